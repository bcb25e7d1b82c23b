"""SIGTERM ends a run as Ctrl-C does: exit 128 + 15, no temporary file left, no old output destroyed."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vidforecast.outputs import render

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "samples" / "walk_turn.mp4"
GL_OK, GL_REASON = render.renderer_available()


@pytest.mark.skipif(not GL_OK, reason=f"offscreen OpenGL (OSMesa) is not available: {GL_REASON}")
def test_sigterm_mid_render_removes_the_temporary_file_and_keeps_the_old_output(tmp_path):
    out = tmp_path / "annotated.mp4"
    out.write_bytes(b"the previous run's video")
    code = "import sys; from vidforecast.cli.app import main; sys.argv[0] = 'vidforecast'; main()"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "run", str(SAMPLE), "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    deadline = time.monotonic() + 120
    while not any(p.name.startswith(".annotated.mp4.") for p in tmp_path.iterdir()):  # rendering has begun
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "the render's temporary file never appeared"
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err.decode()
    assert b"Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["annotated.mp4"]
    assert out.read_bytes() == b"the previous run's video"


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
