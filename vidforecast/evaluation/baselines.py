"""Reference forecasters evaluated on the same windows as the model: (B, N, 75) -> (B, T', 75)."""

from __future__ import annotations

import torch
from torch import Tensor

DAMPING = 0.5  # gamma of the damped constant-velocity forecast


def zero_velocity(observed: Tensor, n_future: int) -> Tensor:
    """Repeat the last observed frame."""
    return observed[:, -1:].expand(-1, n_future, -1).clone()


def damped_constant_velocity(observed: Tensor, n_future: int, gamma: float = DAMPING) -> Tensor:
    """x_{N+k} = x_N + v * sum_{i=1..k} gamma^i with v = x_N - x_{N-1} (per parameter)."""
    v = observed[:, -1] - observed[:, -2]
    k = torch.arange(1, n_future + 1, dtype=observed.dtype, device=observed.device)
    gain = torch.cumsum(gamma**k, 0)
    return observed[:, -1:] + gain[None, :, None] * v[:, None]
