"""BlazePose landmarks -> SMPL pose, camera-frame translation and FrankMocap-format people.

BlazePose gives, per person and frame, 33 landmarks in the image (pixels, with a visibility)
and in its "world" space (metres, origin between the hips, axes as the crop it looked through
sees them: x right, y down, z away). From those:

1. **Pose**: the world landmarks plus a few virtual joints (mid-hip pelvis, a chest point on the
   trunk, mid-shoulder neck, mid-ear head) go through the project's position-based retargeting
   (:func:`vidforecast.datasets.retarget.pose_from_positions`): SMPL's 24 local rotations whose
   bones point as the landmarks' do. The global orientation that comes out is relative to the
   crop, exactly what FrankMocap's regressor gives (it too saw only a crop).
2. **Translation**: the camera-frame orientation is ``R_ray @ R_crop``
   (:func:`vidforecast.geometry.camera.crop_ray_rotation`); with it, the mean-shape SMPL joints are placed
   so that their perspective projection best matches the landmarks' pixels: a linear least-squares
   problem in the pelvis position t, weighted by visibility (the skeleton drawn is SMPL's, so
   fitting SMPL's joints, not BlazePose's own metric guess, keeps the drawing on the person).
3. **FrankMocap layout**: a box around the visible landmarks, the weak-perspective camera of its
   crop fitted to the posed joints' projections, and the 49 image joints from SMPL's, so every
   reader of FrankMocap's outputs (this project's loader included) gets the same translation back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vidforecast.core import skeleton as smpl
from vidforecast.core.rotations import aa_to_matrix, matrix_to_aa
from vidforecast.datasets.retarget import JointMap, pose_from_positions, with_virtual_joints
from vidforecast.geometry.camera import Intrinsics, crop_ray_rotation, project
from vidforecast.inputs.frankmocap_writer import (
    HEAD_TOP,
    JOINTS49_FROM_SMPL,
    body_space,
    crop_window,
    fit_weak_perspective,
    person_from_params,
)

if TYPE_CHECKING:
    from vidforecast.inputs.blazepose import PoseLandmarks

# BlazePose GHUM's 33 landmarks, in order ("left" is the subject's left)
LANDMARK_NAMES = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye", "right_eye_outer",
    "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder", "right_shoulder", "left_elbow",
    "right_elbow", "left_wrist", "right_wrist", "left_pinky", "right_pinky", "left_index", "right_index",
    "left_thumb", "right_thumb", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_heel", "right_heel", "left_foot_index", "right_foot_index",
)  # fmt: skip
N_LANDMARKS = len(LANDMARK_NAMES)
# Points BlazePose lacks, as weighted means of its landmarks. The chest sits on the trunk line,
# three quarters of the way up: it carries the shoulder line's twist apart from the hips'.
VIRTUAL_JOINTS = {
    "mid_hip": {"left_hip": 0.5, "right_hip": 0.5},
    "mid_shoulder": {"left_shoulder": 0.5, "right_shoulder": 0.5},
    "chest": {"left_hip": 0.125, "right_hip": 0.125, "left_shoulder": 0.375, "right_shoulder": 0.375},
    "mid_ear": {"left_ear": 0.5, "right_ear": 0.5},
}
BLAZEPOSE = JointMap(
    "blazepose33",
    {
        "pelvis": "mid_hip",
        "spine3": "chest",
        "neck": "mid_shoulder",
        "head": "mid_ear",
        **{f"{side}_{j}": f"{side}_{j}" for side in ("left", "right") for j in ("hip", "knee", "ankle")},
        **{f"{side}_{j}": f"{side}_{j}" for side in ("left", "right") for j in ("shoulder", "elbow", "wrist")},
        "left_foot": "left_foot_index",
        "right_foot": "right_foot_index",
    },
)
# The SMPL joints whose pixels the translation is fitted to, and the (virtual) landmark of each: not
# the pelvis, chest or neck, which BlazePose has no landmark at (SMPL's pelvis is 9 cm above its hip
# joints, its neck 5 cm above the shoulders), only where a landmark and a joint are the same point.
FIT_JOINTS = {
    smpl.JOINT_NAMES.index(k): v for k, v in BLAZEPOSE.joints.items() if k not in ("pelvis", "spine3", "neck")
}
# SMPL's head joint sits mid-head; the top of the head (FrankMocap joint 38) about this far above it
HEAD_TOP_ABOVE_M = 0.1
BOX_MARGIN = 0.1  # the box around the visible landmarks grows by this fraction of its size each way
MIN_VISIBILITY = 0.5  # landmarks below it do not shape the box
ESTIMATOR_KEY = "estimator"  # the extra top-level key of the frame files this estimator writes


@dataclass(frozen=True)
class LandmarkBatch:
    """B person-frames of BlazePose output (any mix of people and frames).

    image_px (B, 33, 2) pixels; visibility (B, 33) in [0, 1]; world_m (B, 33, 3) metres, origin
    mid-hip, the crop's axes (x right, y down, z away).
    """

    image_px: np.ndarray
    visibility: np.ndarray
    world_m: np.ndarray

    @classmethod
    def of(cls, landmarks: list[PoseLandmarks]) -> LandmarkBatch:
        """The estimator's per-person landmarks stacked."""
        return cls(
            image_px=np.stack([p.image_px for p in landmarks]),
            visibility=np.stack([p.visibility for p in landmarks]),
            world_m=np.stack([p.world_m for p in landmarks]),
        )

    def __len__(self) -> int:
        return len(self.image_px)


@dataclass(frozen=True)
class SmplPeople:
    """The same B person-frames as SMPL: what FrankMocap's regressor would report, and more.

    pose_crop_aa (B, 72): SMPL axis-angle, global orientation relative to the crop (FrankMocap's);
    pose_cam_aa (B, 72): the same with the camera-frame global orientation; pelvis_m (B, 3) camera
    frame; joints_cam_m (B, 24, 3); bbox_xywh (B, 4) integer pixels.
    """

    pose_crop_aa: np.ndarray
    pose_cam_aa: np.ndarray
    pelvis_m: np.ndarray
    joints_cam_m: np.ndarray
    bbox_xywh: np.ndarray


def virtual_joint_weights(names: list[str]) -> np.ndarray:
    """(V, J) the weights of :data:`VIRTUAL_JOINTS` over points named ``names`` (for ``with_virtual_joints``)."""
    weights = np.zeros((len(VIRTUAL_JOINTS), len(names)))
    for row, parts in enumerate(VIRTUAL_JOINTS.values()):
        for name, w in parts.items():
            weights[row, names.index(name)] = w
    return weights


def _extended(batch: LandmarkBatch) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """World points, pixels and visibilities with the virtual joints appended, and their names."""
    names = list(LANDMARK_NAMES)
    weights = virtual_joint_weights(names)
    world, names_ext = with_virtual_joints(batch.world_m, names, weights, list(VIRTUAL_JOINTS))
    pixels, _ = with_virtual_joints(batch.image_px, names, weights, list(VIRTUAL_JOINTS))
    # a virtual joint is as visible as the least visible landmark it is made of
    parts = [[names.index(n) for n in p] for p in VIRTUAL_JOINTS.values()]
    vis_virtual = np.stack([batch.visibility[:, idx].min(axis=1) for idx in parts], axis=1)
    return world, pixels, np.concatenate([batch.visibility, vis_virtual], axis=1), names_ext


def boxes_of(image_px: np.ndarray, visibility: np.ndarray) -> np.ndarray:
    """(B, 4) integer [x, y, w, h] around each person's visible landmarks (all of them if none is)."""
    seen = visibility >= MIN_VISIBILITY
    seen[~seen.any(axis=1)] = True
    lo = np.where(seen[..., None], image_px, np.inf).min(axis=1)
    hi = np.where(seen[..., None], image_px, -np.inf).max(axis=1)
    size = np.maximum(hi - lo, 1.0)
    lo, hi = lo - BOX_MARGIN * size, hi + BOX_MARGIN * size
    return np.rint(np.concatenate([lo, hi - lo], axis=1))


def fit_translation(joints_rel_m: np.ndarray, pixels: np.ndarray, weights: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(B, 3) pelvis positions t minimising the weighted pixel error of ``project(joints_rel + t)``.

    joints_rel_m (B, J, 3) camera-frame joints relative to the pelvis; pixels (B, J, 2); weights
    (B, J). Multiplying the projection out by depth makes it linear in t: for each joint,
    ``fx (X + tx) - (u - cx)(Z + tz) = 0`` and the same in y.
    """
    du = pixels[..., 0] - intr.cx
    dv = pixels[..., 1] - intr.cy
    x, y, z = joints_rel_m[..., 0], joints_rel_m[..., 1], joints_rel_m[..., 2]
    zeros = np.zeros_like(du)
    rows_u = np.stack([np.full_like(du, intr.fx), zeros, -du], axis=-1)
    rows_v = np.stack([zeros, np.full_like(dv, intr.fy), -dv], axis=-1)
    a = np.concatenate([rows_u, rows_v], axis=1)  # (B, 2J, 3)
    b = np.concatenate([du * z - intr.fx * x, dv * z - intr.fy * y], axis=1)  # (B, 2J)
    w = np.sqrt(np.concatenate([weights, weights], axis=1))[..., None]
    ata = np.einsum("bji,bjk->bik", a * w, a * w)
    atb = np.einsum("bji,bj->bi", a * w, b * w[..., 0])
    return np.linalg.solve(ata + 1e-9 * np.eye(3), atb[..., None])[..., 0]


def landmarks_to_smpl(batch: LandmarkBatch, intr: Intrinsics) -> SmplPeople:
    """Pose, translation and box of every person-frame of ``batch`` (see the module docstring)."""
    world, pixels, vis, names = _extended(batch)
    pose_crop = pose_from_positions(world, names, BLAZEPOSE).pose_aa
    bbox = boxes_of(batch.image_px, batch.visibility)
    centres = np.array([crop_window(b)[0] for b in bbox]).reshape(-1, 2)
    r_cam = crop_ray_rotation(centres, intr).reshape(-1, 3, 3) @ aa_to_matrix(pose_crop[:, :3])
    pose_cam = pose_crop.copy()
    pose_cam[:, :3] = matrix_to_aa(r_cam)
    joints_rel = smpl.forward_kinematics_np(pose_cam, np.zeros((len(batch), 3)))
    smpl_idx = list(FIT_JOINTS)
    cols = [names.index(v) for v in FIT_JOINTS.values()]
    pelvis = fit_translation(joints_rel[:, smpl_idx], pixels[:, cols], vis[:, cols], intr)
    return SmplPeople(pose_crop, pose_cam, pelvis, joints_rel + pelvis[:, None], bbox)


def _joints49_px(joints_cam: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(49, 3) FrankMocap image joints from one person's SMPL joints (a head top added above the head)."""
    head, neck = joints_cam[smpl.JOINT_NAMES.index("head")], joints_cam[smpl.JOINT_NAMES.index("neck")]
    up = (head - neck) / max(float(np.linalg.norm(head - neck)), 1e-9)
    ext = np.concatenate([joints_cam, (head + HEAD_TOP_ABOVE_M * up)[None]])
    assert ext.shape[0] == HEAD_TOP + 1
    out = np.zeros((49, 3))
    out[:, :2] = project(ext[JOINTS49_FROM_SMPL], intr)
    return out


def frankmocap_people(people: SmplPeople, intr: Intrinsics) -> list[dict]:
    """One FrankMocap body-demo person dict per person-frame (:func:`person_from_params`)."""
    out = []
    for k in range(len(people.pelvis_m)):
        joints = people.joints_cam_m[k]
        centre, side = crop_window(people.bbox_xywh[k])
        camera_wp = fit_weak_perspective(body_space(joints), project(joints, intr), centre, side)
        joints49 = _joints49_px(joints, intr)
        out.append(person_from_params(people.pose_crop_aa[k], np.zeros(10), camera_wp, people.bbox_xywh[k], joints49))
    return out
