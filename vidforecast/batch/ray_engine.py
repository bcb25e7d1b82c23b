"""The Ray engine of ``vidforecast batch`` (``--engine ray``): each clip a Ray task on a cluster.

The cluster is the one at ``--address`` (or ``RAY_ADDRESS``), or a local Ray started for the run
and shut down after it. Every worker runs what the local engine runs (:func:`vidforecast.batch.jobs.run_job`)
in a process Ray reuses from clip to clip, so the model is loaded once per worker (the module keeps
it), and reads and writes the same paths: inputs and outputs must be on a filesystem every machine
shares, under the same absolute paths. At most one clip per CPU is handed to the cluster at a
time, each to a worker a warm-up task has readied, so a clip's time limit runs from when it
starts, and after Ctrl-C or SIGTERM no queued clip starts: the running ones are cancelled (their
workers killed) and what they left is swept (:func:`vidforecast.batch.jobs.sweep`). Ray is imported
only here, only for ``--engine ray``.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress

from vidforecast.batch.jobs import BatchProgress, BatchRow, ClipJob, cached_model, run_job, sweep
from vidforecast.batch.stopping import STOP_GRACE_S, signals_deferred
from vidforecast.core.errors import InputError
from vidforecast.core.wording import count

LOCAL_OBJECT_STORE = 256 * 2**20  # only the clips' rows travel through it
_RAY_SETTINGS = {"log_to_driver": False, "logging_level": logging.ERROR}  # a table, not Ray's logs
# Ray has no authentication, and on Linux a Ray started by ray.init listens on every interface (its
# node address is the machine's outward one, and 127.0.0.1 passed as that address is swapped for
# it). With this switch off, as on macOS and Windows, the node's address is the loopback and Ray's
# processes (which inherit the environment) listen only there. Ray reads it at import, and its
# processes read it at their start.
_RAY_CLUSTER_SWITCH = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def ray_clip(job: ClipJob) -> BatchRow:
    """One clip on a Ray worker (the task's name in its process title: ``ray::ray_clip``)."""
    return run_job(job)


def ray_warm_up(weights: str | None) -> None:
    """Import the pipeline and load the model in a worker before its first clip, so a clip's
    ``--timeout-s`` measures the clip, not the worker's start. Weights that do not load are the
    clips' to report."""
    with suppress(Exception):
        cached_model(weights)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise InputError(None, "--engine ray needs Ray, which is not installed: pip install vidforecast[ray]") from None
    return ray


def _check_reachable(address: str) -> None:
    """One sentence, at once, for an address nobody answers at (Ray itself retries for minutes)."""
    if address == "auto":  # the cluster `ray start` began last on this machine: Ray finds it
        return
    host, _, port = address.split("://", 1)[-1].rpartition(":")
    if not host or not port.isdigit():
        raise InputError(None, f"--address {address} is not a Ray address (HOST:PORT, as `ray start --head` prints)")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=5) as conn:
            speaks_grpc = _answers_http2(conn)
    except OSError as err:
        raise InputError(
            None, f"--address {address}: no Ray cluster answers there ({err.strerror or err}); is `ray start` running?"
        ) from None
    if not speaks_grpc:  # Ray would retry for minutes, printing its raw log lines
        raise InputError(
            None,
            f"--address {address}: something answers there, but not a Ray cluster (no gRPC within "
            f"{_ANSWER_S:g} s); give the address `ray start --head` printed",
        )


_ANSWER_S = 5.0  # how long a port is given to answer as Ray's GCS (gRPC over HTTP/2) does
# HTTP/2's client preface and an empty SETTINGS frame: a gRPC server answers with its own SETTINGS frame
_HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def _answers_http2(conn: socket.socket) -> bool:
    """Whether the server on ``conn`` speaks HTTP/2 (as gRPC, Ray's GCS, does): its first frame, within
    ``_ANSWER_S`` seconds, is a SETTINGS frame (type 4). An HTTP/1 server answers with text or closes."""
    conn.settimeout(_ANSWER_S)
    try:
        conn.sendall(_HTTP2_PREFACE)
        head = b""
        while len(head) < 9:
            chunk = conn.recv(9 - len(head))
            if not chunk:
                return False
            head += chunk
    except OSError:  # a timeout too: nothing answered
        return False
    return head[3] == 4


@contextmanager
def _loopback_only(ray) -> Iterator[None]:
    """A Ray started inside the block listens on 127.0.0.1 only (see ``_RAY_CLUSTER_SWITCH``); the
    process's environment and Ray's switch are as before once it ends."""
    from ray._private import ray_constants

    before_env, before_switch = os.environ.get(_RAY_CLUSTER_SWITCH), ray_constants.ENABLE_RAY_CLUSTER
    os.environ[_RAY_CLUSTER_SWITCH] = "0"
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before_switch
        if before_env is None:
            os.environ.pop(_RAY_CLUSTER_SWITCH, None)
        else:
            os.environ[_RAY_CLUSTER_SWITCH] = before_env


@contextmanager
def _connected(ray, address: str | None, jobs: int | None) -> Iterator[str]:
    """Connected to the cluster (a local one started, when no address is given) until the block ends;
    yields where the clips run, with the cluster's size."""
    address = address or os.environ.get("RAY_ADDRESS") or None
    address = None if address == "local" else address
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        if address:
            _check_reachable(address)
            try:
                ray.init(address=address, **_RAY_SETTINGS)
            except (ConnectionError, ValueError, RuntimeError) as err:
                raise InputError(None, f"--address {address}: cannot join the Ray cluster there ({err})") from None
        else:
            cpus = jobs or os.cpu_count() or 1
            # "local": a new Ray even where one is running (ray.init would join the last one `ray start` began)
            with _loopback_only(ray):
                ray.init(
                    address="local",
                    num_cpus=cpus,
                    include_dashboard=False,
                    object_store_memory=LOCAL_OBJECT_STORE,
                    **_RAY_SETTINGS,
                )
        for sig, handler in handlers.items():  # Ray's own SIGTERM handler aborts the process, unwinding nothing
            if handler is not None:
                signal.signal(sig, handler)
        nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
        cpus = int(ray.cluster_resources().get("CPU", 0))
        at = f"the Ray cluster at {address}" if address else "a local Ray started for this run"
        yield f"{at}: {count(nodes, 'node')}, {count(cpus, 'CPU')}"
    finally:
        with signals_deferred():  # a local Ray is shut down however the batch ends
            ray.shutdown()


def run_ray(
    todo: list[ClipJob],
    progress: BatchProgress,
    jobs: int | None = None,
    address: str | None = None,
    timeout_s: float | None = None,
) -> None:
    """Run ``todo`` as Ray tasks, each row reported to ``progress``; ``jobs`` caps the clips at once
    (default: the cluster's CPUs)."""
    ray = _import_ray()
    with _sigterm_as_interrupt(), _connected(ray, address, jobs) as where:
        progress.start(where)
        slots = jobs or max(1, int(ray.cluster_resources().get("CPU", 1)))
        _run_tasks(ray, todo, progress, slots, timeout_s)


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM still ends the batch with 128 + 15. Inside Ray's waits a SystemExit raised by a signal
    handler comes out as exit code 1, a KeyboardInterrupt comes out as itself: so SIGTERM raises
    KeyboardInterrupt here, and is told apart by the note it leaves."""
    got: list[int] = []

    def on_term(signum: int, _frame) -> None:
        got.append(signum)
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():  # only the main thread sets handlers
        yield
        return
    old = signal.signal(signal.SIGTERM, on_term)
    try:
        yield
    except KeyboardInterrupt:
        if got:
            raise SystemExit(128 + got[0]) from None
        raise
    finally:
        signal.signal(signal.SIGTERM, old)


def _run_tasks(ray, todo: list[ClipJob], progress: BatchProgress, slots: int, timeout_s: float | None) -> None:
    # max_retries=0: a clip whose worker died is reported, not run again behind the user's back
    clip = ray.remote(num_cpus=1, max_retries=0)(ray_clip)
    warm = ray.remote(num_cpus=1, max_retries=0)(ray_warm_up)
    queue = list(todo)
    # object ref -> (its clip, when it was handed out); (None, 0) for a warm-up, which holds a slot
    # until its worker is ready: at the start, and in place of a worker a clip's end killed
    running: dict = {warm.remote(todo[0].weights): (None, 0.0) for _ in range(min(slots, len(todo)))}
    gone: list[ClipJob] = []  # clips whose worker was killed
    try:
        while queue or running:
            while queue and len(running) < slots:
                job = queue.pop(0)
                running[clip.remote(job)] = (job, time.monotonic())
            ready, _ = ray.wait(list(running), num_returns=1, timeout=_wait_s(running, timeout_s))
            ended = [(job, *_row(ray, ref, job)) for ref in ready if (job := running.pop(ref)[0]) is not None]
            for ref, (job, since) in list(running.items()):
                if job is not None and timeout_s is not None and time.monotonic() - since > timeout_s:
                    _cancel(ray, {ref: running.pop(ref)})
                    ended.append((job, BatchRow(os.path.basename(job.video), "failed", reason=_over(timeout_s)), True))
            for job, row, worker_gone in ended:
                progress.done(row)
                if worker_gone:
                    gone.append(job)
                    if queue:
                        running[warm.remote(todo[0].weights)] = (None, 0.0)
    finally:
        with signals_deferred():
            _cancel(ray, running)
            # swept when each died, and once more now: an encoder the killed worker had just started
            # lives on and may have made its temporary file again (it exits when its input ends)
            for job in gone + [job for job, _ in running.values() if job is not None]:
                sweep(job, wait_s=1.0)


def _over(timeout_s: float) -> str:
    return f"ran over --timeout-s {timeout_s:g} and was stopped"


def _wait_s(running: dict, timeout_s: float | None) -> float | None:
    """Until the first clip runs out of time (None: no limit, or only warm-ups running)."""
    started = [since for job, since in running.values() if job is not None]
    if timeout_s is None or not started:
        return None
    return max(0.0, min(started) + timeout_s - time.monotonic()) + 0.01


def _row(ray, ref, job: ClipJob) -> tuple[BatchRow, bool]:
    """The clip's row, or why its worker could not send one (killed, out of memory, its node lost);
    and whether the worker died."""
    try:
        return ray.get(ref), False
    except ray.exceptions.RayError as err:
        sweep(job)
        why = str(err).strip().splitlines()[0] if str(err).strip() else ""
        reason = f"its Ray worker died mid-clip ({type(err).__name__}: {why})"
        return BatchRow(os.path.basename(job.video), "failed", reason=reason), True


def _cancel(ray, running: dict) -> None:
    """Cancel the tasks (their workers are killed), wait for them to end, sweep what they left."""
    refs = list(running)
    if not refs:
        return
    for ref in refs:
        ray.cancel(ref, force=True)
    ray.wait(refs, num_returns=len(refs), timeout=STOP_GRACE_S)
    for job, _ in running.values():
        if job is not None:
            sweep(job)
