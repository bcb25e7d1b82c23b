"""The causal engine: one video frame's detections in, every tracked person's current forecast out.

A robot beside a person cannot wait for the end of the clip. :class:`ForecastStream` uses only
what came before each frame: the tracker links detections frame by frame
(:class:`~vidforecast.tracking.tracker.OnlineTracker`), each person's depth is smoothed over the past
only and the 25 fps grid grows as detections arrive (:class:`~vidforecast.stream.online_track.OnlineTrack`),
grid times not yet seen are left to the model's occlusion recovery, and the camera's up direction
is estimated from the people seen so far (level until there are enough, then frozen; see
:class:`OnlineUp`). ``vidforecast run --online`` and ``vidforecast stream`` run this engine; the
offline ``run`` sees each whole track instead.

Usage::

    stream = ForecastStream(load_model(DEFAULT_WEIGHTS), fps=25.0, width=1280, height=720)
    for frame, detections in enumerate(source):  # FrankMocap-format Detections of one frame
        for f in stream.push(detections, time_s=frame / 25.0, frame=frame):
            print(f.person_id, f.as_json()["forecast"]["translation_m"][-1])
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from vidforecast.core.motion import grid_step_at
from vidforecast.forecast.model import ForecastBackend
from vidforecast.forecast.onnx_model import OnnxForecaster
from vidforecast.forecast.predict import PersonForecasts, predict
from vidforecast.forecast.still_gate import DEFAULT_GATE, StillGate, hold_still
from vidforecast.forecast.track_forecast import to_camera
from vidforecast.geometry.camera import Intrinsics
from vidforecast.geometry.camera_up import LEVEL_UP, MIN_SAMPLES, CameraUp, estimate_up
from vidforecast.geometry.trajectory import camera_to_world, detection_geometry
from vidforecast.inputs.frankmocap import Detection
from vidforecast.outputs.export import forecast_json, refusals
from vidforecast.stream.online_track import DEPTH_WINDOW_S, OnlineTrack, Window
from vidforecast.tracking.tracker import OnlineTracker, TrackerConfig


class OnlineUp:
    """The camera's up direction as a stream learns it: the one given, or :func:`estimate_up` over the
    detections so far, re-estimated as they double from ``MIN_SAMPLES`` and frozen at ``freeze_at``
    (a camera that does not move has one; the estimate has settled long before, and its cost stops)."""

    def __init__(self, given: CameraUp | None = None, freeze_at: int = 400):
        self.up = given or CameraUp(LEVEL_UP, "level", 0, f"level camera assumed until {MIN_SAMPLES} detections")
        self.learning = given is None
        self.freeze_at, self._next = freeze_at, MIN_SAMPLES
        self._poses: list[np.ndarray] = []
        self.r_cw = self.up.camera_to_world()

    def add(self, pose_aa_camera: np.ndarray) -> None:
        if not self.learning:
            return
        self._poses.append(np.asarray(pose_aa_camera, dtype=np.float64).reshape(72))
        if len(self._poses) >= self._next:
            self.up = estimate_up([np.stack(self._poses)])
            self.r_cw = self.up.camera_to_world()
            self._next *= 2
            if len(self._poses) >= self.freeze_at:
                self.learning, self._poses = False, []


@dataclass
class StreamForecast:
    """One person's current forecast: ``forecast`` holds one forecast (K = 1) shown at ``frame``."""

    person_id: int
    frame: int
    forecast: PersonForecasts

    def as_json(self) -> dict:
        """The fields of one JSON forecast entry (``vidforecast schema``), with the person's id."""
        return {"person": self.person_id, **forecast_json(self.forecast, 0, [self.frame])}


class ForecastStream:
    """Push each frame's detections in time order; get the forecasts of every person being tracked.

    ``model``: the 2CH-TR (torch, or :class:`~vidforecast.forecast.onnx_model.OnnxForecaster`); ``fps``: the
    source's frame rate (the tracker's gaps are in frames); ``up``: the camera's up direction if
    known, else learnt (:class:`OnlineUp`); ``gate``: people who stood still are forecast still
    (:mod:`vidforecast.forecast.still_gate`; None: the model's forecasts as made). ``dropped``: reason -> the
    frames whose forecast was dropped for it (:func:`~vidforecast.outputs.export.refusals`);
    ``detections``: person id -> how many detections their track had (counted from its first
    forecast on, when the id is given).
    """

    def __init__(
        self,
        model: ForecastBackend,
        fps: float,
        width: int,
        height: int,
        focal_px: float | None = None,
        up: CameraUp | None = None,
        depth_window_s: float = DEPTH_WINDOW_S,
        gate: StillGate | None = DEFAULT_GATE,
    ):
        self.model, self.fps = model, float(fps)
        self.intr = Intrinsics.default(width, height, focal_px)
        self.tracker = OnlineTracker(self.fps, TrackerConfig(), keep_history=False)
        self.up = OnlineUp(up)
        self.depth_window_s, self.gate = depth_window_s, gate
        self._people: dict[int, OnlineTrack] = {}  # tracker's track order -> state
        self._next_id = 0
        self.dropped: dict[str, list[int]] = {}
        self.detections: dict[int, int] = {}

    def push(self, detections: list[Detection], time_s: float, frame: int | None = None) -> list[StreamForecast]:
        """This frame's detections (FrankMocap-format) at ``time_s`` seconds -> the forecast of every
        tracked person with 400 ms of history, made from detections at or before ``time_s`` only."""
        frame = int(round(time_s * self.fps)) if frame is None else int(frame)
        joined = self.tracker.step(time_s * self.fps, list(detections))
        open_orders = {tr.order for tr in self.tracker.open}
        self._people = {k: p for k, p in self._people.items() if k in open_orders}
        geometry = detection_geometry(list(detections), self.intr)  # every detection's in one go
        for k, (tr, det) in enumerate(zip(joined, detections)):
            person = self._people.get(tr.order)
            if person is None:
                person = self._people[tr.order] = OnlineTrack(self.intr, self.n_observed, self.depth_window_s)
            _, pose_aa, _ = person.add(time_s, det, geometry.row(k))
            self.up.add(pose_aa)
            if person.person_id is not None:
                self.detections[person.person_id] += 1
        step = int(grid_step_at(time_s))
        due = []
        for person in self._people.values():
            if person.n_detections < self.tracker.cfg.min_frames:
                continue
            w = person.window(step)
            if w is None:
                continue
            seen = person.last_window
            if seen is None or seen.step != w.step or seen.known != w.known:
                due.append((person, w))
            elif person.last_forecast is not None:
                person.last_forecast = _shown_at(person.last_forecast, frame)
        self._forecast(due, frame)
        return [
            StreamForecast(p.last_forecast.person_id, frame, p.last_forecast)
            for p in self._people.values()
            if p.last_forecast is not None and p.last_forecast.frames[0] == frame
        ]

    @property
    def n_observed(self) -> int:
        return self.model.config.n_observed

    def _forecast(self, due: list[tuple[OnlineTrack, Window]], frame: int) -> None:
        """One model call for every window that changed, the gate and the checks on all of them at
        once; each person's forecast kept, or dropped with a note."""
        for person, w in due:
            person.last_window, person.last_forecast = w, None
        if not due:
            return
        c, r_cw = self.model.config, self.up.r_cw
        pose_w, trans_w = camera_to_world(
            np.stack([w.pose_aa for _, w in due]), np.stack([w.translation_m for _, w in due]), r_cw
        )
        observed = np.stack([w.observed for _, w in due])
        motion = _world_step(self.model, np.concatenate([pose_w, trans_w], axis=-1).astype(np.float32), observed)
        arrays = to_camera(motion.astype(np.float64), self.intr, r_cw)  # observation and forecast in one go
        p = _forecasts([w for _, w in due], frame, observed, arrays, c.n_observed)
        if self.gate is not None:
            p = hold_still(p, self.gate, self.intr)
        refused = refusals(p, self.intr.width, self.intr.height)
        for k, (person, _) in enumerate(due):
            reasons = [why for why, bad in refused.items() if bad[k]]
            if reasons:
                self.dropped.setdefault(reasons[0], []).append(frame)
                continue
            if person.person_id is None:
                person.person_id, self._next_id = self._next_id, self._next_id + 1
                self.detections[person.person_id] = person.n_detections
            person.last_forecast = _row(p, k, person.person_id)


def _world_step(model: ForecastBackend, motion: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """(K, N, 75) world-frame windows, (K, N) observed -> (K, N + T', 75): the recovered observation,
    then the forecast. A backend that runs the whole step (ONNX Runtime) is called on the arrays
    themselves where nothing is missing (the usual frame), sparing torch's conversions."""
    if observed.all() and isinstance(model, OnnxForecaster) and model.takes_world:
        return np.concatenate([motion, model.world_forecast(motion)[:, observed.shape[1] :]], axis=1)
    missing = torch.from_numpy(~observed)[..., None].expand(-1, -1, model.config.n_params)
    fut, obs = predict(model, torch.from_numpy(motion), missing, "model")
    return torch.cat([obs, fut], dim=1).numpy()


def _forecasts(
    windows: list[Window], frame: int, observed: np.ndarray, arrays: tuple[np.ndarray, ...], n_obs: int
) -> PersonForecasts:
    """The K windows' forecasts shown at ``frame`` as one :class:`PersonForecasts` (the gate and the
    checks run on all at once): ``arrays``, :func:`to_camera`'s, observation then forecast in time."""
    steps = np.array([w.step for w in windows])
    k, (pose, trans, joints, px) = len(windows), arrays
    past = (pose[:, :n_obs], trans[:, :n_obs], joints[:, :n_obs], px[:, :n_obs])
    future = (pose[:, n_obs:], trans[:, n_obs:], joints[:, n_obs:], px[:, n_obs:])
    return PersonForecasts.of_windows(-1, np.full(k, frame), np.arange(k), steps, ~observed, past, future)


def _row(p: PersonForecasts, k: int, person_id: int) -> PersonForecasts:
    """Forecast ``k`` of ``p`` as a K = 1 :class:`PersonForecasts` of person ``person_id``."""
    rows = {name: getattr(p, name)[k : k + 1] for name in p.PER_FORECAST}
    return replace(p, person_id=person_id, frames=p.frames[k : k + 1], frame_forecast=np.array([0]), **rows)


def _shown_at(p: PersonForecasts, frame: int) -> PersonForecasts:
    """The same forecast, shown at another video frame (a frame whose window did not change)."""
    return replace(p, frames=np.array([frame]))
