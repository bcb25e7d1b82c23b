"""Issue 13: video input that used to crash OpenCV, lie about its frame count or print raw log lines."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vidforecast.core import video
from vidforecast.core.errors import InputError, display_path

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"
SAMPLE_FRAMES = 251


def _clip(path: Path, n: int = 12, fps: float = 20) -> Path:
    """A small H.264 clip of ``n`` frames (a square moving over a gradient)."""
    with video.VideoWriter(path, fps=fps, width=64, height=48) as w:
        for i in range(n):
            f = np.zeros((48, 64, 3), np.uint8)
            f[:, :, 0] = np.linspace(0, 200, 64, dtype=np.uint8)[None]
            f[12:24, 2 + 3 * i : 14 + 3 * i] = 255
            w.write(f)
    return path


def _ffmpeg(*args: str | Path, stdout=None) -> None:
    exe = pytest.importorskip("imageio_ffmpeg").get_ffmpeg_exe()
    subprocess.run([exe, "-y", "-hide_banner", "-loglevel", "error", *map(str, args)], check=True, stdout=stdout)


def _python(script: str, tmp_path: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run ``script`` in a fresh interpreter: a segfault there fails the test instead of killing pytest."""
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120
    )
    assert out.returncode == 0, f"exit {out.returncode} (139 or -11: a segfault)\n{out.stderr}"
    return out


NON_UTF8_SCRIPT = r"""
import json, os, sys, warnings
import numpy as np
from vidforecast.core import video
from vidforecast.core.errors import InputError

def opened(name):
    try:
        info = video.probe(name)
        return [info.n_frames, info.container_frames, sum(1 for _ in video.read_frames(name))]
    except InputError as err:
        return str(err)

names = {"file": b"caf\xe9.mp4", "folder": os.path.join(b"dir\xe9", b"clip.mp4"), "junk": b"junk\xe9.mp4"}
result = {k: opened(os.fsdecode(v)) for k, v in names.items()}
video._ffmpeg_with_x264 = lambda: None  # OpenCV's writer takes the name too
warnings.simplefilter("ignore", RuntimeWarning)
with video.VideoWriter(os.fsdecode(b"out\xe9.mp4"), fps=10, width=32, height=32) as w:
    for _ in range(3):
        w.write(np.zeros((32, 32, 3), np.uint8))
result["written"] = video.probe(os.fsdecode(b"out\xe9.mp4")).n_frames
print(json.dumps(result))
"""


@pytest.mark.skipif(sys.platform == "darwin", reason="macOS file systems refuse names that are not UTF-8")
def test_names_that_are_not_utf8_open_and_write(tmp_path):
    clip = _clip(tmp_path / "clip.mp4")
    shutil.copy(clip, os.fsencode(tmp_path) + b"/caf\xe9.mp4")
    os.mkdir(os.fsencode(tmp_path) + b"/dir\xe9")
    shutil.copy(clip, os.fsencode(tmp_path) + b"/dir\xe9/clip.mp4")
    with open(os.fsencode(tmp_path) + b"/junk\xe9.mp4", "wb") as f:
        f.write(b"this is not a video" * 10)
    links = tmp_path / "tmp"
    links.mkdir()
    env = {**os.environ, "TMPDIR": str(links)}
    result = json.loads(_python(NON_UTF8_SCRIPT, tmp_path, env).stdout.strip().splitlines()[-1])
    assert result["file"] == result["folder"] == [12, 12, 12]
    assert result["junk"] == "junk\\xe9.mp4: cannot be opened as a video (OpenCV found no readable video stream)."
    assert result["written"] == 3
    assert list(links.iterdir()) == []  # the symlinks went with their temporary folders


def test_sentence_names_a_file_that_is_not_utf8_printably():
    name = os.fsdecode(b"/videos/caf\xe9.mp4")
    err = InputError(name, "is broken")
    assert str(err) == "/videos/caf\\xe9.mp4: is broken."
    assert err.path == name  # still the name that opens the file
    str(err).encode("utf-8")  # prints anywhere
    assert display_path("/videos/café.mp4") == "/videos/café.mp4"


def test_truncated_video_counts_the_frames_that_decode(tmp_path):
    data = SAMPLE.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: int(len(data) * 0.3)])
    info = video.probe(cut)
    decoded = sum(1 for _ in video.read_frames(cut))
    assert 0 < info.n_frames == decoded < info.container_frames == SAMPLE_FRAMES
    note = info.count_note()
    assert note == f"{cut} claims {SAMPLE_FRAMES} frames but only {decoded} decode (truncated or damaged?)"


def test_whole_video_is_counted_from_its_packets_without_decoding(monkeypatch):
    calls = []
    count = video._count
    monkeypatch.setattr(video, "_count", lambda path, packets=False: calls.append(packets) or count(path, packets))
    info = video.probe(SAMPLE)
    assert info.n_frames == info.container_frames == SAMPLE_FRAMES
    assert info.count_note() is None
    assert calls == [True]  # packets only: the frames were not decoded


def test_raw_h264_stream_is_one_sentence(tmp_path):
    raw = tmp_path / "clip.h264"
    _ffmpeg("-i", _clip(tmp_path / "clip.mp4"), "-c:v", "copy", "-f", "h264", raw)
    with pytest.raises(InputError) as err:
        video.probe(raw)
    message = str(err.value)
    assert message.startswith(f"{raw}: is a raw h264 stream with no container")
    assert "-framerate" in message and "\n" not in message and message.endswith("OUT.mp4`.")


def test_container_without_duration_is_counted_by_decoding(tmp_path):
    live = tmp_path / "live.mkv"  # as a live recorder writes it: no duration, so no frame count
    with live.open("wb") as out:
        _ffmpeg("-i", _clip(tmp_path / "clip.mp4", n=17), "-c:v", "copy", "-f", "matroska", "pipe:1", stdout=out)
    info = video.probe(live)
    assert (info.n_frames, info.container_frames) == (17, 0)
    assert info.fps == pytest.approx(20.0)
    assert info.count_note() is None


QUIET_SCRIPT = r"""
import sys
from vidforecast.core import video
from vidforecast.core.errors import InputError
for name in sys.argv[1:]:
    try:
        print(video.probe(name).count_note())
    except InputError as err:
        print(err)
"""


def test_opencv_and_ffmpeg_print_nothing_before_the_sentence(tmp_path):
    data = SAMPLE.read_bytes()
    (tmp_path / "cut.mp4").write_bytes(data[: int(len(data) * 0.3)])  # FFmpeg: "[h264 @ 0x...] Invalid NAL unit"
    (tmp_path / "junk.mp4").write_bytes(b"\0\0\0\x20ftypisom" + b"junk" * 100)  # "moov atom not found"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OPENCV_LOG", "OPENCV_FFMPEG"))}
    out = subprocess.run(
        [sys.executable, "-c", QUIET_SCRIPT, "cut.mp4", "junk.mp4"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""
    assert out.stdout.splitlines()[0].startswith("cut.mp4 claims 251 frames but only")
    assert out.stdout.splitlines()[1].startswith("junk.mp4: cannot be opened as a video")


@pytest.mark.parametrize("size", ["4098x64", "64x4098"])
def test_frames_over_4096_pixels_on_a_side_are_refused_when_probed(tmp_path, size):
    """An 8000 x 8000 clip of 3 frames took 1.5-2.2 GB and exited 0; the limit is said before any frame decodes."""
    clip = tmp_path / "big.mp4"
    _ffmpeg("-f", "lavfi", "-i", f"color=c=gray:s={size}:r=25", "-frames:v", "3", "-pix_fmt", "yuv420p", clip)
    w, h = size.split("x")
    with pytest.raises(InputError, match=f"big.mp4: has {w} x {h} pixel frames; frames of at most 4096 pixels on a"):
        video.probe(clip)


@pytest.mark.slow
def test_a_run_renders_exactly_the_frames_it_probed(tmp_path, monkeypatch):
    """A video still being written has more frames when it is rendered than when it was probed: the JSON
    said 130, the video had 251, the last 121 without forecasts."""
    from dataclasses import replace

    import vidforecast.run.inputs as run_inputs
    from vidforecast.outputs.render import renderer_available

    if not renderer_available()[0]:
        pytest.skip(f"offscreen OpenGL is not available: {renderer_available()[1]}")
    real_probe = run_inputs.probe  # where the run probes its video
    monkeypatch.setattr(run_inputs, "probe", lambda path, fps=None: replace(real_probe(path, fps), n_frames=130))
    out, js = tmp_path / "a.mp4", tmp_path / "a.json"
    from vidforecast.run.options import RunOptions
    from vidforecast.run.pipeline import run_clip

    run_clip(SAMPLE, RunOptions(out_video=out, json_out=js, quiet=True))
    monkeypatch.undo()
    assert json.loads(js.read_text())["video"]["frames"] == 130
    assert video.probe(out).n_frames == 130
