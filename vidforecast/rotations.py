"""Batched rotation conversions (numpy, float64 inside).

Conventions: column vectors, ``v_world = R @ v_local``; axis-angle ``aa`` (..., 3) is the
rotation axis times the angle in radians (the SMPL / exp-map convention). Anything beyond
these few helpers (Euler orders, quaternions, slerp) goes through ``scipy.spatial.transform``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


def aa_to_matrix(aa: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle -> (..., 3, 3) rotation matrices."""
    aa = np.asarray(aa, dtype=np.float64)
    flat = aa.reshape(-1, 3)
    return Rotation.from_rotvec(flat).as_matrix().reshape(aa.shape[:-1] + (3, 3))


def matrix_to_aa(mat: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 3) axis-angle with angle in [0, pi]."""
    mat = np.asarray(mat, dtype=np.float64)
    flat = mat.reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_rotvec().reshape(mat.shape[:-2] + (3,))


def slerp_aa(aa_from: np.ndarray, aa_to: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Shortest-path interpolation between rotation pairs, what ``scipy``'s ``Slerp`` gives between
    two key rotations: (..., 3) axis-angle pairs and (...,) weights (0: ``aa_from``, 1: ``aa_to``),
    broadcast against each other -> (..., 3); all pairs at once (a ``Slerp`` per joint costs ~50 us
    to build, too slow for the stream engine's frames)."""
    a, b = np.asarray(aa_from, dtype=np.float64), np.asarray(aa_to, dtype=np.float64)
    w = np.asarray(weight, dtype=np.float64)
    shape = np.broadcast_shapes(a.shape, b.shape, w.shape + (3,))
    r0 = Rotation.from_rotvec(np.array(np.broadcast_to(a, shape)).reshape(-1, 3))
    r1 = Rotation.from_rotvec(np.array(np.broadcast_to(b, shape)).reshape(-1, 3))
    w = np.broadcast_to(w[..., None], shape[:-1] + (1,)).reshape(-1, 1)
    step = Rotation.from_rotvec((r0.inv() * r1).as_rotvec() * w)
    return (r0 * step).as_rotvec().reshape(shape)


def axis_rotation(axis: str, angle_rad: float | np.ndarray) -> np.ndarray:
    """Rotation matrix (or stack) about one of the coordinate axes 'x', 'y', 'z'."""
    return Rotation.from_euler(axis, np.atleast_1d(angle_rad)).as_matrix().squeeze()


def _time_grids(n_frames: int, src_fps: float, dst_fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Source and target sample times (s); the target grid never runs past the last source sample."""
    src_t = np.arange(n_frames) / src_fps
    n_out = int(np.floor(src_t[-1] * dst_fps + 1e-6)) + 1
    return src_t, np.minimum(np.arange(n_out) / dst_fps, src_t[-1])


def resample_rotations(mats: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """Resample (F, J, 3, 3) rotations from ``src_fps`` to ``dst_fps`` with slerp per joint."""
    n_frames, n_joints = mats.shape[:2]
    src_t, dst_t = _time_grids(n_frames, src_fps, dst_fps)
    out = np.empty((len(dst_t), n_joints, 3, 3))
    for j in range(n_joints):
        slerp = Slerp(src_t, Rotation.from_matrix(mats[:, j]))
        out[:, j] = slerp(dst_t).as_matrix()
    return out


def resample_linear(values: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """Resample (F, ...) values linearly in time, on the same grid as ``resample_rotations``."""
    n_frames = values.shape[0]
    src_t, dst_t = _time_grids(n_frames, src_fps, dst_fps)
    flat = values.reshape(n_frames, -1)
    out = np.stack([np.interp(dst_t, src_t, flat[:, k]) for k in range(flat.shape[1])], axis=1)
    return out.reshape((len(dst_t),) + values.shape[1:])


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit vectors ``a`` onto ``b``; (..., 3) -> (..., 3, 3)."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    axis = np.cross(a, b)
    sin = np.linalg.norm(axis, axis=-1, keepdims=True)
    cos = np.sum(a * b, axis=-1, keepdims=True)
    angle = np.arctan2(sin, cos)
    # Antiparallel vectors: any axis perpendicular to a will do.
    fallback = np.cross(a, np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
    axis = np.where(sin > 1e-9, axis, fallback)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return aa_to_matrix(axis * angle)
