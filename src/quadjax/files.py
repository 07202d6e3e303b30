"""Writing files so that nothing half-written is ever left under the final name.

One low module for the file helpers every layer uses (presets, configs, reports, sysid).
"""

import json
import os
import tempfile
from pathlib import Path

__all__ = [
    "forget_on_abort",
    "on_abort",
    "run_abort_cleanups",
    "writable_folder",
    "write_json",
    "write_text",
]

_ABORT_CLEANUPS: dict[int, object] = {}
_ABORTING = [False]
"""Set once :func:`run_abort_cleanups` ran: from then on owners cannot forget their
folders, so the last call before the exit removes whatever a late writer re-created."""


def on_abort(path: str | os.PathLike) -> int:
    """Have the folder ``path`` removed if a signal stops the process first.

    Returns a token for :func:`forget_on_abort` (once its owner has cleaned up).
    """
    token = id(path)
    _ABORT_CLEANUPS[token] = Path(path)
    return token


def forget_on_abort(token: int) -> None:
    """The folder of ``token`` is cleaned up by its owner: no longer on abort.

    After an abort began (a signal), the folder stays registered all the same.
    """
    if not _ABORTING[0]:
        _ABORT_CLEANUPS.pop(token, None)


def run_abort_cleanups(attempts: int = 20) -> None:
    """Remove every folder registered with :func:`on_abort` (a signal handler calls it).

    Another thread may still be writing into a folder (JAX's compilation cache): a
    folder that reappears or is not empty yet is removed again, up to ``attempts``
    times 50 ms apart. Every folder stays registered until its owner forgets it
    (:func:`forget_on_abort`): a thread that re-creates one after this call (a compile
    that was still running) has it removed again by the next call, the grace timer's
    last one before the process exits.
    """
    import shutil
    import time

    _ABORTING[0] = True
    for path in list(_ABORT_CLEANUPS.values()):
        for _ in range(attempts):
            shutil.rmtree(path, ignore_errors=True)
            if not path.exists():
                break
            time.sleep(0.05)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    The text goes to a uniquely named temporary file beside ``path``, which is then renamed
    into place: a crash or a full disk leaves the previous file (or none), never a part
    of one, and two writers never share a temporary file. The temporary file is removed
    on any failure.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path: str | os.PathLike, data: dict) -> Path:
    """Write ``data`` as JSON atomically (:func:`write_text`).

    Non-finite numbers are refused (strict JSON: ``ValueError``), before anything is
    written.
    """
    return write_text(path, json.dumps(data, indent=1, allow_nan=False))


def writable_folder(folder: str | os.PathLike) -> Path:
    """Create ``folder`` if needed and check it takes files, before any work starts.

    Raises:
        ValueError: it cannot be created or written, naming it.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".quadjax-write-test-"):
            pass
    except OSError as e:
        raise ValueError(f"output folder {str(folder)!r} is not writable ({e.strerror})") from None
    return folder
