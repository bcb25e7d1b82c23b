"""The least-squares straight line through the observed window, extrapolated: a reference forecaster.

Each coordinate of the N observed frames (t = 0 ... N-1) is fitted by the line a + b t that
minimises the squared residuals (what ``np.polyfit(t, x, 1)`` fits), and the line is read at
t = N ... N + T' - 1. Where damped constant velocity trusts the last step alone, the line uses
the whole window (400 ms at 25 fps), so one noisy frame moves it less.

The fit is linear in the observation, so the forecast is a fixed (T', N) matrix applied to every
coordinate of every window: with centred times s_i = i - (N-1)/2 and S = sum_i s_i^2,

    forecast_k = sum_i W[k, i] x_i,   W[k, i] = 1/N + ((N-1)/2 + k) s_i / S,   k = 1 ... T'

Same signature as the other baselines (:mod:`vidforecast.evaluation.baselines`), so ``score``
and ``evaluate`` apply it where they apply those.
"""

from __future__ import annotations

import torch
from torch import Tensor


def line_weights(n_observed: int, n_future: int, dtype: torch.dtype = torch.float64) -> Tensor:
    """(T', N) weights: row k - 1 applied to N observed values gives the line's value k frames after the
    last one. Rows sum to 1 (a constant stays constant) and their sum weighted by the times is the
    future time (a line stays that line). Computed in float64, returned in ``dtype``."""
    if n_observed < 2:
        raise ValueError(f"a line needs at least 2 observed frames, not {n_observed}")
    if n_future < 0:
        raise ValueError(f"n_future must be 0 or more, not {n_future}")
    centre = (n_observed - 1) / 2.0
    s = torch.arange(n_observed, dtype=torch.float64) - centre  # (N,) centred observed times
    ahead = torch.arange(1, n_future + 1, dtype=torch.float64) + centre  # (T',) future times, centred
    w = 1.0 / n_observed + ahead[:, None] * s[None, :] / (s * s).sum()
    return w.to(dtype)


def least_squares_line(observed: Tensor, n_future: int) -> Tensor:
    """observed (B, N, D), N >= 2 -> (B, T', D) with T' = ``n_future``: per window and coordinate, the
    least-squares line through the N observed frames (equally spaced) at the T' frames that follow.

    Pure: the input is not changed; dtype and device follow ``observed`` (float dtypes only)."""
    if observed.ndim != 3:
        raise ValueError(f"expected (B, N, D) observed frames, got shape {tuple(observed.shape)}")
    w = line_weights(observed.shape[1], n_future).to(device=observed.device, dtype=observed.dtype)
    # the rows sum to 1, so the line may be fitted to the offsets from the last frame: a window that did
    # not move stays exactly still in float32, and a far-away pelvis loses no digits to its offset
    last = observed[:, -1:]
    return last + torch.einsum("kn,bnd->bkd", w, observed - last)
