"""Issue 17: ``vidforecast batch --engine ray``: the same rows and byte-equal JSON as ``--engine local``;
a clip that raises, whose worker is killed, or that runs over ``--timeout-s`` fails alone, leaves no
temporary file, and a rerun finishes only what is missing; Ctrl-C ends it as it ends the local engine."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.batch import (
    batch_cli,
    clip_copies,
    hidden,
    holder,
    interrupt,
    needs_render,
    rerun_finishes,
    start_batch,
    table_rows,
    wait_until,
)

from vidforecast.batch import runner as batch
from vidforecast.batch.runner import run_batch
from vidforecast.core.errors import InputError

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install vidforecast[ray]; make install does)")


@pytest.fixture(scope="module")
def cluster():
    """A Ray head of 2 CPUs started as a user would (``ray start --head``), its address; stopped after."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ray_cli = Path(sys.executable).with_name("ray")
    head = subprocess.Popen(
        [str(ray_cli), "start", "--head", "--block", f"--port={port}", "--num-cpus=2", "--node-ip-address=127.0.0.1"]
        + ["--include-dashboard=false", "--disable-usage-stats"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.monotonic() + 120
    while subprocess.run([str(ray_cli), "status", f"--address=127.0.0.1:{port}"], capture_output=True).returncode:
        assert head.poll() is None and time.monotonic() < deadline, "ray start --head did not come up"
        time.sleep(1)
    yield f"127.0.0.1:{port}"
    head.send_signal(signal.SIGTERM)
    head.wait(timeout=60)


@needs_render
@pytest.mark.slow
def test_ray_gives_the_local_engines_rows_and_byte_equal_json(tmp_path):
    """A local Ray started for the run (2 CPUs), as without --address; one clip broken."""
    in_dir = clip_copies(tmp_path / "in", ["a", "b"], broken=("c",))
    code_local, local, _ = batch_cli(in_dir, tmp_path / "local", "--jobs", "2")
    code_ray, on_ray, err = batch_cli(in_dir, tmp_path / "ray", "--engine", "ray", "--jobs", "2")
    assert code_local == code_ray == 1, err
    assert [r[2] for r in on_ray.values()] == ["done", "done", "failed"]
    assert {c: r[:3] for c, r in on_ray.items()} == {c: r[:3] for c, r in local.items()}
    assert on_ray["c.mp4"][3] == local["c.mp4"][3] and "cannot be opened as a video" in on_ray["c.mp4"][3]
    for name in ("a", "b"):
        js = f"{name}_forecast.json"
        assert (tmp_path / "ray" / js).read_bytes() == (tmp_path / "local" / js).read_bytes()
    assert hidden(tmp_path / "ray") == []
    code, again, err = batch_cli(in_dir, tmp_path / "ray", "--engine", "ray", "--jobs", "2")
    assert code == 1 and [r[2] for r in again.values()] == ["skipped", "skipped", "failed"], err


@needs_render
@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="finding the worker's process needs /proc")
def test_a_killed_worker_fails_its_clip_only_and_the_rerun_finishes_it(tmp_path, cluster):
    in_dir, out = clip_copies(tmp_path / "in", ["a", "b"], broken=("c",)), tmp_path / "out"
    proc = start_batch(in_dir, out, "--engine", "ray", "--address", cluster)
    lock = Path(os.path.realpath(out)) / ".a_forecast.mp4.lock"
    wait_until(proc, lambda: any(".a_forecast.mp4." in n and n.endswith(".mp4") for n in hidden(out)), "a's render")
    worker = holder(lock)
    assert worker is not None and Path(f"/proc/{worker}/cmdline").read_bytes().startswith(b"ray::ray_clip")
    os.kill(worker, signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=600)
    rows = table_rows(stdout)
    assert proc.returncode == 1, stderr.decode()
    assert rows["a.mp4"][2] == "failed" and "its Ray worker died mid-clip (WorkerCrashedError" in rows["a.mp4"][3]
    assert rows["b.mp4"][2] == "done" and rows["c.mp4"][2] == "failed"
    assert hidden(out) == [] and not (out / "a_forecast.mp4").exists()
    code, again, err = batch_cli(in_dir, out, "--engine", "ray", "--address", cluster)
    assert code == 1 and [r[2] for r in again.values()] == ["done", "skipped", "failed"], err
    assert hidden(out) == []


@needs_render
@pytest.mark.slow
def test_a_clip_over_the_time_limit_is_stopped_and_said(tmp_path, cluster):
    """Every full-length copy runs for longer than 3 s; the broken clip fails at once, for its own reason."""
    in_dir, out = clip_copies(tmp_path / "in", ["a", "b"], broken=("c",)), tmp_path / "out"
    code, rows, err = batch_cli(in_dir, out, "--engine", "ray", "--address", cluster, "--timeout-s", "3")
    assert code == 1, err
    for clip in ("a.mp4", "b.mp4"):
        assert rows[clip][2:] == ("failed", "ran over --timeout-s 3 and was stopped")
    assert "cannot be opened as a video" in rows["c.mp4"][3]
    assert hidden(out) == [] and not list(out.glob("*_forecast.*"))


@needs_render
@pytest.mark.slow
def test_ctrl_c_cancels_the_running_clips_starts_no_queued_one_and_the_rerun_finishes(tmp_path, cluster):
    names = ["a", "b", "c"]
    in_dir, out = clip_copies(tmp_path / "in", names, frames=40), tmp_path / "out"
    proc = start_batch(in_dir, out, "--engine", "ray", "--address", cluster)
    wait_until(proc, lambda: any(n.endswith(".mp4") and ".mp4." in n for n in hidden(out)), "a render")
    took, started_after = interrupt(proc, out, signal.SIGINT, True, queued="c_forecast")
    err = proc.stderr.read().decode()
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert took < 20 and started_after == []
    assert hidden(out) == []
    rerun_finishes(in_dir, out, names, "--engine", "ray", "--address", cluster)


def test_an_address_nobody_answers_at_is_one_sentence_at_once(tmp_path, monkeypatch):
    monkeypatch.setattr(batch, "require_renderer", lambda hint: None)
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "a.mp4").write_bytes(b"never read")
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    start = time.monotonic()
    with pytest.raises(InputError) as err:
        run_batch(tmp_path / "in", tmp_path / "out", engine="ray", address=f"127.0.0.1:{port}")
    assert str(err.value).startswith(f"--address 127.0.0.1:{port}: no Ray cluster answers there (")
    assert time.monotonic() - start < 10 and not ray.is_initialized()
    with pytest.raises(InputError, match="is not a Ray address"):
        run_batch(tmp_path / "in", tmp_path / "out", engine="ray", address="nowhere")


def test_without_ray_the_engine_says_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setattr(batch, "require_renderer", lambda hint: None)
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "a.mp4").write_bytes(b"never read")
    with pytest.raises(
        InputError, match=r"--engine ray needs Ray, which is not installed: pip install vidforecast\[ray\]"
    ):
        run_batch(tmp_path / "in", tmp_path / "out", engine="ray")


def test_the_local_engine_never_imports_ray(tmp_path):
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "a.mp4").write_bytes(b"never read")
    code = (
        "import sys; from vidforecast.batch import jobs, local_engine, runner; "
        "runner.require_renderer = lambda hint: None; "
        "local_engine.run_job = lambda job: jobs.BatchRow('a.mp4', 'done'); "
        f"rows = runner.run_batch({str(tmp_path / 'in')!r}, {str(tmp_path / 'out')!r}, jobs=1); "
        "print(rows[0].status, 'ray' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.split() == [
        "done",
        "False",
    ]


# Run in a fresh interpreter, so that nothing else of this test module (its `ray start` cluster, a
# driver that joined it) is among the processes looked at: this one's Ray and what it started.
_LISTENING = """
import contextlib, json, os, sys
from pathlib import Path
import ray
from vidforecast.batch import ray_engine

def descendants(root):
    parent = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, IndexError):
            parent[int(stat.parent.name)] = int(stat.read_text().rsplit(")", 1)[1].split()[1])
    found, grew = {root}, True
    while grew:
        more = {pid for pid, ppid in parent.items() if ppid in found} - found
        found |= more
        grew = bool(more)
    return found

def listening_beyond_loopback(pids):
    inodes = set()
    for pid in pids:
        for fd in Path(f"/proc/{pid}/fd").glob("*"):
            with contextlib.suppress(OSError):
                link = os.readlink(fd)
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
    loopback = {"0100007F", "00000000000000000000000001000000", "0000000000000000FFFF00000100007F"}
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in open(table).readlines()[1:]:
            cells = line.split()
            address = cells[1].split(":")[0]
            if cells[3] == "0A" and cells[9] in inodes and address not in loopback:
                found.append(cells[1])
    return found

with ray_engine._connected(ray, None, 1):
    assert ray.get(ray.remote(lambda: 1).remote()) == 1  # a worker started too
    opened = listening_beyond_loopback(descendants(os.getpid()))
print(json.dumps({"opened": opened, "switch": os.environ.get(ray_engine._RAY_CLUSTER_SWITCH)}))
"""


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads the listening sockets from Linux's /proc")
def test_a_local_ray_listens_on_the_loopback_only():
    """Ray has no authentication: the Ray a batch starts for itself must not be reachable from outside."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    r = subprocess.run([sys.executable, "-c", _LISTENING], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert result["opened"] == [], f"Ray listens beyond the loopback: {result['opened']}"
    assert result["switch"] is None  # the environment as it was


@pytest.mark.slow
@needs_render
def test_an_address_where_something_else_answers_is_one_sentence_in_seconds(tmp_path):
    """An open port that is no Ray (here Python's http.server) had Ray retry for minutes, printing its log."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen(
        [sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline, "http.server did not come up"
                time.sleep(0.1)
        (tmp_path / "in").mkdir()
        (tmp_path / "in" / "a.mp4").write_bytes(b"never read")
        start = time.monotonic()
        proc = start_batch(tmp_path / "in", tmp_path / "out", "--engine", "ray", "--address", f"127.0.0.1:{port}")
        try:
            _, stderr = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            pytest.fail("batch --engine ray at a port that is no Ray ran past 60 s")
        err = " ".join(stderr.decode().split())
        assert proc.returncode == 1 and time.monotonic() - start < 30, err
        assert err == (
            f"error: --address 127.0.0.1:{port}: something answers there, but not a Ray cluster (no gRPC within "
            "5 s); give the address `ray start --head` printed."
        ), err
    finally:
        server.terminate()
        server.wait(timeout=30)
