"""People who stood still are forecast still (vidforecast.still_gate), offline and in the stream engine."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from vidforecast import skeleton as smpl
from vidforecast.camera import Intrinsics, project
from vidforecast.cli import app
from vidforecast.forecast import PersonForecasts
from vidforecast.still_gate import DEFAULT_GATE, StillGate, hold_still, model_weight, observed_motion_pct

INTR = Intrinsics.default(1280, 720)
SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "walk_turn.mp4"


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


def test_the_motion_is_the_pelvis_pixels_over_the_box_height_as_score_measures_it():
    p = _forecasts([0.0, 1.0, 3.0, 10.0])
    np.testing.assert_allclose(observed_motion_pct(p.observed_joints_px), [0.0, 1.0, 3.0, 10.0], atol=0.05)
    np.testing.assert_allclose(model_weight(p.observed_joints_px, DEFAULT_GATE), [0.0, 0.0, 0.5, 1.0], atol=0.03)


def test_a_still_person_is_held_a_moving_one_keeps_the_models_forecast_and_between_is_between():
    p, before = _forecasts([0.5, 3.0, 10.0]), _forecasts([0.5, 3.0, 10.0])
    g = hold_still(p, DEFAULT_GATE, INTR)
    assert g is p  # in place: a long track's forecasts are not copied
    p = before
    for name in ("pose_aa", "translation_m", "joints_m", "joints_px"):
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
    for name in ("pose_aa", "translation_m", "joints_m", "joints_px"):
        np.testing.assert_array_equal(getattr(p, name), getattr(_forecasts([5.0, 12.0]), name))
    with pytest.raises(ValueError, match="from_pct_box < to_pct_box"):
        StillGate(3.0, 2.0)


def test_run_holds_only_the_still_forecasts_and_the_json_says_how(tmp_path):
    """The sample through `run` with and without --hold-still: the forecasts differ exactly where the
    observation shows no motion, and there they are the last observed frame held."""
    runs = {}
    for flag in ("--hold-still", "--no-hold-still"):
        out = tmp_path / f"{flag}.json"
        r = CliRunner().invoke(app, ["run", str(SAMPLE), "--no-video", "--json", str(out), "--quiet", flag])
        assert r.exit_code == 0, r.output
        runs[flag] = json.loads(out.read_text())
    assert runs["--hold-still"]["model"]["hold_still"] == {"from_pct_box": 2.0, "to_pct_box": 4.0}
    assert runs["--no-hold-still"]["model"]["hold_still"] is None
    held = changed = 0
    for on, off in zip(runs["--hold-still"]["persons"], runs["--no-hold-still"]["persons"]):
        for f_on, f_off in zip(on["forecasts"], off["forecasts"]):
            px = np.array(f_off["observed"]["joints_px"])[None]
            w = float(model_weight(px, DEFAULT_GATE)[0])
            same = f_on["forecast"] == f_off["forecast"]
            assert same == (w >= 1.0 - 1e-9) or abs(w - 1.0) < 0.01, (w, f_on["id"])
            if w == 0.0:
                held += 1
                last = f_on["observed"]["joints_m"][-1]
                assert all(frame == last for frame in f_on["forecast"]["joints_m"])
            changed += not same
    assert held > 0 and changed >= held
