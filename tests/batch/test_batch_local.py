"""The local engine's pool: a worker killed mid-clip or a clip over ``--timeout-s`` fails that clip
alone, with its reason, leaves no temporary file, and the rerun finishes only what is missing."""

import os
import signal
import time
from pathlib import Path

import pytest
from helpers.batch import batch_cli, clip_copies, hidden, holder, needs_render, start_batch, table_rows, wait_until

from vidforecast.batch.jobs import ClipJob, sweep
from vidforecast.core.files import lock_path
from vidforecast.inputs.mocap_places import user_mocap_cache


@needs_render
@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="finding the worker's process needs /proc")
def test_a_killed_pool_worker_fails_its_clip_only_and_the_rerun_finishes_it(tmp_path):
    in_dir, out = clip_copies(tmp_path / "in", ["a", "b"], frames=60, broken=("c",)), tmp_path / "out"
    proc = start_batch(in_dir, out, "--jobs", "2")
    wait_until(proc, lambda: any(".a_forecast.mp4." in n and n.endswith(".mp4") for n in hidden(out)), "a's render")
    worker = holder(Path(os.path.realpath(out)) / ".a_forecast.mp4.lock")
    assert worker is not None and worker != proc.pid
    os.kill(worker, signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=600)
    rows = table_rows(stdout)
    assert proc.returncode == 1, stderr.decode()
    assert rows["a.mp4"][2:] == ("failed", "its worker process ended mid-clip (killed by SIGKILL)")
    assert rows["b.mp4"][2] == "done" and rows["c.mp4"][2] == "failed"
    assert hidden(out) == [] and not (out / "a_forecast.mp4").exists()
    code, again, err = batch_cli(in_dir, out, "--jobs", "2")
    assert code == 1 and [r[2] for r in again.values()] == ["done", "skipped", "failed"], err
    assert hidden(out) == []


@pytest.mark.slow
@needs_render
@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_clip_over_the_time_limit_is_stopped_and_the_others_go_on(tmp_path, jobs):
    """The full-length copies each run for longer than 3 s; the broken clip fails at once, for its own reason."""
    in_dir, out = clip_copies(tmp_path / "in", ["a", "b"], broken=("c",)), tmp_path / "out"
    code, rows, err = batch_cli(in_dir, out, "--jobs", jobs, "--timeout-s", "3")
    assert code == 1, err
    for clip in ("a.mp4", "b.mp4"):
        assert rows[clip][2:] == ("failed", "ran over --timeout-s 3 and was stopped")
    assert "cannot be opened as a video" in rows["c.mp4"][3]
    assert hidden(out) == [] and not list(out.glob("*_forecast.*"))


def test_sweep_removes_what_a_killed_clip_left_and_nothing_a_live_run_holds(tmp_path):
    fcntl = pytest.importorskip("fcntl")
    in_dir, out = tmp_path / "in", tmp_path / "out"
    (in_dir / "a").mkdir(parents=True)
    out.mkdir()
    left = [".a_forecast.mp4.k2j3.mp4", ".a_forecast.mp4.lock", ".a_forecast.json.x9.json"]
    left += [".a_forecast.made_from.json.q1.json", ".a_forecast.made_from.json.lock"]
    for name in [*left, ".b_forecast.mp4.live.mp4", "a_forecast.mp4", "b_forecast.mp4"]:
        (out / name).write_bytes(b"x")
    (in_dir / "a.mp4").write_bytes(b"video a")
    cached = user_mocap_cache(in_dir / "a.mp4").parent  # where run builds a's estimate
    cached.mkdir(parents=True)
    for partial in (".mocap.partial-1234", ".mocap.partial-live"):
        (cached / partial).mkdir()
        (cached / partial / "00000_prediction_result.pkl").write_bytes(b"x")
    held = os.open(lock_path(out / "b_forecast.mp4"), os.O_RDWR | os.O_CREAT, 0o666)  # a live run writing b
    fcntl.flock(held, fcntl.LOCK_EX)
    building = os.open(lock_path(cached / ".mocap.partial-live"), os.O_RDWR | os.O_CREAT, 0o666)  # a live estimate
    fcntl.flock(building, fcntl.LOCK_EX)
    try:
        for clip in ("a", "b"):
            sweep(ClipJob(str(in_dir / f"{clip}.mp4"), str(out), True, None, "auto"), wait_s=0.3)
    finally:
        os.close(held)
        os.close(building)
    assert sorted(p.name for p in out.iterdir()) == [".b_forecast.mp4.live.mp4", ".b_forecast.mp4.lock"] + [
        "a_forecast.mp4",
        "b_forecast.mp4",
    ]
    assert sorted(p.name for p in cached.iterdir()) == sorted(
        [".mocap.partial-live", lock_path(cached / ".mocap.partial-live").name]
    )


def test_a_worker_that_dies_while_another_reports_still_has_its_clip_reported(monkeypatch):
    """The race a review found: worker B is killed right after the wait that woke for worker A's row.
    The next pass dropped every dead worker, B's clip with it, and the batch ended on a KeyError."""
    from vidforecast.batch import local_engine as batch_local

    made = []

    class Proc:
        def __init__(self):
            self.returncode = None

        def poll(self):
            return self.returncode

    class Conn:
        def send(self, item):
            pass

    class FakeWorker:
        def __init__(self, threads):
            self.proc, self.conn, self.jobs = Proc(), Conn(), Conn()
            self.ready, self.job, self.since = False, None, 0.0
            made.append(self)

        def started(self, ready):
            self.ready = self.conn in ready

        def give(self, job):
            self.job = job

        def collect(self, ready, timeout_s):
            if self.conn not in ready:
                return None
            how = "done" if self.proc.returncode is None else "its worker process ended mid-clip"
            row, self.job = batch_local.BatchRow(os.path.basename(self.job.video), how), None
            return row

        def stop(self, told_to_exit=False):
            pass

    passes = []

    def fake_wait(conns, timeout):
        passes.append(len(conns))
        if len(passes) == 1:
            return conns  # both workers started
        a, b = made
        if len(passes) == 2:
            b.proc.returncode = -9  # B is killed just as A's row arrives
            return [a.conn]
        return [w.conn for w in made if w.conn in conns]  # B's pipe at its end

    monkeypatch.setattr(batch_local, "_Worker", FakeWorker)
    monkeypatch.setattr(batch_local, "wait", fake_wait)
    rows = []

    class Progress:
        def done(self, row):
            rows.append(row)

    jobs = [ClipJob(f"/in/{name}.mp4", "/out", False, None, "auto") for name in ("a", "b")]
    batch_local._pool(jobs, 2, None, Progress())
    assert sorted((r.clip, r.status) for r in rows) == [
        ("a.mp4", "done"),
        ("b.mp4", "its worker process ended mid-clip"),
    ]


def test_idle_workers_told_to_exit_end_by_themselves_not_by_a_sigterm():
    """A SIGTERM racing an idle worker's own exit once printed a traceback on a finished batch's
    stderr (its SystemExit raised inside a finalizer); told to exit, they are now left to do so."""
    from multiprocessing.connection import wait

    from vidforecast.batch import local_engine as batch_local

    workers = [batch_local._Worker(1) for _ in range(2)]
    try:
        deadline = time.monotonic() + 300
        while not all(w.ready for w in workers) and time.monotonic() < deadline:
            ready = wait([w.conn for w in workers if not w.ready], 1.0)
            for w in workers:
                if not w.ready:
                    w.started(ready)
        assert all(w.ready for w in workers), "the workers did not start"
    finally:
        batch_local._stop_all(workers)
    assert [w.proc.returncode for w in workers] == [0, 0]  # 143: ended by the SIGTERM's SystemExit


def test_a_workers_signal_inside_a_finalizer_is_sent_again_not_dropped(monkeypatch):
    """Seen mid-render: the SIGTERM that unwinds a clip landed in pyrender's Renderer.__del__, where
    Python printed the SystemExit as a traceback and dropped it. It is now delivered again."""
    import sys

    from vidforecast.batch import local_engine as batch_local

    sent = []
    monkeypatch.setattr(batch_local.os, "kill", lambda pid, sig: sent.append((pid, sig)))

    class Finalized:
        def __del__(self):
            batch_local._end_by_signal(signal.SIGTERM, sys._getframe())

    Finalized()  # its __del__ runs at once
    deadline = time.monotonic() + 5
    while not sent and time.monotonic() < deadline:
        time.sleep(0.01)
    assert sent == [(os.getpid(), signal.SIGTERM)]
    with pytest.raises(SystemExit) as raised:  # anywhere else: at once
        batch_local._end_by_signal(signal.SIGTERM, sys._getframe())
    assert raised.value.code == 128 + signal.SIGTERM
