"""score --gt: forecasts against ground-truth boxes, on a person walking a straight line in pixels."""

from __future__ import annotations

import numpy as np
import pytest

from vidforecast.evaluation.boxes import FrameTruth
from vidforecast.evaluation.forecast_json import PersonRun
from vidforecast.evaluation.ground_truth import TRUE_LINE, person_at, person_errors
from vidforecast.evaluation.score import HORIZONS_S

FPS = 25.0
HEIGHT_PX = 100.0
SPEED_PX_S = 50.0  # half a box height a second, to the right


def _centre(frame: int) -> np.ndarray:
    return np.array([100.0 + SPEED_PX_S * frame / FPS, 200.0])


def _truth(n_frames: int) -> dict[int, FrameTruth]:
    """Person 7 walking right, and person 8 standing far away."""
    out = {}
    for f in range(n_frames):
        c = _centre(f)
        boxes = np.array([[c[0] - 20, c[1] - HEIGHT_PX / 2, 40, HEIGHT_PX], [800, 100, 40, HEIGHT_PX]])
        out[f] = FrameTruth(boxes, np.array([7, 8]), np.array([True, True]))
    return out


def _person(steps: np.ndarray, forecast_shift_px: float) -> PersonRun:
    """Forecasts whose pelvis follows the true path (plus ``forecast_shift_px`` to the right)."""
    k = len(steps)
    obs = np.zeros((k, 10, 24, 2))
    fut = np.zeros((k, 25, 24, 2))
    for i, s in enumerate(steps):
        obs[i, :, :, :] = np.stack([_centre(s - 9 + j) for j in range(10)])[:, None, :]
        fut[i, :, :, :] = np.stack([_centre(s + 1 + j) + [forecast_shift_px, 0] for j in range(25)])[:, None, :]
    obs[:, :, 1:, 1] += np.linspace(-40, 40, 23)  # the other joints spread over the box's height
    fut[:, :, 1:, 1] += np.linspace(-40, 40, 23)
    zeros = np.zeros((k, 10, 24, 3))
    return PersonRun(0, steps, np.zeros((k, 10), bool), zeros, obs, np.zeros((k, 25, 24, 3)), fut)


def test_the_box_holding_the_pelvis_names_the_person():
    truth = _truth(1)[0]
    assert person_at(truth, _centre(0)) == 7
    assert person_at(truth, np.array([820.0, 150.0])) == 8
    assert person_at(truth, np.array([500.0, 500.0])) is None


def test_a_perfect_forecast_scores_zero_the_line_too_and_holding_still_its_displacement():
    steps = np.arange(9, 40)
    result = person_errors(_person(steps, 0.0), _truth(80), FPS, FPS)
    errors = result["errors"]
    assert np.allclose(errors["2CH-TR"], 0.0, atol=1e-6)
    assert np.allclose(errors["least-squares-line"], 0.0, atol=1e-6)
    assert np.allclose(errors[TRUE_LINE], 0.0, atol=1e-6)
    for i, h in enumerate(HORIZONS_S):  # holding still misses by the distance walked, in % of the height
        assert errors["zero-velocity"][i] == pytest.approx(SPEED_PX_S * h / HEIGHT_PX * 100.0)
    assert (result["still"] == 0.0).all()  # walking, not standing


def test_a_forecast_off_by_ten_pixels_scores_ten_percent_of_a_100_px_box():
    result = person_errors(_person(np.arange(9, 20), 10.0), _truth(60), FPS, FPS)
    assert np.allclose(result["errors"]["2CH-TR"], 10.0)


def test_targets_past_the_ground_truth_are_not_scored():
    result = person_errors(_person(np.array([30]), 0.0), _truth(40), FPS, FPS)  # 1 s ahead is frame 55
    errors = result["errors"]["2CH-TR"][:, 0]
    assert np.isfinite(errors[0]) and np.isnan(errors[-1])
