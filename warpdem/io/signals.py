"""Writes that a Ctrl-C must not cut in half (`uninterrupted`)."""

from __future__ import annotations

import contextlib
import signal
import threading


@contextlib.contextmanager
def uninterrupted():
    """Defer SIGINT (Ctrl-C) to the end of the block, then act on it as the handler in place
    before would have (KeyboardInterrupt by default), so that a file being written is left
    whole: an HDF5 group half created, a time series with some columns appended and others
    not. Outside the main thread, where no handler can be set, the block runs as it is; if
    the block raises, that exception goes on and a deferred Ctrl-C is dropped (the run stops
    on the exception already). Usable as a decorator."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(frame))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        if callable(previous):
            previous(signal.SIGINT, caught[0])
        elif previous != signal.SIG_IGN:
            raise KeyboardInterrupt
