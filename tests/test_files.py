"""The abort cleanups: a folder another thread still writes into is removed all the same."""

import threading
import time

from quadjax import files
from quadjax.files import forget_on_abort, on_abort, run_abort_cleanups


def test_a_folder_being_written_is_removed_on_abort(tmp_path):
    folder = tmp_path / "quadjax-xla-test"
    folder.mkdir()
    on_abort(folder)
    stop = time.time() + 0.3

    def writer():  # as JAX's compilation cache does, from its own thread
        i = 0
        while time.time() < stop:
            try:
                (folder / f"entry-{i}").write_bytes(b"x" * 1000)
            except OSError:
                pass
            i += 1

    thread = threading.Thread(target=writer)
    thread.start()
    time.sleep(0.05)
    run_abort_cleanups(attempts=40)
    thread.join()
    assert not folder.exists()
    token = on_abort(folder)
    forget_on_abort(token)  # an owner's finally after the signal: it stays registered
    (folder / "late").mkdir(parents=True)  # a compile still running re-creates it
    run_abort_cleanups()  # the last call before the exit (atexit, or the grace timer)
    assert not folder.exists()
    files._ABORTING[0] = False  # this process goes on: no abort in progress
    files._ABORT_CLEANUPS.clear()
