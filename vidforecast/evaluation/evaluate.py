"""``vidforecast evaluate``: the held-out splits, one table per split (and with occluded prefixes).

Protocol (SMPL + translation, 25 fps): windows of N = 10 observed + T' = 25 future frames,
every ``STRIDE`` frames of every held-out clip (at most ``MAX_WINDOWS`` per split, evenly
spread). At 80/160/320/400/560/1000 ms (future frames 2, 4, 8, 10, 14, 25):
- MPJPE: mean over the 24 SMPL joints of the distance between predicted and true joints,
  both relative to their own pelvis (mean-shape skeleton), millimetres;
- root: distance between predicted and true pelvis translation, millimetres;
- orient: angle of the rotation between predicted and true global orientation, degrees.
Occlusion tables: time-consistent occlusions (fixed seed) of 40% and 80% of the prefix's joint
values (the translation stays observed), filled by the model's own reconstruction or by linear
interpolation, then forecast by the model.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from vidforecast import skeleton as smpl
from vidforecast.datasets.convert import default_cache_dir
from vidforecast.errors import InputError
from vidforecast.evaluation.baselines import damped_constant_velocity, zero_velocity
from vidforecast.forecast import predict
from vidforecast.model import TwoChannelTransformer
from vidforecast.torch_rotations import aa_to_matrix, rotation_angle
from vidforecast.training.data import load_windows
from vidforecast.training.masks import expand_mask, time_consistent_mask

HORIZON_FRAMES = (2, 4, 8, 10, 14, 25)
HORIZONS_MS = tuple(f * 40 for f in HORIZON_FRAMES)
STRIDE = 10
MAX_WINDOWS = 3000
OCCLUSION_RATIOS = (0.4, 0.8)
OCCLUSION_SEED = 1234
TEST_SPLITS = ("h36m", "bandai_namco", "cmu_expmap")


@dataclass
class Errors:
    """Per-horizon means: mpjpe_mm, root_mm, orient_deg (each a list over HORIZONS_MS)."""

    mpjpe_mm: list[float]
    root_mm: list[float]
    orient_deg: list[float]


def errors(pred: Tensor, truth: Tensor) -> Errors:
    """pred, truth: (B, T', 75) world-frame forecasts."""
    idx = [f - 1 for f in HORIZON_FRAMES]
    p, t = pred[:, idx].double(), truth[:, idx].double()
    jp = smpl.forward_kinematics(p[..., :72]).joints_m
    jt = smpl.forward_kinematics(t[..., :72]).joints_m
    mpjpe = (jp - jt).norm(dim=-1).mean(dim=(0, 2)) * 1000
    root = (p[..., 72:] - t[..., 72:]).norm(dim=-1).mean(0) * 1000
    orient = torch.rad2deg(rotation_angle(aa_to_matrix(p[..., :3]), aa_to_matrix(t[..., :3]))).mean(0)
    r = lambda x: [round(float(v), 2) for v in x]  # noqa: E731
    return Errors(r(mpjpe), r(root), r(orient))


def _batched(fn: Callable[[Tensor], Tensor], x: Tensor, size: int = 512) -> Tensor:
    return torch.cat([fn(x[i : i + size]) for i in range(0, len(x), size)])


def evaluate_split(model: TwoChannelTransformer, windows: Tensor) -> dict[str, dict]:
    """All tables for one split's windows (B, N + T', 75)."""
    c = model.config
    obs, fut = windows[:, : c.n_observed], windows[:, c.n_observed :]
    tables = {
        "clean": {
            "2CH-TR": errors(_batched(lambda o: predict(model, o)[0], obs), fut),
            "zero-velocity": errors(zero_velocity(obs, c.n_future), fut),
            "damped-const-velocity": errors(damped_constant_velocity(obs, c.n_future), fut),
        }
    }
    rng = np.random.default_rng(OCCLUSION_SEED)
    for ratio in OCCLUSION_RATIOS:
        missing = expand_mask(torch.from_numpy(time_consistent_mask(len(obs), c.n_observed, ratio, rng)))
        both = torch.cat([obs, missing.to(obs.dtype)], dim=-1)
        split = lambda rec: lambda ob: predict(model, ob[..., :75], ob[..., 75:] > 0.5, rec)[0]  # noqa: E731
        tables[f"occluded{int(ratio * 100)}"] = {
            "2CH-TR (model recovery)": errors(_batched(split("model"), both), fut),
            "2CH-TR (linear interpolation)": errors(_batched(split("linear"), both), fut),
        }
    return tables


def test_windows(name: str, cache_dir: Path, window: int) -> Tensor | None:
    path = cache_dir / f"{name}_test.npz"
    if not path.exists():
        return None
    ws = load_windows([path], window, stride=STRIDE)
    starts = ws.starts
    if len(starts) > MAX_WINDOWS:
        starts = starts[np.linspace(0, len(starts) - 1, MAX_WINDOWS).astype(int)]
    return torch.from_numpy(ws.gather(starts))


def evaluate(
    model: TwoChannelTransformer, cache_dir: Path | None = None, splits: tuple[str, ...] = TEST_SPLITS
) -> dict:
    """``{"splits": {NAME: {"horizons_ms", "windows", "models": {MODEL: {metric: [...]}}}}}``; occluded
    variants are splits named ``NAME@occluded40`` / ``NAME@occluded80``."""
    cache_dir = cache_dir or default_cache_dir()
    out: dict = {"protocol": "smpl-trans-25fps", "horizons_ms": list(HORIZONS_MS), "splits": {}}
    torch.set_grad_enabled(False)
    for name in splits:
        windows = test_windows(name, cache_dir, model.config.n_frames)
        if windows is None:
            continue
        for table, models in evaluate_split(model, windows).items():
            key = f"{name}_test" if table == "clean" else f"{name}_test@{table}"
            out["splits"][key] = {
                "horizons_ms": list(HORIZONS_MS),
                "windows": len(windows),
                "models": {m: vars(e) for m, e in models.items()},
            }
    if not out["splits"]:
        raise InputError(
            cache_dir, "holds no held-out split (*_test.npz); build it with `vidforecast data build DATA_DIR`"
        )
    return out
