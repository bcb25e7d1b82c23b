"""The forecaster over one track: its 25 fps world motion, a 2CH-TR forecast at every grid time
with 400 ms of history, back to the camera frame as :class:`~vidforecast.forecast.predict.PersonForecasts`.

Forecast timing: each track is resampled onto the shared 25 fps grid (multiples of 40 ms).
The forecast shown at video frame f is the one made from the 10 grid samples ending at the
last grid time at or before f's time (up to 40 ms earlier); its 25 frames follow at 40 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from vidforecast.core import skeleton as smpl
from vidforecast.core.motion import FPS, grid_step_at
from vidforecast.core.video import VideoInfo
from vidforecast.forecast.model import ForecastBackend
from vidforecast.forecast.predict import PersonForecasts, predict
from vidforecast.forecast.still_gate import DEFAULT_GATE, StillGate, hold_still
from vidforecast.geometry.camera import Intrinsics, project
from vidforecast.geometry.trajectory import R_CW, Resampled, Trajectory, camera_to_world, resample_to, world_to_camera
from vidforecast.outputs.export import drop_forecasts, refusals
from vidforecast.tracking.tracker import Track

BATCH = 256
NO_SAMPLE = "no observed sample in their 400 ms of history (inside a gap the tracker bridged)"


def world_grid(traj: Trajectory, r_cw: np.ndarray = R_CW) -> Resampled:
    """A camera-frame trajectory in the upright world (``r_cw``), resampled at 25 fps."""
    pose_w, trans_w = camera_to_world(traj.pose_aa, traj.translation_m, r_cw)
    return resample_to(pose_w, trans_w, traj.times_s, FPS)


@dataclass
class Windows:
    """The forecast windows of one track on its 25 fps grid: ``ends`` (K,) the grid index of each
    window's last sample (every one with 10 samples of history), ``idx`` (K, 10) the grid indices of
    each window, ``frames`` (F,) the video frames that show a forecast and ``row`` (F,) which one."""

    ends: np.ndarray
    idx: np.ndarray
    frames: np.ndarray
    row: np.ndarray


def _windows(tr: Track, grid: Resampled, video_fps: float, n_observed: int) -> Windows:
    """One window per grid time with ``n_observed`` samples of history; each video frame of the
    track shows the one ending at the last grid time at or before it."""
    first_grid = int(round(grid.times_s[0] * FPS))
    frames = np.arange(tr.frames[0], tr.frames[-1] + 1)
    g = grid_step_at(frames / video_fps) - first_grid
    ok = (g >= n_observed - 1) & (g < len(grid.times_s))
    ends = np.arange(n_observed - 1, len(grid.times_s))
    idx = ends[:, None] - np.arange(n_observed - 1, -1, -1)[None, :]
    return Windows(ends, idx, frames[ok], g[ok] - (n_observed - 1))


def to_camera(motion_w: np.ndarray, intr: Intrinsics, r_cw: np.ndarray) -> tuple[np.ndarray, ...]:
    """World-frame (K, n, 75) motion -> camera-frame pose (K, n, 72), translation (K, n, 3),
    joints (K, n, 24, 3) and their pixels (K, n, 24, 2), computed in float64 and kept in float32:
    a forecast's arrays are most of a long run's memory, and float32 holds more digits than the
    JSON's 4-5 decimals (1e-6 m at 10 m, 1e-4 px at 2000 px)."""
    k, n = motion_w.shape[:2]
    pose, trans = world_to_camera(motion_w[..., :72].reshape(-1, 72), motion_w[..., 72:].reshape(-1, 3), r_cw)
    joints = smpl.forward_kinematics_np(pose, trans).reshape(k, n, 24, 3)
    out = pose.reshape(k, n, 72), trans.reshape(k, n, 3), joints, project(joints, intr)
    return tuple(a.astype(np.float32) for a in out)


def _camera_arrays(
    model: ForecastBackend, grid: Resampled, w: Windows, seen: np.ndarray, intr: Intrinsics, r_cw: np.ndarray
) -> list[np.ndarray]:
    """Every window's recovered observation and forecast (those not ``seen`` keep their input) in the
    camera frame, :func:`to_camera`'s arrays, made ``BATCH`` windows at a time into float32 arrays: a
    long track's float64 intermediates at once were several times its result (830 MB of peak memory
    for a 2-minute track)."""
    c = model.config
    motion = torch.from_numpy(np.concatenate([grid.pose_aa, grid.translation_m], axis=1)).float()
    k, n, t = len(w.ends), c.n_observed, c.n_future
    shapes = [(n, 72), (n, 3), (n, 24, 3), (n, 24, 2), (t, 72), (t, 3), (t, 24, 3), (t, 24, 2)]
    out = [np.empty((k, *shape), np.float32) for shape in shapes]
    for i in range(0, k, BATCH):
        rows = slice(i, i + BATCH)
        idx, fit = torch.from_numpy(w.idx[rows]), seen[rows]
        obs = motion[idx].double().numpy()
        fut = np.repeat(obs[:, -1:], t, axis=1)
        if fit.any():
            missing = torch.from_numpy(~grid.observed[w.idx[rows][fit]])[..., None].expand(-1, -1, c.n_params)
            f, o = predict(model, motion[idx[fit]], missing, "model")
            fut[fit], obs[fit] = f.double().numpy(), o.double().numpy()
        for a, part in zip(out, to_camera(obs, intr, r_cw) + to_camera(fut, intr, r_cw)):
            a[rows] = part
    return out


def forecast_track(
    model: ForecastBackend,
    tr: Track,
    traj: Trajectory,
    info: VideoInfo,
    intr: Intrinsics,
    r_cw: np.ndarray = R_CW,
    notes: list[str] | None = None,
    gate: StillGate | None = DEFAULT_GATE,
) -> PersonForecasts | None:
    """All distinct forecasts of one track (``traj``: its camera-frame motion), in the camera frame, or None.
    The model works in the world ``r_cw`` turns the camera into. Dropped with a note on ``notes``: windows
    with no observed sample (:class:`~vidforecast.geometry.trajectory.Resampled` says why) and forecasts no
    camera could show (:func:`~vidforecast.outputs.export.refusals`). None and no note: under 10 frames of history.
    ``gate``: people who stood still are forecast still (:func:`~vidforecast.forecast.still_gate.hold_still`)."""
    c = model.config
    grid = world_grid(traj, r_cw)
    if len(grid.times_s) < c.n_observed:
        return None
    w = _windows(tr, grid, info.fps, c.n_observed)
    seen = grid.observed[w.idx].any(axis=1)  # windows to forecast; the others keep their input, and are dropped
    obs_pose, obs_trans, obs_joints, obs_px, pose, trans, joints, px = _camera_arrays(model, grid, w, seen, intr, r_cw)
    steps = int(round(grid.times_s[0] * FPS)) + w.ends
    observed, forecast = (obs_pose, obs_trans, obs_joints, obs_px), (pose, trans, joints, px)
    p = PersonForecasts.of_windows(tr.id, w.frames, w.row, steps, ~grid.observed[w.idx], observed, forecast)
    if gate is not None:
        p = hold_still(p, gate, intr)
    reasons = {NO_SAMPLE: ~seen, **refusals(p, info.width, info.height)}
    p, dropped = drop_forecasts(p, reasons)
    (notes if notes is not None else []).extend(dropped)
    return p if p.n_forecasts else None
