"""The local engine of ``vidforecast batch``: the clips in this process one after another, or in a
pool of worker processes on this machine.

The pool is its own, not a ``ProcessPoolExecutor``: each worker is handed one clip at a time, so no
clip waits in a worker's queue (after Ctrl-C or SIGTERM none starts), and a worker that is killed
or stopped for running over ``--timeout-s`` fails its own clip only and is replaced (an executor's
pool breaks as a whole). Workers are fresh interpreters in a session of their own, not forks: the
terminal's Ctrl-C (sent to its foreground process group) reaches only this process, which decides,
and nothing is forked from a process whose threads (the renderer's, the progress bar's) may hold
locks. Stopping a worker is SIGTERM, which unwinds its clip's open outputs (their temporary files
are removed); what a worker that had to be killed left behind, :func:`vidforecast.batch.jobs.sweep` removes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from contextlib import suppress
from multiprocessing.connection import Connection, wait
from types import FrameType

from vidforecast.batch.jobs import BatchProgress, BatchRow, ClipJob, run_job, sweep
from vidforecast.batch.stopping import STOP_GRACE_S, signals_deferred
from vidforecast.core.wording import count

_READY = "ready"
_SERVE = "from vidforecast.batch.local_engine import serve; serve()"


FINALIZER_RETRY_S = 0.05  # how soon a signal that landed in a finalizer is delivered again


def _end_by_signal(signum: int, frame: FrameType | None) -> None:
    """A worker's SIGTERM: SystemExit, which unwinds its clip. Inside a finalizer (a ``__del__``,
    a weakref callback: pyrender's renderer, mid-render) Python prints such an exception as a
    traceback and drops it, the clip going on; there the signal is sent again a moment later."""
    while frame is not None:
        code = frame.f_code
        if code.co_name == "__del__" or code.co_filename.endswith("weakref.py"):
            threading.Timer(FINALIZER_RETRY_S, os.kill, (os.getpid(), signum)).start()
            return
        frame = frame.f_back
    raise SystemExit(128 + signum)


def serve() -> None:
    """A worker: clips from stdin, one at a time, each row written back, until stdin ends (or says
    None), or SIGTERM unwinds the clip. ``sys.argv[1]``: its torch threads."""
    signal.signal(signal.SIGTERM, _end_by_signal)
    rows = Connection(os.dup(1), readable=False)
    os.dup2(2, 1)  # what a library prints goes to stderr, not into the rows
    jobs = Connection(os.dup(0), writable=False)
    import torch

    torch.set_num_threads(int(sys.argv[1]))  # the pool's clips share the CPUs, as Ray's one-CPU tasks do
    rows.send(_READY)
    with suppress(EOFError):  # the parent is gone
        while (job := jobs.recv()) is not None:
            rows.send(run_job(job))
    # no clip left to unwind: the parent's SIGTERM, racing this exit, must not raise inside the
    # interpreter's shutdown (an "Exception ignored ... SystemExit" traceback on the batch's stderr)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


class _Worker:
    """A worker process, whether it has started, and the clip it holds, if any."""

    def __init__(self, threads: int):
        posix = os.name == "posix"
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _SERVE, str(threads)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            start_new_session=posix,  # a new process group: POSIX's session, Windows' CREATE_NEW_PROCESS_GROUP
            creationflags=0 if posix else 0x200,
        )
        assert self.proc.stdin is not None and self.proc.stdout is not None  # both pipes, as asked
        self.jobs = Connection(os.dup(self.proc.stdin.fileno()), readable=False)
        self.conn = Connection(os.dup(self.proc.stdout.fileno()), writable=False)
        self.proc.stdin.close()
        self.proc.stdout.close()
        self.ready = False
        self.job: ClipJob | None = None
        self.since = 0.0

    def give(self, job: ClipJob) -> None:
        self.job, self.since = job, time.monotonic()
        with suppress(OSError):  # a worker that ended meanwhile: collect() reports it
            self.jobs.send(job)

    def started(self, ready: list) -> None:
        """Ready once it has imported the pipeline (a clip's time limit starts after that)."""
        if self.conn in ready:
            try:
                self.ready = self.conn.recv() == _READY
            except (EOFError, OSError):
                self.proc.wait()
                raise RuntimeError(f"a batch worker process could not start ({_how(self.proc.returncode)})") from None

    def collect(self, ready: list, timeout_s: float | None) -> BatchRow | None:
        """The clip's row once there is one: sent back, or failed because the worker ended or ran
        over the time; None while it works. Only for a worker holding a clip (``_pool`` watches those)."""
        job = self.job
        assert job is not None, "collect() on a worker without a clip"
        if self.conn in ready:
            try:
                row = self.conn.recv()
            except (EOFError, OSError):
                self.stop()  # reaps it; its clip is swept
                row = _failed(job, f"its worker process ended mid-clip ({_how(self.proc.returncode)})")
        elif timeout_s is not None and time.monotonic() - self.since > timeout_s:
            self.stop()
            row = _failed(job, f"ran over --timeout-s {timeout_s:g} and was stopped")
        else:
            return None
        self.job = None
        return row

    def stop(self, told_to_exit: bool = False) -> None:
        """End the worker (its clip unwinds; if it cannot in time, it is killed and swept). One
        ``told_to_exit`` (sent None) is first given the grace to end by itself: a SIGTERM racing its
        exit could land in a finalizer, where the SystemExit it raises is printed as a traceback."""
        if told_to_exit:
            with suppress(subprocess.TimeoutExpired):
                self.proc.wait(STOP_GRACE_S)
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.jobs.close()
        self.conn.close()
        if self.job is not None:
            # what it started lives on in its process group (an ffmpeg encoder would write a header
            # into the output's temporary file after the sweep): end it first
            if hasattr(os, "killpg"):
                with suppress(OSError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
            sweep(self.job)


def _failed(job: ClipJob, reason: str) -> BatchRow:
    return BatchRow(os.path.basename(job.video), "failed", reason=reason)


def _how(returncode: int | None) -> str:
    if returncode is not None and returncode < 0:
        try:
            return f"killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"killed by signal {-returncode}"
    return f"exit code {returncode}"


def run_local(
    todo: list[ClipJob], progress: BatchProgress, jobs: int | None = None, timeout_s: float | None = None, **_
) -> None:
    """Run ``todo`` on this machine, each row reported to ``progress``: in this process when one at a
    time without a time limit (nothing to isolate), else in a pool of ``jobs`` worker processes."""
    n = min(jobs or 1, len(todo))
    if n == 1 and timeout_s is None:
        progress.start("this machine, one at a time in this process")
        for job in todo:
            progress.done(run_job(job))
        return
    progress.start(f"this machine: {count(n, 'worker')} ({count(os.cpu_count() or 1, 'CPU')})")
    _pool(todo, n, timeout_s, progress)


def _pool(todo: list[ClipJob], n: int, timeout_s: float | None, progress: BatchProgress) -> None:
    threads = max(1, (os.cpu_count() or 1) // n)
    queue = deque(todo)
    workers: list[_Worker] = []
    try:
        while queue or any(w.job is not None for w in workers):
            # one that ended or was stopped is replaced, once the clip it held (if any) is reported
            workers = [w for w in workers if w.proc.poll() is None or w.job is not None]
            while len(workers) < min(n, len(queue) + sum(w.job is not None for w in workers)):
                workers.append(_Worker(threads))
            for w in workers:
                if w.ready and w.job is None and queue:
                    w.give(queue.popleft())
            watched = [w for w in workers if w.job is not None or not w.ready]
            ready = wait([w.conn for w in watched], _wait_s(watched, timeout_s))
            for w in watched:
                if not w.ready:
                    w.started(ready)
                elif (row := w.collect(ready, timeout_s)) is not None:
                    progress.done(row)
    finally:
        with signals_deferred():
            _stop_all(workers)


def _wait_s(watched: list[_Worker], timeout_s: float | None) -> float | None:
    """Until the first clip runs out of time (None: no limit, or no clip yet)."""
    started = [w.since for w in watched if w.job is not None]
    if timeout_s is None or not started:
        return None
    return max(0.0, min(started) + timeout_s - time.monotonic()) + 0.01


def _stop_all(workers: list[_Worker]) -> None:
    """Idle workers are told to exit; busy or starting ones (an interrupt) are stopped, all at once."""
    for w in workers:
        if w.ready and w.job is None:
            with suppress(OSError):  # it has ended already
                w.jobs.send(None)
        elif w.proc.poll() is None:
            w.proc.terminate()
    for w in workers:
        w.stop(
            told_to_exit=w.ready and w.job is None
        )  # the idle ones were sent None above; waits; one that did not end in time is killed, and its clip swept
