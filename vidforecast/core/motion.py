"""The SMPL motion every stage after the readers works on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_FPS, MAX_FPS = 1.0, 240.0  # the video frame rates run reads (a container's, its timestamps' or --fps)
FPS = 25.0  # the model's frame rate: 10 observed frames = 400 ms, 25 predicted = 1 s
# The 25 fps grid, one rule for the offline resampling and the stream engine alike. A sample this close
# to a grid time is on it (times are sums of fractions such as n / 30)...
SAMPLE_SLACK_S = 1e-9
# ...and a video frame shows the grid step at or before its time, a frame this close below a grid
# time (in steps) counting as on it.
FRAME_SLACK_STEPS = 1e-6


def grid_span(first_s: float, last_s: float, fps: float = FPS) -> tuple[int, int]:
    """The first and last grid step (multiples of 1 / ``fps``) from ``first_s`` to ``last_s``, both
    ends within :data:`SAMPLE_SLACK_S`; empty (first > last) where no grid time lies between."""
    return int(np.ceil(first_s * fps - SAMPLE_SLACK_S * fps)), int(np.floor(last_s * fps + SAMPLE_SLACK_S * fps))


def grid_step_at(time_s: np.ndarray | float) -> np.ndarray:
    """The 25 fps grid step a video frame at ``time_s`` shows: the last at or before it."""
    return np.floor(np.asarray(time_s, dtype=np.float64) * FPS + FRAME_SLACK_STEPS).astype(np.int64)


@dataclass
class SmplMotion:
    """SMPL body motion in the common y-up world frame.

    pose_aa: (F, 72) float32, 24 joints x axis-angle (radians), global orientation first,
        SMPL joint order (see ``vidforecast.core.skeleton.JOINT_NAMES``).
    translation_m: (F, 3) float32, pelvis (SMPL joint 0) position, metres, y up.
    fps: frames per second.
    name: clip identifier, e.g. ``"h36m/S1/walking_1"``.
    """

    pose_aa: np.ndarray
    translation_m: np.ndarray
    fps: float
    name: str = ""

    @property
    def n_frames(self) -> int:
        return int(self.pose_aa.shape[0])
