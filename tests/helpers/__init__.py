"""Generated fixtures shared by the tests (no external data)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from vidforecast.core import skeleton as smpl
from vidforecast.core.rotations import aa_to_matrix
from vidforecast.datasets.retarget import JointMap
from vidforecast.datasets.source import SourceMotion, SourceSkeleton


def smpl_like_source(n_frames: int = 60, seed: int = 0, scale: float = 1.1, fps: float = 50.0):
    """A source skeleton with SMPL's tree but its own joint axes, units and world frame.

    Returns (SourceMotion, JointMap, true SMPL pose (F,72)). Poses are smooth random motions.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / fps
    freq = rng.uniform(0.3, 1.5, size=(24, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(24, 3))
    amp = rng.uniform(0.1, 0.5, size=(24, 3))
    amp[[3, 6, 9]] *= 0.3  # a spine that bends, but evenly enough for slerp to share it
    pose = (amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)).reshape(n_frames, 72)
    pose[:, 3 * 18 : 3 * 18 + 3] = [0.0, -0.8, 0.0]  # bent elbows and knees give a twist to follow
    pose[:, 3 * 19 : 3 * 19 + 3] = [0.0, 0.8, 0.0]
    for knee in (4, 5):  # knees and elbows are hinges, as in people
        pose[:, 3 * knee : 3 * knee + 3] = [0.7, 0.0, 0.0]
        pose[:, 3 * knee] += 0.3 * np.sin(2 * np.pi * freq[knee, 0] * t)
    local = aa_to_matrix(pose.reshape(n_frames, 24, 3))
    frames = Rotation.random(24, random_state=seed).as_matrix()  # each joint's own local axes
    src_local = np.empty_like(local)
    offsets = np.zeros((24, 3))
    src_local[:, 0] = local[:, 0] @ frames[0]
    for j in range(1, 24):
        p = smpl.PARENTS[j]
        src_local[:, j] = frames[p].T @ local[:, j] @ frames[j]
        offsets[j] = frames[p].T @ smpl.REST_OFFSETS_M[j] * scale
    to_yup = Rotation.from_euler("x", -90, degrees=True).as_matrix()  # the source world is z-up
    root = np.stack([np.sin(t), 0.9 + 0.05 * np.cos(3 * t), 0.5 * t], axis=1) * scale
    names = tuple(f"src_{n}" for n in smpl.JOINT_NAMES)
    skel = SourceSkeleton("smpl-like", names, smpl.PARENTS.copy(), offsets)
    motion = SourceMotion(skel, src_local @ np.eye(3), root @ to_yup, fps, to_yup, "generated")
    keep = [n for n in smpl.JOINT_NAMES if n not in ("spine1", "spine2", "left_hand", "right_hand")]
    return motion, JointMap("smpl-like", {n: f"src_{n}" for n in keep}), pose


def write_text(path, text: str):
    """Write ``text`` to ``path``, xz-compressed when the name ends in ``.xz`` (readers take both)."""
    import lzma

    if path.suffix == ".xz":
        with lzma.open(path, "wt") as f:
            f.write(text)
    else:
        path.write_text(text)
    return path
