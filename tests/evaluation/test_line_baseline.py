"""The least-squares line baseline: np.polyfit's line, extrapolated, on every coordinate of every window."""

import numpy as np
import pytest
import torch

from vidforecast.evaluation.baselines import damped_constant_velocity
from vidforecast.evaluation.line_baseline import least_squares_line, line_weights


def _polyfit_forecast(observed: np.ndarray, n_future: int) -> np.ndarray:
    """The same forecast one coordinate at a time with np.polyfit / np.polyval."""
    b, n, d = observed.shape
    t, future = np.arange(n), np.arange(n, n + n_future)
    out = np.empty((b, n_future, d))
    for i in range(b):
        for j in range(d):
            out[i, :, j] = np.polyval(np.polyfit(t, observed[i, :, j], 1), future)
    return out


@pytest.mark.parametrize(("n", "n_future"), [(10, 25), (2, 3), (7, 1)])
def test_matches_polyfit_on_random_data(n, n_future):
    obs = np.random.default_rng(n).normal(0.0, 2.0, (6, n, 5)) + np.linspace(0, 3, n)[None, :, None]
    got = least_squares_line(torch.from_numpy(obs), n_future).numpy()
    assert got.shape == (6, n_future, 5) and got.dtype == np.float64
    np.testing.assert_allclose(got, _polyfit_forecast(obs, n_future), rtol=1e-10, atol=1e-10)


def test_a_noiseless_line_is_continued_exactly_and_a_constant_stays():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(4, 1, 75)), rng.normal(size=(4, 1, 75))
    t = np.arange(35)[None, :, None]
    line = a + b * t
    got = least_squares_line(torch.from_numpy(line[:, :10]), 25).numpy()
    np.testing.assert_allclose(got, line[:, 10:], rtol=0, atol=1e-12)
    const = torch.full((2, 10, 3), 4.25)
    assert torch.equal(least_squares_line(const, 25), torch.full((2, 25, 3), 4.25))


def test_float32_stays_float32_and_close_to_float64():
    obs = torch.from_numpy(np.random.default_rng(2).normal(size=(3, 10, 75)))
    got32 = least_squares_line(obs.float(), 25)
    assert got32.dtype == torch.float32
    np.testing.assert_allclose(got32.double().numpy(), least_squares_line(obs, 25).numpy(), atol=1e-4)


def test_it_is_not_damped_constant_velocity_on_a_noisy_window():
    """One jolt in the last frame: the last step (damped constant velocity) follows it, the line mostly does not."""
    obs = torch.zeros(1, 10, 1)
    obs[0, -1, 0] = 1.0
    line, damped = least_squares_line(obs, 25)[0, -1, 0], damped_constant_velocity(obs, 25)[0, -1, 0]
    # slope 9 * 4.5 / 82.5 per frame = 0.4909..., read 29.5 frames from the window's centre, plus the mean 0.1
    assert float(line) == pytest.approx(0.1 + 29.5 * 4.5 / 82.5, abs=1e-6)
    assert float(damped) == pytest.approx(2.0, abs=1e-6)  # 1 + 1 x (gamma + gamma^2 + ...) -> 2


def test_weights_rows_sum_to_one_and_the_input_is_not_changed():
    w = line_weights(10, 25)
    assert w.shape == (25, 10)
    np.testing.assert_allclose(w.sum(1).numpy(), 1.0, atol=1e-12)
    np.testing.assert_allclose((w * torch.arange(10.0, dtype=torch.float64)).sum(1).numpy(), np.arange(10, 35))
    obs = torch.randn(2, 10, 3)
    before = obs.clone()
    least_squares_line(obs, 5)
    assert torch.equal(obs, before)


@pytest.mark.parametrize(("shape", "said"), [((2, 1, 3), "at least 2"), ((10, 3), "(B, N, D)")])
def test_bad_shapes_are_refused(shape, said):
    with pytest.raises(ValueError, match=said.replace("(", r"\(").replace(")", r"\)")):
        least_squares_line(torch.zeros(shape), 25)


def test_evaluate_tables_hold_the_line_beside_the_other_baselines():
    """Windows whose pose holds and whose pelvis walks a straight line: the line is exact, the others are not."""
    from vidforecast.evaluation.evaluate import evaluate_split
    from vidforecast.forecast.model import CONFIGS, TwoChannelTransformer

    torch.manual_seed(0)
    windows = (torch.randn(6, 1, 75) * 0.3).expand(6, 35, 75).clone()
    windows[..., 72:] += torch.arange(35.0)[None, :, None] * torch.tensor([0.04, 0.0, 0.02])
    clean = evaluate_split(TwoChannelTransformer(CONFIGS["tiny"]), windows)["clean"]
    assert list(clean)[-3:] == ["zero-velocity", "damped-const-velocity", "least-squares-line"]
    line, damped = clean["least-squares-line"], clean["damped-const-velocity"]
    assert max(line.root_mm + line.mpjpe_mm + line.orient_deg) < 0.05
    assert damped.root_mm[-1] > 500  # about 24 frames x 45 mm short at 1 s
