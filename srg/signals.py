"""How a long command stops when it is told to: SIGTERM and SIGHUP (a batch system's time limit,
`kill`, a closed terminal) and SIGINT (Ctrl-C) raise `Stopped` in the main thread, so every
`finally` on the way out runs: the sweep's spawn workers are terminated, the pipeline's stages
stopped and logged, locks released, and nothing half-written is renamed into place (rows are
appended whole, checkpoints written to a temporary file first). A rerun continues from there."""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Callable

STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)


class Stopped(BaseException):
    """A signal asked the command to stop. A BaseException, as KeyboardInterrupt is, so that no
    `except Exception` on the way out takes it for an error of the work."""

    def __init__(self, signum: int):
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = signum


def raise_stopped_on_signals() -> Callable[[], None]:
    """From now on STOP_SIGNALS raise `Stopped`; returns what puts the earlier handlers back.
    Signals reach only the main thread's handlers, so elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def stop(signum, frame):
        raise Stopped(signum)

    before = {signum: signal.signal(signum, stop) for signum in STOP_SIGNALS}

    def restore() -> None:
        for signum, handler in before.items():
            signal.signal(signum, handler)
    return restore


@contextmanager
def stop_on_signals():
    """Within the block, STOP_SIGNALS raise `Stopped` (`raise_stopped_on_signals`)."""
    restore = raise_stopped_on_signals()
    try:
        yield
    finally:
        restore()
