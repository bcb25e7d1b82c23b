"""Shared by the tests (tracking): FPS, area, scene, walker."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from helpers.camera import synth_detection, upright_pose
from vidforecast.inputs.frankmocap import Detection, MocapFrames

FPS = 25.0


def walker(
    n: int, x: tuple[float, float], z: tuple[float, float], yaw: float, seed: int = 0, y: float = 0.1
) -> list[Detection]:
    """n frames of a person walking from (x0, z0) to (x1, z1) (camera frame, metres), legs swinging."""
    rng = np.random.default_rng(seed)
    base = upright_pose(yaw, rng, noise=0.05)
    out = []
    for k in range(n):
        a = k / max(n - 1, 1)
        pose = base.copy()
        swing = 0.5 * np.sin(2 * np.pi * 1.8 * k / FPS)
        pose[1 * 3] += swing  # hips swing opposite ways
        pose[2 * 3] -= swing
        pose[3:] += rng.normal(0, 0.02, 69)
        pelvis = np.array([x[0] + a * (x[1] - x[0]), y, z[0] + a * (z[1] - z[0])])
        out.append(synth_detection(pose, pelvis)[0])
    return out


def area(det: Detection) -> float:
    return float(det.bbox_xywh[2] * det.bbox_xywh[3])


def scene(people: dict[str, dict[int, Detection]]) -> tuple[MocapFrames, dict[int, str]]:
    """MocapFrames with each frame's people sorted by area (largest first), as FrankMocap does."""
    frames: dict[int, list[Detection]] = {}
    who: dict[int, str] = {}
    for name, dets in people.items():
        for f, d in dets.items():
            frames.setdefault(f, []).append(d)
            who[id(d)] = name
    for f in frames:
        frames[f].sort(key=area, reverse=True)
    return MocapFrames(folder=Path("generated"), n_frames_hint=None, frames=dict(sorted(frames.items()))), who
