"""``vidforecast evaluate``: the held-out splits, one table per split (and with occluded prefixes).

Protocol (SMPL + translation, 25 fps): windows of N = 10 observed + T' = 25 future frames,
every ``STRIDE`` frames of every held-out clip (at most ``MAX_WINDOWS`` per split, evenly
spread). At 80/160/320/400/560/1000 ms (future frames 2, 4, 8, 10, 14, 25, :mod:`.horizons`):
- MPJPE: mean over the 24 SMPL joints of the distance between predicted and true joints,
  both relative to their own pelvis (mean-shape skeleton), millimetres;
- root: distance between predicted and true pelvis translation, millimetres;
- orient: angle of the rotation between predicted and true global orientation, degrees.
Peers (``--peer``, e.g. siMLPe) are scored on the same windows beside the model, and so are the
baselines: zero-velocity, damped constant velocity and the least-squares line through the 10
observed frames, each applied per value of the 75 (the 72 axis-angle values, the 3 of the pelvis).
Occlusion tables: time-consistent occlusions (fixed seed) of 40% and 80% of the prefix's joint
values (the translation stays observed), filled by the model's own reconstruction or by linear
interpolation, then forecast by the model.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from vidforecast.core import skeleton as smpl
from vidforecast.core.errors import InputError
from vidforecast.core.torch_rotations import aa_to_matrix, rotation_angle
from vidforecast.datasets.convert import default_cache_dir
from vidforecast.evaluation.baselines import damped_constant_velocity, zero_velocity
from vidforecast.evaluation.horizons import HORIZON_INDICES, HORIZONS_MS
from vidforecast.evaluation.line_baseline import least_squares_line
from vidforecast.forecast.model import ARCHITECTURE_NAMES, ForecastModel, architecture_of
from vidforecast.forecast.predict import Recovery, predict
from vidforecast.geometry.canonical import POSE_DIMS
from vidforecast.training.data import load_windows
from vidforecast.training.masks import expand_mask, time_consistent_mask

STRIDE = 10
MAX_WINDOWS = 3000
OCCLUSION_RATIOS = (0.4, 0.8)
OCCLUSION_SEED = 1234
TEST_SPLITS = ("h36m", "bandai_namco", "cmu_expmap")
BATCH = 512  # windows per forward pass
POSE, TRANS = slice(0, POSE_DIMS), slice(POSE_DIMS, POSE_DIMS + 3)  # a frame: 24 axis-angles, then the pelvis
MM_PER_M = 1000.0
DECIMALS = 2  # the tables' precision: finer differences are noise at these window counts
# how the occluded tables fill the missing values, and their rows' label
OCCLUDED_RECOVERIES: tuple[tuple[Recovery, str], ...] = (
    ("model", "model recovery"),
    ("linear", "linear interpolation"),
)


@dataclass
class Errors:
    """Per-horizon means: mpjpe_mm, root_mm, orient_deg (each a list over HORIZONS_MS)."""

    mpjpe_mm: list[float]
    root_mm: list[float]
    orient_deg: list[float]


def _rounded(values: Tensor) -> list[float]:
    return [round(float(v), DECIMALS) for v in values]


def errors(pred: Tensor, truth: Tensor) -> Errors:
    """pred, truth: (B, T', 75) world-frame forecasts -> the three errors at each horizon."""
    idx = list(HORIZON_INDICES)
    p, t = pred[:, idx].double(), truth[:, idx].double()
    jp = smpl.forward_kinematics(p[..., POSE]).joints_m
    jt = smpl.forward_kinematics(t[..., POSE]).joints_m
    mpjpe = (jp - jt).norm(dim=-1).mean(dim=(0, 2)) * MM_PER_M
    root = (p[..., TRANS] - t[..., TRANS]).norm(dim=-1).mean(0) * MM_PER_M
    orient = torch.rad2deg(rotation_angle(aa_to_matrix(p[..., :3]), aa_to_matrix(t[..., :3]))).mean(0)
    return Errors(_rounded(mpjpe), _rounded(root), _rounded(orient))


def _batched(fn: Callable[[Tensor], Tensor], x: Tensor, size: int = BATCH) -> Tensor:
    """Bounded memory on the CPU: the splits hold up to MAX_WINDOWS windows."""
    return torch.cat([fn(x[i : i + size]) for i in range(0, len(x), size)])


def _clean_forecast(model: ForecastModel) -> Callable[[Tensor], Tensor]:
    """(B, N, P) complete observations -> the forecast."""
    return lambda obs: predict(model, obs)[0]


def _occluded_forecast(model: ForecastModel, recovery: Recovery) -> Callable[[Tensor], Tensor]:
    """(B, N, 2 P) observed values and their missing mask side by side -> the forecast, so that
    :func:`_batched` slices both together."""

    def forecast(both: Tensor) -> Tensor:
        n_values = both.shape[-1] // 2
        return predict(model, both[..., :n_values], both[..., n_values:] > 0.5, recovery)[0]

    return forecast


def model_name(model: ForecastModel) -> str:
    """The name of a forecaster's rows in the tables: its architecture's ("2CH-TR", "siMLPe")."""
    return ARCHITECTURE_NAMES[architecture_of(model.config)]


def named_models(models: Sequence[ForecastModel]) -> dict[str, ForecastModel]:
    """The tables' names of a model and its peers; a peer of the model's own architecture is "NAME (peer)"."""
    named: dict[str, ForecastModel] = {}
    for m in models:
        name = model_name(m)
        named[name if name not in named else f"{name} (peer)"] = m
    return named


def evaluate_split(
    model: ForecastModel, windows: Tensor, peers: Sequence[ForecastModel] = ()
) -> dict[str, dict[str, Errors]]:
    """All tables for one split's windows (B, N + T', 75): ``model`` and its ``peers`` (other
    forecasters of the same window shape) side by side, then the baselines."""
    c = model.config
    obs, fut = windows[:, : c.n_observed], windows[:, c.n_observed :]
    forecasters = named_models([model, *peers])
    clean = {name: errors(_batched(_clean_forecast(m), obs), fut) for name, m in forecasters.items()}
    clean["zero-velocity"] = errors(zero_velocity(obs, c.n_future), fut)
    clean["damped-const-velocity"] = errors(damped_constant_velocity(obs, c.n_future), fut)
    clean["least-squares-line"] = errors(least_squares_line(obs, c.n_future), fut)  # per axis-angle value too
    tables = {"clean": clean}
    rng = np.random.default_rng(OCCLUSION_SEED)
    for ratio in OCCLUSION_RATIOS:
        missing = expand_mask(torch.from_numpy(time_consistent_mask(len(obs), c.n_observed, ratio, rng)))
        both = torch.cat([obs, missing.to(obs.dtype)], dim=-1)
        tables[f"occluded{int(ratio * 100)}"] = {
            f"{name} ({label})": errors(_batched(_occluded_forecast(m, recovery), both), fut)
            for name, m in forecasters.items()
            for recovery, label in OCCLUDED_RECOVERIES
        }
    return tables


def split_windows(name: str, cache_dir: Path, window: int) -> Tensor | None:
    """The held-out windows of one cached data set (``<name>_test.npz``), None if it is not cached."""
    path = cache_dir / f"{name}_test.npz"
    if not path.exists():
        return None
    ws = load_windows([path], window, stride=STRIDE)
    starts = ws.starts
    if len(starts) > MAX_WINDOWS:
        starts = starts[np.linspace(0, len(starts) - 1, MAX_WINDOWS).astype(int)]
    return torch.from_numpy(ws.gather(starts))


@torch.no_grad()
def evaluate(
    model: ForecastModel,
    cache_dir: Path | None = None,
    splits: tuple[str, ...] = TEST_SPLITS,
    peers: Sequence[ForecastModel] = (),
) -> dict:
    """``{"splits": {NAME: {"horizons_ms", "windows", "models": {MODEL: {metric: [...]}}}}}``; occluded
    variants are splits named ``NAME@occluded40`` / ``NAME@occluded80``.

    No gradients are kept (evaluation only), inside this call alone: the caller's grad mode is
    left as it was.
    """
    cache_dir = cache_dir or default_cache_dir()
    out: dict = {"protocol": "smpl-trans-25fps", "horizons_ms": list(HORIZONS_MS), "splits": {}}
    for name in splits:
        windows = split_windows(name, cache_dir, model.config.n_frames)
        if windows is None:
            continue
        for table, models in evaluate_split(model, windows, peers).items():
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
