"""Training windows that look like a monocular estimator's output seen through an unknown camera.

Clean mocap is not what ``vidforecast run`` feeds the model: a single-camera estimator adds
per-frame jitter to every joint and much more to depth, is biased per joint (the retargeting
of BlazePose landmarks to SMPL never matches a body exactly), and the camera is rarely level.
:func:`estimator_like` turns a batch of world-frame windows (B, T, 75) into the model's input
and target:

- on input and target alike (they persist into the frames the forecast is scored against):
  a whole-window tilt (pitch and roll of the world, a camera that is not level), a constant
  per-joint rotation offset (the estimator's bias for this person), and a translation scale
  (body size and focal length, which scale every displacement);
- on the observed frames only (the target stays clean, the best guess of a noisy future):
  per-frame rotation jitter of every joint, and translation jitter that is largest along the
  camera's viewing ray, in proportion to the distance (monocular depth), the ray looking down
  at the person by up to ``ray_pitch_deg``.

Every magnitude is drawn per window, uniformly from zero to its maximum, so the model sees clean
and heavily corrupted windows alike.

:func:`hold_still` freezes a share of the windows on one of their frames before any of that: people
in real footage often stand still for seconds (at a workbench, a table, a counter), which mocap
sessions, recorded to capture motion, rarely hold. A still person seen through a noisy estimator
must stay still in the forecast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from vidforecast.core.torch_rotations import aa_to_matrix, matrix_to_aa

POSE_DIMS = 72


@dataclass(frozen=True)
class EstimatorNoise:
    """Maxima of the corruptions (module docstring); ``share`` of the windows get them (0: off)."""

    share: float = 0.5
    still_share: float = 0.2  # of all windows, frozen on one observed frame (``hold_still``)
    tilt_deg: float = 15.0  # pitch and roll, each uniform in +-tilt_deg
    bias_deg: float = 5.0  # per-joint constant offset, std of each axis-angle component
    jitter_deg: float = 1.0  # per-frame, per-joint, std of each component
    lateral_jitter_m: float = 0.008  # per-frame translation noise, std per axis
    depth_jitter: float = 0.008  # std along the viewing ray, as a fraction of the distance
    distance_m: tuple[float, float] = (2.0, 6.0)  # camera-to-person distance, uniform
    ray_pitch_deg: float = 40.0  # the viewing ray looks down by U(0, ray_pitch_deg)
    scale: tuple[float, float] = (0.85, 1.15)  # translation scale, uniform

    def __post_init__(self) -> None:
        for name in ("share", "still_share"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"estimator-noise {name} must be in [0, 1], not {getattr(self, name)}")


def _tilt(b: int, max_deg: float, gen: torch.Generator) -> Tensor:
    """(B, 3, 3) rotations: pitch about x, then roll about z (the y-up world's horizontal axes)."""
    pitch, roll = (torch.rand(2, b, generator=gen) * 2 - 1) * np.radians(max_deg)
    zero = torch.zeros(b)
    return aa_to_matrix(torch.stack([zero, zero, roll], -1)) @ aa_to_matrix(torch.stack([pitch, zero, zero], -1))


def _perturb_joints(pose: Tensor, rot: Tensor) -> Tensor:
    """(B, T, 72) axis-angle, (B, T or 1, 24, 3, 3) -> each joint's rotation R as ``rot @ R``."""
    b, t = pose.shape[:2]
    mats = aa_to_matrix(pose.reshape(b, t, 24, 3))
    return matrix_to_aa(rot @ mats).reshape(b, t, POSE_DIMS)


def hold_still(world: Tensor, n_observed: int, share: float, gen: torch.Generator) -> Tensor:
    """(B, T, 75) windows, ``share`` of them replaced by one of their observed frames held throughout."""
    b, t, _ = world.shape
    pick = torch.rand(b, generator=gen) < share
    if not pick.any():
        return world
    frame = torch.randint(n_observed, (b,), generator=gen)
    out = world.clone()
    out[pick] = world[pick, frame[pick]][:, None].expand(-1, t, -1)
    return out


def estimator_like(
    world: Tensor, n_observed: int, noise: EstimatorNoise, gen: torch.Generator
) -> tuple[Tensor, Tensor]:
    """(B, T, 75) clean world-frame windows -> (input, target), both (B, T, 75) world frame.

    Only the input's first ``n_observed`` frames carry the per-frame jitter; the rest of the input
    is whatever the caller does with it (the model sees only the observed frames, padded).
    """
    b, t, _ = world.shape
    pick = torch.rand(b, generator=gen) < noise.share
    n = int(pick.sum())
    if n == 0:
        return world, world
    x = world[pick].double()
    u = lambda *shape: torch.rand(*shape, generator=gen, dtype=torch.float64)  # noqa: E731
    g = lambda *shape: torch.randn(*shape, generator=gen, dtype=torch.float64)  # noqa: E731
    deg = np.pi / 180
    # shared by input and target: tilt (root and translation), per-joint bias (body joints), scale
    tilt = _tilt(n, noise.tilt_deg, gen).double()
    bias = g(n, 1, 24, 3) * (u(n, 1, 1, 1) * noise.bias_deg * deg)
    bias[:, :, 0] = 0.0
    rot = aa_to_matrix(bias).clone()
    rot[:, :, 0] = tilt[:, None]
    pose = _perturb_joints(x[..., :POSE_DIMS], rot)
    scale = noise.scale[0] + u(n, 1, 1) * (noise.scale[1] - noise.scale[0])
    trans = (x[..., POSE_DIMS:] @ tilt.transpose(1, 2)) * scale
    target = torch.cat([pose, trans], -1)
    # the input's observed frames only: per-frame jitter of the joints and of the translation
    obs = target[:, :n_observed].clone()
    jitter = g(n, n_observed, 24, 3) * (u(n, 1, 1, 1) * noise.jitter_deg * deg)
    obs[..., :POSE_DIMS] = _perturb_joints(obs[..., :POSE_DIMS], aa_to_matrix(jitter))
    heading = u(n) * 2 * np.pi
    down = u(n) * noise.ray_pitch_deg * deg
    ray = torch.stack(
        [torch.sin(heading) * torch.cos(down), -torch.sin(down), torch.cos(heading) * torch.cos(down)], -1
    )
    distance = noise.distance_m[0] + u(n) * (noise.distance_m[1] - noise.distance_m[0])
    along = g(n, n_observed, 1) * (u(n, 1, 1) * noise.depth_jitter * distance[:, None, None])
    lateral = g(n, n_observed, 3) * (u(n, 1, 1) * noise.lateral_jitter_m)
    obs[..., POSE_DIMS:] = obs[..., POSE_DIMS:] + along * ray[:, None] + lateral
    noisy = target.clone()
    noisy[:, :n_observed] = obs
    inp, out = world.clone(), world.clone()
    inp[pick], out[pick] = noisy.to(world.dtype), target.to(world.dtype)
    return inp, out
