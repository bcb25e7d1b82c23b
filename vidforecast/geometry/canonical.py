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

from vidforecast.core.torch_rotations import aa_to_quat, quat_to_aa, yaw_times_quat

POSE_DIMS = 72
FORWARD = (0.0, 0.0, 1.0)


@dataclass
class CanonicalFrame:
    """Per-sequence transform: world = Ry(yaw) @ canonical + origin. origin_m (B, 3); yaw (B,) the
    heading's angle about y (rad)."""

    origin_m: Tensor
    yaw: Tensor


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
    w, qx, qy, qz = aa_to_quat(x[:, index, :3]).unbind(-1)
    # the body's forward R @ (0, 0, 1), from the quaternion: its x and z components
    yaw = torch.atan2(2 * (qx * qz + w * qy), 1 - 2 * (qx * qx + qy * qy))
    return CanonicalFrame(x[:, index, POSE_DIMS : POSE_DIMS + 3].clone(), yaw)


def _apply(x: Tensor, yaw: Tensor, shift_before: Tensor | None, shift_after: Tensor | None) -> Tensor:
    """Turn sequences by the yaw ``yaw`` (B,) about y, with the translation shifted before or after.
    The root orientation turns as quaternions and the translation by the yaw's matrix multiplied out,
    the result put together with one ``cat``: a few tensor operations, where a matrix round trip is
    dozens (each ~10 us on the stream engine's one-window batches), and no in-place writes (each a
    dozen nodes of index arithmetic in the exported ONNX graph)."""
    root = quat_to_aa(yaw_times_quat(yaw[:, None], aa_to_quat(x[..., :3])))
    t = x[..., POSE_DIMS : POSE_DIMS + 3]
    if shift_before is not None:
        t = t - shift_before[:, None]
    c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    tx, ty, tz = t.unbind(-1)
    t = torch.stack([c * tx + s * tz, ty, c * tz - s * tx], dim=-1)  # Ry(yaw) @ t
    if shift_after is not None:
        t = t + shift_after[:, None]
    return torch.cat([root, x[..., 3:POSE_DIMS], t, x[..., POSE_DIMS + 3 :]], dim=-1)


def to_canonical(x: Tensor, frame: CanonicalFrame) -> Tensor:
    """(B, F, 75) world -> canonical."""
    return _apply(x, -frame.yaw, frame.origin_m, None)


def from_canonical(x: Tensor, frame: CanonicalFrame) -> Tensor:
    """(B, F, 75) canonical -> world (the inverse of :func:`to_canonical`)."""
    return _apply(x, frame.yaw, None, frame.origin_m)
