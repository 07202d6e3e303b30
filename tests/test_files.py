"""The abort cleanups: a folder another thread still writes into is removed all the same."""

import threading
import time

from quadjax.files import on_abort, run_abort_cleanups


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
    run_abort_cleanups()  # a second call (the grace timer's) finds nothing left to do
    assert not folder.exists()
