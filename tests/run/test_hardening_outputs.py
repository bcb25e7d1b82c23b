"""Issue 13: outputs that would destroy an input or a special file, options out of range, batch name
clashes, and two runs writing the same outputs: each refused with one sentence before any byte is written.

Exit codes: typer's own range checks (``--every``, ``--json-every``, ``--jobs``: ``min=1``) exit 2 with
click's usage message; everything else is an InputError sentence, exit 1.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import stat
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vidforecast.batch import local_engine
from vidforecast.batch import runner as batch
from vidforecast.batch.jobs import BatchRow
from vidforecast.batch.runner import run_batch
from vidforecast.cli.app import app
from vidforecast.core.errors import InputError
from vidforecast.core.files import atomic_path, lock_path, write_text_atomic
from vidforecast.run.options import RunOptions
from vidforecast.run.pipeline import run_clip

SAMPLES = Path(__file__).resolve().parents[2] / "samples"


@pytest.fixture
def video(tmp_path: Path) -> Path:
    """The bundled sample and its FrankMocap outputs, copied where `run` finds them."""
    shutil.copy(SAMPLES / "walk_turn.mp4", tmp_path / "walk_turn.mp4")
    shutil.copytree(SAMPLES / "walk_turn" / "mocap", tmp_path / "walk_turn" / "mocap")
    return tmp_path / "walk_turn.mp4"


def _run(*args: object):
    return CliRunner().invoke(app, ["run", *map(str, args), "--quiet"])


def _refused(result, *words: str) -> None:
    assert result.exit_code == 1, result.output
    assert "error:" in result.output and "Traceback" not in result.output
    for word in words:
        assert word in result.output, result.output


# 1. an output that is an input


def test_out_or_json_equal_to_the_input_video_is_refused_and_the_video_kept(video, tmp_path):
    before = video.read_bytes()
    _refused(_run(video, "--out", video), "is the input video", "--out")
    _refused(_run(video, "--no-video", "--json", video), "is the input video", "--json")
    _refused(_run(video, "--out", tmp_path / "sub" / ".." / video.name), "is the input video")  # same resolved path
    os.link(video, tmp_path / "hard.mp4")  # same file by another name
    _refused(_run(video, "--out", tmp_path / "hard.mp4"), "hard.mp4", "is the input video")
    (tmp_path / "soft.mp4").symlink_to(video)
    _refused(_run(video, "--no-video", "--json", tmp_path / "soft.mp4"), "is the input video")
    assert video.read_bytes() == before


def test_out_equal_to_json_is_refused(video, tmp_path):
    _refused(_run(video, "--out", tmp_path / "x.mp4", "--json", tmp_path / "x.mp4"), "both --out and --json")
    _refused(_run(video, "--out", tmp_path / "x.mp4", "--json", tmp_path / "d" / ".." / "x.mp4"), "both --out")
    assert not (tmp_path / "x.mp4").exists()


def test_json_equal_to_the_weights_is_refused(video, tmp_path):
    weights = tmp_path / "w.safetensors"
    weights.write_bytes(b"not really weights")
    _refused(_run(video, "--no-video", "--json", weights, "--weights", weights), "is the weights file")
    assert weights.read_bytes() == b"not really weights"


# 2. special files and folders


def test_devices_fifos_and_links_to_them_are_never_replaced(video, tmp_path):
    _refused(_run(video, "--out", "/dev/null"), "/dev/null", "character device")
    _refused(_run(video, "--no-video", "--json", "/dev/null"), "/dev/null", "character device", "--json")
    fifo = tmp_path / "f.json"
    os.mkfifo(fifo)
    _refused(_run(video, "--no-video", "--json", fifo), "f.json", "FIFO")
    link = tmp_path / "null.mp4"
    link.symlink_to("/dev/null")
    _refused(_run(video, "--out", link), "null.mp4", "symlink to /dev/null", "character device")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode) and stat.S_ISFIFO(os.stat(fifo).st_mode) and link.is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.json", "null.mp4", "walk_turn", "walk_turn.mp4"]


def test_an_existing_folder_as_out_or_json_is_one_sentence(video, tmp_path):
    folder = tmp_path / "results"
    folder.mkdir()
    _refused(_run(video, "--out", folder), "results", "is a folder", "--out must name a file")
    _refused(_run(video, "--no-video", "--json", folder), "is a folder", "--json must name a file")
    assert list(folder.iterdir()) == []


def test_atomic_writes_refuse_special_files_too(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="FIFO"):
        write_text_atomic(fifo, "x")
    with pytest.raises(InputError, match="is a folder"):
        write_text_atomic(tmp_path, "x")
    assert [p.name for p in tmp_path.iterdir()] == ["pipe"]


def test_batch_out_an_existing_file_is_one_sentence(tmp_path, monkeypatch):
    monkeypatch.setattr(batch, "require_renderer", lambda hint: None)
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "a.mp4").write_bytes(b"")
    (tmp_path / "out").write_text("a file")
    r = CliRunner().invoke(app, ["batch", str(tmp_path / "in"), "--out", str(tmp_path / "out")])
    _refused(r, "out", "is a file, not a folder")
    assert (tmp_path / "out").read_text() == "a file"


# 3. options out of range


@pytest.mark.parametrize(
    ("option", "value"), [("--every", "0"), ("--every", "-1"), ("--json-every", "0"), ("--json-every", "-3")]
)
def test_every_and_json_every_below_1_exit_2(video, tmp_path, option, value):
    r = _run(video, "--no-video", "--json", tmp_path / "f.json", f"{option}={value}")
    assert r.exit_code == 2 and "greater than or equal to 1" in r.output, r.output  # typer: min=1
    assert not (tmp_path / "f.json").exists()


@pytest.mark.parametrize("value", ["0", "-5", "nan", "inf"])
def test_focal_must_be_finite_and_positive_exit_1(video, tmp_path, value):
    _refused(_run(video, "--no-video", "--json", tmp_path / "f.json", f"--focal={value}"), "--focal must be a finite")
    assert not (tmp_path / "f.json").exists()


def test_run_clip_checks_the_same_ranges(video, tmp_path):
    for opts in (RunOptions(every=0), RunOptions(json_every=-3), RunOptions(focal_px=float("nan"))):
        with pytest.raises(InputError, match="must be"):
            run_clip(video, opts)


def test_batch_jobs_0_exit_2_and_run_batch_refuses_it(tmp_path):
    r = CliRunner().invoke(app, ["batch", str(tmp_path), "--out", str(tmp_path / "out"), "--jobs", "0"])
    assert r.exit_code == 2 and "greater than or equal to 1" in r.output, r.output
    with pytest.raises(InputError, match="--jobs must be at least 1"):
        run_batch(tmp_path, tmp_path / "out", jobs=0)


def test_a_person_matching_no_track_is_a_note(video, tmp_path):
    js = tmp_path / "f.json"
    r = _run(video, "--no-video", "--json", js, "--person", "99")
    assert r.exit_code == 0, r.output
    assert "--person 99 matches no track (the track ids are: 0, 1)" in r.output
    assert js.exists()


# 4. batch names


def test_batch_refuses_two_videos_that_would_write_one_output(tmp_path, monkeypatch):
    monkeypatch.setattr(batch, "require_renderer", lambda hint: None)
    for name in ("a.mp4", "a.mov", "b.mp4"):
        (tmp_path / name).write_bytes(b"")
    with pytest.raises(InputError) as err:
        run_batch(tmp_path, tmp_path / "out")
    assert str(err.value) == f"{tmp_path}: holds a.mov and a.mp4, which would both write a_forecast.mp4; rename one."
    assert not (tmp_path / "out").exists()


def test_batch_into_its_input_folder_leaves_its_outputs_out(tmp_path, monkeypatch):
    """Chosen: with --out IN_DIR, files named like outputs (*_forecast.mp4) are not inputs."""
    monkeypatch.setattr(batch, "require_renderer", lambda hint: None)
    ran: list[str] = []
    monkeypatch.setattr(
        local_engine, "run_job", lambda job: ran.append(Path(job[0]).name) or BatchRow(Path(job[0]).name, "done")
    )
    for name in ("a.mp4", "a_forecast.mp4", "b.mov"):
        (tmp_path / name).write_bytes(b"")
    rows = run_batch(tmp_path, tmp_path / ".", force=True)
    assert [r.clip for r in rows] == ran == ["a.mp4", "b.mov"]
    (tmp_path / "c_forecast.mp4").write_bytes(b"")  # named like an output, but no c's video beside it
    rows = run_batch(tmp_path, tmp_path / "elsewhere", force=True)
    # elsewhere, a_forecast.mp4 beside a.mp4 is still run's output of a.mp4; c_forecast.mp4 is a video
    assert [r.clip for r in rows] == ["a.mp4", "b.mov", "c_forecast.mp4"]


# 5. two runs, one output


def _hold(target: Path) -> int:
    """Hold ``target``'s advisory lock as another run would (a separate open file description)."""
    fd = os.open(lock_path(target), os.O_RDWR | os.O_CREAT, 0o666)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


def test_a_run_whose_output_another_run_is_writing_is_refused(video, tmp_path):
    js, out = tmp_path / "f.json", tmp_path / "f.mp4"
    fd = _hold(js)
    try:
        _refused(_run(video, "--no-video", "--json", js), "f.json", "is being written by another run")
        _refused(_run(video, "--out", out, "--json", js), "is being written by another run")
        assert not js.exists() and not out.exists() and not lock_path(out).exists()  # all or none
        with pytest.raises(InputError, match="being written by another run"), atomic_path(js):
            pass
    finally:
        os.close(fd)
    r = _run(video, "--no-video", "--json", js, "--person", "99")  # free again: runs, and removes the lock file
    assert r.exit_code == 0, r.output
    assert js.exists() and not lock_path(js).exists()


def test_the_lock_is_held_during_the_write_and_released_after_the_rename(tmp_path):
    target = tmp_path / "doc.json"
    with atomic_path(target) as tmp:
        tmp.write_text("{}")
        assert lock_path(target).exists()
        with pytest.raises(BlockingIOError):
            _hold(target)
    assert target.read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["doc.json"]


@pytest.mark.slow
def test_a_json_or_render_step_that_fails_leaves_neither_new_output(video, tmp_path, monkeypatch):
    """Neither output is renamed into place before both are complete (the video used to be renamed
    before the JSON was written, so a failing JSON step left a new video without its JSON)."""
    from vidforecast.outputs import overlay
    from vidforecast.run import pipeline

    out, js = tmp_path / "out" / "f.mp4", tmp_path / "out" / "f.json"
    out.parent.mkdir()
    monkeypatch.setattr(overlay, "require_renderer", lambda hint: None)
    rendered = []
    # the real renderer's VideoWriter writes atomically too, and so releases the output's lock
    monkeypatch.setattr(overlay, "render_video", lambda v, o, *a, **k: rendered.append(o) or write_text_atomic(o, "x"))

    def full_disk(path, **kwargs):
        Path(path).write_text('{"schema_version"')
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(pipeline, "write_forecasts", full_disk)
        with pytest.raises(OSError, match="No space left"):
            run_clip(video, RunOptions(out_video=out, json_out=js, quiet=True))
    assert list(out.parent.iterdir()) == []  # neither output, no temporary file, no lock file

    def broken_render(v, o, *a, **k):
        raise RuntimeError("ffmpeg died")

    with monkeypatch.context() as m:
        m.setattr(overlay, "render_video", broken_render)
        with pytest.raises(RuntimeError, match="ffmpeg died"):
            run_clip(video, RunOptions(out_video=out, json_out=js, quiet=True))
    assert list(out.parent.iterdir()) == []

    run_clip(video, RunOptions(out_video=out, json_out=js, quiet=True))
    assert rendered == [out], rendered
    assert sorted(p.name for p in out.parent.iterdir()) == ["f.json", "f.mp4"]


def test_an_out_without_a_suffix_is_an_mp4(video, tmp_path):
    out = tmp_path / "annotated"
    r = _run(video, "--out", out, "--json", tmp_path / "f.json", "--every", "100", "--person", "0")
    assert r.exit_code == 0, r.output
    assert out.read_bytes()[4:8] == b"ftyp"  # an MP4 container
    assert sorted(p.name for p in tmp_path.iterdir()) == ["annotated", "f.json", "walk_turn", "walk_turn.mp4"]
