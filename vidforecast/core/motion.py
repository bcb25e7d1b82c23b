"""The SMPL motion every stage after the readers works on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_FPS, MAX_FPS = 1.0, 240.0  # the video frame rates run reads (a container's, its timestamps' or --fps)
FPS = 25.0  # the model's frame rate: 10 observed frames = 400 ms, 25 predicted = 1 s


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
