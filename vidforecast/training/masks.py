"""Occlusions of the observed prefix (paper IV-D) for training and evaluation (the fills are in ``forecast.py``).

A mask is a bool array (B, N, G) over N prefix frames and G parameter groups (the 24 joints'
axis-angle triples, then the translation), True where the value is missing.

- Time-consistent occlusions: each joint is missing over one interval whose length is drawn
  from an exponential distribution, rescaled so that the sample misses ``ratio`` of its joint
  values. The translation is never hidden this way: a person who is detected at all has a
  position (FrankMocap's camera), and whole frames without a detection are a different case
  (a gap in the track, filled the same way).
- Whole-prefix occlusions: ``ratio`` of the body joints (not the root orientation nor the
  translation) are missing in every prefix frame, as when a body part is hidden behind something.
"""

from __future__ import annotations

import numpy as np
from torch import Tensor

N_GROUPS = 25  # 24 joints + translation
JOINT_GROUPS = 24
BODY_GROUPS = np.arange(1, 24)


def time_consistent_mask(
    n_batch: int, n_frames: int, ratio: float | np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """(B, N, 25) bool; each sample misses round(ratio * N * 24) joint values in per-joint intervals."""
    ratio = np.broadcast_to(np.asarray(ratio, float), (n_batch,))
    budget = np.round(ratio * n_frames * JOINT_GROUPS).astype(int)
    lengths = rng.exponential(np.maximum(ratio, 1e-3)[:, None] * n_frames, size=(n_batch, JOINT_GROUPS))
    lengths = np.minimum(
        np.round(lengths * budget[:, None] / np.maximum(lengths.sum(1, keepdims=True), 1e-9)), n_frames
    ).astype(int)
    for b in range(n_batch):  # hand the rounding remainder to groups that still have room
        short = budget[b] - lengths[b].sum()
        while short != 0:
            room = np.flatnonzero(lengths[b] < n_frames) if short > 0 else np.flatnonzero(lengths[b] > 0)
            g = rng.choice(room)
            lengths[b, g] += 1 if short > 0 else -1
            short += -1 if short > 0 else 1
    starts = (rng.random((n_batch, JOINT_GROUPS)) * (n_frames - lengths + 1)).astype(int)
    t = np.arange(n_frames)[None, :, None]
    mask = np.zeros((n_batch, n_frames, N_GROUPS), bool)
    mask[..., :JOINT_GROUPS] = (t >= starts[:, None, :]) & (t < (starts + lengths)[:, None, :])
    return mask


def whole_prefix_mask(n_batch: int, n_frames: int, ratio: float | np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(B, N, 25) bool; round(ratio * 23) body joints missing over the whole prefix."""
    ratio = np.broadcast_to(np.asarray(ratio, float), (n_batch,))
    mask = np.zeros((n_batch, n_frames, N_GROUPS), bool)
    for b in range(n_batch):
        hidden = rng.choice(BODY_GROUPS, size=int(round(ratio[b] * len(BODY_GROUPS))), replace=False)
        mask[b, :, hidden] = True
    return mask


def expand_mask(mask: Tensor) -> Tensor:
    """(B, N, 25) -> (B, N, 75), one entry per parameter."""
    return mask.repeat_interleave(3, dim=-1)
