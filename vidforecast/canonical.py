"""The model's canonical frame: translation relative to the last observed pelvis, heading removed.

Motion comes in the common y-up world (``SmplMotion``): (..., F, 75) with pose axis-angle
(72, global orientation first) then pelvis translation in metres (3). The heading is the yaw
of the body's forward axis (SMPL faces +z) at the last observed frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from vidforecast.torch_rotations import aa_to_matrix, matrix_to_aa, yaw_matrix

POSE_DIMS = 72
FORWARD = (0.0, 0.0, 1.0)


@dataclass
class CanonicalFrame:
    """Per-sequence transform: world = heading @ canonical + origin. heading (B,3,3), origin_m (B,3)."""

    heading: Tensor
    origin_m: Tensor


def heading_of(rot_root: np.ndarray) -> np.ndarray:
    """(..., 3, 3) y-up world root rotations -> heading (rad): the yaw of the body's forward (+z) about y.

    0 faces world +z, +pi/2 faces +x. The numpy form, for data preparation and pictures;
    :func:`frame_at` takes the same yaw in torch, on the model's batches.
    """
    fwd = np.asarray(rot_root)[..., :, 2]  # R @ (0, 0, 1)
    return np.arctan2(fwd[..., 0], fwd[..., 2])


def frame_at(x: Tensor, index: int) -> CanonicalFrame:
    """The canonical frame of sequences x (B, F, 75) at frame ``index`` (the last observed one).

    Its heading is :func:`heading_of`'s yaw, computed in torch (batched, on the model's device).
    """
    root = aa_to_matrix(x[:, index, :3])
    fwd = root[..., :, 2]  # R @ (0, 0, 1)
    yaw = torch.atan2(fwd[:, 0], fwd[:, 2])
    return CanonicalFrame(yaw_matrix(yaw), x[:, index, POSE_DIMS : POSE_DIMS + 3].clone())


def _apply(x: Tensor, rot: Tensor, shift_before: Tensor | None, shift_after: Tensor | None) -> Tensor:
    out = x.clone()
    root = aa_to_matrix(x[..., :3])
    out[..., :3] = matrix_to_aa(rot[:, None] @ root)
    t = x[..., POSE_DIMS : POSE_DIMS + 3]
    if shift_before is not None:
        t = t - shift_before[:, None]
    t = (rot[:, None] @ t[..., None])[..., 0]
    if shift_after is not None:
        t = t + shift_after[:, None]
    out[..., POSE_DIMS : POSE_DIMS + 3] = t
    return out


def to_canonical(x: Tensor, frame: CanonicalFrame) -> Tensor:
    """(B, F, 75) world -> canonical."""
    return _apply(x, frame.heading.transpose(1, 2), frame.origin_m, None)


def from_canonical(x: Tensor, frame: CanonicalFrame) -> Tensor:
    """(B, F, 75) canonical -> world (the inverse of :func:`to_canonical`)."""
    return _apply(x, frame.heading, None, frame.origin_m)
