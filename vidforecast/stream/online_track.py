"""One person's causal state in the stream engine: their motion so far, from the past only.

Each detection becomes a camera-frame sample at once (:func:`~vidforecast.geometry.trajectory.detection_geometry`),
its depth smoothed over the past :data:`DEPTH_WINDOW_S` only: the offline run's smoother fits a
local line through the samples around a time, this one through the samples before it and the new
one, read at the new one (the same :func:`~vidforecast.geometry.camera.smooth_scale`, given only the past,
on a window twice as long so that its past half is ``depth_window_s``). Read at the end of its
samples, a line's slope carries their noise into the depth (a still person's depth wobbles as
each new sample tilts it), so its slope is shrunk by its significance (:data:`DEPTH_SLOPE_T`): a
slope within noise of zero goes, that of a person walking toward the camera stays. A sample is
never revised.

The 25 fps grid grows as samples arrive: the grid times between the previous sample and the new
one are interpolated between the two (slerp, linear), exactly as the offline resampling
(:func:`~vidforecast.geometry.trajectory.resample_to`) does between the same two samples, and marked
unobserved when the two are more than ``max_gap_s`` apart. Grid times after the last sample are
not known yet: a window that reaches them has them missing, filled by the model's occlusion
recovery from what came before (the offline run interpolates across them from the next
detection, which a robot does not have yet).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vidforecast.core.motion import FPS, SAMPLE_SLACK_S, grid_span
from vidforecast.core.rotations import slerp_aa
from vidforecast.geometry.camera import Intrinsics
from vidforecast.geometry.trajectory import DetectionGeometry, detection_geometry, smoothed_scale

if TYPE_CHECKING:  # named in annotations only: the predict module would import torch here
    from vidforecast.forecast.predict import PersonForecasts
    from vidforecast.inputs.frankmocap import Detection

Sample = tuple[float, np.ndarray, np.ndarray]  # (time_s, pose_aa (72,), translation_m (3,)), camera frame

# How far back the depth is smoothed. The offline smoother's 0.3 s, centred, reads a line at the
# middle of its samples; read at their end, a line through 0.3 s of noisy body scales swings much
# more, so the past-only line looks further back (docs/streaming.md compares 0.3, 0.8 and 1.6 s).
DEPTH_WINDOW_S = 1.6
# The depth line's slope is shrunk by max(0, 1 - (2 / t)^2) for its t statistic (camera.smooth_scale's
# slope_t): 2, the usual two standard errors, not a value fitted to a clip; a still person's depth
# then no longer wobbles with each new sample, a walker's slope stays.
DEPTH_SLOPE_T = 2.0


@dataclass
class Window:
    """The camera-frame history of one forecast: 10 grid samples ending at grid step ``step``.

    pose_aa (10, 72), translation_m (10, 3); observed (10,) False where the grid time is inside a
    gap longer than max_gap_s or after the last sample (a placeholder: the last sample's values);
    ``known``: how many of the 10 came from samples (a window seen again with as many known is the same).
    """

    step: int
    pose_aa: np.ndarray
    translation_m: np.ndarray
    observed: np.ndarray
    known: int


class OnlineTrack:
    """One tracked person's causal motion: :meth:`add` a detection, :meth:`window` at a grid step."""

    def __init__(
        self, intr: Intrinsics, n_observed: int, depth_window_s: float = DEPTH_WINDOW_S, max_gap_s: float = 0.4
    ):
        self.intr, self.n_observed = intr, n_observed
        self.depth_window_s, self.max_gap_s = depth_window_s, max_gap_s
        self.person_id: int | None = None  # given at the first forecast, so a passing false detection uses up no id
        self.n_detections = 0
        self.first_step: int | None = None
        self.last_step: int | None = None  # the last grid step made so far
        self.last_sample: Sample | None = None
        # the detections the depth is smoothed over: time, body scale (px per m), box cut by the frame's edge
        self._recent: deque[tuple[float, float, bool]] = deque()
        self._grid: deque[tuple[int, np.ndarray, np.ndarray, bool]] = deque(maxlen=n_observed)
        self.last_window: Window | None = None
        self.last_forecast: PersonForecasts | None = None  # what the engine made of last_window

    def add(self, time_s: float, det: Detection, geo: DetectionGeometry | None = None) -> Sample:
        """One detection at ``time_s`` (after every earlier one): a sample, and the grid up to it; returns
        the track's last sample (this one, or the one already at that time).
        ``geo``: its :func:`~vidforecast.geometry.trajectory.detection_geometry` if already made (the engine
        makes one for all of a frame's detections at once)."""
        if self.last_sample is not None and time_s <= self.last_sample[0] + SAMPLE_SLACK_S:
            return self.last_sample  # a second detection at the same time: the first one stands
        geo = geo if geo is not None else detection_geometry([det], self.intr)
        self._recent.append((time_s, float(geo.px_per_m[0]), bool(geo.cut[0])))
        while self._recent[0][0] < time_s - self.depth_window_s - SAMPLE_SLACK_S:
            self._recent.popleft()
        times, px_per_m, cut = (np.array(v) for v in zip(*self._recent))
        scale = smoothed_scale(px_per_m, cut, times, 2 * self.depth_window_s, True, DEPTH_SLOPE_T)[-1:]
        if not np.isfinite(scale).all():
            scale = geo.px_per_m
        translation = geo.translation_m(scale, self.intr)[0]
        self._extend_grid(time_s, geo.pose_aa[0], translation)
        self.last_sample = (time_s, geo.pose_aa[0], translation)
        self.n_detections += 1
        return self.last_sample

    def _extend_grid(self, time_s: float, pose_aa: np.ndarray, translation_m: np.ndarray) -> None:
        first, last = grid_span(self.last_sample[0] if self.last_sample is not None else time_s, time_s)
        if self.last_sample is None:
            if first <= last:
                self._grid.append((first, pose_aa, translation_m, True))
                self.first_step = self.last_step = first
            return
        t0, pose0, trans0 = self.last_sample
        start = first if self.last_step is None else self.last_step + 1
        steps = np.arange(start, last + 1)
        if not len(steps):
            return
        w = (steps / FPS - t0) / (time_s - t0)
        poses = slerp_aa(pose0.reshape(24, 3), pose_aa.reshape(24, 3), w[:, None])
        trans = trans0 + (translation_m - trans0) * w[:, None]
        on_sample = (np.abs(steps / FPS - t0) <= SAMPLE_SLACK_S) | (np.abs(steps / FPS - time_s) <= SAMPLE_SLACK_S)
        observed = on_sample | (time_s - t0 <= self.max_gap_s + SAMPLE_SLACK_S)
        for k, s in enumerate(steps.tolist()):
            self._grid.append((s, poses[k].reshape(72), trans[k], bool(observed[k])))
        if self.first_step is None:
            self.first_step = int(steps[0])
        self.last_step = int(steps[-1])

    def window(self, step: int) -> Window | None:
        """The 10 grid samples ending at ``step``, or None: under 10 steps since the first, or not one
        of them observed. Steps after the last sample hold its values, unobserved."""
        n = self.n_observed
        if self.first_step is None or self.last_sample is None or step - self.first_step < n - 1:
            return None
        by_step = {s: (p, t, o) for s, p, t, o in self._grid}
        _, hold_pose, hold_trans = self.last_sample
        wanted = range(step - n + 1, step + 1)
        rows = [by_step.get(s, (hold_pose, hold_trans, False)) for s in wanted]
        observed = np.array([o for _, _, o in rows])
        if not observed.any():
            return None
        known = sum(s in by_step for s in wanted)
        return Window(step, np.stack([p for p, _, _ in rows]), np.stack([t for _, t, _ in rows]), observed, known)
