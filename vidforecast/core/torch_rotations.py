"""Differentiable batched rotation helpers in torch (column vectors, axis-angle in radians)."""

from __future__ import annotations

import torch
from smplx.lbs import batch_rodrigues
from torch import Tensor


def aa_to_matrix(aa: Tensor) -> Tensor:
    """(..., 3) axis-angle -> (..., 3, 3)."""
    return batch_rodrigues(aa.reshape(-1, 3)).reshape(aa.shape[:-1] + (3, 3))


def matrix_to_aa(mat: Tensor) -> Tensor:
    """(..., 3, 3) -> (..., 3) axis-angle, angle in [0, pi], via a quaternion (stable near 0 and pi)."""
    m = mat.reshape(-1, 3, 3)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    # Shepperd: build the quaternion from the largest of the four candidate components.
    cand = torch.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = cand.argmax(-1)
    s = torch.sqrt(cand.gather(-1, best[:, None]).clamp_min(1e-12))[:, 0] * 2  # 4 * |largest component|
    w = torch.stack(
        [s / 4, (m[:, 2, 1] - m[:, 1, 2]) / s, (m[:, 0, 2] - m[:, 2, 0]) / s, (m[:, 1, 0] - m[:, 0, 1]) / s], -1
    )
    x = torch.stack(
        [(m[:, 2, 1] - m[:, 1, 2]) / s, s / 4, (m[:, 0, 1] + m[:, 1, 0]) / s, (m[:, 0, 2] + m[:, 2, 0]) / s], -1
    )
    y = torch.stack(
        [(m[:, 0, 2] - m[:, 2, 0]) / s, (m[:, 0, 1] + m[:, 1, 0]) / s, s / 4, (m[:, 1, 2] + m[:, 2, 1]) / s], -1
    )
    z = torch.stack(
        [(m[:, 1, 0] - m[:, 0, 1]) / s, (m[:, 0, 2] + m[:, 2, 0]) / s, (m[:, 1, 2] + m[:, 2, 1]) / s, s / 4], -1
    )
    q = torch.stack([w, x, y, z], 1).gather(1, best[:, None, None].expand(-1, 1, 4))[:, 0]
    q = q * torch.where(q[:, :1] < 0, -1.0, 1.0)  # w >= 0: angle in [0, pi]
    vec = q[:, 1:]
    sin_half = vec.norm(dim=-1, keepdim=True)
    angle = 2 * torch.atan2(sin_half, q[:, :1])
    scale = torch.where(sin_half > 1e-8, angle / sin_half.clamp_min(1e-12), 2.0 / q[:, :1].clamp_min(1e-12))
    return (vec * scale).reshape(mat.shape[:-2] + (3,))


def aa_to_quat(aa: Tensor) -> Tensor:
    """(..., 3) axis-angle -> (..., 4) unit quaternions (w, x, y, z)."""
    half = aa.norm(dim=-1, keepdim=True) / 2
    # sin(half) / (2 half) without the 0 / 0 at the identity: its series below 1e-4 rad (error ~1e-18).
    # Not torch.sinc, which ONNX has no operator for (the stream's graph holds this, vidforecast.forecast.onnx_model)
    scale = torch.where(half > 1e-4, torch.sin(half) / (2 * half.clamp_min(1e-4)), 0.5 - half * half / 12)
    return torch.cat([torch.cos(half), aa * scale], dim=-1)


def quat_to_aa(q: Tensor) -> Tensor:
    """(..., 4) unit quaternions (w, x, y, z) -> (..., 3) axis-angle, angle in [0, pi]."""
    q = q * torch.where(q[..., :1] < 0, -1.0, 1.0)
    vec = q[..., 1:]
    sin_half = vec.norm(dim=-1, keepdim=True)
    angle = 2 * torch.atan2(sin_half, q[..., :1])
    scale = torch.where(sin_half > 1e-8, angle / sin_half.clamp_min(1e-12), 2.0 / q[..., :1].clamp_min(1e-12))
    return vec * scale


# q -> (-y, z, w, -x): the yaw quaternion's sine part as a signed permutation of q's components
_YAW_SINE_PART = ((0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, -1.0), (-1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0))


def yaw_times_quat(yaw: Tensor, q: Tensor) -> Tensor:
    """The Hamilton product of the yaw's quaternion (cos(yaw/2), 0, sin(yaw/2), 0) and q (..., 4) (w, x, y, z):
    the rotation q, then the yaw about +y; yaw broadcast against q's axes but its last. The zeros
    multiplied out, ``cos * q + sin * (q @ P)`` for a constant signed permutation P (exact: products
    with 0 and 1): a few tensor operations, where a general product is dozens (and as many nodes in
    the exported graph)."""
    c, s = torch.cos(yaw / 2)[..., None], torch.sin(yaw / 2)[..., None]
    return c * q + s * (q @ torch.tensor(_YAW_SINE_PART, dtype=q.dtype, device=q.device))


def rotation_angle(a: Tensor, b: Tensor) -> Tensor:
    """Angle (radians) of the rotation between (..., 3, 3) matrices a and b."""
    rel = a.transpose(-1, -2) @ b
    cos = ((rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1.0, 1.0)
    return torch.acos(cos)


def continuous_expmap(x: Tensor, start: int, stop: int) -> Tensor:
    """(B, T, P) sequences whose columns ``start:stop`` are exp-map triples -> the same rotations
    written without jumps: the first frame's with its angle in [-pi, pi] along its axis (norm at
    most pi), every later frame's as the representation u (phi + 2 pi k) nearest the frame before
    (k the whole number that brings it closest along the axis u). A rotation has many exp-maps (r
    and r (1 - 2 pi / |r|) are the same); raw Human3.6M values reach norms of 15 rad, where a small
    error in the values is a large rotation error. Near the identity (angle under 1e-6) the axis is
    noise: k stays 0. The other columns are returned as they are."""
    b, t, _ = x.shape
    r = x[..., start:stop].reshape(b, t, -1, 3)
    theta = r.norm(dim=-1, keepdim=True)
    axis = r / theta.clamp_min(1e-12)
    phi = torch.remainder(theta + torch.pi, 2 * torch.pi) - torch.pi  # the signed angle in [-pi, pi)
    frames = [axis[:, 0] * phi[:, 0]]
    for i in range(1, t):
        along = (frames[-1] * axis[:, i]).sum(-1, keepdim=True)
        k = torch.round((along - phi[:, i]) / (2 * torch.pi)) * (theta[:, i] > 1e-6)
        frames.append(axis[:, i] * (phi[:, i] + 2 * torch.pi * k))
    out = x.clone()
    out[..., start:stop] = torch.stack(frames, 1).reshape(b, t, stop - start)
    return out
