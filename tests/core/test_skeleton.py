import numpy as np
import pytest
import torch

from vidforecast.core import skeleton as smpl
from vidforecast.core.errors import InputError


def test_zero_pose_gives_rest_joints():
    out = smpl.forward_kinematics(
        torch.zeros(3, 72, dtype=torch.float64), torch.tensor([[0.1, 0.9, -0.2]] * 3, dtype=torch.float64)
    )
    assert np.allclose(out.joints_m[1].numpy(), smpl.REST_JOINTS_M + [0.1, 0.9, -0.2], atol=1e-12)
    assert np.allclose(out.global_rotations.numpy(), np.eye(3), atol=1e-12)


def test_rotating_one_joint_moves_exactly_its_subtree():
    pose = torch.zeros(1, 72, dtype=torch.float64)
    elbow = smpl.JOINT_NAMES.index("left_elbow")
    pose[0, 3 * elbow + 1] = 1.0  # 1 rad about y
    moved = smpl.forward_kinematics(pose).joints_m[0].numpy()
    rest = smpl.REST_JOINTS_M
    subtree = {elbow}
    for j in range(24):
        if smpl.PARENTS[j] in subtree:
            subtree.add(j)
    for j in range(24):
        changed = np.linalg.norm(moved[j] - rest[j]) > 1e-9
        assert changed == (j in subtree - {elbow}), smpl.JOINT_NAMES[j]
    # bone lengths are kept and the bone turned by exactly the joint's angle
    wrist = smpl.JOINT_NAMES.index("left_wrist")
    a, b = rest[wrist] - rest[elbow], moved[wrist] - moved[elbow]
    assert np.isclose(np.linalg.norm(a), np.linalg.norm(b))
    angle = np.arccos(np.dot(a, b) / np.linalg.norm(a) ** 2)
    axis_y = np.array([0.0, 1.0, 0.0])
    a_perp, b_perp = a - a @ axis_y * axis_y, b - b @ axis_y * axis_y
    assert np.isclose(np.arccos(a_perp @ b_perp / np.linalg.norm(a_perp) ** 2), 1.0, atol=1e-9)
    assert angle > 0.5


def test_global_rotations_compose_down_the_tree():
    rng = np.random.default_rng(1)
    pose = torch.as_tensor(rng.normal(0, 0.4, (2, 72)))
    out = smpl.forward_kinematics(pose)
    from vidforecast.core.rotations import aa_to_matrix

    local = aa_to_matrix(pose.numpy().reshape(2, 24, 3))
    g = out.global_rotations.numpy()
    for j in range(1, 24):
        assert np.allclose(g[:, j], g[:, smpl.PARENTS[j]] @ local[:, j], atol=1e-10)


def test_rest_table_is_the_smpl_tree():
    assert len(smpl.JOINT_NAMES) == 24 and smpl.PARENTS[0] == -1
    assert all(smpl.PARENTS[j] < j for j in range(1, 24))
    assert 0.75 < smpl.LEG_LENGTH_M < 0.9
    assert smpl.REST_JOINTS_M[smpl.JOINT_NAMES.index("left_hip"), 0] > 0  # SMPL's left is +x


def test_missing_user_model_is_one_clear_sentence(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        smpl.user_rest_joints(tmp_path / "SMPL_NEUTRAL.pkl")
    bad = tmp_path / "model.txt"
    bad.write_text("x")
    with pytest.raises(InputError, match="not an SMPL model file"):
        smpl.user_rest_joints(bad)
