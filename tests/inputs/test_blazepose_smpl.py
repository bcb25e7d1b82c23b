"""BlazePose landmarks -> SMPL -> FrankMocap layout, checked by a round trip through the loader.

The landmarks are made from the synthetic sample's true SMPL joints (each BlazePose landmark at
the SMPL joint it stands for), so the estimator itself is not needed here.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from vidforecast.core import skeleton as smpl
from vidforecast.datasets.retarget import with_virtual_joints
from vidforecast.geometry.camera import (
    Intrinsics,
    crop_geometry,
    crop_ray_rotation,
    pelvis_pixel,
    pelvis_translation,
    project,
)
from vidforecast.inputs.blazepose_smpl import (
    LANDMARK_NAMES,
    LandmarkBatch,
    boxes_of,
    fit_translation,
    frankmocap_people,
    landmarks_to_smpl,
)
from vidforecast.inputs.frankmocap import load_mocap
from vidforecast.inputs.frankmocap_writer import crop_window, write_frame

ROOT = Path(__file__).resolve().parents[2]
J = {n: i for i, n in enumerate(smpl.JOINT_NAMES)}
# each BlazePose landmark at the SMPL joint it stands for (the face at the head)
AT_SMPL = {
    **{
        f"{s}_{j}": f"{s}_{j}"
        for s in ("left", "right")
        for j in ("hip", "knee", "ankle", "shoulder", "elbow", "wrist")
    },
    **{f"{s}_heel": f"{s}_ankle" for s in ("left", "right")},
    **{f"{s}_foot_index": f"{s}_foot" for s in ("left", "right")},
    **{f"{s}_{h}": f"{s}_hand" for s in ("left", "right") for h in ("pinky", "index", "thumb")},
}
EAR_HALF_WIDTH_M = 0.07


def _truth() -> tuple[np.ndarray, Intrinsics]:
    gt = np.load(ROOT / "samples" / "walk_turn" / "ground_truth.npz")
    f = float(gt["focal_px"])
    intr = Intrinsics(f, f, *map(float, gt["principal_point"]), int(gt["width"]), int(gt["height"]))
    seen = np.isfinite(gt["pelvis_cam"][:, 0, 0])
    return gt["joints_cam"][seen, 0].astype(np.float64)[::5], intr


def _landmarks_at(joints: np.ndarray) -> np.ndarray:
    """(F, 33, 3) camera-frame landmarks placed on SMPL joints (F, 24, 3)."""
    lateral = joints[:, J["left_shoulder"]] - joints[:, J["right_shoulder"]]
    lateral /= np.linalg.norm(lateral, axis=1, keepdims=True)
    out = np.repeat(joints[:, J["head"]][:, None], len(LANDMARK_NAMES), axis=1)
    for k, name in enumerate(LANDMARK_NAMES):
        if name in AT_SMPL:
            out[:, k] = joints[:, J[AT_SMPL[name]]]
    out[:, LANDMARK_NAMES.index("left_ear")] += EAR_HALF_WIDTH_M * lateral
    out[:, LANDMARK_NAMES.index("right_ear")] -= EAR_HALF_WIDTH_M * lateral
    return out


def _batch(joints: np.ndarray, intr: Intrinsics) -> LandmarkBatch:
    """What BlazePose would report for these people: pixels, and world points in the crop's axes."""
    cam = _landmarks_at(joints)
    px = project(cam, intr)
    vis = np.ones(px.shape[:2])
    centres = np.array([crop_window(b)[0] for b in boxes_of(px, vis)])
    r_ray = crop_ray_rotation(centres, intr)
    mid_hip = 0.5 * (cam[:, LANDMARK_NAMES.index("left_hip")] + cam[:, LANDMARK_NAMES.index("right_hip")])
    world = np.einsum("fji,fkj->fki", r_ray, cam - mid_hip[:, None])  # R_ray.T @ (p - mid-hip)
    return LandmarkBatch(px, vis, world)


def test_virtual_joints_are_weighted_means():
    pts = np.arange(2 * 3 * 3, dtype=float).reshape(2, 3, 3)
    ext, names = with_virtual_joints(pts, ["a", "b", "c"], np.array([[0.5, 0.5, 0.0], [0.0, 0.25, 0.75]]), ["ab", "bc"])
    assert names == ["a", "b", "c", "ab", "bc"]
    np.testing.assert_allclose(ext[:, 3], 0.5 * (pts[:, 0] + pts[:, 1]))
    np.testing.assert_allclose(ext[:, 4], 0.25 * pts[:, 1] + 0.75 * pts[:, 2])


def test_translation_fit_is_exact_for_a_perspective_image():
    rng = np.random.default_rng(0)
    intr = Intrinsics.default(960, 540)
    rel = rng.normal(scale=0.4, size=(4, 12, 3))
    t = np.array([[0.3, -0.1, 4.0], [-1.0, 0.2, 7.0], [0.0, 0.0, 2.5], [2.0, 0.5, 9.0]])
    px = project(rel + t[:, None], intr)
    np.testing.assert_allclose(fit_translation(rel, px, np.ones((4, 12)), intr), t, atol=1e-6)


def test_landmarks_give_the_skeleton_and_translation_back():
    joints, intr = _truth()
    people = landmarks_to_smpl(_batch(joints, intr), intr)
    rel = people.joints_cam_m - people.pelvis_m[:, None]
    err_mm = 1000 * np.linalg.norm(rel - (joints - joints[:, :1]), axis=-1).mean()
    pelvis_mm = 1000 * np.median(np.linalg.norm(people.pelvis_m - joints[:, 0], axis=1))
    # the trunk is approximate (BlazePose has no pelvis, chest or neck landmark); limbs are exact
    assert err_mm < 25
    assert pelvis_mm < 25


def test_the_frankmocap_layout_reads_back_to_the_same_translation(tmp_path):
    joints, intr = _truth()
    people = landmarks_to_smpl(_batch(joints, intr), intr)
    persons = frankmocap_people(people, intr)
    back = []
    for d in persons:
        det = SimpleNamespace(
            camera_wp=d["pred_camera"].astype(float),
            bbox_top_left=d["bbox_top_left"].astype(float),
            bbox_scale_ratio=d["bbox_scale_ratio"],
            joints_img=d["pred_joints_img"].astype(float),
        )
        centre, side = crop_geometry(det)
        back.append(pelvis_translation(det.camera_wp, centre, side, pelvis_pixel(det), intr))
    # the weak-perspective camera is an approximation of the perspective image: centimetres at metres away
    depth_rel = np.abs(np.array(back)[:, 2] - people.pelvis_m[:, 2]) / people.pelvis_m[:, 2]
    assert np.median(depth_rel) < 0.02
    for k, person in enumerate(persons[:3]):
        write_frame(tmp_path, k, [person], image_path="x.png", placeholders=False, extra={"estimator": {"name": "t"}})
    mocap = load_mocap(tmp_path, 3)
    assert sorted(mocap.frames) == [0, 1, 2]
    np.testing.assert_allclose(mocap.frames[0][0].pose_aa, people.pose_crop_aa[0], atol=1e-6)


@pytest.mark.parametrize("hidden", [0, 5])
def test_boxes_cover_the_visible_landmarks(hidden):
    px = np.zeros((1, 33, 2))
    px[0, :, 0] = np.linspace(100, 200, 33)
    px[0, :, 1] = np.linspace(50, 450, 33)
    vis = np.ones((1, 33))
    vis[0, :hidden] = 0.0
    x, y, w, h = boxes_of(px, vis)[0]
    assert x <= px[0, hidden:, 0].min() and x + w >= 200 and y + h >= 450
    assert y > px[0, 0, 1] if hidden else y < 50
