"""Issue 13, part 1: no forecast from a window inside a bridged gap, and no absurd values drawn or written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from helpers.camera import INTR
from helpers.forecast_json import META, forecast_person
from helpers.trajectory import walking_track

from vidforecast.core.video import VideoInfo
from vidforecast.forecast.model import CONFIGS, TwoChannelTransformer
from vidforecast.forecast.track_forecast import NO_SAMPLE, forecast_track
from vidforecast.geometry.trajectory import trajectory_of
from vidforecast.outputs.export import (
    MAX_FRAMES_OFF,
    MIN_DEPTH_M,
    document,
    drop_forecasts,
    keep_forecasts,
    refusals,
    schema,
)
from vidforecast.run.options import RunOptions
from vidforecast.run.pipeline import _forecast_all, run_clip

SAMPLES = Path(__file__).resolve().parents[2] / "samples"
INFO = VideoInfo(Path("generated.mp4"), 25.0, INTR.width, INTR.height, 75)
GAP = range(30, 53)  # frames 29 and 53 are seen: 0.96 s between them, bridged by the tracker


def _tiny() -> TwoChannelTransformer:
    return TwoChannelTransformer(CONFIGS["tiny"]).eval()  # untrained: zero-velocity


def _sane(k: int = 3) -> dict[str, np.ndarray]:
    """A person 3 m in front of a 64 x 48 camera (META's), all joints on the image."""
    return {
        "observed_translation_m": np.tile([0.0, 0.0, 3.0], (k, 10, 1)),
        "translation_m": np.tile([0.0, 0.0, 3.0], (k, 25, 1)),
        "observed_joints_px": np.full((k, 10, 24, 2), 30.0),
        "joints_px": np.full((k, 25, 24, 2), 30.0),
    }


def test_a_window_wholly_inside_a_bridged_gap_makes_no_forecast():
    tr, _ = walking_track(75, 25.0, drop=tuple(GAP))
    notes: list[str] = []
    p = forecast_track(_tiny(), tr, trajectory_of(tr, INFO.fps, INTR, True), INFO, INTR, notes=notes)
    # windows ending at grid steps 39 .. 52 hold only frames 30 .. 52, none seen: no forecast
    assert p is not None and not (set(range(39, 53)) & set(p.steps.tolist()))
    assert p.observed_filled.any(axis=1).any() and not p.observed_filled.all(axis=1).any()
    assert {38, 53} <= set(p.steps.tolist())  # partly seen windows are still recovered by the model
    assert not set(range(39, 53)) & set(p.frames.tolist())  # the frames in the gap show nothing
    assert np.array_equal(p.steps[p.frame_forecast], p.frames)  # each frame its own grid time (25 fps)
    assert notes == [f"person 4: 14 forecasts dropped (frames 39-52): {NO_SAMPLE}"]
    assert (p.observed_translation_m[..., 2] > 2.0).all() and (p.translation_m[..., 2] > 2.0).all()
    assert (np.abs(p.joints_px) < 2 * INTR.width).all()


def test_a_track_whose_every_window_is_refused_is_skipped_with_its_own_note():
    tr, _ = walking_track(40, 25.0)
    model = _tiny()
    model.temporal_channel.decoder.bias.data[73] = 1000.0  # every forecast flies 1 km up, far off the image
    persons, notes, _ = _forecast_all(model, [tr], INFO, INTR, RunOptions())
    assert persons == [] and len(notes) == 1
    assert notes[0] == "person 4: 31 forecasts dropped (frames 9-39): joints beyond 10x the image size"


def test_refusals_name_nan_a_pelvis_behind_the_camera_and_pixels_far_off_the_image():
    arrays = _sane(5)
    arrays["pose_aa"] = np.zeros((5, 25, 72))
    arrays["pose_aa"][1, 3, 7] = np.nan
    arrays["translation_m"][2, -1, 2] = MIN_DEPTH_M  # at the camera counts as behind it
    arrays["observed_translation_m"][3, 0, 2] = -1.0
    arrays["joints_px"][4, 0, 5, 0] = (MAX_FRAMES_OFF + 0.5) * 64
    p = forecast_person(5, bad=arrays)
    why = refusals(p, 64, 48)
    nan, behind, off = why.values()
    assert nan.tolist() == [False, True, False, False, False]
    assert behind.tolist() == [False, False, True, True, False]
    assert off.tolist() == [False, False, False, False, True]
    kept, notes = drop_forecasts(p, why)
    assert kept.steps.tolist() == [9] and kept.frames.tolist() == [0, 1] and kept.frame_forecast.tolist() == [0, 0]
    assert notes[0] == "person 0: 1 forecast dropped (frames 2-3): NaN or infinite values"
    assert notes[1].startswith("person 0: 2 forecasts dropped (frames 4-7): a pelvis at or behind")
    assert notes[2].startswith("person 0: 1 forecast dropped (frames 8-9): joints beyond 10x")
    jsonschema.validate(document(**META, persons=[kept]), schema())


def test_keep_forecasts_renumbers_the_rows_the_frames_refer_to():
    p = forecast_person(4, frames_per=2, bad={"translation_m": np.arange(4.0)[:, None, None] * np.ones((4, 25, 3))})
    kept = keep_forecasts(p, np.array([True, False, True, True]))
    assert kept.steps.tolist() == [9, 11, 12] and kept.frames.tolist() == [0, 1, 4, 5, 6, 7]
    assert kept.frame_forecast.tolist() == [0, 0, 1, 1, 2, 2] and kept.translation_m[1, 0, 0] == 2.0
    same, notes = drop_forecasts(p, {"never": np.zeros(4, dtype=bool)})
    assert same is p and notes == []


@pytest.mark.slow
def test_the_sample_with_a_gap_bridged_by_the_tracker_exports_no_made_up_forecast(tmp_path):
    """The issue's reproduction: frames 150-173 of the sample lose their FrankMocap files."""
    shutil.copy(SAMPLES / "walk_turn.mp4", tmp_path / "walk_turn.mp4")
    shutil.copytree(SAMPLES / "walk_turn" / "mocap", tmp_path / "walk_turn" / "mocap")
    for f in range(150, 174):
        (tmp_path / "walk_turn" / "mocap" / f"{f:05d}_prediction_result.pkl").unlink()
    js = tmp_path / "f.json"
    summary = run_clip(tmp_path / "walk_turn.mp4", RunOptions(json_out=js, quiet=True, json_every=1))
    gap_note = "person 0: 11 forecasts dropped (frames 161-173): no observed sample"
    assert any(n.startswith(gap_note) for n in summary.notes), summary.notes
    doc = json.loads(js.read_text())
    jsonschema.validate(doc, schema())
    w, h = doc["video"]["width"], doc["video"]["height"]
    for person in doc["persons"]:
        for fc in person["forecasts"]:
            assert not all(fc["observed"]["filled"])
            for part in ("observed", "forecast"):
                assert min(np.array(fc[part]["translation_m"])[:, 2]) > MIN_DEPTH_M
                px = np.abs(np.array(fc[part]["joints_px"]))
                assert (px[..., 0] <= MAX_FRAMES_OFF * w).all() and (px[..., 1] <= MAX_FRAMES_OFF * h).all()
    shown = {f for fc in doc["persons"][0]["forecasts"] for f in fc["frames"]}
    assert not shown & set(range(161, 174)) and {159, 160, 174} <= shown  # partly seen windows still forecast


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_the_document_still_refuses_non_finite_values(value):
    arrays = _sane()
    arrays["joints_px"][0, 0, 0, 0] = value
    with pytest.raises(ValueError, match="NaN or inf"):
        document(**META, persons=[forecast_person(3, bad=arrays)])


# --- forecast JSON that follows the schema but holds values that made score and export hang or fill memory ---

READ_CLI = (
    "import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30)); "
    "from vidforecast.cli.app import main; sys.argv[0] = 'vidforecast'; main()"
)


def _read_with_limits(*args: str | Path, timeout: float = 60.0) -> tuple[int, str]:
    """A command in its own interpreter under 3 GB of address space and ``timeout`` s: its exit and stderr."""
    import subprocess
    import sys

    try:
        r = subprocess.run(
            [sys.executable, "-c", READ_CLI, *map(str, args)], capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"{args[0]} ran past {timeout:g} s")
    return r.returncode, " ".join(r.stderr.split())


def _later(doc: dict) -> dict:
    """A later forecast of the first person: the schema check reads only each person's first."""
    return doc["persons"][0]["forecasts"][-1]


def _times_1e300(doc: dict) -> None:
    for e in doc["persons"][0]["forecasts"][1:]:
        for block in ("observed", "forecast"):
            e[block]["translation_m"] = (np.asarray(e[block]["translation_m"]) * 1e300).tolist()


HOSTILE = {
    "video.fps 1e-300": (lambda d: d["video"].update(fps=1e-300), "video.fps is 1e-300; it must be between 1 and 240"),
    "video.frames 1e12": (lambda d: d["video"].update(frames=10**12), "video.frames is 1000000000000"),
    "a later id 10**9": (lambda d: _later(d).update(id=10**9), "forecast 1000000000: id is 1000000000"),
    "a later frame 10**12": (lambda d: _later(d).update(frames=[10**12]), "frames is 1000000000000"),
    "translations x 1e300": (_times_1e300, "translation_m is -9.52e+299; it must be between -10000 and 10000 m"),
    "joints_px 1e200 (numpy warned)": (
        lambda d: _later(d)["forecast"].update(joints_px=[[[1e200, 1e200]] * 24] * 25),
        "forecast.joints_px is 1e+200",
    ),
    "forecast_fps 1e300": (lambda d: d.update(forecast_fps=1e300), "forecast_fps is 1e+300"),
    "up_camera 1e308": (
        lambda d: d["camera"].update(up_camera=[1e308, 1e308, 0.0]),
        "camera.up_camera[0] is 1e+308; it must be between -1000 and 1000",
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("mutate, said", HOSTILE.values(), ids=HOSTILE.keys())
def test_values_no_run_writes_are_one_sentence_for_score_and_export_in_bounded_time(tmp_path, mutate, said):
    from helpers.forecast_json import write_forecast_json

    src = tmp_path / "f.json"
    write_forecast_json(src)
    doc = json.loads(src.read_text())
    mutate(doc)
    src.write_text(json.dumps(doc))
    for args in (["score", src], ["export", src, "--bvh", tmp_path / "bvh", "--map", tmp_path / "m.png"]):
        code, err = _read_with_limits(*args)
        assert code == 1 and "Traceback" not in err and "RuntimeWarning" not in err, err
        assert "f.json: holds a value no run writes (" in err and said in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.json"]


@pytest.mark.slow
def test_json_nested_past_the_parsers_depth_is_one_sentence(tmp_path):
    src = tmp_path / "deep.json"
    src.write_text('{"schema_version": "2.0", "video": ' + "[" * 100_000 + "]" * 100_000 + "}")
    for args in (["score", src], ["export", src, "--bvh", tmp_path / "bvh"]):
        code, err = _read_with_limits(*args)
        assert code == 1 and "Traceback" not in err, err
        assert "deep.json: is not a forecast JSON: its arrays or objects are nested too deep to read." in err, err
