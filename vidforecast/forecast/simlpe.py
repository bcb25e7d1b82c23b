"""siMLPe, the peer forecaster: Guo et al., "Back to MLP: A Simple Baseline for Human Motion
Prediction", WACV 2023. Written from the paper's description, for our windows.

The paper's model: the observed sequence goes through a DCT over time; a fully connected layer
mixes the parameters of each DCT coefficient (spatial), then a stack of blocks that each mix the
coefficients of every parameter (temporal: one T x T layer, a layer norm across the parameters,
a residual); a last spatial layer, the inverse DCT, and the last observed frame added back. No
attention and no non-linearity other than the layer norms.

Here it reads the same padded window as the 2CH-TR (the observation with its last frame repeated
to T = N + T' frames, ``model.pad_observation``) and writes all T rows: rows 0..N-1 reconstruct
the observation (the occlusion recovery of ``forecast.recover`` uses them), rows N..T-1 are the
forecast. The last spatial layer starts at zero, so an untrained model is the zero-velocity
forecast, as with the 2CH-TR (the paper starts it near zero for the same reason).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral

import torch
from torch import Tensor, nn


@dataclass(frozen=True)
class SiMLPeConfig:
    n_params: int = 75  # P: 72 SMPL axis-angle + 3 translation (99 for the H3.6M variant)
    n_observed: int = 10  # N
    n_future: int = 25  # T'
    n_blocks: int = 48  # the paper's depth

    def __post_init__(self):
        for name in ("n_params", "n_observed", "n_future", "n_blocks"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, Integral) or value < 1:
                raise ValueError(f"{name} must be a positive whole number, not {value!r}")

    @property
    def n_frames(self) -> int:  # T
        return self.n_observed + self.n_future


def dct_matrix(n: int) -> Tensor:
    """(n, n) orthonormal DCT-II: ``dct_matrix(n) @ x`` transforms x (..., n, P) over time; its
    transpose inverts it. Made on the CPU (see ``model.sinusoidal_encoding``)."""
    k = torch.arange(n, dtype=torch.float64, device="cpu")[:, None]
    t = torch.arange(n, dtype=torch.float64, device="cpu")[None, :]
    m = torch.cos(math.pi * (2 * t + 1) * k / (2 * n)) * math.sqrt(2.0 / n)
    m[0] /= math.sqrt(2.0)
    return m.float()


class TemporalBlock(nn.Module):
    """y + LayerNorm(W y + b): W (T x T) mixes the DCT coefficients of each parameter, the norm
    (with a scale and shift per parameter) runs across the parameters: (B, T, P) -> (B, T, P)."""

    def __init__(self, n_frames: int, n_params: int):
        super().__init__()
        self.mix = nn.Linear(n_frames, n_frames)
        self.norm = nn.LayerNorm(n_params)

    def forward(self, y: Tensor) -> Tensor:
        # W @ y from the left: no transposes (on the CPU they cost as much as the layer).
        return y + self.norm(torch.matmul(self.mix.weight, y) + self.mix.bias[:, None])


class SiMLPe(nn.Module):
    """``forward(x)``: padded sequence (B, T, P) -> (B, T, P), the 2CH-TR's interface."""

    def __init__(self, config: SiMLPeConfig):
        super().__init__()
        self.config = c = config
        self.dct: Tensor  # a buffer: nn.Module's attribute lookup types it Tensor | Module
        self.register_buffer("dct", dct_matrix(c.n_frames), persistent=False)
        self.spatial_in = nn.Linear(c.n_params, c.n_params)
        self.blocks = nn.ModuleList(TemporalBlock(c.n_frames, c.n_params) for _ in range(c.n_blocks))
        self.spatial_out = nn.Linear(c.n_params, c.n_params)
        nn.init.zeros_(self.spatial_out.weight)
        nn.init.zeros_(self.spatial_out.bias)

    def forward(self, x: Tensor) -> Tensor:
        c = self.config
        if x.dim() != 3 or x.shape[1:] != (c.n_frames, c.n_params):
            raise ValueError(f"expected (B, {c.n_frames}, {c.n_params}) padded input, got {tuple(x.shape)}")
        y = self.spatial_in(self.dct @ x)
        for block in self.blocks:
            y = block(y)
        return self.dct.T @ self.spatial_out(y) + x
