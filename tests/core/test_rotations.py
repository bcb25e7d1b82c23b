"""The numpy rotation and pose helpers the stream engine's frames run on, against scipy and torch.

They were rewritten for speed (fewer array operations a call); these pin them to the reference
implementations they replace.
"""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation, Slerp

from vidforecast.core import rotations as rot
from vidforecast.core import skeleton as smpl
from vidforecast.geometry import camera as cm


def _same_rotation(a: np.ndarray, b: np.ndarray) -> float:
    """Largest angle (rad) between the rotations of two (..., 3) axis-angle arrays."""
    rel = Rotation.from_rotvec(a.reshape(-1, 3)).inv() * Rotation.from_rotvec(b.reshape(-1, 3))
    return float(rel.magnitude().max())


def test_slerp_matches_scipy_between_keys_and_on_them():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(300, 3)), rng.normal(size=(300, 3))
    b[:50] = a[:50] + rng.normal(size=(50, 3)) * 1e-8  # nearly the same rotation: the arc's edge case
    w = rng.uniform(size=300)
    w[50:60], w[60:70] = 0.0, 1.0  # keys inside a call that interpolates others
    got = rot.slerp_aa(a, b, w)
    want = np.array([Slerp([0, 1], Rotation.from_rotvec([a[i], b[i]]))(w[i]).as_rotvec() for i in range(300)])
    assert _same_rotation(got, want) < 1e-12
    assert (np.linalg.norm(got, axis=-1) <= np.pi + 1e-12).all()
    np.testing.assert_array_equal(got[50:60], a[50:60])  # the key itself, not a round trip
    np.testing.assert_array_equal(got[60:70], b[60:70])


def test_slerp_on_keys_only_gives_the_keys_with_their_angle_in_range():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(24, 3)) * 0.5, rng.normal(size=(24, 3)) * 0.5  # angles below pi
    b[0] = [4.0, 0.0, 0.0]  # beyond pi: slerp's result is the same rotation the short way round
    got = rot.slerp_aa(a, b, np.ones(24))
    np.testing.assert_array_equal(got[1:], b[1:])
    np.testing.assert_allclose(got[0], [4.0 - 2 * np.pi, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(rot.slerp_aa(a, b, np.zeros((5, 1))), np.broadcast_to(a, (5, 24, 3)))


def test_quaternion_product_and_fixed_rotation_match_scipy():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(40, 3)), rng.normal(size=(40, 3))
    product = rot.quat_to_aa(rot.quat_mul(rot.aa_to_quat(a), rot.aa_to_quat(b)))
    assert _same_rotation(product, (Rotation.from_rotvec(a) * Rotation.from_rotvec(b)).as_rotvec()) < 1e-12
    one = rot.quat_mul(rot.aa_to_quat(a[0]), rot.aa_to_quat(b))  # broadcast: one left factor for all
    np.testing.assert_allclose(one, rot.quat_mul(rot.aa_to_quat(a[:1]).repeat(40, 0), rot.aa_to_quat(b)), atol=1e-15)
    for seed in range(3):
        turn = Rotation.random(random_state=seed)
        got = rot.rotate_by_matrix(turn.as_matrix(), b.reshape(4, 10, 3))
        assert got.shape == (4, 10, 3)
        assert _same_rotation(got, (turn * Rotation.from_rotvec(b)).as_rotvec()) < 1e-12


def _chain_reference(pose_aa: np.ndarray, translation_m: np.ndarray) -> np.ndarray:
    """(72,), (3,) -> (24, 3): the kinematic chain walked joint by joint, in float64."""
    r = Rotation.from_rotvec(pose_aa.reshape(24, 3)).as_matrix()
    glob, joints = [r[0]], [np.zeros(3)]
    for j in range(1, 24):
        parent = smpl.PARENTS[j]
        joints.append(joints[parent] + glob[parent] @ (smpl.REST_JOINTS_M[j] - smpl.REST_JOINTS_M[parent]))
        glob.append(glob[parent] @ r[j])
    return np.array(joints) + translation_m


def test_numpy_forward_kinematics_matches_the_chain_and_torch():
    rng = np.random.default_rng(3)
    pose, trans = rng.normal(size=(2, 7, 72)) * 0.6, rng.normal(size=(2, 7, 3))
    got = smpl.forward_kinematics_np(pose, trans)
    assert got.shape == (2, 7, 24, 3)
    want = np.array([_chain_reference(p, t) for p, t in zip(pose.reshape(-1, 72), trans.reshape(-1, 3))])
    np.testing.assert_allclose(got.reshape(-1, 24, 3), want, atol=1e-12)
    torch_fk = smpl.forward_kinematics(torch.from_numpy(pose), torch.from_numpy(trans)).joints_m.numpy()
    np.testing.assert_allclose(got, torch_fk, atol=1e-7)  # smplx's batch_rodrigues adds 1e-8 to each axis-angle


@pytest.mark.parametrize("span_s", [0.5, 3.0])  # within one window (the stream's case), and longer
def test_smoothing_only_the_last_sample_reads_what_the_whole_run_does_there(span_s):
    rng = np.random.default_rng(4)
    t = np.sort(rng.uniform(0, span_s, size=40))
    s = 300 * (1 + 0.1 * t) + rng.normal(size=40)
    s[[5, 17]] *= 1.3  # glitches, left out as outliers
    full = cm.smooth_scale(s, t, window_s=2.0)
    last = cm.smooth_scale(s, t, window_s=2.0, only_last=True)
    assert last[-1] == pytest.approx(full[-1], rel=1e-12)


def test_slerp_extrapolates_beyond_its_keys_as_before():
    a, b = np.array([0.0, 0.0, 0.2]), np.array([0.0, 0.0, 0.5])
    got = rot.slerp_aa(a, b, np.array([-0.2, 1.3]))
    np.testing.assert_allclose(got, [[0.0, 0.0, 0.14], [0.0, 0.0, 0.59]], atol=1e-12)
