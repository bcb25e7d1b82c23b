"""Camera geometry against a synthetic perspective scene with known pelvis positions.

The scene generator here (``synth_detection``) is also used by test_tracking and test_trajectory.
It does what FrankMocap does, with the geometry known: SMPL joints (mean shape, FK) are placed
at a known camera-frame pelvis position and projected with a pinhole camera; the detector's bbox
is the joints' box padded for head and feet; the crop is FrankMocap's; the regressor's global
orientation is the crop-relative one (the camera-frame one with the crop ray rotation taken
out); its weak-perspective camera is the least-squares fit of
``u = c + (b/2) (s X[:2] + t)`` to the perspective image of the joints, with X the body-space
joints (pelvis at the SMPL mean-shape J0, as in SMPL's model space).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.camera import INTR, synth_detection, upright_pose

from vidforecast.core.rotations import aa_to_matrix, matrix_to_aa
from vidforecast.core.skeleton import forward_kinematics_np
from vidforecast.geometry import camera as cm
from vidforecast.inputs.frankmocap import Detection, load_mocap
from vidforecast.inputs.frankmocap_writer import write_frame


def recover(det: Detection, intr: cm.Intrinsics = INTR) -> tuple[np.ndarray, np.ndarray]:
    """(pelvis (3,), camera-frame joints (24,3)) recovered from one detection."""
    c, b = cm.crop_geometry(det)
    pelvis = cm.pelvis_translation(det.camera_wp, c, b, cm.pelvis_pixel(det), intr)
    pose = det.pose_aa.astype(np.float64).copy()
    pose[:3] = matrix_to_aa(cm.crop_ray_rotation(c, intr) @ aa_to_matrix(pose[:3]))
    return pelvis, forward_kinematics_np(pose) + pelvis


SCENE = [  # (pelvis camera frame m, yaw rad)
    ((0.0, 0.0, 3.0), 0.0),
    ((0.0, 0.0, 3.0), 1.2),
    ((1.0, 0.3, 3.5), 0.0),
    ((1.0, 0.3, 3.5), -1.2),
    ((-1.5, 0.4, 4.0), 0.5),
    ((-1.5, 0.4, 4.0), 2.5),
    ((2.5, -0.2, 6.0), 0.0),
    ((2.5, -0.2, 6.0), 1.2),
    ((-0.8, 0.5, 3.0), 3.0),
    ((0.6, 0.2, 5.0), 1.2),
]


def scene_errors() -> list[dict]:
    rng = np.random.default_rng(7)
    out = []
    for pelvis, yaw in SCENE:
        det, info = synth_detection(upright_pose(yaw, rng), np.array(pelvis))
        rec, joints = recover(det)
        out.append(
            {
                "depth_rel": (rec[2] - pelvis[2]) / pelvis[2],
                "lateral_m": float(np.linalg.norm(rec[:2] - np.array(pelvis[:2]))),
                "reproj_px": cm.reprojection_error_px(joints, det.joints_img, INTR),
                "reproj_true_px": cm.reprojection_error_px(info["joints_cam"], det.joints_img, INTR),
                "crop_side": cm.crop_geometry(det)[1],
                "joints_err_m": float(np.linalg.norm(joints - info["joints_cam"], axis=1).mean()),
            }
        )
    return out


def test_intrinsics_default():
    intr = cm.Intrinsics.default(1920, 1080)
    assert intr.fx == intr.fy == pytest.approx(np.hypot(1920, 1080))
    assert (intr.cx, intr.cy) == (960.0, 540.0)
    assert cm.Intrinsics.default(640, 480, focal_px=500.0).fx == 500.0
    with pytest.raises(ValueError):
        cm.Intrinsics.default(0, 480)
    np.testing.assert_allclose(intr.matrix[:2, 2], [960, 540])


def test_weak_to_perspective_matches_format_doc():
    """The doc's formulas (principal point at W/2, H/2), vectorised."""
    intr = cm.Intrinsics.default(1280, 720, focal_px=1000.0)
    rng = np.random.default_rng(1)
    cam = np.c_[rng.uniform(0.5, 1.2, 5), rng.uniform(-0.2, 0.2, (5, 2))]
    c = rng.uniform(100, 600, (5, 2))
    b = rng.uniform(200, 500, 5)
    t = cm.weak_to_perspective(cam, c, b, intr)
    s = cam[:, 0]
    np.testing.assert_allclose(t[:, 2], 2 * 1000 / (s * b))
    np.testing.assert_allclose(t[:, 0], cam[:, 1] / s + 2 * (c[:, 0] - 640) / (s * b))
    np.testing.assert_allclose(t[:, 1], cam[:, 2] / s + 2 * (c[:, 1] - 360) / (s * b))
    # the origin projects where the weak camera maps X = 0
    np.testing.assert_allclose(cm.project(t, intr), c + 0.5 * b[:, None] * cam[:, 1:], atol=1e-9)


def test_project_and_crop_geometry():
    intr = cm.Intrinsics.default(640, 480, focal_px=500.0)
    np.testing.assert_allclose(
        cm.project(np.array([[0.0, 0.0, 2.0], [1.0, -0.5, 2.0]]), intr), [[320, 240], [570, 115]]
    )
    det, _ = synth_detection(upright_pose(), np.array([0.2, 0.1, 4.0]))
    c, b = cm.crop_geometry(det)
    assert b == pytest.approx(224 / det.bbox_scale_ratio)
    np.testing.assert_allclose(c, det.bbox_top_left + b / 2)


def test_crop_ray_rotation():
    intr = cm.Intrinsics.default(1920, 1080)
    np.testing.assert_allclose(cm.crop_ray_rotation(np.array([960.0, 540.0]), intr), np.eye(3), atol=1e-12)
    px = np.array([[1700.0, 200.0], [100.0, 900.0]])
    R = cm.crop_ray_rotation(px, intr)
    assert R.shape == (2, 3, 3)
    np.testing.assert_allclose(R @ np.transpose(R, (0, 2, 1)), np.broadcast_to(np.eye(3), (2, 3, 3)), atol=1e-12)
    ray = R[:, :, 2] * 3.0
    np.testing.assert_allclose(cm.project(ray, intr), px, atol=1e-9)


def test_translation_recovery_on_synthetic_scene():
    errs = scene_errors()
    depth = np.array([e["depth_rel"] for e in errs])
    lateral = np.array([e["lateral_m"] for e in errs])
    assert np.abs(depth).max() < 0.03, depth
    assert lateral.max() < 0.03, lateral
    assert np.mean([e["joints_err_m"] for e in errs]) < 0.06


def test_reprojection_error_on_synthetic_scene():
    errs = scene_errors()
    for e in errs:
        # the weak-perspective image differs from the perspective one by about 1% of the crop
        assert e["reproj_px"] < 0.015 * e["crop_side"], e
    det, info = synth_detection(upright_pose(), np.array([0.0, 0.0, 4.0]))
    _, joints = recover(det)
    assert cm.reprojection_error_px(joints, det.joints_img, INTR) < 10.0
    assert cm.reprojection_error_px(joints + [0.1, 0, 0], det.joints_img, INTR) > 40.0


def test_pelvis_is_not_the_model_origin():
    """The weak camera locates SMPL's origin; the pelvis sits J0 (22 cm) away from it."""
    pelvis = np.array([0.5, 0.2, 4.0])
    det, _ = synth_detection(upright_pose(), pelvis)
    c, b = cm.crop_geometry(det)
    origin = cm.weak_to_perspective(det.camera_wp, c, b, INTR)
    assert np.linalg.norm(origin[:2] - pelvis[:2]) > 0.18
    rec = cm.pelvis_translation(det.camera_wp, c, b, cm.pelvis_pixel(det), INTR)
    assert np.linalg.norm(rec - pelvis) < 0.05
    # without joints_img the mean-shape J0 predicts the pelvis pixel
    no_joints = Detection(**{**det.__dict__, "joints_img": None})
    np.testing.assert_allclose(cm.pelvis_pixel(no_joints), det.joints_img[8, :2], atol=0.5)


def test_through_the_pickle(tmp_path):
    det, info = synth_detection(upright_pose(0.7), np.array([-1.0, 0.3, 4.5]))
    write_frame(tmp_path, 0, [info["person"]], "/frames/00000.jpg")
    loaded = load_mocap(tmp_path).frames[0][0]
    rec, _ = recover(loaded)
    np.testing.assert_allclose(rec, recover(det)[0], atol=1e-3)
    np.testing.assert_allclose(rec, [-1.0, 0.3, 4.5], rtol=0.03, atol=0.03)


def test_smooth_scale():
    rng = np.random.default_rng(0)
    t = np.arange(100) / 25.0
    depth = 3.0 + 0.5 * t  # walking away at 0.5 m/s
    s_true = 1.0 / depth
    s = s_true * (1 + rng.normal(0, 0.03, t.size))
    s[40] *= 1.8  # a one-frame outlier
    s[60] = np.nan  # invalid
    out = cm.smooth_scale(s, t, window_s=0.3)
    assert out.shape == s.shape and np.isfinite(out).all()
    raw_err = np.abs(1 / s[np.isfinite(s)] - depth[np.isfinite(s)]).mean()
    err = np.abs(1 / out - depth)
    assert err[5:-5].mean() < 0.5 * raw_err
    assert abs(1 / s[40] - depth[40]) > 1.5 and err[40] < 0.25  # the outlier is gone
    # a clean linear depth passes unchanged, ends and gaps in the sampling included
    keep = np.r_[0:30, 38:100]
    clean = cm.smooth_scale(s_true[keep], t[keep], 0.3)
    np.testing.assert_allclose(1 / clean, depth[keep], rtol=1e-9)
    assert np.isnan(cm.smooth_scale(np.array([np.nan, -1.0]), np.array([0.0, 0.04]))).all()


def _past_only(s: np.ndarray, t: np.ndarray, window_s: float, slope_t: float) -> np.ndarray:
    """Each sample's depth as the stream engine reads it: the samples up to it, the last one's value."""
    return np.array(
        [
            1
            / cm.smooth_scale(
                s[max(0, i - 40) : i + 1], t[max(0, i - 40) : i + 1], window_s, only_last=True, slope_t=slope_t
            )[-1]
            for i in range(10, len(t))
        ]
    )


def test_a_past_only_lines_slope_within_noise_is_shrunk_and_a_clear_one_kept():
    rng = np.random.default_rng(1)
    t = np.arange(120) / 7.2  # the CC BY clip's frame rate
    noise = 1 + rng.normal(0, 0.03, t.size)
    still = _past_only((1 / 4.0) * noise, t, 3.2, 0.0), _past_only((1 / 4.0) * noise, t, 3.2, 2.0)
    # a still person: the plain line read at its end wobbles with each new sample; shrunk, much less
    assert np.abs(still[1] - 4.0).mean() < 0.7 * np.abs(still[0] - 4.0).mean()
    assert np.median(np.abs(np.diff(still[1]))) < 0.7 * np.median(np.abs(np.diff(still[0])))
    # walking away at 1 m/s from 2 m: the slope is clear and kept, so the depth does not trail behind
    t = t[:45]
    depth = 2.0 + 1.0 * t
    walking = _past_only((1 / depth) * noise[:45], t, 3.2, 2.0)
    assert np.abs(walking - depth[10:]).mean() < 0.2
    assert abs(np.mean(walking - depth[10:])) < 0.15  # the mean of the last 1.6 s would trail by 0.76 m
    # a clean line is kept whole
    clean = 1 / cm.smooth_scale(1 / depth[:30], t[:30], 3.2, only_last=True, slope_t=2.0)[-1]
    assert clean == pytest.approx(depth[29], rel=1e-9)


def test_two_samples_keep_their_line_and_a_third_is_judged():
    s, t = np.array([1.0, 1.1]), np.array([0.0, 0.04])
    # two samples have no spread to judge a slope by: read at the newer, as the plain line does
    assert cm.smooth_scale(s, t, 3.2, only_last=True, slope_t=2.0)[-1] == pytest.approx(1.1)
    s3, t3 = np.array([1.0, 1.05, 0.98]), np.array([0.0, 0.04, 0.08])  # no clear trend in three: shrunk
    held = 1 / np.mean(1 / s3)  # what no slope at all would read (1/s is what is smoothed)
    plain = cm.smooth_scale(s3, t3, 3.2, only_last=True)[-1]
    shrunk = cm.smooth_scale(s3, t3, 3.2, only_last=True, slope_t=2.0)[-1]
    assert abs(shrunk - held) < 0.2 * abs(plain - held)
