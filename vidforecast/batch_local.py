"""The local engine of ``vidforecast batch``: the clips in this process one after another, or in a
pool of worker processes on this machine.

The pool is its own, not a ``ProcessPoolExecutor``: each worker is handed one clip at a time, so no
clip waits in a worker's queue (after Ctrl-C or SIGTERM none starts), and a worker that is killed
or stopped for running over ``--timeout-s`` fails its own clip only and is replaced (an executor's
pool breaks as a whole). Ctrl-C reaches every process of the terminal's process group: workers
ignore it, and the parent, which gets it too, stops them with SIGTERM, which unwinds each clip's
open outputs (their temporary files are removed); what a worker that had to be killed left behind,
:func:`vidforecast.batch.sweep` removes. Workers are forked from a fork server that has imported the
pipeline once (quick to start, and no fork of a process running threads: the progress bar's, torch's).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from multiprocessing.connection import wait

from vidforecast import batch
from vidforecast.batch import BatchProgress, BatchRow, ClipJob
from vidforecast.wording import count

STOP_GRACE_S = 5.0  # how long a stopped worker has to unwind before it is killed
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def signals_deferred() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block has run (a worker started and recorded, the workers
    stopped and their clips swept), then act as they would have. Handlers, not a signal mask: a
    mask holds one thread, and any other thread (the progress bar's, Ray's) would take the signal."""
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


def _end_by_signal(signum: int, _frame) -> None:
    raise SystemExit(128 + signum)


def _serve(conn, threads: int) -> None:
    """A worker: one clip at a time until told to stop (None) or stopped (SIGTERM unwinds the clip)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what Ctrl-C does
    signal.signal(signal.SIGTERM, _end_by_signal)
    import torch

    torch.set_num_threads(threads)  # the pool's clips share the CPUs, as Ray's one-CPU tasks do
    try:
        while (job := conn.recv()) is not None:
            conn.send(batch._one(job))
    except EOFError:  # the parent is gone
        pass


class _Worker:
    """A worker process and the clip it holds, if any."""

    def __init__(self, ctx, threads: int):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child, threads), daemon=True, name="vidforecast batch worker")
        self.proc.start()
        child.close()
        self.job: ClipJob | None = None
        self.since = 0.0

    def give(self, job: ClipJob) -> None:
        self.job, self.since = job, time.monotonic()
        with suppress(OSError):  # a worker that ended meanwhile: collect() reports it
            self.conn.send(job)

    def collect(self, ready: list, timeout_s: float | None) -> BatchRow | None:
        """The clip's row once there is one: sent back, or failed because the worker ended or ran
        over the time; None while it works."""
        job = self.job
        if self.conn in ready or self.proc.sentinel in ready:
            try:
                row = self.conn.recv()
            except (EOFError, OSError):
                self.proc.join(STOP_GRACE_S)
                row = _failed(job, f"its worker process ended mid-clip ({_how(self.proc.exitcode)})")
                batch.sweep(job)
        elif timeout_s is not None and time.monotonic() - self.since > timeout_s:
            self.stop()
            row = _failed(job, f"ran over --timeout-s {timeout_s:g} and was stopped")
        else:
            return None
        self.job = None
        return row

    def stop(self) -> None:
        """End the worker (its clip unwinds; if it cannot in time, it is killed and swept)."""
        self.proc.terminate()
        self.proc.join(STOP_GRACE_S)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        if self.job is not None:
            batch.sweep(self.job)


def _failed(job: ClipJob, reason: str) -> BatchRow:
    return BatchRow(os.path.basename(job.video), "failed", reason=reason)


def _how(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


def run_local(
    todo: list[ClipJob], progress: BatchProgress, jobs: int | None = None, timeout_s: float | None = None, **_
) -> None:
    """Run ``todo`` on this machine, each row reported to ``progress``: in this process when one at a
    time without a time limit (nothing to isolate), else in a pool of ``jobs`` worker processes."""
    n = min(jobs or 1, len(todo))
    if n == 1 and timeout_s is None:
        progress.start("this machine, one at a time in this process")
        for job in todo:
            progress.done(batch._one(job))
        return
    progress.start(f"this machine: {count(n, 'worker')} ({count(os.cpu_count() or 1, 'CPU')})")
    _pool(todo, n, timeout_s, progress)


def _context():
    """A fork server that has imported the pipeline, where there is one; else spawn."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload([__name__])
    return ctx


def _pool(todo: list[ClipJob], n: int, timeout_s: float | None, progress: BatchProgress) -> None:
    ctx = _context()
    threads = max(1, (os.cpu_count() or 1) // n)
    queue = deque(todo)
    workers: list[_Worker] = []
    try:
        while queue or any(w.job is not None for w in workers):
            workers = [w for w in workers if w.proc.is_alive()]  # one that ended or was stopped is replaced
            for w in workers:
                if w.job is None and queue:
                    w.give(queue.popleft())
            while len(workers) < n and queue:
                with signals_deferred():
                    workers.append(_Worker(ctx, threads))
                workers[-1].give(queue.popleft())
            busy = [w for w in workers if w.job is not None]
            ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], _wait_s(busy, timeout_s))
            for w in busy:
                if (row := w.collect(ready, timeout_s)) is not None:
                    progress.done(row)
    finally:
        with signals_deferred():
            _stop_all(workers)


def _wait_s(busy: list[_Worker], timeout_s: float | None) -> float | None:
    """Until the first busy worker's clip runs out of time (None: no limit)."""
    if timeout_s is None:
        return None
    return max(0.0, min(w.since for w in busy) + timeout_s - time.monotonic()) + 0.01


def _stop_all(workers: list[_Worker]) -> None:
    """Idle workers are told to exit; busy ones (an interrupt) are stopped, all at once."""
    for w in workers:
        if w.job is None:
            with suppress(OSError):  # it has ended already
                w.conn.send(None)
        else:
            w.proc.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for w in workers:
        w.proc.join(max(0.0, deadline - time.monotonic()))
    for w in workers:
        w.stop()  # a worker that did not end in time is killed, and its clip swept
