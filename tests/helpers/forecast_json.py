"""Shared by the tests (forecast json): generated inputs and what reads them back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from vidforecast.forecast.predict import PersonForecasts
from vidforecast.geometry.camera import Intrinsics, project
from vidforecast.geometry.camera_up import rotation_from_up
from vidforecast.geometry.trajectory import R_CW, world_to_camera
from vidforecast.outputs.export import document, write_document


def forecast_person(k=3, frames_per=2, bad=None):
    """``k`` distinct forecasts at grid steps 9.., each shown at ``frames_per`` video frames."""
    steps = 9 + np.arange(k)
    arrays = {
        "frames": np.arange(k * frames_per),
        "frame_forecast": np.repeat(np.arange(k), frames_per),
        "steps": steps,
        "time_s": steps / 25,
        "observed_time_s": (steps[:, None] + np.arange(-9, 1)) / 25,
        "observed_pose_aa": np.zeros((k, 10, 72)),
        "observed_translation_m": np.tile([0.0, 0.0, 3.0], (k, 10, 1)),  # 3 m in front of the camera
        "observed_filled": np.zeros((k, 10), bool),
        "observed_joints_m": np.zeros((k, 10, 24, 3)),
        "observed_joints_px": np.zeros((k, 10, 24, 2)),
        "forecast_time_s": (steps[:, None] + np.arange(1, 26)) / 25,
        "pose_aa": np.zeros((k, 25, 72)),
        "translation_m": np.tile([0.0, 0.0, 3.0], (k, 25, 1)),
        "joints_m": np.zeros((k, 25, 24, 3)),
        "joints_px": np.zeros((k, 25, 24, 2)),
    }
    if bad:
        arrays.update(bad)
    return PersonForecasts(person_id=0, **arrays)


META = {
    "video": {"path": "v.mp4", "fps": 30.0, "width": 64, "height": 48, "frames": 10},
    "camera": {"fx": 80.0, "fy": 80.0, "cx": 32.0, "cy": 24.0},
    "model": {"name": "2CH-TR", "weights": "w", "sha256": "0" * 64, "backend": "torch", "hold_still": None},
    "forecast_fps": 25.0,
}


N = 60  # grid steps of the synthetic track: 2.4 s


def world_walk(n: int = N, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(n, 72) pose and (n, 3) pelvis in the y-up world: an upright body swinging its joints, turning
    about y by 1.5 turns while it walks along +x."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 25
    pose = 0.4 * np.sin(2 * np.pi * rng.uniform(0.3, 1.5, 72) * t[:, None] + rng.uniform(0, 6, 72))
    pose[:, :3] = Rotation.from_euler("y", (3 * np.pi * t / t[-1])[:, None]).as_rotvec()
    trans = np.stack([-1.0 + 1.2 * t, 0.9 + 0.02 * np.sin(4 * t), -4.0 + 0.1 * t], axis=1)
    return pose, trans


def walking_person_doc(pose_c: np.ndarray, trans_c: np.ndarray, pid: int = 0) -> PersonForecasts:
    """Forecasts at every grid step with 10 steps of history; each forecast is the track's own next 25."""
    n = len(pose_c)
    steps = np.arange(9, n)
    obs = steps[:, None] + np.arange(-9, 1)
    fut = np.clip(steps[:, None] + np.arange(1, 26), 0, n - 1)
    k = len(steps)
    return PersonForecasts(
        person_id=pid,
        frames=np.arange(k),
        frame_forecast=np.arange(k),
        steps=steps,
        time_s=steps / 25,
        observed_time_s=obs / 25,
        observed_pose_aa=pose_c[obs],
        observed_translation_m=trans_c[obs],
        observed_filled=np.zeros((k, 10), bool),
        observed_joints_m=np.zeros((k, 10, 24, 3)),
        observed_joints_px=np.zeros((k, 10, 24, 2)),
        forecast_time_s=(steps[:, None] + np.arange(1, 26)) / 25,
        pose_aa=pose_c[fut] * 0.9,  # not the track: a forecast is its own motion
        translation_m=trans_c[fut],
        joints_m=np.zeros((k, 25, 24, 3)),
        joints_px=np.zeros((k, 25, 24, 2)),
    )


def write_forecast_json(path: Path, up_camera: np.ndarray | None = None, persons=None) -> tuple[np.ndarray, np.ndarray]:
    """A forecast JSON of the synthetic walk; returns the world motion, rounded as the JSON rounds it."""
    pose_w, trans_w = world_walk()
    r_cw = R_CW if up_camera is None else rotation_from_up(up_camera)
    pose_c, trans_c = world_to_camera(pose_w, trans_w, r_cw)
    camera = {"fx": 800.0, "fy": 800.0, "cx": 320.0, "cy": 240.0}
    if up_camera is not None:
        camera["up_camera"] = [float(v) for v in up_camera]
    video = {"path": "v.mp4", "fps": 25.0, "width": 640, "height": 480, "frames": N}
    model = {"name": "2CH-TR", "weights": "w", "sha256": "0" * 64}
    doc = document(video, camera, model, 25.0, persons or [walking_person_doc(pose_c, trans_c)])
    write_document(path, doc)
    return np.round(pose_c, 5), np.round(trans_c, 4)


# the scoring tests' clip: 640x480 at 25 fps
SCORE_INTR = Intrinsics(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)


SCORE_META = {
    "video": {"path": "v.mp4", "fps": 25.0, "width": 640, "height": 480, "frames": 60},
    "camera": {"fx": 500.0, "fy": 500.0, "cx": 320.0, "cy": 240.0},
    "model": {"name": "2CH-TR", "weights": "w", "sha256": "0" * 64},
    "forecast_fps": 25.0,
}


def still_or_moving_doc(velocity: np.ndarray, exact: bool, n_steps: int = 60, filled_steps=()) -> dict:
    """A person whose 24 joints move at ``velocity`` m per 40 ms (the limbs wobbling unless it is 0);
    every grid step a forecast, which, when ``exact``, is what was observed later, else the last frame held."""
    rng = np.random.default_rng(0)
    base = np.array([0.0, 0.0, 4.0]) + rng.normal(0, 0.3, (24, 3)) * [1, 3, 0.3]
    t = np.arange(n_steps + 26)
    wobble = 0.02 * np.any(velocity) * np.sin(t / 3)[:, None, None] * (np.arange(24) > 0)[None, :, None]
    joints = base[None] + t[:, None, None] * velocity + wobble  # (T, 24, 3), camera frame
    steps = np.arange(9, n_steps)
    obs = steps[:, None] + np.arange(-9, 1)
    fut = steps[:, None] + np.arange(1, 26) if exact else np.repeat(steps[:, None], 25, 1)
    k = len(steps)
    p = PersonForecasts(
        person_id=0,
        frames=steps,
        frame_forecast=np.arange(k),
        steps=steps,
        time_s=steps / 25,
        observed_time_s=obs / 25,
        observed_pose_aa=np.zeros((k, 10, 72)),
        observed_translation_m=joints[obs][:, :, 0],
        observed_filled=np.isin(obs, filled_steps),
        observed_joints_m=joints[obs],
        observed_joints_px=project(joints[obs], SCORE_INTR),
        forecast_time_s=(steps[:, None] + np.arange(1, 26)) / 25,
        pose_aa=np.zeros((k, 25, 72)),
        translation_m=joints[fut][:, :, 0],
        joints_m=joints[fut],
        joints_px=project(joints[fut], SCORE_INTR),
    )
    return document(**SCORE_META, persons=[p])
