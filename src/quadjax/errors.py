"""How the console scripts report what a user can fix: one ``error:`` line, exit 2."""

import sys

from quadjax.optional import MissingExtraError

__all__ = ["USER_ERRORS", "fail"]

USER_ERRORS = (
    ValueError, OSError, MissingExtraError, MemoryError, RecursionError, OverflowError
)  # fmt: skip
"""What a console script reports as one ``error:`` line and exit status 2: bad input
(``ValueError``: configs, checkpoints), files and disks (``OSError``: a read-only or full
disk), a missing extra, and inputs too large or too deep for this machine."""


def fail(e: BaseException) -> int:
    """Print ``e`` as one ``error:`` line on stderr; returns the exit status 2."""
    if isinstance(e, OSError) and e.strerror:
        where = e.filename if e.filename is not None else ""
        text = f"{where}: {e.strerror}" if where else e.strerror
    elif isinstance(e, MemoryError):
        text = "not enough memory for this input (make it smaller)"
    elif isinstance(e, RecursionError):
        text = "the input is nested too deeply"
    else:
        text = str(e) or type(e).__name__
    print(f"error: {text}", file=sys.stderr)
    return 2
