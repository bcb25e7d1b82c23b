"""The causal stream engine (issue 15): forecasts use only the past, and ``run --online`` / ``stream`` use it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.tracking import scene, walker

from vidforecast.core.video import probe
from vidforecast.forecast.weights import DEFAULT_WEIGHTS, load_model
from vidforecast.inputs.frankmocap import MocapFrames, load_mocap
from vidforecast.stream.engine import ForecastStream

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "samples" / "walk_turn.mp4"
SAMPLE_MOCAP = ROOT / "samples" / "walk_turn" / "mocap"
ARRAYS = ("observed_translation_m", "observed_pose_aa", "observed_joints_px", "pose_aa", "translation_m", "joints_px")


@pytest.fixture(scope="module")
def model():
    return load_model(DEFAULT_WEIGHTS)


def pushed(model, frames: dict, n_frames: int, fps: float, size=(1280, 720), last: int | None = None) -> dict:
    """frame -> [(person id, PersonForecasts)] of every forecast the engine gave, pushing frames up to ``last``."""
    stream = ForecastStream(model, fps, *size)
    out = {}
    for f in range(n_frames if last is None else last + 1):
        out[f] = [(s.person_id, s.forecast) for s in stream.push(frames.get(f, []), f / fps, f)]
    return out


def assert_same(a: dict, b: dict, upto: int) -> None:
    for f in range(upto + 1):
        assert [pid for pid, _ in a[f]] == [pid for pid, _ in b[f]], f"frame {f}: other people"
        for (_, pa), (_, pb) in zip(a[f], b[f]):
            assert pa.steps.tolist() == pb.steps.tolist()
            for name in ARRAYS:
                np.testing.assert_allclose(getattr(pa, name), getattr(pb, name), atol=1e-9, err_msg=f"{f} {name}")


@pytest.mark.slow
def test_forecasts_up_to_a_frame_do_not_change_when_the_later_detections_are_deleted(model):
    info = probe(SAMPLE)
    mocap = load_mocap(SAMPLE_MOCAP, info.n_frames)
    full = pushed(model, mocap.frames, info.n_frames, info.fps, (info.width, info.height))
    assert sum(len(v) for v in full.values()) > 300  # both people forecast most of the clip
    for cut in (40, 130, 200):
        early = {f: d for f, d in mocap.frames.items() if f <= cut}
        assert_same(full, pushed(model, early, info.n_frames, info.fps, (info.width, info.height)), cut)


def crossing_with_gaps() -> MocapFrames:
    """Two people crossing at the same depth, one of them missed for 9 frames, the other for 14."""
    a = dict(enumerate(walker(90, (-1.2, 1.2), (5.0, 5.0), 0.6, seed=1)))
    b = {f + 5: d for f, d in enumerate(walker(85, (1.2, -1.2), (5.2, 5.2), -0.6, seed=2))}
    for f in range(40, 49):
        a.pop(f)
    for f in range(55, 69):
        b.pop(f)
    mocap, _ = scene({"a": a, "b": b})
    return mocap


@pytest.mark.slow
def test_causal_on_generated_crossings_and_gaps(model):
    mocap = crossing_with_gaps()
    full = pushed(model, mocap.frames, 95, 25.0)
    assert {pid for v in full.values() for pid, _ in v} == {0, 1}
    during_gaps = [f for f in range(40, 69) if full[f]]
    assert during_gaps  # forecasts go on through a short occlusion, from the past only
    for cut in (38, 45, 60, 80):
        early = {f: d for f, d in mocap.frames.items() if f <= cut}
        assert_same(full, pushed(model, early, 95, 25.0), cut)


def test_a_hidden_persons_window_is_filled_from_the_past_not_the_next_detection(model):
    mocap = crossing_with_gaps()
    full = pushed(model, mocap.frames, 95, 25.0)
    (pid, p), *_ = [x for x in full[44] if x[0] == 0]  # person a, unseen since frame 39
    assert p.observed_filled[0, -1] and not p.observed_filled[0, 0]


def test_memory_stays_flat_on_a_long_stream(model):
    stream = ForecastStream(model, 25.0, 1280, 720)
    dets = walker(400, (-2.0, 2.0), (6.0, 4.0), 0.3, seed=3)
    for f, d in enumerate(dets):
        stream.push([d], f / 25.0, f)
    (tr,) = stream.tracker.open
    assert len(tr.frames) <= 8 and len(tr.detections) == 1 and not stream.tracker.closed
    (person,) = stream._people.values()
    assert len(person._grid) == 10 and person.n_detections == 400


@pytest.mark.slow  # two runs of the sample: minutes on a busy 2-core machine
def test_run_online_writes_the_schema_and_scores_near_offline(tmp_path):
    from vidforecast.evaluation.score import score_file
    from vidforecast.outputs.export import validate
    from vidforecast.run.options import RunOptions
    from vidforecast.run.pipeline import run_clip

    runs = {}
    for online in (False, True):
        out = tmp_path / f"{online}.json"
        s = run_clip(SAMPLE, RunOptions(json_out=out, json_every=1, quiet=True, online=online))
        assert s.persons == 2
        validate(json.loads(out.read_text()))
        runs[online] = out
    offline = score_file(runs[False])["models"]["2CH-TR"]
    online = score_file(runs[True], truth=runs[False])["models"]["2CH-TR"]
    for key in ("joints_2d_pct_bbox", "root_relative_mm"):  # at 1 s, against the same observations
        assert online[key]["median"][-1] < 1.25 * offline[key]["median"][-1], key


@pytest.mark.slow
def test_stream_prints_one_json_line_per_forecast():
    out = subprocess.run(
        [sys.executable, "-m", "vidforecast.cli.app", "stream", str(SAMPLE), "--person", "1"],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    ).stdout.splitlines()
    entries = [json.loads(line) for line in out]
    assert len(entries) > 100 and {e["person"] for e in entries} == {1}
    frames = [e["frames"][0] for e in entries]
    assert frames == sorted(frames) and len(set(frames)) == len(frames)
    assert all(e["time_s"] <= f / probe(SAMPLE).fps + 1e-6 for e, f in zip(entries, frames))  # made from the past
    assert np.array(entries[0]["forecast"]["joints_px"]).shape == (25, 24, 2)


def _stream_lines(*args: str) -> list[str]:
    cmd = [sys.executable, "-m", "vidforecast.cli.app", "stream", str(SAMPLE), "--person", "0", *args]
    return subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT).stdout.splitlines()


@pytest.mark.slow
def test_stream_takes_the_camera_up_as_run_does():
    """--up 0,-1,0 (world up is the camera's -y) is a level camera, as --level is; ignored, the up
    would be learnt from the people, whose bodies are not exactly upright."""
    level = _stream_lines("--level")
    assert _stream_lines("--up", "0,-1,0") == level and _stream_lines() != level


@pytest.mark.slow
def test_stream_notes_a_person_it_never_saw_as_run_does():
    cmd = [sys.executable, "-m", "vidforecast.cli.app", "stream", str(SAMPLE), "--person", "99", "--no-hold-still"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)
    assert done.stdout == ""
    assert "--person 99 matches no track (the track ids are: 0, 1)" in " ".join(done.stderr.split())


def _no_estimator() -> str | None:
    from vidforecast.inputs.blazepose import estimator_problem

    return estimator_problem()


@pytest.mark.slow
@pytest.mark.skipif(_no_estimator() is not None, reason=f"the CPU estimator cannot run: {_no_estimator()}")
def test_stream_live_estimates_each_frame_and_forecasts_what_the_estimates_folder_gives(tmp_path):
    """--live: each frame estimated as it is read, nothing written; the same lines as `stream` over
    `vidforecast estimate`'s folder of the same video."""
    import shutil

    video = tmp_path / "clip.mp4"
    shutil.copy(SAMPLE, video)

    def lines(*args: str) -> list[str]:
        cmd = [sys.executable, "-m", "vidforecast.cli.app", "stream", str(video), *args]
        return subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT).stdout.splitlines()

    live = lines("--live")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]  # nothing written beside it
    subprocess.run(
        [sys.executable, "-m", "vidforecast.cli.app", "estimate", str(video), "--quiet"], check=True, cwd=ROOT
    )
    assert len(live) > 100 and live == lines()
    cmd = [sys.executable, "-m", "vidforecast.cli.app", "stream", str(video), "--live", "--mocap", str(SAMPLE_MOCAP)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 1 and done.stdout == "" and "Traceback" not in done.stderr
    assert "estimates each frame as it is read; give --mocap or --live." in " ".join(done.stderr.split())


@pytest.mark.slow
@pytest.mark.skipif(_no_estimator() is not None, reason=f"the CPU estimator cannot run: {_no_estimator()}")
def test_stream_live_pushes_the_frames_that_do_not_decode_and_says_when_nobody_was_found(tmp_path, monkeypatch):
    """A review's findings: frames probed but not decoded are pushed empty, as a folder's missing
    frames are (people tracked then get their forecasts through the gap); a video with nobody says so."""
    import io
    import itertools

    import cv2
    from rich.console import Console

    from vidforecast.run.options import RunOptions
    from vidforecast.stream import run as stream_run

    def live_lines(video: Path) -> tuple[list[dict], str]:
        out, err = io.StringIO(), io.StringIO()
        stream_run.stream_video(video, RunOptions(quiet=True), out, console=Console(file=err, width=300), live=True)
        return [json.loads(line) for line in out.getvalue().splitlines()], err.getvalue()

    real = stream_run.read_frames
    monkeypatch.setattr(stream_run, "read_frames", lambda v: itertools.islice(real(v), 180))
    cut, _ = live_lines(SAMPLE)
    frames = [e["frames"][0] for e in cut]
    assert max(frames) >= 180 and min(frames) < 180  # forecasts go on into the frames that did not decode
    monkeypatch.setattr(stream_run, "read_frames", real)
    blank = tmp_path / "blank.mp4"
    writer = cv2.VideoWriter(str(blank), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (320, 240))
    for _ in range(20):
        writer.write(np.zeros((240, 320, 3), np.uint8))
    writer.release()
    lines, err = live_lines(blank)
    assert lines == [] and f"nobody was found in {blank}" in " ".join(err.split())


@pytest.mark.slow
@pytest.mark.skipif(_no_estimator() is not None, reason=f"the CPU estimator cannot run: {_no_estimator()}")
def test_bench_times_stream_live_frame_by_frame():
    from rich.console import Console

    from vidforecast.bench.stream import LIVE_PARTS, bench_live, live_table

    b = bench_live(rounds=1)
    assert b["frames"] == probe(SAMPLE).n_frames and set(b["ms"]) == set(LIVE_PARTS)
    assert all(0 < b["ms"][p]["median"] <= b["ms"][p]["p90"] for p in LIVE_PARTS)
    assert b["ms"]["estimate"]["median"] + b["ms"]["push"]["median"] <= b["ms"]["frame"]["p90"]
    console = Console(record=True, width=300)
    console.print(live_table(b))
    assert "stream --live on walk_turn.mp4 (960x540, 30 fps: 33.3 ms a frame), 251 frames x 1" in " ".join(
        console.export_text().split()
    )
