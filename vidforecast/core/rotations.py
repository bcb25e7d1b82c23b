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


def _hamilton_table() -> np.ndarray:
    """(16, 4) T with ``quat_mul(a, b) == (a[:, None] * b[None, :]).reshape(16) @ T``: each product
    term a_i b_j lands in one component of the result, with a sign."""
    table = np.zeros((4, 4, 4))
    for i, j, k, sign in [
        (0, 0, 0, 1), (1, 1, 0, -1), (2, 2, 0, -1), (3, 3, 0, -1),
        (0, 1, 1, 1), (1, 0, 1, 1), (2, 3, 1, 1), (3, 2, 1, -1),
        (0, 2, 2, 1), (1, 3, 2, -1), (2, 0, 2, 1), (3, 1, 2, 1),
        (0, 3, 3, 1), (1, 2, 3, 1), (2, 1, 3, -1), (3, 0, 3, 1),
    ]:  # fmt: skip
        table[i, j, k] = sign
    return table.reshape(16, 4)


_HAMILTON = _hamilton_table()


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (..., 4) quaternions (w, x, y, z): the rotation b, then a (every
    product of their components, then one table product: three array operations, not thirty)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    outer = a[..., :, None] * b[..., None, :]
    return outer.reshape(outer.shape[:-2] + (16,)) @ _HAMILTON


@lru_cache(maxsize=64)
def _fixed_rotation_product(matrix_bytes: bytes) -> np.ndarray:
    """(4, 4) M with ``q @ M == quat_mul(q_R, q)`` for the matrix's quaternion q_R: the Hamilton
    product by a fixed left factor is linear in the right one."""
    q_r = aa_to_quat(matrix_to_aa(np.frombuffer(matrix_bytes, dtype=np.float64).reshape(3, 3)))
    product = np.ascontiguousarray(np.einsum("i,ijk->jk", q_r, _HAMILTON.reshape(4, 4, 4)))
    product.setflags(write=False)  # shared by every caller of the cache
    return product


def rotate_by_matrix(rot: np.ndarray, aa: np.ndarray) -> np.ndarray:
    """``R @ R(aa)`` as axis-angle for one fixed rotation matrix ``rot`` (3, 3) and aa (..., 3), the
    result's angle in [0, pi]: the matrix's quaternion product is remembered (a camera's turn is the
    same on every frame of a clip), so each call is one product of the aa's quaternions by it."""
    product = _fixed_rotation_product(np.ascontiguousarray(rot, dtype=np.float64).tobytes())
    return quat_to_aa(aa_to_quat(aa) @ product)


def rotate_aa(rot_aa: np.ndarray, aa: np.ndarray) -> np.ndarray:
    """The rotation ``rot_aa`` applied after ``aa`` (``R(rot_aa) @ R(aa)``), both axis-angle (..., 3),
    broadcast; the result's angle in [0, pi]. As quaternions: a few array operations where a round
    trip through matrices costs a scipy conversion each way (the stream engine's per-frame budget)."""
    return quat_to_aa(quat_mul(aa_to_quat(rot_aa), aa_to_quat(aa)))


KEY_EPS = 1e-12  # slerp_aa's weights this close to 0 or 1 give the key rotation itself


def slerp_aa(aa_from: np.ndarray, aa_to: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Shortest-path interpolation between rotation pairs, what ``scipy``'s ``Slerp`` gives between
    two key rotations: (..., 3) axis-angle pairs and (...,) weights (0: ``aa_from``, 1: ``aa_to``),
    broadcast against each other -> (..., 3); all pairs at once, as quaternions (a ``Slerp`` per
    joint costs ~50 us to build, too slow for the stream engine's frames)."""
    a, b = np.asarray(aa_from, dtype=np.float64), np.asarray(aa_to, dtype=np.float64)
    w = np.asarray(weight, dtype=np.float64)
    shape = np.broadcast_shapes(a.shape, b.shape, w.shape + (3,))
    # a weight within KEY_EPS of 0 or 1 is on a key: the key itself, not its round trip through quaternions
    at_b, at_a = np.abs(w - 1.0) <= KEY_EPS, np.abs(w) <= KEY_EPS  # beyond [0, 1]: extrapolated
    key = (at_a | at_b)[..., None]
    if key.all():  # every weight on a key (a video at the grid's own rate): nothing to interpolate
        return _key_aa(np.broadcast_to(np.where(at_b[..., None], b, a), shape))
    q0, q1 = aa_to_quat(np.broadcast_to(a, shape)), aa_to_quat(np.broadcast_to(b, shape))
    w = np.broadcast_to(w[..., None], shape[:-1] + (1,))
    # q1 on q0's side of the sphere (the shortest path), then the arc between them: its angle from
    # the chord and its complement (atan2, accurate where the two are close, unlike arccos of a dot)
    q1 = np.where(np.einsum("...i,...i->...", q0, q1)[..., None] < 0, -q1, q1)
    arc = 2.0 * np.arctan2(np.linalg.norm(q1 - q0, axis=-1), np.linalg.norm(q1 + q0, axis=-1))[..., None]
    sin_arc = np.sin(arc)
    close = sin_arc < 1e-9  # the same rotation: the line between them is the arc
    safe = np.where(close, 1.0, sin_arc)
    k0 = np.where(close, 1.0 - w, np.sin((1.0 - w) * arc) / safe)
    k1 = np.where(close, w, np.sin(w * arc) / safe)
    q = k0 * q0 + k1 * q1
    out = quat_to_aa(q / np.linalg.norm(q, axis=-1, keepdims=True))
    if key.any():  # the keys as the shortcut above gives them, whatever else shares the call
        out = np.where(key, _key_aa(np.broadcast_to(np.where(at_b[..., None], b, a), shape)), out)
    return out


def _key_aa(aa: np.ndarray) -> np.ndarray:
    """A key rotation as slerp returns it: itself, its angle brought into [0, pi] where beyond."""
    angle = np.sqrt(np.einsum("...i,...i->...", aa, aa))
    if (angle <= np.pi).all():
        return np.array(aa)
    return np.where((angle <= np.pi)[..., None], aa, quat_to_aa(aa_to_quat(aa)))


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
