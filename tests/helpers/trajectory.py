"""Shared by the tests (trajectory): walking_track."""

from __future__ import annotations

import numpy as np

from helpers.camera import synth_detection, upright_pose
from vidforecast.core.rotations import aa_to_matrix
from vidforecast.tracking.tracker import Track


def walking_track(n: int = 50, fps: float = 25.0, drop: tuple[int, ...] = ()) -> tuple[Track, dict]:
    rng = np.random.default_rng(3)
    frames = [f for f in range(n) if f not in drop]
    t = np.array(frames) / fps
    pelvis = np.c_[-1.5 + 1.0 * t, 0.15 + 0 * t, 5.0 - 0.8 * t]  # walking right and toward the camera
    yaw = 0.6
    dets, truth_rot = [], []
    for k in range(len(frames)):
        pose = upright_pose(yaw, rng, noise=0.05)
        det, info = synth_detection(pose, pelvis[k])
        dets.append(det)
        truth_rot.append(aa_to_matrix(pose[:3]))
    tr = Track(id=4, frames=np.array(frames, dtype=np.int64), detections=dets)
    return tr, {"pelvis": pelvis, "rot": np.array(truth_rot), "yaw": yaw, "times": t}
