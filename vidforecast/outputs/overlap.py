"""Overlap video I/O with rendering: read frames ahead and write them behind, in threads.

Decoding (OpenCV) and writing to the encoder's pipe release the GIL, so on a 2-core machine
they run beside the main thread's drawing instead of after it (at 720p they are ~6 ms of a
~35 ms frame). Queues are bounded, so memory stays at a few frames; an error in a thread is
raised again in the caller, at its next call or when the block ends.

The threads are not daemons, and every way out of the caller (an interrupt included, even one that
lands while ``Thread.start`` waits for the thread) ends them: a thread still inside OpenCV when the
interpreter shuts down is ended by a forced unwind, which OpenCV's catch-all handlers swallow, and
the process aborts ("FATAL: exception not rethrown") instead of exiting with its own code.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import suppress
from typing import Generic, TypeVar

T = TypeVar("T")
_DONE = object()


def read_ahead(items: Iterable[T], depth: int = 4) -> Iterator[T]:
    """Yield ``items`` in order while a thread produces up to ``depth`` of them in advance."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def offer(entry) -> bool:
        """Put unless the consumer has stopped (then a full queue would block forever), or the
        interpreter is shutting down with this generator never closed (a caller that kept it and
        raised: the main thread is no longer alive while shutdown waits for this thread)."""
        while not stop.is_set() and threading.main_thread().is_alive():
            try:
                q.put(entry, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in items:
                if not offer((item, None)):
                    return
            offer((_DONE, None))
        except BaseException as err:  # handed to the consumer
            offer((_DONE, err))

    thread = threading.Thread(target=produce, name="read-ahead")
    try:
        thread.start()
        while True:
            item, err = q.get()
            if err is not None:
                raise err
            if item is _DONE:
                return
            yield item
    finally:
        stop.set()  # the thread ends at its next item, even if this join is cut short
        with suppress(RuntimeError):  # start() was interrupted before the thread said it had started
            thread.join(timeout=5)


class WriteBehind(Generic[T]):
    """``put(item)`` returns at once; a thread calls ``write(item)`` on each, in order.

    Use as a context manager: leaving the block waits for every write to finish, and raises the
    first error a write raised (an error also surfaces at the next ``put``).
    """

    def __init__(self, write: Callable[[T], None], depth: int = 4, abandon_after_s: float = 5.0):
        self._write = write
        self._q: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="write-behind")
        self._closed = self._discard = False
        # A block left by an exception waits this long for a write in progress (a stalled ffmpeg
        # pipe would block forever), so that the caller's clean-up, e.g. killing ffmpeg, can run.
        self.abandon_after_s = abandon_after_s

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is _DONE:
                return
            if self._error is None and not self._discard:
                try:
                    self._write(item)
                except BaseException as err:
                    self._error = err

    def put(self, item: T) -> None:
        if self._thread.ident is None or self._closed:  # never started, or its block has ended
            raise RuntimeError("WriteBehind.put outside its with block: no thread would write the item")
        if self._error is not None:
            raise self._error
        self._q.put(item)

    def __enter__(self) -> WriteBehind[T]:
        try:
            self._thread.start()
        except BaseException:  # an interrupt while start() waits: the thread may run, so tell it to end
            self._q.put(_DONE)
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self._closed = True
        if exc_type is not None:  # the output is being abandoned: what is queued is not written
            self._discard = True
            with suppress(queue.Empty):
                while True:
                    self._q.get_nowait()
        self._q.put(_DONE)  # room for it: the queue was just emptied, or the thread is taking items
        self._thread.join(timeout=None if exc_type is None else self.abandon_after_s)
        if exc_type is None and self._error is not None:
            raise self._error
