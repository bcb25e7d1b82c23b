import numpy as np
from helpers import smpl_like_source

from vidforecast.core import skeleton as smpl
from vidforecast.datasets.retarget import plan_segments, retarget
from vidforecast.datasets.source import source_forward_kinematics


def test_retargeting_matches_bone_directions_on_generated_motion():
    motion, jmap, _ = smpl_like_source(n_frames=80, seed=3)
    result = retarget(motion, jmap)
    assert result.bone_angle_deg.shape == (80, len(result.segments))
    assert result.bone_angle_deg.mean() < 2.0
    assert np.percentile(result.bone_angle_deg, 95) < 6.0
    # limbs are single-target segments: matched exactly
    limb = [
        i for i, s in enumerate(result.segments) if smpl.JOINT_NAMES[s.b] in ("left_knee", "right_wrist", "left_ankle")
    ]
    assert result.bone_angle_deg[:, limb].max() < 1e-3


def test_retargeted_joints_follow_the_source_positions():
    motion, jmap, _ = smpl_like_source(n_frames=40, seed=5, scale=1.0)
    result = retarget(motion, jmap, fps_out=motion.fps)
    src_pos, _ = source_forward_kinematics(motion)
    joints = smpl.forward_kinematics_np(result.pose_aa_source_fps, result.translation_m_source_fps)
    # same skeleton, same scale: after the floor shift, limb joints coincide with the source's
    shift = joints[:, 0] - src_pos[:, 0]
    err = np.linalg.norm(joints - src_pos - shift[:, None], axis=-1)
    for name in ("left_knee", "right_ankle", "left_elbow", "right_wrist", "neck"):
        assert err[:, smpl.JOINT_NAMES.index(name)].max() < 0.03, name
    assert np.allclose(shift - shift[0], 0, atol=1e-9)  # a constant floor offset, no drift


def test_twist_follows_the_bend_of_the_next_joint():
    motion, jmap, true_pose = smpl_like_source(n_frames=30, seed=7, scale=1.0)
    result = retarget(motion, jmap, fps_out=motion.fps)
    import torch

    # the true thigh rotation in the common y-up world vs the retargeted one: with the knee
    # bent, the twist of the thigh is recovered from the bend plane
    true_g = motion.to_yup @ smpl.forward_kinematics(torch.as_tensor(true_pose)).global_rotations.numpy()
    got_g = smpl.forward_kinematics(torch.as_tensor(result.pose_aa_source_fps)).global_rotations.numpy()
    hip = smpl.JOINT_NAMES.index("left_hip")
    rel = np.einsum("fji,fjk->fik", true_g[:, hip], got_g[:, hip])
    angle = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert np.median(angle) < 10.0


def test_plan_segments_uses_hip_and_shoulder_lines():
    _, jmap, _ = smpl_like_source(n_frames=5)
    pairs = {(smpl.JOINT_NAMES[s.a], smpl.JOINT_NAMES[s.b]) for s in plan_segments(jmap)}
    assert ("right_hip", "left_hip") in pairs and ("pelvis", "spine3") in pairs
    assert ("right_collar", "left_collar") in pairs and ("pelvis", "left_hip") not in pairs


def test_resampling_to_25fps_keeps_duration():
    motion, jmap, _ = smpl_like_source(n_frames=101, fps=50.0)
    result = retarget(motion, jmap)
    assert result.motion_25fps.fps == 25.0
    assert result.motion_25fps.n_frames == 51
    assert np.isfinite(result.motion_25fps.pose_aa).all()
