"""Batched rotation conversions (numpy, float64 inside).

Conventions: column vectors, ``v_world = R @ v_local``; axis-angle ``aa`` (..., 3) is the
rotation axis times the angle in radians (the SMPL / exp-map convention). Anything beyond
these few helpers (Euler orders, resampling) goes through ``scipy.spatial.transform``; quaternion
composition and slerp are done here in numpy (cheaper than scipy's conversions on a few rotations).
"""

from __future__ import annotations

from functools import lru_cache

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


def aa_to_quat(aa: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle -> (..., 4) unit quaternions (w, x, y, z)."""
    aa = np.asarray(aa, dtype=np.float64)
    half = 0.5 * np.sqrt(np.einsum("...i,...i->...", aa, aa))[..., None]
    return np.concatenate([np.cos(half), aa * (0.5 * np.sinc(half / np.pi))], axis=-1)  # sinc(u) = sin(pi u)/(pi u)


def quat_to_aa(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z) -> (..., 3) axis-angle, angle in [0, pi]."""
    q = np.where(q[..., :1] < 0, -q, q)
    vec, w = q[..., 1:], q[..., :1]
    sin_half = np.sqrt(np.einsum("...i,...i->...", vec, vec))[..., None]
    tiny = sin_half <= 1e-8  # angle / sin_half -> 2 / w at the identity
    return vec * np.where(
        tiny, 2.0 / np.where(tiny, w, 1.0), 2 * np.arctan2(sin_half, w) / np.where(tiny, 1.0, sin_half)
    )


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (..., 4) quaternions (w, x, y, z): the rotation b, then a."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


@lru_cache(maxsize=64)
def _fixed_rotation_aa(matrix_bytes: bytes) -> np.ndarray:
    aa = matrix_to_aa(np.frombuffer(matrix_bytes, dtype=np.float64).reshape(3, 3))
    aa.setflags(write=False)  # shared by every caller of the cache
    return aa


def rotate_by_matrix(rot: np.ndarray, aa: np.ndarray) -> np.ndarray:
    """``R @ R(aa)`` as axis-angle for one fixed rotation matrix ``rot`` (3, 3) and aa (..., 3): the
    matrix's axis-angle is remembered (a camera's turn is the same on every frame of a clip)."""
    rot_aa = _fixed_rotation_aa(np.ascontiguousarray(rot, dtype=np.float64).tobytes())
    return rotate_aa(rot_aa, aa)


def rotate_aa(rot_aa: np.ndarray, aa: np.ndarray) -> np.ndarray:
    """The rotation ``rot_aa`` applied after ``aa`` (``R(rot_aa) @ R(aa)``), both axis-angle (..., 3),
    broadcast; the result's angle in [0, pi]. As quaternions: a few array operations where a round
    trip through matrices costs a scipy conversion each way (the stream engine's per-frame budget)."""
    return quat_to_aa(quat_mul(aa_to_quat(rot_aa), aa_to_quat(aa)))


def slerp_aa(aa_from: np.ndarray, aa_to: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Shortest-path interpolation between rotation pairs, what ``scipy``'s ``Slerp`` gives between
    two key rotations: (..., 3) axis-angle pairs and (...,) weights (0: ``aa_from``, 1: ``aa_to``),
    broadcast against each other -> (..., 3); all pairs at once, as quaternions (a ``Slerp`` per
    joint costs ~50 us to build, too slow for the stream engine's frames)."""
    a, b = np.asarray(aa_from, dtype=np.float64), np.asarray(aa_to, dtype=np.float64)
    w = np.asarray(weight, dtype=np.float64)
    shape = np.broadcast_shapes(a.shape, b.shape, w.shape + (3,))
    q0, q1 = aa_to_quat(np.broadcast_to(a, shape)), aa_to_quat(np.broadcast_to(b, shape))
    w = np.broadcast_to(w[..., None], shape[:-1] + (1,))
    # the relative rotation q0^-1 q1 as an axis-angle of at most pi (the shortest path), scaled by w
    q0_inv = q0 * np.array([1.0, -1.0, -1.0, -1.0])
    step = aa_to_quat(quat_to_aa(quat_mul(q0_inv, q1)) * w)
    return quat_to_aa(quat_mul(q0, step))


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
    return aa_to_matrix(rotation_between_aa(a, b))


def rotation_between_aa(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`rotation_between` as axis-angle (..., 3)."""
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
    return axis * angle
