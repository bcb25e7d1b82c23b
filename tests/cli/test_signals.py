"""SIGTERM ends a run as Ctrl-C does: exit 128 + 15, no temporary file left, no old output destroyed."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vidforecast.outputs import render

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "samples" / "walk_turn.mp4"
GL_OK, GL_REASON = render.renderer_available()


CLI = "import sys; from vidforecast.cli.app import main; sys.argv[0] = 'vidforecast'; main()"


def _start_render(tmp_path: Path, *extra: str) -> subprocess.Popen:
    """``run`` of the sample into tmp_path/annotated.mp4, returned once its render has begun."""
    proc = subprocess.Popen(
        [sys.executable, "-c", CLI, "run", str(SAMPLE), "--out", str(tmp_path / "annotated.mp4"), "--quiet", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        # as from a terminal: a suite run under nohup would hand its ignored SIGHUP down (run keeps an ignored one)
        preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 120
    video_tmp = re.compile(r"\.annotated\.mp4\..{8}\.mp4")  # the render's temporary file: rendering has begun
    while not any(video_tmp.fullmatch(p.name) for p in tmp_path.iterdir()):
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "the render's temporary file never appeared"
        time.sleep(0.05)
    time.sleep(0.5)
    return proc


@pytest.mark.slow
@pytest.mark.skipif(not GL_OK, reason=f"offscreen OpenGL (OSMesa) is not available: {GL_REASON}")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_signal_mid_render_removes_the_temporary_file_and_keeps_the_old_output(tmp_path, sig):
    """SIGHUP is a closed terminal: it ends the run as SIGTERM does."""
    out = tmp_path / "annotated.mp4"
    out.write_bytes(b"the previous run's video")
    proc = _start_render(tmp_path)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err.decode()
    assert b"Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["annotated.mp4"]
    assert out.read_bytes() == b"the previous run's video"


@pytest.mark.slow
@pytest.mark.skipif(not GL_OK, reason=f"offscreen OpenGL (OSMesa) is not available: {GL_REASON}")
def test_a_rerun_removes_what_a_killed_run_left_and_nothing_of_anyone_elses(tmp_path):
    """kill -9 cannot be caught: its temporary files and lock files stay until the next run of the same
    outputs, which removes them (their lock, free, says their writer is gone)."""
    js = tmp_path / "forecasts.json"
    proc = _start_render(tmp_path, "--json", str(js))
    proc.kill()
    proc.communicate(timeout=60)
    left = sorted(p.name for p in tmp_path.iterdir())
    assert any(n.startswith(".annotated.mp4.") and n.endswith(".mp4") for n in left), left
    assert any(n.startswith(".forecasts.json.") and n.endswith(".json") for n in left), left
    (tmp_path / ".annotated.mp4.notes").write_text("a user's file named alike")
    r = subprocess.run(
        [sys.executable, "-c", CLI, "run", str(SAMPLE), "--out", str(tmp_path / "annotated.mp4"), "--json", str(js)]
        + ["--quiet"],
        capture_output=True,
        timeout=300,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert r.returncode == 0, r.stderr.decode()
    assert sorted(p.name for p in tmp_path.iterdir()) == [".annotated.mp4.notes", "annotated.mp4", "forecasts.json"]


@pytest.mark.slow
def test_a_write_that_runs_out_of_room_is_one_sentence_and_leaves_nothing(tmp_path):
    """A full disk, as a file-size limit: the JSON cannot be written past 1 MB (EFBIG)."""
    js = tmp_path / "forecasts.json"
    js.write_text("the previous run's JSON")
    code = (
        "import resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
        "resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 20, 1 << 20)); "
        "from vidforecast.cli.app import main; sys.argv[0] = 'vidforecast'; main()"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, "run", str(SAMPLE), "--no-video", "--json", str(js), "--quiet"],
        capture_output=True,
        timeout=300,
    )
    err = " ".join(r.stderr.decode().split())
    assert r.returncode == 1 and "Traceback" not in err, err
    assert "writing failed (File too large)" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["forecasts.json"]
    assert js.read_text() == "the previous run's JSON"


@pytest.mark.slow
@pytest.mark.skipif(not GL_OK, reason=f"offscreen OpenGL (OSMesa) is not available: {GL_REASON}")
def test_running_out_of_memory_is_one_sentence_and_leaves_nothing(tmp_path):
    """Under ``ulimit -v 2000000`` a run with video ended in a 312-line traceback."""
    out = tmp_path / "annotated.mp4"
    out.write_bytes(b"the previous run's video")
    code = (
        "import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (2_048_000_000, 2_048_000_000)); "
        "from vidforecast.cli.app import main; sys.argv[0] = 'vidforecast'; main()"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, "run", str(SAMPLE), "--out", str(out), "--json", str(tmp_path / "f.json")]
        + ["--quiet"],
        capture_output=True,
        timeout=300,
    )
    err = " ".join(r.stderr.decode().split())
    assert r.returncode == 1 and "Traceback" not in err, err
    assert err.startswith("error: the run ran out of memory and stopped; nothing was written"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["annotated.mp4"]
    assert out.read_bytes() == b"the previous run's video"
