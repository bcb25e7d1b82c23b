"""Shared by the tests (camera): INTR, R_CW, synth_detection, upright_pose."""

from __future__ import annotations

import numpy as np

from vidforecast.core.rotations import aa_to_matrix, matrix_to_aa
from vidforecast.core.skeleton import forward_kinematics_np
from vidforecast.geometry import camera as cm
from vidforecast.inputs.frankmocap import Detection
from vidforecast.inputs.frankmocap_writer import crop_of_bbox, person_from_params

R_CW = np.diag([1.0, -1.0, -1.0])  # camera (y down, z forward) <-> model world (y up)


INTR = cm.Intrinsics.default(1920, 1080)  # f = 2202.9 px


def upright_pose(yaw: float = 0.0, rng: np.random.Generator | None = None, noise: float = 0.1) -> np.ndarray:
    """(72,) camera-frame SMPL pose of an upright person turned by ``yaw`` about the vertical.

    yaw 0 faces the camera. Arms lowered (A-pose-ish), other joints jittered by ``noise`` rad.
    """
    pose = np.zeros(72)
    if rng is not None:
        pose[3:] = rng.normal(0.0, noise, 69)
    pose[16 * 3 + 2] = -1.2
    pose[17 * 3 + 2] = 1.2
    pose[:3] = matrix_to_aa(R_CW @ aa_to_matrix(np.array([0.0, yaw, 0.0])))
    return pose


def synth_detection(
    pose_cam: np.ndarray, pelvis_cam: np.ndarray, intr: cm.Intrinsics = INTR, pad: float = 0.1
) -> tuple[Detection, dict]:
    """A Detection as FrankMocap would write it for this person, and the ground truth.

    Returns (det, info) with info: joints_cam (24,3) true camera-frame joints, uv (24,2) their
    perspective projection, person (dict for write_frame), pose_crop (72,) what the regressor
    outputs. Values go through float32 as in the pickles.
    """
    pose_cam = np.asarray(pose_cam, dtype=np.float64)
    pelvis_cam = np.asarray(pelvis_cam, dtype=np.float64)
    joints_cam = forward_kinematics_np(pose_cam) + pelvis_cam
    uv = cm.project(joints_cam, intr)
    lo, hi = uv.min(0), uv.max(0)
    h = hi[1] - lo[1]
    lo, hi = lo - [0.5 * pad * h, 1.2 * pad * h], hi + [0.5 * pad * h, 0.8 * pad * h]
    bbox = np.rint(np.r_[lo, hi - lo])
    top_left, ratio = crop_of_bbox(bbox)
    side = cm.IMG_RES / ratio
    centre = top_left + side / 2
    r_ray = cm.crop_ray_rotation(centre, intr)
    pose_crop = pose_cam.copy()
    pose_crop[:3] = matrix_to_aa(r_ray.T @ aa_to_matrix(pose_cam[:3]))
    body = forward_kinematics_np(pose_crop) + cm.SMPL_PELVIS_REST_M  # SMPL model space
    q = (uv - centre) * 2.0 / side
    A = np.zeros((48, 3))
    A[0::2, 0], A[1::2, 0] = body[:, 0], body[:, 1]
    A[0::2, 1], A[1::2, 2] = 1.0, 1.0
    cam = np.linalg.lstsq(A, q.reshape(-1), rcond=None)[0]
    wp = cm.weak_project(body, cam, centre, side)
    joints49 = np.zeros((49, 3))
    joints49[:, :2] = wp[0]
    for j, k in cm.SMPL_TO_JOINTS49.items():
        joints49[k, :2] = wp[j]
    person = person_from_params(pose_crop, np.zeros(10), cam, bbox, joints49)
    det = Detection(
        bbox_xywh=bbox.astype(np.float64),
        pose_aa=person["pred_body_pose"].reshape(72),
        betas=person["pred_betas"].reshape(10),
        camera_wp=person["pred_camera"].astype(np.float64),
        bbox_top_left=top_left.astype(np.float64),
        bbox_scale_ratio=float(ratio),
        joints_img=person["pred_joints_img"].astype(np.float64),
    )
    return det, {"joints_cam": joints_cam, "uv": uv, "person": person, "pose_crop": pose_crop}
