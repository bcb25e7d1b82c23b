"""Retarget any source skeleton's motion onto SMPL's 24 joints plus pelvis translation.

The method matches bone *directions*, which every skeleton shares, rather than local joint
axes, which every skeleton defines its own way (Bandai-Namco's rest pose is a stick along x):

1. The source's own forward kinematics gives joint positions in a y-up world (metres).
2. A :class:`JointMap` (data, one per skeleton) names the source joint for each SMPL joint
   it has. Every mapped SMPL joint with mapped descendants is a *driver*; its targets are
   the segments to its next mapped descendants. A left/right pair of branches (hips,
   collars) becomes the line between them, since the branch bones themselves are
   conventions that differ between skeletons while the hip and shoulder lines do not.
3. Drivers with two or more targets get their global rotation from Wahba's problem
   (weighted SVD). A driver with one target is swung onto it exactly; its twist about the
   bone follows the bend plane of the next joint (knee, elbow, ankle) where that joint is
   bent, and the parent's twist where it is straight.
4. Unmapped joints between drivers (e.g. SMPL's spine1/spine2) share the rotation between
   them by slerp; unmapped end joints (hands without a source hand) keep identity.
5. The pelvis follows the source root joint, scaled by the ratio of leg lengths so the
   feet do not slide, and the clip is lifted so its feet stand on y = 0.
6. Rotations are resampled to 25 fps with slerp, translation linearly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from vidforecast.core import skeleton as smpl
from vidforecast.core.motion import FPS, SmplMotion
from vidforecast.core.rotations import matrix_to_aa, resample_linear, resample_rotations, rotation_between
from vidforecast.datasets.source import SourceMotion, source_forward_kinematics

FOOT_JOINTS = (7, 8, 10, 11)  # ankles and feet: what touches the ground
# Bend direction of the straight-in-rest limbs, in the rest (T-pose) frame: knees bend
# backward, elbows forward. Other joints take their bend plane from the rest pose itself.
BEND_DIRECTIONS = {
    "left_knee": (0.0, 0.0, -1.0),
    "right_knee": (0.0, 0.0, -1.0),
    "left_elbow": (0.0, 0.0, 1.0),
    "right_elbow": (0.0, 0.0, 1.0),
}
PARENT_TWIST_WEIGHT = 0.05  # weight of "twist like the parent" against sin(bend angle)


@dataclass(frozen=True)
class JointMap:
    """SMPL joint name -> source joint name, for one source skeleton family."""

    skeleton: str
    joints: dict[str, str]
    # Unmapped SMPL joints that share the rotation between the drivers above and below them
    # (a spine bends along its length); other unmapped joints keep the identity (collars,
    # hands: they follow their parent).
    interpolate: tuple[str, ...] = ("spine1", "spine2")


@dataclass(frozen=True)
class Segment:
    """A target direction of one driver: SMPL joints (a -> b), rest vector in the driver's frame."""

    driver: int
    a: int
    b: int
    rest_local: np.ndarray  # (3,)


@dataclass
class RetargetResult:
    """The SMPL motion at the source's frame rate and at 25 fps, with its quality figures.

    bone_angle_deg: (F_source, S) angle between each target segment in SMPL FK and the source.
    """

    motion_25fps: SmplMotion
    pose_aa_source_fps: np.ndarray
    translation_m_source_fps: np.ndarray
    bone_angle_deg: np.ndarray
    segments: list[Segment]
    foot_drift_m: float


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _mapped_descendants(j: int, mapped: set[int], children: dict[int, list[int]]) -> list[int]:
    """The nearest mapped joint down each branch below SMPL joint j."""
    found = []
    for c in children[j]:
        if c in mapped:
            found.append(c)
        else:
            found.extend(_mapped_descendants(c, mapped, children))
    return found


def _rest_vector(a: int, b: int) -> np.ndarray:
    """Rest vector from SMPL joint a to b (b below a, or both below a common driver)."""
    return smpl.REST_JOINTS_M[b] - smpl.REST_JOINTS_M[a]


def plan_segments(joint_map: JointMap) -> list[Segment]:
    """The target segments of every driver, in SMPL topological order."""
    names = smpl.JOINT_NAMES
    mapped = {names.index(n) for n in joint_map.joints}
    children: dict[int, list[int]] = {j: [] for j in range(smpl.N_JOINTS)}
    for j in range(1, smpl.N_JOINTS):
        children[int(smpl.PARENTS[j])].append(j)
    segments: list[Segment] = []
    for j in range(smpl.N_JOINTS):
        if j not in mapped:
            continue
        below = _mapped_descendants(j, mapped, children)
        pairs = []
        for b in below:
            name = names[b]
            if name.startswith("left_") and names.index("right_" + name[5:]) in below:
                pairs.append((names.index("right_" + name[5:]), b))  # the right -> left line
            elif not name.startswith("right_") or names.index("left_" + name[6:]) not in below:
                pairs.append((j, b))
        segments.extend(Segment(j, a, b, _rest_vector(a, b)) for a, b in pairs)
    return segments


def _wahba(rest: np.ndarray, target: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Rotations R (F, 3, 3) minimising sum_i w_i |R rest_i - target_i|^2; rest (S,3), target (F,S,3)."""
    b = np.einsum("s,fsi,sj->fij", weights, target, rest)
    u, _, vt = np.linalg.svd(b)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    return u @ vt


def _about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(axis * angle[:, None]).as_matrix()


@dataclass
class PositionPose:
    """SMPL rotations solved from joint positions (any frame, any units: only directions count).

    local_rotations: (F, 24, 3, 3) parent-relative, the global orientation in the positions' frame;
    bone_angle_deg: (F, S) angle between each target segment in SMPL FK and in the positions.
    """

    local_rotations: np.ndarray
    segments: list[Segment]
    bone_angle_deg: np.ndarray

    @property
    def pose_aa(self) -> np.ndarray:
        """(F, 72) axis-angle, global orientation first."""
        return matrix_to_aa(self.local_rotations).reshape(len(self.local_rotations), 72)


def with_virtual_joints(
    positions: np.ndarray, names: list[str], weights: np.ndarray, virtual_names: list[str]
) -> tuple[np.ndarray, list[str]]:
    """Append joints a skeleton lacks as weighted means of its own (e.g. a mid-hip pelvis).

    positions (..., J, C); weights (V, J), each row summing to 1. Returns (..., J + V, C) and the names.
    """
    extra = np.einsum("vj,...jc->...vc", np.asarray(weights, dtype=np.float64), positions)
    return np.concatenate([positions, extra], axis=-2), [*names, *virtual_names]


def pose_from_positions(positions: np.ndarray, names: list[str], joint_map: JointMap) -> PositionPose:
    """SMPL's 24 local rotations whose bones point as the mapped joints' do, frame by frame.

    positions (F, J, 3) with ``names`` (J,); ``joint_map`` names, for each SMPL joint it has, the
    column standing for it. The core of every retargeting: from a source's forward kinematics
    (:func:`retarget`) or from an estimator's landmarks.
    """
    smpl_names = smpl.JOINT_NAMES
    column = {smpl_names.index(k): names.index(v) for k, v in joint_map.joints.items()}
    segments = plan_segments(joint_map)

    def src_dir(a: int, b: int) -> np.ndarray:
        return _unit(positions[:, column[b]] - positions[:, column[a]])

    glob: dict[int, np.ndarray] = {}
    by_driver: dict[int, list[Segment]] = {}
    for s in segments:
        by_driver.setdefault(s.driver, []).append(s)
    for j in range(smpl.N_JOINTS):
        if j not in by_driver:
            continue
        segs = by_driver[j]
        if len(segs) > 1 or j == 0:
            rest = np.stack([_unit(s.rest_local) for s in segs])
            target = np.stack([src_dir(s.a, s.b) for s in segs], axis=1)
            glob[j] = _wahba(rest, target, np.ones(len(segs)))
            continue
        seg = segs[0]
        ref = _solved_ancestor(j, glob)
        p = src_dir(seg.a, seg.b)
        g0 = rotation_between(ref @ seg.rest_local, p) @ ref
        glob[j] = _twist_by_bend(j, seg, g0, p, src_dir, by_driver) @ g0
    local = _local_rotations(glob, {smpl_names.index(n) for n in joint_map.interpolate})
    joints = smpl.forward_kinematics_np(matrix_to_aa(local).reshape(len(local), 72), np.zeros((len(local), 3)))
    angles = []
    for s in segments:
        smpl_dir = _unit(joints[:, s.b] - joints[:, s.a])
        cos = np.clip(np.sum(smpl_dir * src_dir(s.a, s.b), axis=-1), -1.0, 1.0)
        angles.append(np.degrees(np.arccos(cos)))
    return PositionPose(local, segments, np.stack(angles, axis=1))


def retarget(motion: SourceMotion, joint_map: JointMap, fps_out: float = FPS) -> RetargetResult:
    """Retarget ``motion`` to SMPL; see the module docstring for the method."""
    src_pos, _ = source_forward_kinematics(motion)
    solved = pose_from_positions(src_pos, list(motion.skeleton.joint_names), joint_map)
    pose_src = solved.pose_aa
    scale = smpl.LEG_LENGTH_M / _source_leg_length(motion, joint_map)
    pelvis = src_pos[:, motion.skeleton.index(joint_map.joints["pelvis"])] * scale
    joints = smpl.forward_kinematics_np(pose_src, pelvis)
    floor = np.percentile(joints[:, FOOT_JOINTS, 1].min(axis=1), 5)
    pelvis[:, 1] -= floor
    joints[..., 1] -= floor
    local_25 = resample_rotations(solved.local_rotations, motion.fps, fps_out)
    pelvis_25 = resample_linear(pelvis, motion.fps, fps_out)
    out = SmplMotion(
        pose_aa=matrix_to_aa(local_25).reshape(-1, 72).astype(np.float32),
        translation_m=pelvis_25.astype(np.float32),
        fps=fps_out,
        name=motion.source_path,
    )
    drift = _foot_drift(joints, motion.fps)
    return RetargetResult(out, pose_src, pelvis, solved.bone_angle_deg, solved.segments, drift)


def _solved_ancestor(j: int, glob: dict[int, np.ndarray]) -> np.ndarray:
    p = int(smpl.PARENTS[j])
    while p not in glob:
        p = int(smpl.PARENTS[p])
    return glob[p]


def _twist_by_bend(j, seg, g0, p, src_dir, by_driver) -> np.ndarray:
    """Twist (F,3,3) about p so that the next joint bends in its own plane (or as the parent)."""
    n_frames = p.shape[0]
    child = seg.b
    nxt = by_driver.get(child)
    if not nxt or len(nxt) != 1:
        return np.broadcast_to(np.eye(3), (n_frames, 3, 3))
    rest_next = nxt[0].rest_local
    bend = BEND_DIRECTIONS.get(smpl.JOINT_NAMES[child])
    rest_cos = np.dot(_unit(seg.rest_local), _unit(rest_next))
    if bend is None and rest_cos > np.cos(np.radians(30)):
        return np.broadcast_to(np.eye(3), (n_frames, 3, 3))
    hinge_local = _unit(np.cross(seg.rest_local, rest_next if bend is None else np.asarray(bend)))
    q = src_dir(nxt[0].a, nxt[0].b)
    normal = np.cross(p, q)
    weight = np.linalg.norm(normal, axis=-1)
    a = g0 @ hinge_local
    a = _unit(a - np.sum(a * p, -1, keepdims=True) * p)
    b = _unit(normal - np.sum(normal * p, -1, keepdims=True) * p)
    theta = np.arctan2(np.sum(p * np.cross(a, b), -1), np.sum(a * b, -1))
    # The normal's sign flips when a limb overextends: keep the hinge within 90 degrees of the parent's twist.
    theta = np.where(theta > np.pi / 2, theta - np.pi, np.where(theta < -np.pi / 2, theta + np.pi, theta))
    theta = np.arctan2(weight * np.sin(theta), weight * np.cos(theta) + PARENT_TWIST_WEIGHT)
    return _about(p, theta)


def _local_rotations(glob: dict[int, np.ndarray], interpolate: set[int]) -> np.ndarray:
    """(F, 24, 3, 3) parent-relative rotations; unmapped joints slerp between drivers or stay identity."""
    n_frames = glob[0].shape[0]
    full: dict[int, np.ndarray] = dict(glob)
    for j in range(1, smpl.N_JOINTS):
        if j in full:
            continue
        chain, d = _chain_to_driver(j, glob) if j in interpolate else ([j], None)
        if d is None:
            full[j] = full[int(smpl.PARENTS[j])]
            continue
        top = full[int(smpl.PARENTS[chain[0]])]
        frac = (chain.index(j) + 1) / (len(chain) + 1)
        rel = Rotation.from_matrix(np.einsum("fji,fjk->fik", top, glob[d]))
        full[j] = top @ Rotation.from_rotvec(rel.as_rotvec() * frac).as_matrix()
    local = np.empty((n_frames, smpl.N_JOINTS, 3, 3))
    local[:, 0] = full[0]
    for j in range(1, smpl.N_JOINTS):
        local[:, j] = np.einsum("fji,fjk->fik", full[int(smpl.PARENTS[j])], full[j])
    return local


def _chain_to_driver(j: int, glob: dict[int, np.ndarray]) -> tuple[list[int], int | None]:
    """Unmapped single-child chain starting at j's top, and the driver below it (or None)."""
    top = j
    while int(smpl.PARENTS[top]) not in glob and int(smpl.PARENTS[top]) > 0:
        top = int(smpl.PARENTS[top])
    chain, cur = [], top
    while True:
        chain.append(cur)
        kids = [c for c in range(smpl.N_JOINTS) if smpl.PARENTS[c] == cur]
        driven = [c for c in kids if c in glob]
        if driven:
            return chain, driven[0]
        unmapped = [c for c in kids if c not in glob]
        if len(unmapped) != 1:
            return chain, None
        cur = unmapped[0]


def _source_leg_length(motion: SourceMotion, joint_map: JointMap) -> float:
    skel = motion.skeleton
    lengths = []
    for side in ("left", "right"):
        knee, ankle = joint_map.joints[f"{side}_knee"], joint_map.joints[f"{side}_ankle"]
        lengths.append(_path_length(skel, joint_map.joints[f"{side}_hip"], knee) + _path_length(skel, knee, ankle))
    return float(np.mean(lengths))


def _path_length(skel, top: str, bottom: str) -> float:
    """Summed offsets from source joint ``top`` down to ``bottom``."""
    j, total, stop = skel.index(bottom), 0.0, skel.index(top)
    while j != stop:
        total += float(np.linalg.norm(skel.offsets_m[j]))
        j = int(skel.parents[j])
    return total


def _foot_drift(joints: np.ndarray, fps: float) -> float:
    """Spread (max - min) of the per-second lowest foot height over the clip, metres."""
    low = joints[:, FOOT_JOINTS, 1].min(axis=1)
    win = max(int(round(fps)), 1)
    mins = [low[i : i + win].min() for i in range(0, len(low) - win + 1, win)] or [low.min()]
    return float(np.max(mins) - np.min(mins))
