"""From observed world-frame motion to a forecast: fill occlusions, canonicalise, predict, undo.

Sequences are (B, F, 75): 72 SMPL axis-angle values (global orientation first) and the pelvis
translation in metres, in the y-up world, at 25 fps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
import torch
from torch import Tensor, nn

from vidforecast.core.motion import FPS
from vidforecast.forecast.model import ForecastBackend, ForecastModel, WorldStepBackend, pad_observation
from vidforecast.geometry.canonical import CanonicalFrame, frame_at, from_canonical, to_canonical

Recovery = Literal["model", "linear", "hold"]


@dataclass
class PersonForecasts:
    """All forecasts of one tracked person (camera frame, OpenCV axes, metres, radians): what
    the forecaster makes of a track, and what the renderer draws and the exporter writes.

    Each distinct forecast is stored once: one per 25 fps grid time with 10 samples of history.
    K forecasts, F video frames:

    frames: (F,) video frames that show a forecast; frame_forecast: (F,) the row of the forecast
    each one shows (the one made at the last grid time at or before the frame's time)
    steps: (K,) the grid step of each forecast's last observed frame (time = step / 25 fps);
    time_s: (K,) that time
    observed_time_s: (K, 10); observed_pose_aa: (K, 10, 72); observed_translation_m: (K, 10, 3);
    observed_filled: (K, 10) bool; observed_joints_m: (K, 10, 24, 3); observed_joints_px: (K, 10, 24, 2)
    forecast_time_s: (K, 25) absolute times; pose_aa: (K, 25, 72); translation_m: (K, 25, 3)
    joints_m: (K, 25, 24, 3); joints_px: (K, 25, 24, 2)
    """

    person_id: int
    frames: np.ndarray
    frame_forecast: np.ndarray
    steps: np.ndarray
    time_s: np.ndarray
    observed_time_s: np.ndarray
    observed_pose_aa: np.ndarray
    observed_translation_m: np.ndarray
    observed_filled: np.ndarray
    observed_joints_m: np.ndarray
    observed_joints_px: np.ndarray
    forecast_time_s: np.ndarray
    pose_aa: np.ndarray
    translation_m: np.ndarray
    joints_m: np.ndarray
    joints_px: np.ndarray

    PER_FORECAST: ClassVar[tuple[str, ...]] = (
        "steps",
        "time_s",
        "observed_time_s",
        "observed_pose_aa",
        "observed_translation_m",
        "observed_filled",
        "observed_joints_m",
        "observed_joints_px",
        "forecast_time_s",
        "pose_aa",
        "translation_m",
        "joints_m",
        "joints_px",
    )

    @classmethod
    def of_windows(
        cls,
        person_id: int,
        frames: np.ndarray,
        frame_forecast: np.ndarray,
        steps: np.ndarray,
        filled: np.ndarray,
        observed: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        forecast: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    ) -> PersonForecasts:
        """K forecasts made at grid ``steps`` from their (K, N) windows (``filled``: recovered, not
        seen): ``observed`` and ``forecast`` each (pose_aa, translation_m, joints_m, joints_px); the
        times follow from the steps on the 25 fps grid."""
        n_observed, n_future = observed[0].shape[1], forecast[0].shape[1]
        return cls(
            person_id=person_id,
            frames=frames,
            frame_forecast=frame_forecast,
            steps=steps,
            time_s=steps / FPS,
            observed_time_s=(steps[:, None] + np.arange(1 - n_observed, 1)) / FPS,
            observed_pose_aa=observed[0],
            observed_translation_m=observed[1],
            observed_filled=filled,
            observed_joints_m=observed[2],
            observed_joints_px=observed[3],
            forecast_time_s=(steps[:, None] + np.arange(1, n_future + 1)) / FPS,
            pose_aa=forecast[0],
            translation_m=forecast[1],
            joints_m=forecast[2],
            joints_px=forecast[3],
        )

    @property
    def n_forecasts(self) -> int:
        return int(len(self.steps))

    def per_frame(self) -> PersonForecasts:
        """The same forecasts with one row per video frame (row k is the one ``frames[k]`` shows),
        the layout the renderer indexes by frame."""
        rows = np.asarray(self.frame_forecast, dtype=np.int64)
        arrays = {name: np.asarray(getattr(self, name))[rows] for name in self.PER_FORECAST}
        return PersonForecasts(self.person_id, self.frames, np.arange(len(rows)), **arrays)


def hold_fill(x: Tensor, missing: Tensor) -> Tensor:
    """Fill missing values (B, N, P) by the last value seen before (else the first after; else 0)."""
    n = x.shape[1]
    idx = torch.arange(n, device=x.device)[None, :, None].expand_as(x)
    seen = ~missing
    last_seen = torch.where(seen, idx, torch.full_like(idx, -1)).cummax(dim=1).values
    rev = torch.where(seen, idx, torch.full_like(idx, n)).flip(1).cummin(dim=1).values.flip(1)
    src = torch.where(last_seen >= 0, last_seen, rev)
    filled = torch.gather(x, 1, src.clamp(0, n - 1))
    return torch.where(src < n, filled, torch.zeros_like(x))


def linear_fill(x: Tensor, missing: Tensor) -> Tensor:
    """Fill missing values by linear interpolation in time between the nearest seen frames
    (held at the ends; 0 where a parameter is never seen)."""
    n = x.shape[1]
    idx = torch.arange(n, device=x.device)[None, :, None].expand_as(x)
    seen = ~missing
    before = torch.where(seen, idx, torch.full_like(idx, -1)).cummax(dim=1).values
    after = torch.where(seen, idx, torch.full_like(idx, n)).flip(1).cummin(dim=1).values.flip(1)
    xb = torch.gather(x, 1, before.clamp(0, n - 1))
    xa = torch.gather(x, 1, after.clamp(0, n - 1))
    w = (idx - before).float() / (after - before).clamp_min(1).float()
    out = torch.where((before >= 0) & (after < n), xb + (xa - xb) * w.to(x.dtype), x)
    out = torch.where((before < 0) & (after < n), xa, out)
    out = torch.where((before >= 0) & (after >= n), xb, out)
    return torch.where((before < 0) & (after >= n), torch.zeros_like(x), out)


@dataclass
class Prepared:
    """Model input (B, T, 75) in the canonical frame, and that frame."""

    x: Tensor
    frame: CanonicalFrame


def prepare(observed: Tensor, n_future: int, missing: Tensor | None = None) -> Prepared:
    """Fill missing values (B, N, 75 bool) by linear interpolation in time, canonicalise at the
    last frame, pad to T frames."""
    if missing is not None:
        observed = linear_fill(observed, missing)
    frame = frame_at(observed, observed.shape[1] - 1)
    return Prepared(pad_observation(to_canonical(observed, frame), n_future), frame)


def world_step(model: ForecastBackend, observed: Tensor) -> Tensor:
    """The model's whole step on world-frame motion: (B, N, 75) without gaps -> (B, N + T', 75), the
    observation's reconstruction then the forecast, in the world. Canonical frame at the last observed
    frame, the model, back. A model that runs the step itself (``takes_world``: ONNX Runtime on
    :class:`WorldForecaster`'s graph, one call where these are dozens of tiny tensor operations) does."""
    if isinstance(model, WorldStepBackend) and model.takes_world:
        return model.world_forecast(observed)
    prep = prepare(observed, model.config.n_future)
    return from_canonical(model(prep.x), prep.frame)


class WorldForecaster(nn.Module):
    """:func:`world_step` as a module, what the ONNX export traces for SMPL models."""

    def __init__(self, model: ForecastModel):
        super().__init__()
        self.model = model

    def forward(self, observed: Tensor) -> Tensor:
        return world_step(self.model, observed)


@torch.no_grad()
def recover(model: ForecastBackend, observed: Tensor, missing: Tensor) -> Tensor:
    """The observation (B, N, 75) with its missing values replaced by the model's reconstruction
    of the prefix, from a first pass on the interpolated input (training uses the same path)."""
    recon = world_step(model, linear_fill(observed, missing))[:, : observed.shape[1]]
    return torch.where(missing, recon, observed)


@torch.no_grad()
def predict(
    model: ForecastBackend,
    observed: Tensor,
    missing: Tensor | None = None,
    recovery: Recovery = "model",
) -> tuple[Tensor, Tensor]:
    """Forecast (B, T', 75) and the recovered observation (B, N, 75), both in the world frame.

    ``recovery`` fills missing observed values: "model" with the model's own reconstruction
    of the prefix (``recover``), "linear" by interpolation in time, "hold" with the last value seen.
    """
    if missing is not None and missing.any():
        if recovery == "linear":
            observed = linear_fill(observed, missing)
        elif recovery == "model":
            observed = recover(model, observed, missing)
        else:
            observed = hold_fill(observed, missing)
    return world_step(model, observed)[:, observed.shape[1] :], observed
