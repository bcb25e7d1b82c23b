"""Tracks -> camera-frame trajectories -> y-up world -> 25 fps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers.camera import INTR, R_CW, synth_detection, upright_pose
from helpers.trajectory import walking_track
from scipy.spatial.transform import Rotation

from vidforecast.core.rotations import aa_to_matrix, matrix_to_aa
from vidforecast.core.skeleton import forward_kinematics_np
from vidforecast.geometry.trajectory import (
    Resampled,
    Trajectory,
    camera_to_world,
    resample_to,
    trajectory_of,
    world_to_camera,
)
from vidforecast.inputs.frankmocap import Detection, MocapFrames
from vidforecast.tracking.tracker import Track, track


def angle_between(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    return np.linalg.norm(matrix_to_aa(np.swapaxes(r1, -1, -2) @ r2), axis=-1)


def test_camera_world_round_trip():
    rng = np.random.default_rng(0)
    pose = Rotation.random(10, random_state=1).as_rotvec()
    pose = np.c_[pose, rng.normal(0, 0.3, (10, 69))]
    trans = rng.normal(0, 2, (10, 3))
    pw, tw = camera_to_world(pose, trans)
    np.testing.assert_array_equal(pw[:, 3:], pose[:, 3:])
    np.testing.assert_allclose(tw, trans * [1, -1, -1])
    pc, tc = world_to_camera(pw, tw)
    np.testing.assert_allclose(tc, trans, atol=1e-12)
    np.testing.assert_allclose(angle_between(aa_to_matrix(pc[:, :3]), aa_to_matrix(pose[:, :3])), 0, atol=1e-9)
    np.testing.assert_allclose(pc[:, 3:], pose[:, 3:])
    with pytest.raises(ValueError):
        camera_to_world(pose[:, :69], trans)


def test_upright_person_comes_out_upright():
    # FrankMocap's orientation for an upright person facing the camera: 180 degrees about x
    pose_cam = np.zeros(72)
    pose_cam[0] = np.pi
    np.testing.assert_allclose(aa_to_matrix(pose_cam[:3]), R_CW, atol=1e-12)
    pw, tw = camera_to_world(pose_cam, np.array([0.3, 0.2, 4.0]))
    np.testing.assert_allclose(aa_to_matrix(pw[:3]), np.eye(3), atol=1e-12)
    joints = forward_kinematics_np(pw, tw)
    up = joints[15] - joints[0]  # pelvis -> head
    assert up[1] > 0.5 and abs(up[0]) < 0.05 and abs(up[2]) < 0.1
    np.testing.assert_allclose(tw, [0.3, -0.2, -4.0])  # in front of the camera, which looks along -z
    facing = aa_to_matrix(pw[:3]) @ [0.0, 0.0, 1.0]  # SMPL faces +z at identity
    assert facing @ (-tw / np.linalg.norm(tw)) > 0.99  # ... toward the camera at the origin
    # a person turned by yaw about the vertical stays upright
    for yaw in (0.5, 2.0, -2.8):
        pw, _ = camera_to_world(upright_pose(yaw, None), np.zeros(3))
        joints = forward_kinematics_np(pw)
        up = joints[15] - joints[0]
        assert up[1] > 0.5 and np.hypot(up[0], up[2]) < 0.1


def test_trajectory_of_recovers_the_walk():
    tr, truth = walking_track()
    traj = trajectory_of(tr, 25.0, INTR, focal_known=True)
    assert isinstance(traj, Trajectory) and traj.track_id == 4 and len(traj) == 50
    np.testing.assert_allclose(traj.times_s, truth["times"])
    assert traj.pose_aa.shape == (50, 72) and traj.translation_m.shape == (50, 3) and traj.betas.shape == (50, 10)
    err = traj.translation_m - truth["pelvis"]
    assert np.abs(err[:, 2] / truth["pelvis"][:, 2]).max() < 0.03
    assert np.linalg.norm(err[:, :2], axis=1).max() < 0.04
    # the crop-ray correction gives back the camera-frame orientation
    assert angle_between(aa_to_matrix(traj.pose_aa[:, :3]), truth["rot"]).max() < 1e-3
    without = np.array([d.pose_aa[:3] for d in tr.detections], dtype=np.float64)
    assert angle_between(aa_to_matrix(without), truth["rot"]).mean() > 0.05
    # in the world the walker is upright and heads toward +x and +z (toward the camera)
    pw, tw = camera_to_world(traj.pose_aa, traj.translation_m)
    joints = forward_kinematics_np(pw, tw)
    up = joints[:, 15] - joints[:, 0]
    assert (up[:, 1] > 0.5).all()
    step = tw[-1] - tw[0]
    assert step[0] > 1.5 and step[2] > 1.2 and abs(step[1]) < 0.05


def test_depth_smoothing():
    tr, truth = walking_track()
    rng = np.random.default_rng(11)
    noisy = []
    for d in tr.detections:  # 4 % jitter in the regressor's scale
        cam = d.camera_wp.copy()
        cam[0] *= 1 + rng.normal(0, 0.04)
        noisy.append(Detection(**{**d.__dict__, "camera_wp": cam}))
    tr = Track(tr.id, tr.frames, noisy)
    raw = trajectory_of(tr, 25.0, INTR, focal_known=False, smooth_window_s=0.0)
    smooth = trajectory_of(tr, 25.0, INTR, focal_known=False)
    assert not smooth.focal_known
    e_raw = np.abs(raw.translation_m[:, 2] - truth["pelvis"][:, 2])[5:-5].mean()
    e_smooth = np.abs(smooth.translation_m[:, 2] - truth["pelvis"][:, 2])[5:-5].mean()
    assert e_smooth < 0.6 * e_raw


def geodesic_path(t: np.ndarray, seed: int = 0) -> np.ndarray:
    """(T, 72): every joint turns at a constant angular velocity (slerp is exact on it)."""
    r0 = Rotation.random(24, random_state=seed)
    omega = np.random.default_rng(seed).normal(0, 1.5, (24, 3))
    out = np.empty((t.size, 72))
    for j in range(24):
        out[:, 3 * j : 3 * j + 3] = (Rotation.from_rotvec(t[:, None] * omega[j]) * r0[j]).as_rotvec()
    return out


@pytest.mark.parametrize("fps_in", [30.0, 24.0])
def test_resample_exact_on_geodesics(fps_in):
    t = np.arange(int(2 * fps_in) + 1) / fps_in + 0.1  # 2 s starting at 0.1 s
    pose = geodesic_path(t)
    trans = np.c_[1 + 0.5 * t, -0.2 * t, 4 - t]
    res = resample_to(pose, trans, t, 25.0, max_gap_s=0.4)
    assert isinstance(res, Resampled) and res.fps == 25.0
    np.testing.assert_allclose(res.times_s, np.arange(3, 53) / 25.0)  # 0.12 .. 2.08
    np.testing.assert_allclose(np.diff(res.times_s), 0.04)
    want = geodesic_path(res.times_s)
    got_r = Rotation.from_rotvec(res.pose_aa.reshape(-1, 3))
    want_r = Rotation.from_rotvec(want.reshape(-1, 3))
    assert (got_r.inv() * want_r).magnitude().max() < 1e-9
    np.testing.assert_allclose(
        res.translation_m, np.c_[1 + 0.5 * res.times_s, -0.2 * res.times_s, 4 - res.times_s], atol=1e-12
    )
    assert res.observed.all()


def test_resample_marks_gaps():
    fps = 30.0
    frames = np.r_[0:30, 48:60, 66:90]  # a 0.6 s gap (18 frames) and a 0.2 s one
    t = frames / fps
    res = resample_to(geodesic_path(t), np.c_[t, t, t], t, 25.0, max_gap_s=0.4)
    inside_long = (res.times_s > t[29] + 1e-9) & (res.times_s < t[30] - 1e-9)
    assert inside_long.sum() == 15  # 1.00 .. 1.56 s
    assert not res.observed[inside_long].any()
    assert res.observed[~inside_long].all()
    np.testing.assert_allclose(res.translation_m[:, 0], res.times_s, atol=1e-12)  # filled all the same
    assert res.times_s[0] == 0.0 and res.times_s[-1] == pytest.approx(89 / 30 - (89 / 30) % 0.04)


def test_resample_edge_cases():
    one = resample_to(np.zeros((1, 72)), np.ones((1, 3)), np.array([0.08]))
    assert one.times_s.tolist() == [0.08] and one.observed.tolist() == [True]
    none = resample_to(np.zeros((1, 72)), np.ones((1, 3)), np.array([0.05]))
    assert none.times_s.size == 0 and none.pose_aa.shape == (0, 72)
    with pytest.raises(ValueError):
        resample_to(np.zeros((2, 72)), np.zeros((2, 3)), np.array([0.1, 0.1]))
    with pytest.raises(ValueError):
        resample_to(np.zeros((2, 72)), np.zeros((3, 3)), np.array([0.1, 0.2]))


def test_tracks_to_world_motion_end_to_end():
    """Two people, FrankMocap list order by area, 30 fps video -> tracks -> 25 fps world motion."""
    fps = 30.0
    tr_a, truth_a = walking_track(45, fps)
    dets_b = [
        synth_detection(upright_pose(-2.0, np.random.default_rng(k), 0.05), np.array([1.8 - 0.03 * k, 0.1, 6.0]))[0]
        for k in range(45)
    ]
    frames = {}
    for k in range(45):
        frames[k] = sorted([tr_a.detections[k], dets_b[k]], key=lambda d: -d.bbox_xywh[2] * d.bbox_xywh[3])
    tracks = track(MocapFrames(Path("generated"), 45, frames), fps)
    assert len(tracks) == 2
    a = next(t for t in tracks if t.detections[0] is tr_a.detections[0])
    traj = trajectory_of(a, fps, INTR, focal_known=True)
    pw, tw = camera_to_world(traj.pose_aa, traj.translation_m)
    res = resample_to(pw, tw, traj.times_s)
    assert res.times_s.size == int(44 / 30 * 25) + 1 and res.observed.all()
    want = truth_a["pelvis"] @ R_CW.T
    for k in range(3):
        np.testing.assert_allclose(
            res.translation_m[:, k], np.interp(res.times_s, truth_a["times"], want[:, k]), atol=0.12
        )


def test_a_box_cut_by_the_frame_edge_takes_its_depth_from_the_others():
    from dataclasses import replace

    from vidforecast.geometry.trajectory import cut_by_frame_edge

    tr, truth = walking_track()
    dets = list(tr.detections)
    for k in (20, 21, 22):  # half the body out of the frame: a small box, a scale 40% too small
        d = dets[k]
        box = np.array([0.0, d.bbox_xywh[1], d.bbox_xywh[2] * 0.5, d.bbox_xywh[3]])
        dets[k] = replace(d, bbox_xywh=box, camera_wp=d.camera_wp * np.array([0.6, 1.0, 1.0]))
    cut = Track(id=tr.id, frames=tr.frames, detections=dets)
    assert cut_by_frame_edge(np.array([d.bbox_xywh for d in dets]), INTR).tolist() == [
        k in (20, 21, 22) for k in range(50)
    ]
    for window in (0.3, 0.0):
        depth = trajectory_of(cut, 25.0, INTR, True, smooth_window_s=window).translation_m[:, 2]
        assert np.abs(depth / truth["pelvis"][:, 2] - 1).max() < 0.03
