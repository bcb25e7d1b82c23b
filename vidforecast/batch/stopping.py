"""How a batch stops: the signals that end it wait until its workers are stopped and swept."""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

STOP_GRACE_S = 5.0  # how long a stopped worker has to unwind before it is killed
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def signals_deferred() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block has run (the workers stopped and their clips swept),
    then act as they would have. Handlers, not a signal mask: a mask holds one thread, and any other
    thread (the progress bar's, Ray's) would take the signal."""
    if threading.current_thread() is not threading.main_thread():  # only the main thread sets handlers
        yield
        return
    pending: list[int] = []
    old = {sig: signal.signal(sig, lambda signum, _frame: pending.append(signum)) for sig in _SIGNALS}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if pending:
            signal.raise_signal(pending[0])
