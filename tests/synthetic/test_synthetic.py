"""vidforecast.synthetic: camera helpers, the writer's weak-perspective fit, motion splicing, short generated clips.

Everything here is generated (no ../shared data): clips are driven by synthetic.generated_walk.
"""

import pickle

import numpy as np
import pytest

from vidforecast import synthetic as syn
from vidforecast.core.rotations import aa_to_matrix
from vidforecast.core.skeleton import REST_JOINTS_M
from vidforecast.datasets.convert import resample_motion
from vidforecast.geometry.camera import (
    SMPL_PELVIS_REST_M,
    SMPL_TO_JOINTS49,
    Intrinsics,
    crop_geometry,
    crop_ray_rotation,
    pelvis_pixel,
    pelvis_translation,
    weak_project,
    weak_to_perspective,
)
from vidforecast.geometry.canonical import heading_of
from vidforecast.inputs.frankmocap import load_mocap
from vidforecast.inputs.frankmocap_writer import fit_weak_perspective
from vidforecast.inputs.mocap_places import find_mocap_dir
from vidforecast.outputs import render

GL_OK, GL_REASON = render.renderer_available()
needs_gl = pytest.mark.skipif(not GL_OK, reason=f"offscreen OpenGL (OSMesa) is not available: {GL_REASON}")


def angle_deg(a, b):
    return float(np.degrees(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1.0, 1.0))))


# ---------------------------------------------------------------------------------------------
# camera and the weak-perspective fit


def test_fit_weak_perspective_recovers_an_exact_weak_projection():
    rng = np.random.default_rng(3)
    X = rng.normal(0.0, 0.4, (24, 3))
    for cam in ([0.93, 0.05, -0.12], [1.4, -0.3, 0.2]):
        c, b = np.array([412.0, 233.5]), 317.0
        u = weak_project(X, np.array(cam), c, b)
        np.testing.assert_allclose(fit_weak_perspective(X, u, c, b), cam, rtol=0, atol=1e-12)


def test_fit_weak_perspective_ignores_non_finite_joints_and_refuses_too_few():
    rng = np.random.default_rng(4)
    X = rng.normal(0.0, 0.4, (24, 3))
    c, b, cam = np.array([100.0, 80.0]), 150.0, np.array([1.1, 0.02, 0.04])
    u = weak_project(X, cam, c, b)
    X[3] = np.nan
    u[7] = np.inf
    np.testing.assert_allclose(fit_weak_perspective(X, u, c, b), cam, atol=1e-12)
    with pytest.raises(ValueError):
        fit_weak_perspective(X[:1], u[:1], c, b)
    with pytest.raises(ValueError):
        fit_weak_perspective(X, u[:, :1], c, b)


def test_fit_of_a_perspective_image_gives_the_bodys_depth():
    cam = syn.SceneCamera(960, 540)
    intr = cam.intrinsics
    pelvis = np.array([0.6, 0.1, 5.0])
    joints = REST_JOINTS_M * [1.0, -1.0, -1.0] + pelvis  # upright in camera axes (y down)
    px = cam.project(joints)
    c, b = np.array([560.0, 300.0]), 400.0
    wp = fit_weak_perspective(joints - joints[0] + SMPL_PELVIS_REST_M, px, c, b)
    depth = weak_to_perspective(wp, c, b, intr)[2] + SMPL_PELVIS_REST_M[2]
    assert depth == pytest.approx(5.0, abs=0.06)
    # the pelvis's own weak image is within a pixel of its perspective image
    assert np.abs(weak_project(SMPL_PELVIS_REST_M[None], wp, c, b)[0] - px[0]).max() < 1.0


def test_scene_camera_convention():
    cam = syn.SceneCamera(640, 360, position_m=(0.5, 1.2, 0.0))
    assert cam.f == pytest.approx(np.hypot(640, 360))
    np.testing.assert_allclose(cam.world_to_camera([0.5, 1.2, -5.0]), [0.0, 0.0, 5.0])  # straight ahead
    np.testing.assert_allclose(cam.world_to_camera([1.5, 2.2, -5.0]), [1.0, -1.0, 5.0])  # right and up
    np.testing.assert_allclose(cam.project(np.array([0.0, 0.0, 5.0])), [320.0, 180.0])
    # a body facing world +z (towards this camera) faces camera -z, its up is camera -y
    r = cam.rotation_to_camera(np.eye(3))
    np.testing.assert_allclose(r @ [0, 0, 1], [0, 0, -1])
    np.testing.assert_allclose(r @ [0, 1, 0], [0, -1, 0])


# ---------------------------------------------------------------------------------------------
# motions


def test_local_motion_round_trip_and_replacement():
    walk = syn.generated_walk(60, fps=30.0, start_xz=(1.0, -3.0), heading_rad=0.4)
    back = syn.LocalMotion.of(walk).to_motion(start_xz=(1.0, -3.0), start_heading=0.4)
    np.testing.assert_allclose(back.translation_m, walk.translation_m, atol=1e-5)
    np.testing.assert_allclose(
        aa_to_matrix(back.pose_aa.reshape(-1, 24, 3).astype(float)),
        aa_to_matrix(walk.pose_aa.reshape(-1, 24, 3).astype(float)),
        atol=1e-5,
    )
    # placed elsewhere, facing another way: same speed, new start and direction
    moved = syn.place_motion(walk, (-2.0, -6.0), np.pi / 2)
    np.testing.assert_allclose(moved.translation_m[0, [0, 2]], [-2.0, -6.0], atol=1e-6)
    travel = moved.translation_m[-1] - moved.translation_m[0]
    assert travel[0] == pytest.approx(1.2 * 59 / 30, rel=1e-4) and abs(travel[2]) < 1e-4
    assert heading_of(aa_to_matrix(moved.pose_aa[0, :3].astype(float))) == pytest.approx(np.pi / 2, abs=1e-5)


def test_splice_is_continuous_and_picks_a_matching_phase():
    a = syn.LocalMotion.of(syn.generated_walk(80, stride_hz=1.0))
    b = syn.LocalMotion.of(syn.generated_walk(80, stride_hz=1.0))
    out, i, j = syn.splice(a, b, 6, (40, 70), (0, 30))
    assert len(out) == i + 6 + len(b) - (j + 6)
    assert (i - j) % 30 == 0  # the same gait phase (30 frames a stride): a seamless cut
    m = out.to_motion()
    steps = np.linalg.norm(np.diff(m.translation_m, axis=0), axis=1)
    assert steps.max() < 1.5 * 1.2 / 30
    with pytest.raises(ValueError):
        syn.splice(a, b, 6, (78, 80), (0, 10))


def test_resample_motion_changes_the_frame_rate():
    walk = syn.generated_walk(26, fps=25.0)
    m30 = resample_motion(walk, 30.0)
    assert m30.fps == 30.0 and m30.n_frames == 31
    np.testing.assert_allclose(m30.translation_m[-1], walk.translation_m[-1], atol=1e-5)


# ---------------------------------------------------------------------------------------------
# predictions


def walker(n=34, fps=25.0, speed_m_s=1.0, **kw):
    """A short walk that stays well inside a 320x240 frame from the default camera."""
    kw.setdefault("start_xz", (-0.7, -6.0))
    return syn.generated_walk(n, fps=fps, speed_m_s=speed_m_s, **kw)


def detections_with_truth(mocap, gt):
    """(frame, person, Detection) for every detection, matched through ground_truth's det_index."""
    out = []
    for i, dets in mocap.frames.items():
        order = [p for p in np.argsort(gt["det_index"][i]) if gt["det_index"][i, p] >= 0 and gt["detected"][i, p]]
        assert len(order) == len(dets)
        out += [(i, int(p), d) for p, d in zip(order, dets)]
    return out


def test_exact_predictions_give_back_the_truth(tmp_path):
    res = syn.make_clip(
        None, tmp_path / "clip" / "mocap", [walker()], 30.0, (320, 240), seed=1, noise=syn.EstimatorNoise.none()
    )
    assert res.n_frames == 40 and res.n_files == 40
    gt = np.load(tmp_path / "clip" / "ground_truth.npz")
    mocap = load_mocap(tmp_path / "clip" / "mocap", 40)
    intr = Intrinsics.default(320, 240)
    assert float(gt["focal_px"]) == pytest.approx(intr.fx)
    for i, p, det in detections_with_truth(mocap, gt):
        c, b = crop_geometry(det)
        est = pelvis_translation(det.camera_wp, c, b, pelvis_pixel(det), intr)
        true = gt["pelvis_cam"][i, p]
        np.testing.assert_allclose(est[:2], true[:2], atol=0.01)
        assert est[2] - true[2] == pytest.approx(SMPL_PELVIS_REST_M[2], abs=0.03)  # the J0_z bias, see the docstring
        r = crop_ray_rotation(c, intr) @ aa_to_matrix(det.pose_aa[:3].astype(float))
        assert angle_deg(r, aa_to_matrix(gt["pose_cam"][i, p, :3].astype(float))) < 0.05
        joints = gt["joints_cam"][i, p]
        px = intr.fx * joints[:, :2] / joints[:, 2:] + [intr.cx, intr.cy]
        for smpl_j, k in SMPL_TO_JOINTS49.items():
            np.testing.assert_allclose(det.joints_img[k, :2], px[smpl_j], atol=1e-3)
        assert np.all(det.joints_img[:, 2] == 0)
        assert np.allclose(det.betas, 0)


def test_noisy_predictions_are_reproducible_and_noisy_by_the_stated_amounts(tmp_path):
    motions = [walker(60, fps=30.0)]
    kw = {"noise": syn.EstimatorNoise(drop_prob=0.0), "image_root": "/frames"}
    syn.make_clip(None, tmp_path / "a" / "mocap", motions, 30.0, (320, 240), seed=7, **kw)
    syn.make_clip(None, tmp_path / "b" / "mocap", motions, 30.0, (320, 240), seed=7, **kw)
    syn.make_clip(None, tmp_path / "c" / "mocap", motions, 30.0, (320, 240), seed=8, **kw)
    name = "00050_prediction_result.pkl"
    read = lambda d: (tmp_path / d / "mocap" / name).read_bytes()  # noqa: E731
    assert read("a") == read("b") and read("a") != read("c")
    gt = np.load(tmp_path / "a" / "ground_truth.npz")
    mocap = load_mocap(tmp_path / "a" / "mocap")
    intr = Intrinsics.default(320, 240)
    angles, depth_rel = [], []
    for i, p, det in detections_with_truth(mocap, gt):
        c, b = crop_geometry(det)
        r = crop_ray_rotation(c, intr) @ aa_to_matrix(det.pose_aa[:3].astype(float))
        angles.append(angle_deg(r, aa_to_matrix(gt["pose_cam"][i, p, :3].astype(float))))
        z = pelvis_translation(det.camera_wp, c, b, pelvis_pixel(det), intr)[2]
        depth_rel.append(z / gt["pelvis_cam"][i, p, 2] - 1)
    # 0.04 rad per axis: rotations of 0.04 * sqrt(8 / pi) rad = 3.7 degrees on average
    assert 2.0 < np.mean(angles) < 6.5
    assert 0.01 < np.std(depth_rel) < 0.06


def test_gaps_none_entries_hidden_people_and_ordering(tmp_path):
    near = walker(40, fps=30.0, speed_m_s=0.0, start_xz=(0.0, -4.5))  # stepping on the spot
    far = walker(40, fps=30.0, speed_m_s=0.0, start_xz=(0.0, -7.0))  # right behind the near one: hidden
    side = walker(40, fps=30.0, start_xz=(-2.2, -8.0))  # farther, to the left: seen, smaller
    res = syn.make_clip(
        None,
        tmp_path / "clip" / "mocap",
        [near, far, side],
        30.0,
        (320, 240),
        seed=2,
        no_detection_frames=[5, 6],
        none_entry_frames={20: 0},
        noise=syn.EstimatorNoise(drop_prob=0.0),
    )
    mocap = load_mocap(tmp_path / "clip" / "mocap", 40)
    assert sorted(set(range(40)) - set(mocap.frames)) == [5, 6]
    gt = np.load(tmp_path / "clip" / "ground_truth.npz")
    assert not gt["detected"][:, 1].any() and res.reasons["hidden"] == 40
    assert gt["none_entry"][20, 0] and not gt["detected"][20, 0]
    with open(tmp_path / "clip" / "mocap" / "00020_prediction_result.pkl", "rb") as f:
        raw = pickle.load(f)
    assert raw["pred_output_list"][gt["det_index"][20, 0]] is None
    assert len(mocap.frames[20]) == 1
    for i, dets in mocap.frames.items():
        areas = [d.bbox_xywh[2] * d.bbox_xywh[3] for d in dets]
        assert areas == sorted(areas, reverse=True)  # FrankMocap's order: largest first
        if i != 20:
            assert gt["det_index"][i, 0] == 0 and gt["det_index"][i, 2] == 1


def test_bbox_covers_the_projected_joints(tmp_path):
    syn.make_clip(None, tmp_path / "clip" / "mocap", [walker()], 30.0, (320, 240), seed=5)
    gt = np.load(tmp_path / "clip" / "ground_truth.npz")
    mocap = load_mocap(tmp_path / "clip" / "mocap", 40)
    intr = Intrinsics.default(320, 240)
    n = 0
    for i, p, det in detections_with_truth(mocap, gt):
        joints = gt["joints_cam"][i, p]
        px = intr.fx * joints[:, :2] / joints[:, 2:] + [intr.cx, intr.cy]
        x, y, w, h = det.bbox_xywh
        assert np.all((px[:, 0] >= x) & (px[:, 0] <= x + w) & (px[:, 1] >= y) & (px[:, 1] <= y + h))
        # and is not much larger than the body: a detector's box, not the crop
        assert w < np.ptp(px[:, 0]) + 0.3 * intr.fx / joints[0, 2] and h < 1.3 * np.ptp(px[:, 1])
        # the crop is FrankMocap's: 1.2 times the longer side
        assert crop_geometry(det)[1] == pytest.approx(1.2 * max(w, h), abs=1.01)
        n += 1
    assert n >= 35  # 2% random misses at most take a few


# ---------------------------------------------------------------------------------------------
# the video


@pytest.mark.slow
@needs_gl
def test_short_generated_clip(tmp_path):
    from vidforecast.core.video import probe, read_frames

    video = tmp_path / "clip.mp4"
    res = syn.make_clip(
        video, tmp_path / "clip" / "mocap", [walker()], 30.0, (320, 240), seed=0, no_detection_frames=[10, 11]
    )
    assert res.n_frames == 40  # 34 frames at 25 fps resampled to 30 fps
    info = probe(video)
    assert (info.width, info.height, info.fps) == (320, 240, 30.0)
    frames = list(read_frames(video))
    assert len(frames) == 40
    folder = find_mocap_dir(video)  # the layout `vidforecast run` finds unaided
    assert folder == tmp_path / "clip" / "mocap"
    mocap = load_mocap(folder, len(frames))
    assert 10 not in mocap.frames and 11 not in mocap.frames and len(mocap.frames) >= 35
    # the mannequin is drawn where the person is: the box differs from the empty scene
    bg = syn.background(syn.SceneCamera(320, 240)).astype(float)
    for i, dets in list(mocap.frames.items())[::10]:
        x, y, w, h = dets[0].bbox_xywh.astype(int)
        inside = np.abs(frames[i][y : y + h, x : x + w].astype(float) - bg[y : y + h, x : x + w]).mean()
        outside = np.abs(frames[i][:, -40:].astype(float) - bg[:, -40:]).mean()  # nobody there
        assert inside > 8.0 > outside
