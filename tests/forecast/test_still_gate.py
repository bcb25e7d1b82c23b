"""People who stood still are forecast still (vidforecast.forecast.still_gate), offline and in the stream engine."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.core import skeleton as smpl
from vidforecast.forecast.predict import PersonForecasts
from vidforecast.forecast.still_gate import (
    DEFAULT_GATE,
    NAMES,
    StillGate,
    hold_still,
    model_weight,
    observed_motion_pct,
    pelvis_motion_pct,
)
from vidforecast.geometry.camera import Intrinsics, project

INTR = Intrinsics.default(1280, 720)
SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"


def _forecasts(moved_pct: list[float], seed: int = 0) -> PersonForecasts:
    """One forecast per entry: a person 4 m away whose pelvis moves sideways by that % of their box
    height over the 10 observed frames; the forecasts are random poses and places (the model's)."""
    rng = np.random.default_rng(seed)
    k, n, t = len(moved_pct), 10, 25
    pose = np.repeat(rng.normal(0, 0.1, (k, 1, 72)), n, axis=1)
    standing = smpl.forward_kinematics_np(pose[:, -1])
    height_m = np.ptp(standing[..., 1], axis=-1)  # the box height at 4 m, in metres, to first order
    trans = np.zeros((k, n, 3)) + [0.0, 0.0, 4.0]
    trans[..., 0] = np.linspace(0, 1, n)[None] * (np.array(moved_pct) / 100 * height_m)[:, None]
    joints = smpl.forward_kinematics_np(pose, trans)
    fut_pose, fut_trans = rng.normal(0, 0.3, (k, t, 72)), trans[:, -1:] + rng.normal(0, 0.2, (k, t, 3))
    fut_joints = smpl.forward_kinematics_np(fut_pose, fut_trans)
    steps = np.arange(k) + 20
    return PersonForecasts(
        person_id=0,
        frames=steps.copy(),
        frame_forecast=np.arange(k),
        steps=steps,
        time_s=steps / 25,
        observed_time_s=(steps[:, None] + np.arange(-9, 1)) / 25,
        observed_pose_aa=pose,
        observed_translation_m=trans,
        observed_filled=np.zeros((k, n), bool),
        observed_joints_m=joints,
        observed_joints_px=project(joints, INTR),
        forecast_time_s=(steps[:, None] + np.arange(1, t + 1)) / 25,
        pose_aa=fut_pose,
        translation_m=fut_trans,
        joints_m=fut_joints,
        joints_px=project(fut_joints, INTR),
    )


def test_sideways_motion_is_the_pelvis_pixels_over_the_box_height_as_score_measures_it():
    p = _forecasts([0.0, 1.0, 3.0, 10.0])
    for measure in (observed_motion_pct, pelvis_motion_pct):
        np.testing.assert_allclose(measure(p.observed_joints_px), [0.0, 1.0, 3.0, 10.0], atol=0.05)
    np.testing.assert_allclose(model_weight(p.observed_joints_px, DEFAULT_GATE), [0.0, 0.0, 0.5, 1.0], atol=0.03)


def _observed_px(pose_aa: np.ndarray, trans_m: np.ndarray) -> np.ndarray:
    return project(smpl.forward_kinematics_np(pose_aa, trans_m), INTR)[None]


def test_walking_at_the_camera_and_turning_in_place_are_motion_though_the_pelvis_pixel_stays():
    """A robot's camera at hip height sees a person walk straight at it (1.4 m/s from 4 m) with the
    pelvis on the optical axis, or turn in place by 50 degrees: neither may be held still."""
    n, t = 10, np.linspace(0, 0.36, 10)[:, None]
    standing = np.zeros((n, 72))
    pelvis_on_axis = -smpl.forward_kinematics_np(standing[0])[0] * [1, 1, 0]
    walking = pelvis_on_axis + np.c_[0 * t, 0 * t, 4.0 - 1.4 * t]
    turning = standing.copy()
    turning[:, 1] = np.deg2rad(50) * t[:, 0] / 0.36
    at_4m = pelvis_on_axis + np.zeros((n, 3)) + [0, 0, 4.0]
    for px in (_observed_px(standing, walking), _observed_px(turning, at_4m)):
        assert pelvis_motion_pct(px)[0] < 0.5
        assert observed_motion_pct(px)[0] > DEFAULT_GATE.to_pct_box  # the model's forecast, whole
    assert observed_motion_pct(_observed_px(standing, at_4m))[0] < 1e-9


def test_frames_the_model_filled_are_not_evidence_of_motion_nor_held():
    p = _forecasts([0.5])
    p.observed_joints_px[0, -3:] += [40.0, 0.0]  # the last three frames made up (after the last detection)
    assert observed_motion_pct(p.observed_joints_px)[0] > DEFAULT_GATE.to_pct_box
    p.observed_filled[0, -3:] = True
    assert observed_motion_pct(p.observed_joints_px, p.observed_filled)[0] < 1.0
    last_seen = p.observed_joints_m[0, -4].copy()
    hold_still(p, DEFAULT_GATE, INTR)
    np.testing.assert_array_equal(p.joints_m[0], np.broadcast_to(last_seen, p.joints_m[0].shape))


def test_a_walker_seen_for_part_of_the_observation_is_not_taken_for_still():
    p = _forecasts([6.0, 6.0, 0.5])  # 6% of the box height over the 400 ms: a walker, then a still person
    p.observed_filled[:2, :6] = True  # seen for the last 4 frames only (3 grid steps, 120 ms)
    p.observed_filled[1, 6:9] = True  # the second seen in its last frame alone: no evidence either way
    p.observed_filled[2, :6] = True
    motion = observed_motion_pct(p.observed_joints_px, p.observed_filled)
    np.testing.assert_allclose(motion[0], 6.0, rtol=0.05)  # the seen span's move, scaled to the observation
    assert np.isnan(motion[1]) and motion[2] < DEFAULT_GATE.from_pct_box
    assert np.isnan(observed_motion_pct(p.observed_joints_px, np.ones_like(p.observed_filled))).all()  # none seen
    np.testing.assert_array_equal(model_weight(p.observed_joints_px, DEFAULT_GATE, p.observed_filled), [1, 1, 0])
    before = p.joints_m.copy()
    hold_still(p, DEFAULT_GATE, INTR)
    np.testing.assert_array_equal(p.joints_m[:2], before[:2])  # the model's forecasts, as made


def test_a_still_person_is_held_a_moving_one_keeps_the_models_forecast_and_between_is_between():
    p, before = _forecasts([0.5, 3.0, 10.0]), _forecasts([0.5, 3.0, 10.0])
    g = hold_still(p, DEFAULT_GATE, INTR)
    assert g is p  # in place: a long track's forecasts are not copied
    p = before
    for name in NAMES:
        held = getattr(p, f"observed_{name}")[0, -1]
        np.testing.assert_array_equal(getattr(g, name)[0], np.broadcast_to(held, getattr(g, name)[0].shape))
        np.testing.assert_array_equal(getattr(g, name)[2], getattr(p, name)[2])
    w = model_weight(p.observed_joints_px, DEFAULT_GATE)[1]
    last = p.observed_translation_m[1, -1]
    np.testing.assert_allclose(g.translation_m[1], last + w * (p.translation_m[1] - last), atol=1e-12)
    # the eased forecast is a body: its joints are its pose's and its pixels their projection
    np.testing.assert_allclose(g.joints_m[1], smpl.forward_kinematics_np(g.pose_aa[1], g.translation_m[1]), atol=1e-9)
    np.testing.assert_allclose(g.joints_px[1], project(g.joints_m[1], INTR), atol=1e-6)
    off_held = np.linalg.norm(g.joints_m[1] - p.observed_joints_m[1, -1:], axis=-1).mean()
    off_model = np.linalg.norm(g.joints_m[1] - p.joints_m[1], axis=-1).mean()
    assert off_held > 0 and off_model > 0  # neither end


def test_everyone_moving_is_returned_as_it_is_and_a_bad_gate_is_refused():
    p = _forecasts([5.0, 12.0])
    assert hold_still(p, DEFAULT_GATE, INTR) is p
    for name in NAMES:
        np.testing.assert_array_equal(getattr(p, name), getattr(_forecasts([5.0, 12.0]), name))
    with pytest.raises(ValueError, match="from_pct_box < to_pct_box"):
        StillGate(3.0, 2.0)


@pytest.mark.slow
@pytest.mark.parametrize("online", [False, True], ids=["offline", "online"])
def test_run_holds_only_the_still_forecasts_and_the_json_says_how(tmp_path, online):
    """The sample, its people standing still for 2 s in the middle (frame 60's detections repeated),
    through `run` (and `run --online`, the stream engine) with and without --hold-still: the forecasts
    differ exactly where the observation shows no motion, and there they are the last frame seen
    held. Forecasts within 0.05% of a threshold are skipped: the JSON's pixels are rounded, the gate
    saw them unrounded."""
    mocap = tmp_path / "mocap"
    shutil.copytree(SAMPLE.parent / SAMPLE.stem / "mocap", mocap)
    frozen = (mocap / "00060_prediction_result.pkl").read_bytes()
    for f in range(61, 121):
        (mocap / f"{f:05d}_prediction_result.pkl").write_bytes(frozen)
    runs = {}
    for flag in ("--hold-still", "--no-hold-still"):
        out = tmp_path / f"{flag}.json"
        args = ["run", str(SAMPLE), "--mocap", str(mocap), "--no-video", "--json", str(out), "--quiet", flag]
        args += ["--online"] if online else []
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 0, r.output
        runs[flag] = json.loads(out.read_text())
    assert runs["--hold-still"]["model"]["hold_still"] == {"from_pct_box": 2.0, "to_pct_box": 4.0}
    assert runs["--no-hold-still"]["model"]["hold_still"] is None
    held = changed = 0
    for on, off in zip(runs["--hold-still"]["persons"], runs["--no-hold-still"]["persons"]):
        for f_on, f_off in zip(on["forecasts"], off["forecasts"]):
            assert f_on["id"] == f_off["id"] and f_on["observed"] == f_off["observed"]
            filled = np.array(f_off["observed"]["filled"])[None]
            pct = float(observed_motion_pct(np.array(f_off["observed"]["joints_px"])[None], filled)[0])
            same = f_on["forecast"] == f_off["forecast"]
            if pct > DEFAULT_GATE.to_pct_box + 0.05:
                assert same, (pct, f_on["id"])
            elif pct < DEFAULT_GATE.from_pct_box - 0.05:
                held += 1
                last = f_on["observed"]["joints_m"][int(np.flatnonzero(~filled[0])[-1])]
                assert all(frame == last for frame in f_on["forecast"]["joints_m"]), f_on["id"]
            changed += not same
    assert held > 0 and changed >= held
