"""Synthetic demo clips: SMPL-driven mannequins filmed by a pinhole camera, with FrankMocap outputs.

Nothing here is a real person or an SMPL mesh. People are mannequins (spheres and cylinders on
the SMPL mean-shape skeleton, drawn with :class:`vidforecast.outputs.render.SkeletonRenderer`) driven by
SMPL motions (:class:`vidforecast.motion.SmplMotion`, y-up world, pelvis translation). The same
ground truth, with estimator-like noise, is written as FrankMocap ``--save_pred_pkl`` outputs
(:mod:`vidforecast.inputs.frankmocap_writer`), so the whole pipeline can run on the clip, and the truth is
kept beside it (``ground_truth.npz``) for checking what the pipeline recovers.

Camera (:class:`SceneCamera`)
    A level pinhole at ``position_m`` (world, y up) looking along world -z. Its axes are
    OpenCV's (x right, y down, z forward): ``R_CW = diag(1, -1, -1)`` holds the camera axes as
    columns in world coordinates, so a world point p is ``R_CW.T @ (p - position_m)`` in the
    camera frame, and a world rotation R (a body's global orientation) is ``R_CW.T @ R`` there.
    Focal length f = sqrt(W^2 + H^2) by default (the project's default guess, so the pipeline's
    default intrinsics are the true ones), principal point (W/2, H/2), square pixels, pixel
    centres at integers (as :mod:`vidforecast.camera` and the renderer use them).

What each prediction file holds, per detected person (see :func:`frame_detections`)
    - ``body_bbox_list``: the box around the projected joints (plus margins in metres that
      cover the mannequin's thickness and head), each edge jittered (by less than the margins),
      rounded to integers, clipped to the image;
    - crop: FrankMocap's (1.2 x the box's longer side, :func:`~vidforecast.inputs.frankmocap_writer.crop_of_bbox`);
    - ``pred_camera`` [s, tx, ty]: FITTED by least squares (:func:`fit_weak_perspective`) so
      that the weak-perspective image of the body-space joints matches their true perspective
      image, then s jittered. Body space is SMPL's model space as FrankMocap uses it: the
      pelvis sits at ``camera.SMPL_PELVIS_REST_M`` (J0), not at the origin, so the points fitted
      are ``joints_cam - pelvis_cam + J0``. (A weak camera fitted to a whole body puts the body's
      scale at roughly the pelvis depth, so the reader's ``2 f / (s b) + J0_z`` is biased by
      about +J0_z = 2.8 cm on top of the noise; real FrankMocap outputs share that property.)
    - ``pred_body_pose``: the true SMPL pose with noise on every joint (a random rotation of
      about ``pose_rad`` per axis, applied in each joint's frame). Its global orientation is in
      the camera frame *as seen through the crop*, like FrankMocap's regressor gives it:
      ``R_ray.T @ R_cam`` with ``R_ray = camera.crop_ray_rotation(crop centre)``; the project's
      reader (``trajectory_of``) applies ``R_ray @`` and gets the camera-frame orientation back.
      ``crop_relative_orientation=False`` writes ``R_cam`` itself.
    - ``pred_betas`` zeros (the mean shape, what the mannequin's skeleton is);
    - ``pred_joints_img`` (49, 3): the true perspective projection of the SMPL joint that each
      of the 49 stands for (:data:`JOINTS49_FROM_SMPL`: exact for the 14 of ``SMPL_TO_JOINTS49``,
      the nearest SMPL joint or the head's top for the others), jittered, z column 0.
    ``img_cropped`` and ``faces`` are left out by default (``placeholders=False`` of the
    writer): FrankMocap always writes them, but they are about 0.3 MB a person, no reader here
    needs them, and ``faces`` would only be a placeholder (SMPL's topology is not ours to ship).

Gaps, as a detector and regressor make them
    A person is not detected where they are off-screen (less than ``min_inside`` of their box in
    the image), hidden (more than ``max_hidden`` of their box behind a nearer person's box), or
    missed at random (``drop_prob`` per person and frame); ``no_detection_frames`` write no file
    at all; ``none_entry_frames`` {frame: person} write that person's entry as ``None`` (a failed
    regression, its bbox zeros). People in a file are sorted by bbox area, largest first, as
    FrankMocap sorts them: list position is not an identity (``ground_truth.npz`` ``det_index``
    maps it).

All randomness comes from one ``numpy.random.default_rng(seed)``: the same inputs and seed give
the same files.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from vidforecast import skeleton as smpl
from vidforecast.camera import SMPL_PELVIS_REST_M, SMPL_TO_JOINTS49, Intrinsics, crop_ray_rotation
from vidforecast.inputs.frankmocap_writer import IMG_RES, crop_of_bbox, person_from_params, write_frame
from vidforecast.motion import SmplMotion
from vidforecast.rotations import aa_to_matrix, matrix_to_aa, resample_linear, resample_rotations

R_CW = np.diag([1.0, -1.0, -1.0])  # camera axes (x right, y down, z forward) as world columns

# For each of FrankMocap's 49 joints (docs/frankmocap_format.md, "Joints"): the SMPL joint whose
# projection stands for it; HEAD_TOP for the top of the head. Exact for SMPL_TO_JOINTS49's 14.
HEAD_TOP = 24
JOINTS49_FROM_SMPL = np.array(
    [
        15,
        12,
        17,
        19,
        21,
        16,
        18,
        20,
        0,
        2,
        5,
        8,
        1,
        4,
        7,  # 0-14 OpenPose: nose .. LAnkle
        15,
        15,
        15,
        15,  # 15-18 eyes, ears
        10,
        10,
        7,
        11,
        11,
        8,  # 19-24 toes, heels
        8,
        5,
        2,
        1,
        4,
        7,
        21,
        19,
        17,
        16,
        18,
        20,  # 25-36 LSP limbs
        12,
        HEAD_TOP,
        0,
        9,
        6,
        15,
        15,  # 37-43 neck, head top, pelvis, thorax, spine, jaw, head
        15,
        15,
        15,
        15,
        15,  # 44-48 nose, eyes, ears
    ]
)
assert len(JOINTS49_FROM_SMPL) == 49
assert all(JOINTS49_FROM_SMPL[k] == j for j, k in SMPL_TO_JOINTS49.items())

HEAD_CENTRE_ABOVE_M = 0.06  # mannequin head: a sphere this far beyond SMPL's head joint, along neck -> head
HEAD_RADIUS_M = 0.10
# detector-box margins beyond the projected joints (metres at the person's depth): the
# mannequin's thickness, its head above the head-top point, its soles below the foot joints
BOX_MARGIN_SIDE_M, BOX_MARGIN_TOP_M, BOX_MARGIN_BOTTOM_M = 0.09, 0.03, 0.07


# ---------------------------------------------------------------------------------------------
# camera


@dataclass(frozen=True)
class SceneCamera:
    """A level pinhole camera at ``position_m`` (world, y up, metres) looking along world -z.

    Camera axes are OpenCV's; see the module docstring. ``focal_px`` None: sqrt(W^2 + H^2).
    """

    width: int
    height: int
    position_m: tuple[float, float, float] = (0.0, 1.0, 0.0)
    focal_px: float | None = None

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics.default(self.width, self.height, self.focal_px)

    @property
    def f(self) -> float:
        return self.intrinsics.fx

    def world_to_camera(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) world points -> camera frame: ``R_CW.T @ (p - position)``."""
        return (np.asarray(points, dtype=np.float64) - np.asarray(self.position_m)) @ R_CW  # row form of R^T p

    def rotation_to_camera(self, rot_world: np.ndarray) -> np.ndarray:
        """(..., 3, 3) world-frame rotations (e.g. SMPL global orientations) -> ``R_CW.T @ R``."""
        return R_CW.T @ np.asarray(rot_world, dtype=np.float64)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """(..., 3) camera-frame points -> (..., 2) pixels."""
        k = self.intrinsics
        p = np.asarray(points_cam, dtype=np.float64)
        return np.stack([k.fx * p[..., 0] / p[..., 2] + k.cx, k.fy * p[..., 1] / p[..., 2] + k.cy], axis=-1)


def fit_weak_perspective(
    joints_rel_cam: np.ndarray, joints_px: np.ndarray, crop_centre: np.ndarray, crop_side: float
) -> np.ndarray:
    """Least-squares weak-perspective camera ``[s, tx, ty]`` of a crop, FrankMocap's convention.

    Finds s, tx, ty minimising the pixel error of ``u = c + (b/2) (s X[:2] + [tx, ty])`` over the
    joints: joints_rel_cam (J, 3) body-space points (metres, camera axes; only x and y enter),
    joints_px (J, 2) their observed pixels, crop_centre c (2,), crop_side b (pixels). Joints with
    a non-finite value are ignored; at least two must remain, not all at one point. Exact (to
    rounding) when the pixels are such a projection; for a perspective image it gives the weak
    camera closest to it.
    """
    X = np.asarray(joints_rel_cam, dtype=np.float64)
    u = np.asarray(joints_px, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3 or u.shape != (X.shape[0], 2):
        raise ValueError(f"joints_rel_cam must be (J, 3) and joints_px (J, 2), got {X.shape} and {u.shape}")
    half = 0.5 * float(crop_side)
    if not half > 0:
        raise ValueError(f"crop_side must be positive, not {crop_side}")
    ok = np.isfinite(X).all(axis=1) & np.isfinite(u).all(axis=1)
    X, q = X[ok, :2], (u[ok] - np.asarray(crop_centre, dtype=np.float64).reshape(1, 2)) / half
    if len(X) < 2 or np.ptp(X, axis=0).max() <= 0:
        raise ValueError("need at least two distinct finite joints to fit a weak-perspective camera")
    # q = s X + t: centre both sides, s from the centred parts, t from the means
    xm, qm = X.mean(axis=0), q.mean(axis=0)
    s = float(np.sum((X - xm) * (q - qm)) / np.sum((X - xm) ** 2))
    t = qm - s * xm
    return np.array([s, t[0], t[1]])


# ---------------------------------------------------------------------------------------------
# motions: resampling, heading-free form, splicing, placing


def resample_motion(motion: SmplMotion, fps: float) -> SmplMotion:
    """The motion at ``fps``: rotations by slerp, translation linearly (``vidforecast.rotations``)."""
    if abs(float(motion.fps) - float(fps)) < 1e-9:
        return motion
    rot = aa_to_matrix(np.asarray(motion.pose_aa, dtype=np.float64).reshape(-1, 24, 3))
    rot = resample_rotations(rot, motion.fps, fps)
    trans = resample_linear(np.asarray(motion.translation_m, dtype=np.float64), motion.fps, fps)
    return SmplMotion(
        matrix_to_aa(rot).reshape(-1, 72).astype(np.float32), trans.astype(np.float32), float(fps), motion.name
    )


def _yaw_matrix(theta: np.ndarray) -> np.ndarray:
    return Rotation.from_euler("y", np.atleast_1d(theta).reshape(-1, 1)).as_matrix()


def heading_of(rot_root: np.ndarray) -> np.ndarray:
    """(..., 3, 3) y-up world root rotations -> heading (rad): the body's forward (+z) about y.

    0 faces world +z, +pi/2 faces +x.
    """
    fwd = np.asarray(rot_root)[..., :, 2]
    return np.arctan2(fwd[..., 0], fwd[..., 2])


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
        rot = aa_to_matrix(np.asarray(motion.pose_aa, dtype=np.float64).reshape(-1, 24, 3))
        trans = np.asarray(motion.translation_m, dtype=np.float64)
        theta = np.unwrap(heading_of(rot[:, 0]))
        rot = rot.copy()
        rot[:, 0] = _yaw_matrix(-theta) @ rot[:, 0]
        d = np.diff(trans, axis=0)
        d = np.concatenate([d, d[-1:]]) if len(d) else np.zeros((1, 3))
        local = np.einsum("fji,fj->fi", _yaw_matrix(theta), d)  # Ry(theta)^T d
        turn = np.diff(theta)
        turn = np.concatenate([turn, turn[-1:]]) if len(turn) else np.zeros(1)
        return LocalMotion(rot, trans[:, 1].copy(), local[:, [0, 2]], turn, float(motion.fps), motion.name)

    def to_motion(self, start_xz=(0.0, 0.0), start_heading: float = 0.0, name: str | None = None) -> SmplMotion:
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
        return SmplMotion(
            matrix_to_aa(rot).reshape(n, 72).astype(np.float32),
            trans.astype(np.float32),
            self.fps,
            self.name if name is None else name,
        )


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
    if abs(a.fps - b.fps) > 1e-9:
        raise ValueError(f"splice needs one frame rate, got {a.fps} and {b.fps}")
    n = int(blend_frames)
    if n < 1 or n > min(len(a), len(b)):
        raise ValueError(f"blend_frames must be 1..{min(len(a), len(b))}, not {blend_frames}")
    ia = range(*(a_window or (0, len(a) - n + 1)))
    jb = range(*(b_window or (0, len(b) - n + 1)))
    ia = [i for i in ia if 0 <= i <= len(a) - n]
    jb = [j for j in jb if 0 <= j <= len(b) - n]
    if not ia or not jb:
        raise ValueError("splice windows leave no room for the blend")
    fa, fb = _pose_features(a), _pose_features(b)
    d = ((fa[:, None, :] - fb[None, :, :]) ** 2).sum(-1)  # (Fa, Fb)
    cost = np.zeros((len(ia), len(jb)))
    for k in range(n):
        cost += d[np.add(ia, k)][:, np.add(jb, k)]
    bi, bj = np.unravel_index(np.argmin(cost), cost.shape)
    i, j = ia[bi], jb[bj]
    w = (np.arange(n) + 0.5) / n
    w = w * w * (3 - 2 * w)
    sa, sb = a.slice(i, i + n), b.slice(j, j + n)
    mid = LocalMotion(
        _slerp_weighted(sa.rot, sb.rot, w),
        (1 - w) * sa.height + w * sb.height,
        (1 - w)[:, None] * sa.step + w[:, None] * sb.step,
        (1 - w) * sa.turn + w * sb.turn,
        a.fps,
    )
    parts = [a.slice(0, i), mid, b.slice(j + n, len(b))]
    out = LocalMotion(
        *(np.concatenate([getattr(p, k) for p in parts]) for k in ("rot", "height", "step", "turn")),
        fps=a.fps,
        name=f"{a.name}+{b.name}",
    )
    return out, i, j


def place_motion(
    motion: SmplMotion, start_xz, direction_rad: float, over_frames: int | None = None, name: str | None = None
) -> SmplMotion:
    """The motion moved rigidly on the floor: frame 0's pelvis at ``start_xz`` (world x, z), the
    travel from frame 0 to ``over_frames`` (default: the last) along ``direction_rad`` (the
    heading convention: 0 = +z, pi/2 = +x). For a motion that does not travel, frame 0's body
    heading is used instead."""
    trans = np.asarray(motion.translation_m, dtype=np.float64)
    rot = aa_to_matrix(np.asarray(motion.pose_aa, dtype=np.float64).reshape(-1, 24, 3))
    k = len(trans) - 1 if over_frames is None else int(np.clip(over_frames, 1, len(trans) - 1))
    travel = trans[k, [0, 2]] - trans[0, [0, 2]]
    now = np.arctan2(travel[0], travel[1]) if np.hypot(*travel) > 0.05 else float(heading_of(rot[0, 0]))
    yaw = _yaw_matrix(direction_rad - now)[0]
    rot[:, 0] = yaw @ rot[:, 0]
    rel = (trans - trans[0] * [1.0, 0.0, 1.0]) @ yaw.T
    rel[:, [0, 2]] += np.asarray(start_xz, dtype=np.float64)
    return SmplMotion(
        matrix_to_aa(rot).reshape(-1, 72).astype(np.float32),
        rel.astype(np.float32),
        motion.fps,
        motion.name if name is None else name,
    )


def generated_walk(
    n_frames: int,
    fps: float = 30.0,
    speed_m_s: float = 1.2,
    stride_hz: float = 0.9,
    start_xz=(0.0, -4.0),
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
    return SmplMotion(matrix_to_aa(rot).reshape(-1, 72).astype(np.float32), trans.astype(np.float32), float(fps), name)


# ---------------------------------------------------------------------------------------------
# detections: ground truth -> FrankMocap-like predictions


@dataclass
class EstimatorNoise:
    """How far the written predictions stray from the truth (standard deviations), and the gaps.

    pose_rad: per axis, every joint; scale_rel: relative jitter of s; cam_t: jitter of tx, ty
    (crop units); bbox_rel: per box edge, as a fraction of the box's height (0.008: 2-3 px for a
    person 300 px tall), clipped at 2.5 sigma, which stays inside the box's margins, so the box
    always holds the joints; joints_px: per coordinate of pred_joints_img.
    drop_prob: chance a visible person is missed in a frame; min_inside: fraction of the box
    that must be in the image; max_hidden: fraction of a box behind a nearer person's box beyond
    which the farther person is missed.
    """

    pose_rad: float = 0.04
    scale_rel: float = 0.025
    cam_t: float = 0.004
    bbox_rel: float = 0.008
    joints_px: float = 2.0
    drop_prob: float = 0.02
    min_inside: float = 0.75
    max_hidden: float = 0.6

    @staticmethod
    def none() -> EstimatorNoise:
        """Exact predictions, and no random misses (off-screen and hidden people are still missed)."""
        return EstimatorNoise(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass
class PersonTruth:
    """One person over the clip, camera frame. Frames outside the motion are NaN / False."""

    pose_cam: np.ndarray  # (F, 72) global orientation in the camera frame
    pelvis_cam: np.ndarray  # (F, 3)
    joints_cam: np.ndarray  # (F, 25, 3): SMPL's 24 and the head top (HEAD_TOP)
    present: np.ndarray  # (F,) bool


def person_truth(motion: SmplMotion, cam: SceneCamera, n_frames: int) -> PersonTruth:
    """Ground truth of a motion (already at the clip's fps) in the camera frame, over ``n_frames``."""
    m = min(motion.n_frames, n_frames)
    pose = np.asarray(motion.pose_aa[:m], dtype=np.float64)
    joints_w = smpl.forward_kinematics_np(pose, np.asarray(motion.translation_m[:m], dtype=np.float64))
    up = joints_w[:, 15] - joints_w[:, 12]
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    head_top = joints_w[:, 15] + (HEAD_CENTRE_ABOVE_M + HEAD_RADIUS_M) * up
    joints_w = np.concatenate([joints_w, head_top[:, None]], axis=1)
    pose_cam = pose.copy()
    pose_cam[:, :3] = matrix_to_aa(cam.rotation_to_camera(aa_to_matrix(pose[:, :3])))
    out = PersonTruth(
        np.full((n_frames, 72), np.nan),
        np.full((n_frames, 3), np.nan),
        np.full((n_frames, 25, 3), np.nan),
        np.zeros(n_frames, bool),
    )
    out.pose_cam[:m] = pose_cam
    out.joints_cam[:m] = cam.world_to_camera(joints_w)
    out.pelvis_cam[:m] = out.joints_cam[:m, 0]
    out.present[:m] = True
    return out


def joints_box(joints_cam: np.ndarray, cam: SceneCamera) -> np.ndarray | None:
    """[x0, y0, x1, y1] px: the projected joints (25, 3) plus the mannequin margins; None if behind."""
    if not np.all(joints_cam[:, 2] > 0.3):
        return None
    px = cam.project(joints_cam)
    m = cam.f / float(joints_cam[0, 2])  # pixels per metre at the pelvis
    return np.array(
        [
            px[:, 0].min() - BOX_MARGIN_SIDE_M * m,
            px[:, 1].min() - BOX_MARGIN_TOP_M * m,
            px[:, 0].max() + BOX_MARGIN_SIDE_M * m,
            px[:, 1].max() + BOX_MARGIN_BOTTOM_M * m,
        ]
    )


def _area(box: np.ndarray) -> float:
    return float(max(box[2] - box[0], 0.0) * max(box[3] - box[1], 0.0))


def _intersection(a: np.ndarray, b: np.ndarray) -> float:
    return _area(np.array([max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3])]))


def _noisy_pose(pose_cam: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    rot = aa_to_matrix(pose_cam.reshape(24, 3))
    noise = aa_to_matrix(rng.normal(0.0, sigma, size=(24, 3))) if sigma > 0 else np.eye(3)
    return matrix_to_aa(rot @ noise).reshape(72)


@dataclass
class FrameResult:
    persons: list[dict | None]  # in FrankMocap's order (bbox area, largest first)
    order: list[int]  # person id of each entry
    reasons: dict[int, str]  # person id -> why not detected ('absent', 'offscreen', 'hidden', 'dropped', 'none')


def frame_detections(
    truths: list[PersonTruth],
    frame: int,
    cam: SceneCamera,
    noise: EstimatorNoise,
    rng: np.random.Generator,
    none_person: int | None = None,
    crop_relative_orientation: bool = True,
) -> FrameResult:
    """The FrankMocap-like person dicts of one frame (see the module docstring)."""
    W, H = cam.width, cam.height
    intr = cam.intrinsics
    reasons: dict[int, str] = {}
    boxes: dict[int, np.ndarray] = {}
    for p, tr in enumerate(truths):
        if not tr.present[frame]:
            reasons[p] = "absent"
            continue
        box = joints_box(tr.joints_cam[frame], cam)
        if box is None:
            reasons[p] = "offscreen"
            continue
        inside = _intersection(box, np.array([0.0, 0.0, W - 1.0, H - 1.0])) / max(_area(box), 1e-9)
        if inside < noise.min_inside:
            reasons[p] = "offscreen"
            continue
        boxes[p] = box
    for p in list(boxes):
        for q in boxes:
            if q != p and truths[q].pelvis_cam[frame, 2] < truths[p].pelvis_cam[frame, 2]:
                if _intersection(boxes[p], boxes[q]) / max(_area(boxes[p]), 1e-9) > noise.max_hidden:
                    reasons[p] = "hidden"
    # one draw per person and frame whatever happens, so changing one frame's gaps leaves the
    # others' noise as it was
    detected: list[tuple[float, int, dict | None]] = []
    for p in range(len(truths)):
        draws = {
            "drop": rng.random(),
            "bbox": rng.normal(0.0, 1.0, 4),
            "scale": rng.normal(0.0, 1.0),
            "cam_t": rng.normal(0.0, 1.0, 2),
            "pose": rng.normal(0.0, 1.0, (24, 3)),
            "joints": rng.normal(0.0, 1.0, (49, 2)),
        }
        if p in reasons or p not in boxes:
            continue
        if draws["drop"] < noise.drop_prob:
            reasons[p] = "dropped"
            continue
        tr = truths[p]
        box = boxes[p] + noise.bbox_rel * (boxes[p][3] - boxes[p][1]) * np.clip(draws["bbox"], -2.5, 2.5)
        box = np.clip(np.rint(box), [0, 0, 0, 0], [W - 1, H - 1, W - 1, H - 1])
        bbox = np.array([box[0], box[1], box[2] - box[0], box[3] - box[1]])
        top_left, ratio = crop_of_bbox(bbox)
        side = IMG_RES / ratio
        centre = top_left + side / 2.0
        joints = tr.joints_cam[frame]
        px = cam.project(joints)
        body = joints[:24] - joints[0] + SMPL_PELVIS_REST_M  # FrankMocap's body space: pelvis at J0
        wp = fit_weak_perspective(body, px[:24], centre, side)
        wp[0] *= 1.0 + noise.scale_rel * draws["scale"]
        wp[1:] += noise.cam_t * draws["cam_t"]
        pose = tr.pose_cam[frame].copy()
        if noise.pose_rad > 0:
            pose = matrix_to_aa(aa_to_matrix(pose.reshape(24, 3)) @ aa_to_matrix(noise.pose_rad * draws["pose"]))
            pose = pose.reshape(72)
        if crop_relative_orientation:
            r_ray = crop_ray_rotation(centre, intr)
            pose[:3] = matrix_to_aa(r_ray.T @ aa_to_matrix(pose[:3]))
        j49 = np.zeros((49, 3))
        j49[:, :2] = px[JOINTS49_FROM_SMPL] + noise.joints_px * draws["joints"]
        person = person_from_params(pose, np.zeros(10), wp, bbox, j49)
        if none_person == p:
            reasons[p] = "none"
            person = None
        detected.append((bbox[2] * bbox[3], p, person))
    detected.sort(key=lambda d: -d[0])
    return FrameResult([d[2] for d in detected], [d[1] for d in detected], reasons)


# ---------------------------------------------------------------------------------------------
# drawing


@dataclass(frozen=True)
class MannequinColours:
    """RGB in 0..1: shirt (torso), trousers (legs), skin (arms, neck, head)."""

    shirt: tuple[float, float, float] = (0.55, 0.60, 0.70)
    trousers: tuple[float, float, float] = (0.33, 0.34, 0.38)
    skin: tuple[float, float, float] = (0.87, 0.72, 0.60)


DEFAULT_COLOURS = (
    MannequinColours(),
    MannequinColours(shirt=(0.80, 0.75, 0.60), trousers=(0.45, 0.42, 0.38), skin=(0.72, 0.56, 0.46)),
    MannequinColours(shirt=(0.50, 0.65, 0.62), trousers=(0.30, 0.30, 0.30), skin=(0.80, 0.65, 0.52)),
)

# body parts: (name, SMPL joints (HEAD_CENTRE = 25 here), parents within the part, colour key, style)
_HEAD_CENTRE = 25
_PARTS = (
    ("torso", (0, 3, 6, 9, 13, 14, 1, 2), (-1, 0, 1, 2, 3, 3, 0, 0), "shirt", (0.085, 0.075)),
    ("neck", (12, 15), (-1, 0), "skin", (0.045, 0.045)),
    ("head", (_HEAD_CENTRE,), (-1,), "skin", (HEAD_RADIUS_M, HEAD_RADIUS_M)),
    ("left_arm", (16, 18, 20, 22), (-1, 0, 1, 2), "skin", (0.05, 0.04)),
    ("right_arm", (17, 19, 21, 23), (-1, 0, 1, 2), "skin", (0.05, 0.04)),
    ("left_upper_arm", (13, 16), (-1, 0), "shirt", (0.06, 0.055)),
    ("right_upper_arm", (14, 17), (-1, 0), "shirt", (0.06, 0.055)),
    ("left_leg", (1, 4, 7, 10), (-1, 0, 1, 2), "trousers", (0.065, 0.06)),
    ("right_leg", (2, 5, 8, 11), (-1, 0, 1, 2), "trousers", (0.065, 0.06)),
)


class MannequinPainter:
    """Draws people as mannequins: body parts (spheres and cylinders) in back-to-front order.

    Each part is one :class:`~vidforecast.outputs.render.SkeletonRenderer` call (its own radii); parts
    are composited from the farthest to the nearest (people by pelvis depth, parts within a
    person by mean depth), a painter's algorithm that is right for bodies seen from the side or
    the front.
    """

    def __init__(self, cam: SceneCamera):
        from vidforecast.outputs.render import SkeletonRenderer, SkeletonStyle

        self._renderers = {}
        rc = cam.intrinsics
        for name, joints, parents, _, (rj, rb) in _PARTS:
            key = (tuple(parents), rj, rb)
            if key not in self._renderers:
                style = SkeletonStyle(
                    joint_radius_m=rj, bone_radius_m=rb, sphere_subdivisions=3 if rj > 0.08 else 2, cylinder_sections=16
                )
                self._renderers[key] = SkeletonRenderer(rc, np.array(parents), style)

    def paint(self, frame_bgr: np.ndarray, people: list[tuple[np.ndarray, MannequinColours]]) -> np.ndarray:
        """people: (joints_cam (25, 3) as :class:`PersonTruth` holds them, colours)."""
        from vidforecast.outputs.render import composite

        out = frame_bgr
        for joints, colours in sorted(people, key=lambda p: -float(p[0][0, 2])):
            up = joints[15] - joints[12]
            up /= np.linalg.norm(up)
            ext = np.concatenate([joints[:25], (joints[15] + HEAD_CENTRE_ABOVE_M * up)[None]])
            parts = []
            for name, idx, parents, colour, (rj, rb) in _PARTS:
                pts = ext[list(idx)]
                parts.append(
                    (float(pts[:, 2].mean()), pts, self._renderers[(tuple(parents), rj, rb)], getattr(colours, colour))
                )
            for _, pts, renderer, rgb in sorted(parts, key=lambda p: -p[0]):
                out = composite(out, renderer.render([(pts, (*rgb, 1.0))]))
        return out

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()


def background(cam: SceneCamera) -> np.ndarray:
    """BGR uint8: a sky gradient above the horizon, a floor with a 1 m grid fading with distance."""
    W, H = cam.width, cam.height
    k = cam.intrinsics
    horizon = k.cy  # a level camera: the horizon is the principal point's row
    v = np.arange(H, dtype=np.float64)[:, None]
    sky_top, sky_low = np.array([200.0, 160.0, 120.0]), np.array([235.0, 225.0, 215.0])  # BGR
    floor_far, floor_near = np.array([175.0, 180.0, 185.0]), np.array([120.0, 128.0, 135.0])
    a = np.clip(v / max(horizon, 1.0), 0, 1)[..., None]
    sky = (1 - a) * sky_top + a * sky_low
    b = np.clip((v - horizon) / max(H - horizon, 1.0), 0, 1)[..., None] ** 0.6
    floor = (1 - b) * floor_far + b * floor_near
    img = np.where((v < horizon)[..., None], sky, floor) * np.ones((1, W, 1))
    img = np.clip(np.rint(img), 0, 255).astype(np.uint8)  # anti-aliased lines need 8 bits

    def line(p0, p1, shade):
        pts = cam.project(cam.world_to_camera(np.array([p0, p1])))
        colour = tuple(float(c) for c in (1 - shade) * floor_near * 0.72 + shade * floor_far)
        cv2.line(
            img,
            tuple(int(x) for x in np.rint(pts[0] * 16)),
            tuple(int(x) for x in np.rint(pts[1] * 16)),
            colour,
            1,
            cv2.LINE_AA,
            shift=4,
        )

    near, far = 1.0, 40.0
    cz = cam.position_m[2]
    for z in np.arange(-np.ceil(near), -far, -1.0):  # lines across, one per metre of depth
        d = cz - z
        line((-4 * d, 0.0, z), (4 * d, 0.0, z), np.clip(d / 25.0, 0, 1))
    for x in np.arange(-30.0, 31.0, 1.0):  # lines along the depth, in 1 m pieces so they fade
        for z in np.arange(-near, -far, -1.0):
            d = cz - z
            line((x, 0.0, z), (x, 0.0, z - 1.0), np.clip(d / 25.0, 0, 1))
    return img


def draw_shadow(img: np.ndarray, cam: SceneCamera, pelvis_world_xz: np.ndarray, radius_m: float = 0.35) -> None:
    """A soft dark ellipse on the floor under a person (in place)."""
    ang = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = np.stack(
        [
            pelvis_world_xz[0] + radius_m * np.cos(ang),
            np.zeros_like(ang),
            pelvis_world_xz[1] + 0.8 * radius_m * np.sin(ang),
        ],
        axis=1,
    )
    pc = cam.world_to_camera(ring)
    if not np.all(pc[:, 2] > 0.3):
        return
    pts = np.rint(cam.project(pc) * 16).astype(np.int32)
    x0, y0 = np.maximum(pts.min(axis=0) // 16 - 8, 0)
    x1, y1 = pts.max(axis=0) // 16 + 8
    x1, y1 = min(x1, img.shape[1]), min(y1, img.shape[0])
    if x1 <= x0 or y1 <= y0:
        return
    mask = np.zeros((y1 - y0, x1 - x0), np.float32)
    cv2.fillPoly(mask, [pts - np.array([x0, y0]) * 16], 1.0, cv2.LINE_AA, shift=4)
    mask = cv2.GaussianBlur(mask, (0, 0), max(1.0, (pts[:, 1].max() - pts[:, 1].min()) / 16 / 6))
    roi = img[y0:y1, x0:x1].astype(np.float32)
    img[y0:y1, x0:x1] = (roi * (1 - 0.35 * mask[..., None])).astype(np.uint8)


def draw_label(img: np.ndarray, text: str) -> None:
    """Small white text with a dark outline in the top-left corner (in place)."""
    scale = max(0.4, img.shape[0] / 1080.0)
    org = (int(12 * scale / 0.5), int(26 * scale / 0.5))
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (40, 40, 40), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)


# ---------------------------------------------------------------------------------------------
# the clip


@dataclass
class ClipResult:
    n_frames: int
    fps: float
    size: tuple[int, int]
    n_files: int
    n_detections: int  # entries written, None entries included
    reasons: dict[str, int] = field(default_factory=dict)  # why people were not detected, counted
    seconds: float = 0.0
    video: Path | None = None
    mocap_dir: Path | None = None
    ground_truth: Path | None = None


def make_clip(
    out_video: str | Path | None,
    out_mocap_dir: str | Path,
    motions: list[SmplMotion],
    fps: float = 30.0,
    size: tuple[int, int] = (960, 540),
    seed: int = 0,
    *,
    n_frames: int | None = None,
    camera: SceneCamera | None = None,
    noise: EstimatorNoise | None = None,
    no_detection_frames=(),
    none_entry_frames: dict[int, int] | None = None,
    colours: list[MannequinColours] | None = None,
    ground_truth: str | Path | None = "auto",
    label: str | None = "SYNTHETIC SAMPLE",
    image_root: str | None = None,
    crop_relative_orientation: bool = True,
    placeholders: bool = False,
    progress=None,
) -> ClipResult:
    """Render a synthetic clip and write its FrankMocap-format predictions and ground truth.

    motions: one SMPL motion per person, y-up world, any fps (resampled to ``fps``); a person
    is in the scene for the motion's frames (from frame 0). size: (width, height). n_frames:
    default the longest motion. out_video None: no video (predictions and truth only).
    out_mocap_dir receives ``%05d_prediction_result.pkl`` for every frame with a detection.
    ground_truth: the ``.npz`` path; "auto" puts ``ground_truth.npz`` beside the mocap folder,
    None writes none. image_root: the folder stored in ``image_path`` (FrankMocap stores the
    absolute path of each extracted frame); default ``/synthetic/<video stem>/frames``.
    See the module docstring for the camera, the predictions, the noise and the gaps.
    """
    t0 = time.monotonic()
    width, height = int(size[0]), int(size[1])
    cam = camera or SceneCamera(width, height)
    if (cam.width, cam.height) != (width, height):
        raise ValueError(f"camera is {cam.width}x{cam.height}, the clip {width}x{height}")
    noise = noise or EstimatorNoise()
    motions = [resample_motion(m, fps) for m in motions]
    if not motions:
        raise ValueError("make_clip needs at least one motion")
    n = int(n_frames or max(m.n_frames for m in motions))
    truths = [person_truth(m, cam, n) for m in motions]
    colours = list(colours or DEFAULT_COLOURS)
    mocap_dir = Path(out_mocap_dir)
    mocap_dir.mkdir(parents=True, exist_ok=True)
    stem = Path(out_video).stem if out_video is not None else mocap_dir.parent.name or "clip"
    image_root = image_root or f"/synthetic/{stem}/frames"
    rng = np.random.default_rng(seed)
    no_det = {int(f) for f in no_detection_frames}
    none_entry = dict(none_entry_frames or {})

    P = len(truths)
    det_index = np.full((n, P), -1, np.int8)
    detected = np.zeros((n, P), bool)
    none_mask = np.zeros((n, P), bool)
    in_view = np.zeros((n, P), bool)
    reasons: dict[str, int] = {}
    n_files = n_entries = 0

    writer = painter = None
    bg = None
    if out_video is not None:
        from vidforecast.video import VideoWriter

        painter = MannequinPainter(cam)
        bg = background(cam)
        writer = VideoWriter(out_video, fps, width, height)
    try:
        for i in range(n):
            res = frame_detections(truths, i, cam, noise, rng, none_entry.get(i), crop_relative_orientation)
            for p in range(P):
                in_view[i, p] = res.reasons.get(p) not in ("absent", "offscreen")
            if i in no_det:
                for p in range(P):
                    if p not in res.reasons:
                        res.reasons[p] = "no_file"
                res = FrameResult([], [], res.reasons)
            for k, p in enumerate(res.order):
                det_index[i, p] = k
                detected[i, p] = res.persons[k] is not None
                none_mask[i, p] = res.persons[k] is None
            for why in res.reasons.values():
                reasons[why] = reasons.get(why, 0) + 1
            if res.persons:
                write_frame(mocap_dir, i, res.persons, f"{image_root}/{i:05d}.jpg", placeholders=placeholders)
                n_files += 1
                n_entries += len(res.persons)
            if writer is not None:
                img = bg.copy()
                people = []
                for p, tr in enumerate(truths):
                    if tr.present[i]:
                        pel_w = np.asarray(motions[p].translation_m[i], dtype=np.float64)
                        draw_shadow(img, cam, pel_w[[0, 2]])
                        people.append((tr.joints_cam[i], colours[p % len(colours)]))
                img = painter.paint(img, people)
                if label:
                    draw_label(img, label)
                writer.write(img)
            if progress is not None:
                progress(i, n)
        if writer is not None:
            writer.close()
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    finally:
        if painter is not None:
            painter.close()

    gt_path = None
    if ground_truth is not None:
        gt_path = mocap_dir.parent / "ground_truth.npz" if ground_truth == "auto" else Path(ground_truth)
        k = cam.intrinsics
        np.savez_compressed(
            gt_path,
            fps=np.float64(fps),
            width=np.int64(width),
            height=np.int64(height),
            focal_px=np.float64(k.fx),
            principal_point=np.array([k.cx, k.cy]),
            camera_position_world=np.asarray(cam.position_m, dtype=np.float64),
            R_cw=R_CW,
            pelvis_cam=np.stack([t.pelvis_cam for t in truths], axis=1).astype(np.float32),
            pose_cam=np.stack([t.pose_cam for t in truths], axis=1).astype(np.float32),
            joints_cam=np.stack([t.joints_cam[:, :24] for t in truths], axis=1).astype(np.float32),
            present=np.stack([t.present for t in truths], axis=1),
            in_view=in_view,
            detected=detected,
            none_entry=none_mask,
            det_index=det_index,
            names=np.array([m.name for m in motions]),
            readme=np.array(GROUND_TRUTH_README),
        )
    return ClipResult(
        n,
        float(fps),
        (width, height),
        n_files,
        n_entries,
        reasons,
        time.monotonic() - t0,
        Path(out_video) if out_video is not None else None,
        mocap_dir,
        gt_path,
    )


GROUND_TRUTH_README = (
    "Synthetic clip ground truth (vidforecast.synthetic.make_clip). F frames, P people (motion order). "
    "Camera frame = OpenCV axes (x right, y down, z forward), metres; camera-frame point = R_cw.T @ "
    "(p_world - camera_position_world), world y up. pelvis_cam (F,P,3) SMPL joint 0; pose_cam (F,P,72) SMPL "
    "axis-angle with the global orientation in the camera frame (not crop-relative); joints_cam (F,P,24,3) "
    "mean-shape SMPL joints; NaN where the person is not in the scene. present: in the scene; in_view: enough "
    "of the box in the image; detected: a full entry was written; none_entry: written as None; det_index: "
    "position in that frame's pred_output_list (-1: none). Frames with no file have detected False."
)
