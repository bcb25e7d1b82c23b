"""Which way is up in the camera frame: the camera's pitch and roll, for the camera-to-world turn.

The model forecasts in a y-up world where people stand upright and walk on level ground. A
camera that looks down (most cameras over a room, a table or a street) or is rolled would, under
a level-camera assumption, hand the model people leaning over and walking up or down a slope.

:func:`estimate_up` reads the clip's up direction from the people themselves: the direction from
the middle of the ankles to the neck of every detection (camera frame, from its global orientation
and body pose on the mean-shape skeleton), its median over the whole clip. People stand and walk
upright far more often than they lie, and the median ignores the rest. A body direction is what
the model needs (an estimator that leans everyone toward the camera is corrected too), where the
floor's plane would not be. Users who know their camera give ``--pitch``/``--roll`` or ``--up``.

The world frame is then built from ``up``: y along it, x the camera's x made horizontal, z = x * y
(right-handed), so a level camera gives :data:`vidforecast.geometry.trajectory.R_CW` exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vidforecast.core import skeleton as smpl

LEVEL_UP = np.array([0.0, -1.0, 0.0])  # world up in OpenCV camera axes for a level camera
MIN_SAMPLES = 25  # detections needed before the bodies are trusted over a level camera
MAX_TILT_DEG = 60.0  # an estimate further from level than this is not believed
NECK, LEFT_ANKLE, RIGHT_ANKLE = 12, 7, 8


@dataclass(frozen=True)
class CameraUp:
    """The world's up direction in camera axes (OpenCV: x right, y down, z forward; unit vector).

    source: "level" (assumed), "estimated" (:func:`estimate_up`), "--pitch/--roll" or "--up";
    samples: detections the estimate used (0 when not estimated); note: why an estimate was not used.
    """

    up_camera: np.ndarray
    source: str = "level"
    samples: int = 0
    note: str | None = None

    @property
    def pitch_deg(self) -> float:
        """Positive when the camera looks down."""
        u = self.up_camera
        return float(np.degrees(np.arctan2(-u[2], -u[1])))

    @property
    def roll_deg(self) -> float:
        """Positive when the camera is turned clockwise about its viewing axis (the image's up leans right)."""
        return float(np.degrees(np.arcsin(np.clip(self.up_camera[0], -1.0, 1.0))))

    def camera_to_world(self) -> np.ndarray:
        """(3, 3) ``R_CW``: ``v_world = R_CW @ v_camera``."""
        return rotation_from_up(self.up_camera)

    def summary(self) -> str:
        """The line ``run`` prints of it: the angles and where they came from, or why a level camera was assumed."""
        if self.source == "level":
            if self.note == "--level":
                return "camera: level, as given by --level"
            why = (self.note or "").removeprefix("level camera assumed").lstrip(": ")
            return f"camera assumed level: {why}" if why else "camera assumed level"
        pitch, roll = self.pitch_deg, self.roll_deg
        facing = "" if abs(pitch) < 1.0 else f" (looking {'down' if pitch > 0 else 'up'})"
        how = (
            f"estimated from {self.samples} detections" if self.source == "estimated" else f"as given by {self.source}"
        )
        return f"camera: pitch {pitch:.1f} deg{facing}, roll {roll:.1f} deg, {how}"

    def as_dict(self) -> dict:
        """What the forecasts' JSON records of it."""
        return {
            "up_source": self.source,
            "up_camera": [round(float(v), 6) for v in self.up_camera],
            "pitch_deg": round(self.pitch_deg, 2),
            "roll_deg": round(self.roll_deg, 2),
            **({"up_samples": self.samples} if self.source == "estimated" else {}),
            **({"up_note": self.note} if self.note else {}),
        }


def rotation_from_up(up_camera: np.ndarray) -> np.ndarray:
    """(3, 3) camera -> world turn whose world y is ``up_camera`` and whose x is the camera's x made horizontal."""
    y = np.asarray(up_camera, dtype=np.float64)
    y = y / np.linalg.norm(y)
    x = np.array([1.0, 0.0, 0.0]) - y[0] * y
    if np.linalg.norm(x) < 1e-6:  # up along the camera's x: a camera on its side
        x = np.array([0.0, 0.0, -1.0]) - y[2] * y
    x = x / np.linalg.norm(x)
    return np.stack([x, y, np.cross(x, y)])


def up_from_pitch_roll(pitch_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """World up in camera axes for a camera pitched down by ``pitch_deg`` and rolled by ``roll_deg``."""
    p, r = np.radians(pitch_deg), np.radians(roll_deg)
    level = np.array([np.sin(r), -np.cos(r), 0.0])  # rolled first, then pitched about the camera's x
    c, s = np.cos(p), np.sin(p)
    return np.array([level[0], c * level[1], s * level[1]])


def body_up_directions(pose_aa_camera: np.ndarray) -> np.ndarray:
    """(K, 72) camera-frame poses -> (K, 3) unit directions from the middle of the ankles to the neck."""
    joints = smpl.forward_kinematics_np(np.asarray(pose_aa_camera, dtype=np.float64).reshape(-1, 72))
    v = joints[:, NECK] - 0.5 * (joints[:, LEFT_ANKLE] + joints[:, RIGHT_ANKLE])
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)


def estimate_up(poses_camera: Sequence[np.ndarray]) -> CameraUp:
    """The clip's up direction from every person's camera-frame poses ((K_i, 72) per track).

    The per-component median of the body directions, normalised; a level camera (with a note)
    when there are fewer than ``MIN_SAMPLES`` detections or the result is more than
    ``MAX_TILT_DEG`` from level (people lying down, an estimator gone wrong).
    """
    poses = [np.asarray(p, dtype=np.float64).reshape(-1, 72) for p in poses_camera]
    n = int(sum(len(p) for p in poses))
    if n < MIN_SAMPLES:
        return CameraUp(LEVEL_UP, "level", n, f"level camera assumed: {n} detections, {MIN_SAMPLES} needed to estimate")
    up = np.median(body_up_directions(np.concatenate(poses)), axis=0)
    up = up / max(np.linalg.norm(up), 1e-9)
    tilt = float(np.degrees(np.arccos(np.clip(up @ LEVEL_UP, -1.0, 1.0))))
    if tilt > MAX_TILT_DEG:
        note = (
            f"level camera assumed: the bodies' up direction is {tilt:.0f} degrees from level (over {MAX_TILT_DEG:.0f})"
        )
        return CameraUp(LEVEL_UP, "level", n, note)
    return CameraUp(up, "estimated", n)
