"""Write FrankMocap-format prediction pickles (tests, the synthetic demo sample, pose estimators).

The layout follows FrankMocap's ``mocap_utils/demo_utils.py`` ``save_pred_to_pkl`` with the
per-person dicts of ``bodymocap/body_mocap_api.py`` ``BodyMocap.regress`` (body demo) and
``integration/copy_and_paste.py`` ``integration_copy_paste`` (frank demo); see
``docs/frankmocap_format.md``. Nothing here comes from a real output: the mesh topology
(``faces``) and the image crop are generated placeholders, never SMPL's.

Anything that has a person in the camera frame (SMPL pose with a camera-frame global
orientation, camera-frame joints, a detector box) and must write it the way FrankMocap would
finds the conversions here: the crop of a box (:func:`crop_of_bbox`, :func:`crop_window`), the
body space FrankMocap's camera maps (:func:`body_space`), the weak-perspective camera of the crop
(:func:`fit_weak_perspective`), the crop-relative global orientation (:func:`orientation_in_crop`)
and the 49 image joints (:data:`JOINTS49_FROM_SMPL`).
"""

from __future__ import annotations

import pickle
from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from vidforecast.core.files import atomic_path
from vidforecast.core.rotations import aa_to_matrix, matrix_to_aa
from vidforecast.geometry.camera import (
    IMG_RES,
    SMPL_PELVIS_REST_M,
    SMPL_TO_JOINTS49,
    Intrinsics,
    crop_geometry,
    crop_ray_rotation,
)

# For each of FrankMocap's 49 joints (docs/frankmocap_format.md, "Joints"): the SMPL joint whose
# projection stands for it, HEAD_TOP (one past SMPL's 24) for the top of the head. Exact for the
# 14 of camera.SMPL_TO_JOINTS49 (checked below), the nearest SMPL joint for the others.
HEAD_TOP = 24
JOINTS49_FROM_SMPL = np.array(
    [15, 12, 17, 19, 21, 16, 18, 20, 0, 2, 5, 8, 1, 4, 7]  # 0-14 OpenPose: nose .. LAnkle
    + [15, 15, 15, 15]  # 15-18 eyes, ears
    + [10, 10, 7, 11, 11, 8]  # 19-24 toes, heels
    + [8, 5, 2, 1, 4, 7, 21, 19, 17, 16, 18, 20]  # 25-36 LSP limbs
    + [12, HEAD_TOP, 0, 9, 6, 15, 15]  # 37-43 neck, head top, pelvis, thorax, spine, jaw, head
    + [15, 15, 15, 15, 15]  # 44-48 nose, eyes, ears
)
assert len(JOINTS49_FROM_SMPL) == 49
assert all(JOINTS49_FROM_SMPL[k] == j for j, k in SMPL_TO_JOINTS49.items())

N_FACES = {"smpl": 13776, "smplx": 20908}
N_VERTS = {"smpl": 6890, "smplx": 10475}
# the private key person_from_params uses to carry the detector's bbox to body_bbox_list
BBOX_KEY = "_body_bbox_xywh"


def crop_of_bbox(bbox_xywh: np.ndarray, res: int = IMG_RES) -> tuple[np.ndarray, float]:
    """FrankMocap's square crop of a body bbox: (top-left int64 (2,), 224 / crop side).

    As ``bodymocap/utils/imutils.py`` does it: centre = bbox centre, side = 1.2 * max(w, h),
    the corners truncated to integer pixels, ratio = 224 / (integer) side.
    """
    bbox = np.asarray(bbox_xywh, dtype=np.float64)
    centre = bbox[:2] + 0.5 * bbox[2:]
    side = 1.2 * float(max(bbox[2], bbox[3]))
    top_left = np.trunc(centre - side / 2).astype(np.int64)
    bottom_right = np.trunc(centre + side / 2).astype(np.int64)
    crop_side = int(bottom_right[1] - top_left[1])
    return top_left, res / max(crop_side, 1)


def crop_window(bbox_xywh: np.ndarray) -> tuple[np.ndarray, float]:
    """(crop centre (2,) px, crop side px) of a bbox's crop, exactly as a reader of the file finds them.

    The crop of :func:`crop_of_bbox` read back through :func:`vidforecast.geometry.camera.crop_geometry`, so
    a weak camera fitted in this window is the one the reader applies.
    """
    top_left, ratio = crop_of_bbox(bbox_xywh)
    return crop_geometry(SimpleNamespace(bbox_top_left=top_left, bbox_scale_ratio=ratio))


def body_space(joints_cam: np.ndarray) -> np.ndarray:
    """(J, 3) camera-frame joints (SMPL order, pelvis first) -> FrankMocap's body space.

    SMPL's model space as FrankMocap's camera maps it: the pelvis sits at
    ``camera.SMPL_PELVIS_REST_M`` (J0), not at the origin (see :mod:`vidforecast.geometry.camera`).
    """
    joints = np.asarray(joints_cam, dtype=np.float64)
    return joints - joints[0] + SMPL_PELVIS_REST_M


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


def orientation_in_crop(global_orient_aa: np.ndarray, crop_centre: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(3,) camera-frame global orientation -> as FrankMocap's regressor gives it, seen through the crop.

    ``R_ray.T @ R_cam`` with ``R_ray = camera.crop_ray_rotation(crop centre)``: the regressor saw
    only the crop, and the reader (``trajectory_of``) applies ``R_ray @`` to get ``R_cam`` back.
    """
    r_ray = crop_ray_rotation(crop_centre, intr)
    return matrix_to_aa(r_ray.T @ aa_to_matrix(global_orient_aa))


def person_from_params(
    pose_aa: np.ndarray,
    betas: np.ndarray,
    camera_wp: np.ndarray,
    bbox_xywh: np.ndarray,
    joints_img: np.ndarray,
) -> dict:
    """One person as FrankMocap's body regressor returns it (body-demo keys and dtypes).

    pose_aa (72,) SMPL axis-angle, global orientation first, camera frame; betas (10,);
    camera_wp (3,) weak-perspective [s, tx, ty] of the 224x224 crop; bbox_xywh (4,) the
    detector's box in original-image pixels (stored int32 in ``body_bbox_list``, so give
    integers for an exact round trip); joints_img (49, 3) joints in original-image pixels.
    ``bbox_top_left`` and ``bbox_scale_ratio`` are derived from the bbox as FrankMocap does.
    """
    pose = np.asarray(pose_aa, dtype=np.float32).reshape(72)
    top_left, ratio = crop_of_bbox(bbox_xywh)
    return {
        "pred_joints_img": np.asarray(joints_img, dtype=np.float32).reshape(49, 3),
        "pred_body_pose": pose.reshape(1, 72),
        "pred_rotmat": aa_to_matrix(pose.reshape(24, 3).astype(np.float64)).astype(np.float32)[None],
        "pred_betas": np.asarray(betas, dtype=np.float32).reshape(1, 10),
        "pred_camera": np.asarray(camera_wp, dtype=np.float32).reshape(3),
        "bbox_top_left": top_left,
        "bbox_scale_ratio": float(ratio),
        BBOX_KEY: np.asarray(bbox_xywh, dtype=np.float64).reshape(4),
    }


def _placeholder_faces(smpl_type: str) -> np.ndarray:
    """Generated triangle indices with SMPL's array shape; deliberately not SMPL's topology."""
    n_faces, n_verts = N_FACES[smpl_type], N_VERTS[smpl_type]
    return (np.arange(n_faces * 3, dtype=np.int64).reshape(n_faces, 3) % n_verts).astype(np.uint32)


def _body_entry(person: dict, save_mesh: bool, placeholders: bool) -> dict:
    out: dict[str, Any] = {}
    if placeholders:
        out["img_cropped"] = np.zeros((IMG_RES, IMG_RES, 3), dtype=np.uint8)
    if save_mesh:
        out["pred_vertices_smpl"] = np.zeros((N_VERTS["smpl"], 3), dtype=np.float16)
        out["pred_vertices_img"] = np.zeros((N_VERTS["smpl"], 3), dtype=np.float16)
    for key in (
        "pred_joints_img",
        "pred_body_pose",
        "pred_rotmat",
        "pred_betas",
        "pred_camera",
        "bbox_top_left",
        "bbox_scale_ratio",
    ):
        if key in person:
            out[key] = person[key]
    if placeholders:
        out["faces"] = _placeholder_faces("smpl")
    return out


def _frank_entry(person: dict, save_mesh: bool, placeholders: bool) -> dict:
    """The dict ``integration_copy_paste`` builds; no hand was found (hand fields None/zeros)."""
    zeros3 = np.zeros((1, 3), dtype=np.float32)
    out: dict[str, Any] = {}
    if save_mesh:
        out["pred_vertices_smpl"] = np.zeros((N_VERTS["smplx"], 3), dtype=np.float16)
    if placeholders:
        out["faces"] = _placeholder_faces("smplx")
    out["bbox_scale_ratio"] = person["bbox_scale_ratio"]
    out["bbox_top_left"] = person["bbox_top_left"]
    out["pred_camera"] = person["pred_camera"]
    out["pred_body_pose"] = person["pred_body_pose"]
    out["pred_betas"] = person["pred_betas"]
    if save_mesh:
        out["pred_vertices_img"] = np.zeros((N_VERTS["smplx"], 3), dtype=np.float16)
    if "pred_joints_img" in person:
        out["pred_body_joints_img"] = person["pred_joints_img"]
    out["pred_lhand_joints_img"] = np.zeros((21, 3), dtype=np.float32)
    out["pred_rhand_joints_img"] = np.zeros((21, 3), dtype=np.float32)
    for side in ("left", "right"):
        out[f"{side}_hand_local_orient_body"] = zeros3.copy()
        out[f"{side}_hand_global_orient_body"] = zeros3.copy()
    for side in ("left", "right"):
        out[f"{side}_hand_local_orient_hand"] = None
        out[f"{side}_hand_global_orient_hand"] = None
    out["pred_left_hand_pose"] = np.zeros((1, 45), dtype=np.float32)
    out["pred_right_hand_pose"] = np.zeros((1, 45), dtype=np.float32)
    for side in ("left", "right"):
        out[f"pred_{side}_hand_betas"] = None
        out[f"{side}_hand_camera"] = None
        out[f"{side}_hand_bbox_scale_ratio"] = None
        out[f"{side}_hand_bbox_top_left"] = None
    return out


def frame_file_name(frame_index: int | str) -> str:
    """``%05d_prediction_result.pkl`` for an int (video input); a str is used as the name."""
    name = f"{frame_index:05d}" if isinstance(frame_index, (int, np.integer)) else str(frame_index)
    return f"{name}_prediction_result.pkl"


def write_frame(
    folder: str | Path,
    frame_index: int | str,
    persons: Sequence[dict | None],
    image_path: str,
    demo_type: str = "body",
    protocol: int = 4,
    save_mesh: bool = False,
    placeholders: bool = True,
    extra: dict | None = None,
) -> Path:
    """Write one frame's ``<name>_prediction_result.pkl`` (:func:`frame_data`) into ``folder`` (atomically)."""
    data = frame_data(persons, image_path, demo_type, save_mesh, placeholders, extra)
    target = Path(folder) / frame_file_name(frame_index)
    with atomic_path(target) as tmp, open(tmp, "wb") as f:
        pickle.dump(data, f, protocol=protocol)
    return target


def frame_data(
    persons: Sequence[dict | None],
    image_path: str,
    demo_type: str = "body",
    save_mesh: bool = False,
    placeholders: bool = True,
    extra: dict | None = None,
) -> OrderedDict[str, Any]:
    """What one frame's prediction file holds, unpickled.

    persons: dicts from :func:`person_from_params` (or any dict with its keys), ``None`` where
    FrankMocap's regression failed for a bbox (a zero bbox is written for it). demo_type 'body'
    writes ``BodyMocap.regress``'s keys, 'frank' the copy-paste integration's keys. The
    top-level ``OrderedDict`` has save_pred_to_pkl's keys in its order. ``image_path`` is stored
    as given (FrankMocap stores the absolute path of the frame on its machine).
    ``placeholders=False`` leaves out ``img_cropped`` and ``faces`` (about 0.3 MB a person),
    which no reader here needs; FrankMocap itself always writes them. ``extra``: more top-level
    keys (e.g. which estimator wrote the file); FrankMocap's readers ignore keys they do not know.
    """
    if demo_type not in ("body", "frank"):
        raise ValueError(f"demo_type must be 'body' or 'frank', not {demo_type!r}")
    body_bbox_list: list[np.ndarray] = []
    hand_bbox_list: list[dict[str, None] | None] = []
    pred_output_list: list[dict | None] = []
    for person in persons:
        if person is None:
            body_bbox_list.append(np.zeros(4, dtype=np.int32))
            pred_output_list.append(None)
        else:
            bbox = person.get(BBOX_KEY, np.zeros(4))
            body_bbox_list.append(np.rint(np.asarray(bbox, dtype=np.float64)).astype(np.int32))
            entry = _body_entry if demo_type == "body" else _frank_entry
            pred_output_list.append(entry(person, save_mesh, placeholders))
        hand_bbox_list.append(None if demo_type == "body" else {"left_hand": None, "right_hand": None})
    data: OrderedDict[str, Any] = OrderedDict()
    data["demo_type"] = demo_type
    data["smpl_type"] = "smpl" if demo_type == "body" else "smplx"
    data["image_path"] = str(image_path)
    data["body_bbox_list"] = body_bbox_list
    data["hand_bbox_list"] = hand_bbox_list
    data["save_mesh"] = bool(save_mesh)
    data["pred_output_list"] = pred_output_list
    data.update(extra or {})
    return data
