"""Motions for the synthetic people: heading-free form, splicing, placing on the floor, a generated walk.

Motions are :class:`vidforecast.core.motion.SmplMotion` (y-up world, pelvis translation). To cut real
clips together (walk, turn, walk back) they go through :class:`LocalMotion`, which takes the
heading out so the pieces can be cross-faded where their poses match (:func:`splice`) and
integrated again from any start (:meth:`LocalMotion.to_motion`); :func:`place_motion` then puts
the result where the scene wants it. Resampling to the clip's rate is
:func:`vidforecast.datasets.convert.resample_motion`; the heading is
:func:`vidforecast.geometry.canonical.heading_of`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from vidforecast.core import skeleton as smpl
from vidforecast.core.motion import SmplMotion
from vidforecast.core.rotations import aa_to_matrix, matrix_to_aa
from vidforecast.geometry.canonical import heading_of

FPS_TOLERANCE = 1e-9  # frame rates closer than this are the same rate
# a motion whose pelvis travels less than this (m) is placed by its body heading, not its travel
MIN_TRAVEL_M = 0.05


def _yaw_matrix(theta: np.ndarray | float) -> np.ndarray:
    """(N, 3, 3) rotations about world y by the N angles of ``theta`` (a scalar gives N = 1).

    Always a stack, unlike ``rotations.axis_rotation`` (which squeezes one angle to (3, 3)).
    """
    return Rotation.from_euler("y", np.atleast_1d(theta).reshape(-1, 1)).as_matrix()


def _smpl_motion(rot: np.ndarray, trans: np.ndarray, fps: float, name: str) -> SmplMotion:
    """(F, 24, 3, 3) joint rotations and (F, 3) pelvis positions -> a float32 SmplMotion."""
    return SmplMotion(matrix_to_aa(rot).reshape(-1, 72).astype(np.float32), trans.astype(np.float32), fps, name)


def _rotations_of(motion: SmplMotion) -> np.ndarray:
    """(F, 24, 3, 3) float64 joint rotations of a motion."""
    return aa_to_matrix(np.asarray(motion.pose_aa, dtype=np.float64).reshape(-1, 24, 3))


def _repeat_last(d: np.ndarray, empty: np.ndarray) -> np.ndarray:
    """Frame-to-frame differences padded to one per frame (the last repeats); ``empty`` for one frame."""
    return np.concatenate([d, d[-1:]]) if len(d) else empty


@dataclass
class LocalMotion:
    """A motion with its heading taken out, so pieces can be spliced and re-placed.

    rot (F, 24, 3, 3): local joint rotations, the root's heading removed (``Ry(-heading) R_root``);
    height (F,): pelvis height; step (F, 2): pelvis displacement (x, z) from frame t to t+1 in
    frame t's heading frame; turn (F,): heading change from t to t+1 (the last frame repeats the
    one before).
    """

    rot: np.ndarray
    height: np.ndarray
    step: np.ndarray
    turn: np.ndarray
    fps: float
    name: str = ""

    def __len__(self) -> int:
        return int(self.rot.shape[0])

    def slice(self, start: int, stop: int) -> LocalMotion:
        s = np.s_[start:stop]
        return LocalMotion(self.rot[s], self.height[s], self.step[s], self.turn[s], self.fps, self.name)

    @staticmethod
    def of(motion: SmplMotion) -> LocalMotion:
        rot = _rotations_of(motion)
        trans = np.asarray(motion.translation_m, dtype=np.float64)
        theta = np.unwrap(heading_of(rot[:, 0]))
        rot = rot.copy()
        rot[:, 0] = _yaw_matrix(-theta) @ rot[:, 0]
        d = _repeat_last(np.diff(trans, axis=0), np.zeros((1, 3)))
        local = np.einsum("fji,fj->fi", _yaw_matrix(theta), d)  # Ry(theta)^T d
        turn = _repeat_last(np.diff(theta), np.zeros(1))
        return LocalMotion(rot, trans[:, 1].copy(), local[:, [0, 2]], turn, float(motion.fps), motion.name)

    def to_motion(
        self, start_xz: tuple[float, float] = (0.0, 0.0), start_heading: float = 0.0, name: str | None = None
    ) -> SmplMotion:
        """Integrate the steps and turns from ``start_xz`` facing ``start_heading`` (rad)."""
        n = len(self)
        theta = start_heading + np.concatenate([[0.0], np.cumsum(self.turn[:-1])])
        yaw = _yaw_matrix(theta)
        step = np.stack([self.step[:, 0], np.zeros(n), self.step[:, 1]], axis=1)
        world_step = np.einsum("fij,fj->fi", yaw, step)
        xz = np.asarray(start_xz, dtype=np.float64) + np.concatenate(
            [[[0.0, 0.0]], np.cumsum(world_step[:-1, [0, 2]], axis=0)]
        )
        rot = self.rot.copy()
        rot[:, 0] = yaw @ rot[:, 0]
        trans = np.stack([xz[:, 0], self.height, xz[:, 1]], axis=1)
        return _smpl_motion(rot, trans, self.fps, self.name if name is None else name)


def _pose_features(lm: LocalMotion) -> np.ndarray:
    """(F, 73): heading-free, pelvis-relative joint positions and the pelvis height."""
    pose = matrix_to_aa(lm.rot).reshape(len(lm), 72)
    joints = smpl.forward_kinematics_np(pose)
    return np.concatenate([joints.reshape(len(lm), -1), lm.height[:, None]], axis=1)


def _slerp_weighted(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(F, J, 3, 3) rotations from a (w=0) to b (w=1), w (F,)."""
    ra, rb = Rotation.from_matrix(a.reshape(-1, 3, 3)), Rotation.from_matrix(b.reshape(-1, 3, 3))
    delta = (ra.inv() * rb).as_rotvec() * np.repeat(w, a.shape[1])[:, None]
    return (ra * Rotation.from_rotvec(delta)).as_matrix().reshape(a.shape)


def _best_cut(
    a: LocalMotion, b: LocalMotion, n: int, a_window: tuple[int, int] | None, b_window: tuple[int, int] | None
) -> tuple[int, int]:
    """(i, j) in the windows minimising the summed pose distance of a[i + k] and b[j + k], k < n."""
    ia = [i for i in range(*(a_window or (0, len(a) - n + 1))) if 0 <= i <= len(a) - n]
    jb = [j for j in range(*(b_window or (0, len(b) - n + 1))) if 0 <= j <= len(b) - n]
    if not ia or not jb:
        raise ValueError("splice windows leave no room for the blend")
    fa, fb = _pose_features(a), _pose_features(b)
    d = ((fa[:, None, :] - fb[None, :, :]) ** 2).sum(-1)  # (Fa, Fb)
    cost = np.zeros((len(ia), len(jb)))
    for k in range(n):
        cost += d[np.add(ia, k)][:, np.add(jb, k)]
    bi, bj = np.unravel_index(np.argmin(cost), cost.shape)
    return ia[bi], jb[bj]


def _cross_fade(sa: LocalMotion, sb: LocalMotion) -> LocalMotion:
    """sa fading into sb (same length): rotations by slerp, the rest linearly, smoothstep weights."""
    n = len(sa)
    w = (np.arange(n) + 0.5) / n
    w = w * w * (3 - 2 * w)
    return LocalMotion(
        _slerp_weighted(sa.rot, sb.rot, w),
        (1 - w) * sa.height + w * sb.height,
        (1 - w)[:, None] * sa.step + w[:, None] * sb.step,
        (1 - w) * sa.turn + w * sb.turn,
        sa.fps,
    )


def splice(
    a: LocalMotion,
    b: LocalMotion,
    blend_frames: int,
    a_window: tuple[int, int] | None = None,
    b_window: tuple[int, int] | None = None,
) -> tuple[LocalMotion, int, int]:
    """``a`` then ``b``, cross-faded where they match best.

    Picks i in ``a_window`` and j in ``b_window`` (frame ranges, stop exclusive; default: all)
    minimising the summed distance of heading-free poses over ``blend_frames`` frames
    (``a[i + k]`` against ``b[j + k]``, so velocities match too), and blends a[i:i+n] into b[j:j+n]
    (rotations by slerp, height, steps and turns linearly, smoothstep weights). Returns the
    spliced motion and (i, j). Both must have the same fps.
    """
    if abs(a.fps - b.fps) > FPS_TOLERANCE:
        raise ValueError(f"splice needs one frame rate, got {a.fps} and {b.fps}")
    n = int(blend_frames)
    if n < 1 or n > min(len(a), len(b)):
        raise ValueError(f"blend_frames must be 1..{min(len(a), len(b))}, not {blend_frames}")
    i, j = _best_cut(a, b, n, a_window, b_window)
    parts = [a.slice(0, i), _cross_fade(a.slice(i, i + n), b.slice(j, j + n)), b.slice(j + n, len(b))]
    rot, height, step, turn = (
        np.concatenate([getattr(p, k) for p in parts]) for k in ("rot", "height", "step", "turn")
    )
    out = LocalMotion(rot, height, step, turn, fps=a.fps, name=f"{a.name}+{b.name}")
    return out, i, j


def place_motion(
    motion: SmplMotion,
    start_xz: tuple[float, float],
    direction_rad: float,
    over_frames: int | None = None,
    name: str | None = None,
) -> SmplMotion:
    """The motion moved rigidly on the floor: frame 0's pelvis at ``start_xz`` (world x, z), the
    travel from frame 0 to ``over_frames`` (default: the last) along ``direction_rad`` (the
    heading convention: 0 = +z, pi/2 = +x). For a motion that does not travel, frame 0's body
    heading is used instead."""
    trans = np.asarray(motion.translation_m, dtype=np.float64)
    rot = _rotations_of(motion)
    k = len(trans) - 1 if over_frames is None else int(np.clip(over_frames, 1, len(trans) - 1))
    travel = trans[k, [0, 2]] - trans[0, [0, 2]]
    now = np.arctan2(travel[0], travel[1]) if np.hypot(*travel) > MIN_TRAVEL_M else float(heading_of(rot[0, 0]))
    yaw = _yaw_matrix(direction_rad - now)[0]
    rot[:, 0] = yaw @ rot[:, 0]
    rel = (trans - trans[0] * [1.0, 0.0, 1.0]) @ yaw.T
    rel[:, [0, 2]] += np.asarray(start_xz, dtype=np.float64)
    return _smpl_motion(rot, rel, motion.fps, motion.name if name is None else name)


def generated_walk(
    n_frames: int,
    fps: float = 30.0,
    speed_m_s: float = 1.2,
    stride_hz: float = 0.9,
    start_xz: tuple[float, float] = (0.0, -4.0),
    heading_rad: float = np.pi / 2,
    name: str = "generated_walk",
) -> SmplMotion:
    """A procedural SMPL walk (no data needed; for tests): legs and arms swinging, straight line.

    Not a model of human gait: sine-driven hips, knees and shoulders on the mean-shape skeleton,
    the pelvis moving at ``speed_m_s`` along ``heading_rad`` with a small bob.
    """
    t = np.arange(int(n_frames)) / float(fps)
    ph = 2 * np.pi * stride_hz * t
    aa = np.zeros((len(t), 24, 3))
    aa[:, 0] = [0.0, heading_rad, 0.0]
    aa[:, 1, 0] = -0.45 * np.sin(ph)  # left hip: negative x is forward
    aa[:, 2, 0] = 0.45 * np.sin(ph)
    aa[:, 4, 0] = 0.15 + 0.55 * np.clip(np.sin(ph - 1.2), 0, None)  # knees bend backward
    aa[:, 5, 0] = 0.15 + 0.55 * np.clip(np.sin(ph - 1.2 + np.pi), 0, None)
    rot = aa_to_matrix(aa)
    # arms down from the T-pose, swinging against the legs; elbows a little bent
    for joint, down, sign in ((16, -1.35, 1.0), (17, 1.35, -1.0)):
        rot[:, joint] = aa_to_matrix(np.stack([sign * 0.35 * np.sin(ph), 0 * t, 0 * t], 1)) @ aa_to_matrix(
            np.array([0.0, 0.0, down])
        )
    rot[:, 18] = aa_to_matrix(np.array([0.0, -0.3, 0.0]))
    rot[:, 19] = aa_to_matrix(np.array([0.0, 0.3, 0.0]))
    fwd = np.array([np.sin(heading_rad), np.cos(heading_rad)])
    xz = np.asarray(start_xz, dtype=np.float64) + speed_m_s * t[:, None] * fwd
    y = 0.91 + 0.015 * np.cos(2 * ph)
    trans = np.stack([xz[:, 0], y, xz[:, 1]], axis=1)
    return _smpl_motion(rot, trans, float(fps), name)
