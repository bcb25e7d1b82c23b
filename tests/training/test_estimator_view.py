"""Training windows seen through the CPU estimator's joint map (issue 12): its straight joints, the same bones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from helpers.training import tiny_train_args
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.core import skeleton as smpl
from vidforecast.forecast.weights import read_card
from vidforecast.training.data import windows_from_clips
from vidforecast.training.estimator_view import estimator_view

# the joints the estimator never turns: feet, collars, head, wrists, hands
STRAIGHT = [smpl.JOINT_NAMES.index(n) for n in ("left_foot", "right_foot", "left_collar", "right_collar", "head")]
STRAIGHT += [smpl.JOINT_NAMES.index(n) for n in ("left_wrist", "right_wrist", "left_hand", "right_hand")]


def _poses(n: int, seed: int = 0) -> np.ndarray:
    """(n, 72) everyday poses: every joint bent by up to about 0.25 rad, wrists by 0.6, any heading."""
    rng = np.random.default_rng(seed)
    pose = rng.normal(0.0, 0.12, (n, 24, 3))
    for name in ("left_wrist", "right_wrist"):
        pose[:, smpl.JOINT_NAMES.index(name)] = rng.normal(0.0, 0.35, (n, 3))
    pose[:, 0] = [0.0, 1.0, 0.0] * rng.uniform(-np.pi, np.pi, (n, 1))
    for name in ("left_elbow", "right_elbow", "left_knee", "right_knee"):  # bent joints: the bones' directions are set
        pose[:, smpl.JOINT_NAMES.index(name), 0] += 0.8
    return pose.reshape(n, 72)


def test_the_view_straightens_what_the_estimator_cannot_see_and_keeps_the_limbs():
    pose = _poses(200)
    view = estimator_view(pose)
    assert view.shape == pose.shape
    norms = np.linalg.norm(view.reshape(-1, 24, 3), axis=-1)
    assert norms[:, STRAIGHT].max() < 1e-6
    assert np.linalg.norm(pose.reshape(-1, 24, 3), axis=-1)[:, STRAIGHT].max() > 0.3  # they were bent before
    before, after = smpl.forward_kinematics_np(pose), smpl.forward_kinematics_np(view)
    err_mm = 1000 * np.linalg.norm(before - after, axis=-1).mean(0)
    for name in ("left_elbow", "right_elbow", "left_knee", "right_knee", "left_ankle", "right_ankle"):
        assert err_mm[smpl.JOINT_NAMES.index(name)] < 40, (name, err_mm)
    # the hands follow the straightened wrists, so they move more than the limbs' joints do
    assert err_mm[smpl.JOINT_NAMES.index("left_hand")] > err_mm[smpl.JOINT_NAMES.index("left_elbow")]
    np.testing.assert_allclose(estimator_view(pose.reshape(4, 50, 72)), view.reshape(4, 50, 72), atol=1e-9)


def _clip(n: int) -> np.ndarray:
    pose = _poses(n, seed=1)
    trans = np.stack([np.zeros(n), np.full(n, 0.9), 0.04 * np.arange(n)], 1)
    return np.concatenate([pose, trans], 1).astype(np.float32)


def test_a_share_of_the_windows_comes_from_the_view_input_and_target_alike():
    ws = windows_from_clips([("a", _clip(120))], window=35)
    view = ws.motion.copy()
    view[:, :72] = estimator_view(ws.motion[:, :72])
    x = ws.with_view(view, 0.5).sample(400, np.random.default_rng(0), mirror=False)
    wrists = [3 * smpl.JOINT_NAMES.index("left_wrist") + k for k in range(3)]
    straight = np.abs(x[:, :, wrists]).max(axis=(1, 2)) < 1e-6  # a whole window from the view, or none of it
    bent = np.abs(x[:, :, wrists]).min(axis=(1, 2)) > 0
    assert (straight | bent).all() and 0.4 < straight.mean() < 0.6
    np.testing.assert_allclose(np.diff(x[..., 74], axis=1), 0.04, atol=1e-5)  # the clip's translation in both


def test_training_with_the_view_is_recorded_and_bad_shares_are_one_sentence(one_thread, tmp_path: Path, monkeypatch):
    monkeypatch.setattr("vidforecast.training.train.os.cpu_count", lambda: 1)
    args, out = tiny_train_args(tmp_path)
    r = CliRunner().invoke(app, [*args, "--estimator-view", "0.5"])
    assert r.exit_code == 0, r.output
    assert read_card(out)["training"]["recipe"]["estimator_view"] == 0.5
    r = CliRunner().invoke(app, [*args, "--estimator-view", "0.5", "--speed", "0.8,1.25"])
    assert r.exit_code != 0 and "--estimator-view" in r.output and "Traceback" not in r.output
