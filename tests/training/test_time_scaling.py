"""Time-scaling augmentation (issue 14, part 3): SMPL windows played faster or slower, never across a clip's end."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers.training import tiny_train_args
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.forecast.weights import read_card
from vidforecast.training.data import windows_from_clips


def _clip(n: int, offset: float = 0.0) -> np.ndarray:
    """(n, 75): every joint turning about x at 0.02 rad a frame, the pelvis walking 0.04 m a frame along z."""
    f = np.arange(n, dtype=np.float64)
    pose = np.zeros((n, 24, 3))
    pose[..., 0] = (0.3 + 0.02 * f)[:, None]
    trans = np.stack([0 * f, 0 * f + 0.9, offset + 0.04 * f], 1)
    return np.concatenate([pose.reshape(n, 72), trans], 1).astype(np.float32)


def test_a_faster_window_covers_more_of_the_clip():
    ws = windows_from_clips([("a", _clip(100)), ("b", _clip(60, offset=50.0))], window=35)
    pick = np.array([0, 10])
    same = ws.gather_at_speed(pick, np.array([1.0, 1.0]))
    np.testing.assert_allclose(same, ws.gather(ws.starts[pick]), atol=1e-5)
    fast = ws.gather_at_speed(pick, np.array([1.5, 0.8]))
    np.testing.assert_allclose(np.diff(fast[0, :, 74]), 0.06, atol=1e-5)  # 1.5 x 0.04 m a frame
    np.testing.assert_allclose(np.diff(fast[1, :, 74]), 0.032, atol=1e-5)
    np.testing.assert_allclose(np.diff(fast[0, :, 0]), 0.03, atol=1e-5)  # the rotation too: 1.5 x 0.02 rad
    np.testing.assert_allclose(fast[:, 0], same[:, 0], atol=1e-6)  # both start where the window starts


def test_a_rate_the_clip_has_no_room_for_is_lowered_to_fit():
    ws = windows_from_clips([("a", _clip(40)), ("b", _clip(60, offset=50.0))], window=35)
    last_start_of_a = 40 - 35
    pick = np.array([last_start_of_a])
    x = ws.gather_at_speed(pick, np.array([2.0]))
    assert x[0, -1, 74] == pytest.approx(0.04 * 39, abs=1e-5)  # ends on a's last frame, not in b
    assert np.all(np.diff(x[0, :, 74]) > 0)


def test_sampling_with_a_speed_range_and_training_with_it(one_thread, tmp_path: Path, monkeypatch):
    ws = windows_from_clips([("a", _clip(200))], window=35)
    x = ws.sample(64, np.random.default_rng(0), mirror=False, speed=(0.8, 1.25))
    steps = np.diff(x[:, :, 74], axis=1).mean(1) / 0.04
    assert steps.min() >= 0.8 - 1e-4 and steps.max() <= 1.25 + 1e-4 and steps.std() > 0.05
    monkeypatch.setattr("vidforecast.training.train.os.cpu_count", lambda: 1)
    args, out = tiny_train_args(tmp_path)
    r = CliRunner().invoke(app, [*args, "--speed", "0.8,1.25"])
    assert r.exit_code == 0, r.output
    assert read_card(out)["training"]["recipe"]["speed"] == [0.8, 1.25]
