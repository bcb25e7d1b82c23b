"""The Human3.6M benchmark protocols (vidforecast.evaluation.protocols and its h36m_* modules)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from helpers.protocols import make_tiny_subject, smooth_expmaps
from scipy.spatial.transform import Rotation

from vidforecast.core.errors import InputError
from vidforecast.core.rotations import aa_to_matrix, matrix_to_aa
from vidforecast.evaluation.h36m_angles import (
    euler_error,
    euler_to_expmap,
    euler_to_rotmat,
    expmap_to_euler,
    rotmat_to_euler,
)
from vidforecast.evaluation.h36m_data import ACTIONS, load_subject, protocol_windows, window_starts
from vidforecast.evaluation.h36m_positions import (
    JOINTS_COPIED_3D,
    JOINTS_IGNORED_3D,
    JOINTS_USED_3D,
    h36m_positions_mm,
    mpjpe_3d,
)
from vidforecast.evaluation.protocols import evaluate_protocol, print_table, zero_velocity_forecaster

SHARED_DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"


# ---- literal (loop) ports of Martinez et al.'s data_utils.py, to check the vectorised code ----


def _martinez_expmap2rotmat(r):
    theta = np.linalg.norm(r)
    r0 = np.divide(r, theta + np.finfo(np.float32).eps)
    r0x = np.array([0, -r0[2], r0[1], 0, 0, -r0[0], 0, 0, 0]).reshape(3, 3)
    r0x = r0x - r0x.T
    return np.eye(3, 3) + np.sin(theta) * r0x + (1 - np.cos(theta)) * (r0x).dot(r0x)


def _martinez_rotmat2euler(R):
    if R[0, 2] == 1 or R[0, 2] == -1:
        E3 = 0
        dlta = np.arctan2(R[0, 1], R[0, 2])
        if R[0, 2] == -1:
            E2 = np.pi / 2
            E1 = E3 + dlta
        else:
            E2 = -np.pi / 2
            E1 = -E3 + dlta
    else:
        E2 = -np.arcsin(R[0, 2])
        E1 = np.arctan2(R[1, 2] / np.cos(E2), R[2, 2] / np.cos(E2))
        E3 = np.arctan2(R[0, 1] / np.cos(E2), R[0, 0] / np.cos(E2))
    return np.array([E1, E2, E3])


def _martinez_euler_error(pred, truth):
    """translate.py / baselines.py, frame by frame (dims chosen on the ground truth's std)."""
    errs = []
    for p, t in zip(pred.copy(), truth.copy()):
        for seq in (p, t):
            for j in range(seq.shape[0]):
                for k in np.arange(3, 97, 3):
                    seq[j, k : k + 3] = _martinez_rotmat2euler(_martinez_expmap2rotmat(seq[j, k : k + 3]))
            seq[:, 0:6] = 0
        idx_to_use = np.where(np.std(t, 0) > 1e-4)[0]
        errs.append(np.sqrt(np.sum((t[:, idx_to_use] - p[:, idx_to_use]) ** 2, 1)))
    return np.mean(errs, 0)


# ------------------------------------------------------------------ rotations


def _random_rotvecs(n: int, seed: int = 0) -> np.ndarray:
    return Rotation.random(n, random_state=seed).as_rotvec()


def _special_rotvecs() -> np.ndarray:
    rng = np.random.default_rng(1)
    axes = rng.normal(size=(12, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.array([0.0, 1e-12, 1e-8, 1e-4, np.pi - 1e-4, np.pi - 1e-8, np.pi, np.pi, 0.0, 1e-6, 3.0, np.pi - 1e-6])
    vecs = axes * angles[:, None]
    vecs[-4] = [0.0, 0.0, 0.0]
    vecs = np.concatenate([vecs, np.diag([np.pi] * 3), np.diag([1e-10] * 3)])
    return vecs


def test_expmap_to_rotmat_matches_rodrigues_and_scipy():
    vecs = np.concatenate([_random_rotvecs(500), _special_rotvecs()])
    ours = aa_to_matrix(vecs)
    literal = np.stack([_martinez_expmap2rotmat(v) for v in vecs])
    # the reference divides by |r| + eps32: within 3.3e-7 of the exact map
    np.testing.assert_allclose(ours, literal, atol=4e-7)
    np.testing.assert_allclose(ours, Rotation.from_rotvec(vecs).as_matrix(), atol=1e-15)
    np.testing.assert_allclose(aa_to_matrix(np.zeros(3)), np.eye(3), atol=0)
    # proper rotations
    np.testing.assert_allclose(ours @ ours.transpose(0, 2, 1), np.broadcast_to(np.eye(3), ours.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(ours), 1.0, atol=1e-12)


def test_expmap_rotmat_round_trip_including_angles_near_0_and_pi():
    vecs = np.concatenate([_random_rotvecs(500, seed=2), _special_rotvecs()])
    mats = Rotation.from_rotvec(vecs).as_matrix()
    back = matrix_to_aa(aa_to_matrix(vecs))
    # same rotation everywhere (r and -r are the same rotation at angle pi) ...
    np.testing.assert_allclose(Rotation.from_rotvec(back).as_matrix(), mats, atol=1e-7)
    # ... and the same vector wherever the angle is clearly below pi
    angle = np.linalg.norm(vecs, axis=1)
    below = angle < np.pi - 1e-3
    np.testing.assert_allclose(back[below], vecs[below], atol=1e-7)
    assert np.all(np.linalg.norm(back, axis=1) <= np.pi + 1e-12)
    np.testing.assert_allclose(aa_to_matrix(matrix_to_aa(mats)), mats, atol=1e-7)


def test_rotmat_euler_round_trip_and_reference_port():
    mats = Rotation.random(1000, random_state=3).as_matrix()
    eul = rotmat_to_euler(mats)
    literal = np.stack([_martinez_rotmat2euler(m) for m in mats])
    np.testing.assert_allclose(eul, literal, atol=1e-12)
    # the convention: R.T = Rz(E3) Ry(E2) Rx(E1), i.e. scipy's extrinsic "xyz" of R.T
    np.testing.assert_allclose(eul, Rotation.from_matrix(mats.transpose(0, 2, 1)).as_euler("xyz"), atol=1e-10)
    assert np.all(np.abs(eul[:, 1]) <= np.pi / 2) and np.all(np.abs(eul[:, [0, 2]]) <= np.pi)
    np.testing.assert_allclose(euler_to_rotmat(eul), mats, atol=1e-12)
    np.testing.assert_allclose(rotmat_to_euler(euler_to_rotmat(eul)), eul, atol=1e-9)


@pytest.mark.parametrize("middle", [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, -np.pi / 2 + 1e-9, np.pi / 2 - 1e-5])
def test_euler_round_trip_at_and_near_gimbal_lock(middle):
    rng = np.random.default_rng(4)
    eul = np.stack([rng.uniform(-np.pi, np.pi, 50), np.full(50, middle), rng.uniform(-np.pi, np.pi, 50)], axis=1)
    mats = euler_to_rotmat(eul)
    back = rotmat_to_euler(mats)
    assert np.all(np.isfinite(back))
    # the first and third angles are not unique at the lock: the rotation is what must survive
    np.testing.assert_allclose(euler_to_rotmat(back), mats, atol=1e-6)
    np.testing.assert_allclose(back[:, 1], middle, atol=1e-4)
    # and through the exp-map as the protocol does it
    np.testing.assert_allclose(euler_to_rotmat(expmap_to_euler(matrix_to_aa(mats))), mats, atol=1e-6)
    np.testing.assert_allclose(aa_to_matrix(euler_to_expmap(back)), mats, atol=1e-6)


def test_exact_gimbal_lock():
    # R[0, 2] exactly +-1 (the reference's special case): the rotation must come back
    rng = np.random.default_rng(5)
    for r02 in (1.0, -1.0):
        for a in rng.uniform(-np.pi, np.pi, 5):
            c, s = np.cos(a), np.sin(a)
            mat = np.array([[0.0, 0.0, r02], [-r02 * s, c, 0.0], [-r02 * c, -s, 0.0]])  # R = Rx(a) Ry(+-90)
            assert np.allclose(mat @ mat.T, np.eye(3)) and mat[0, 2] == r02
            eul = rotmat_to_euler(mat)
            np.testing.assert_allclose(eul[1], -r02 * np.pi / 2, atol=1e-12)
            np.testing.assert_allclose(eul[2], 0.0, atol=1e-12)
            np.testing.assert_allclose(euler_to_rotmat(eul), mat, atol=1e-12)
    # a value rounded just past 1 gives a rotation, not NaN
    mat = np.array([[0.0, 0.0, 1.0 + 2e-16], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    np.testing.assert_allclose(euler_to_rotmat(rotmat_to_euler(mat)), mat, atol=1e-12)


# ------------------------------------------------------------------ windows


def test_window_starts_hand_checked_rng_sequence():
    # S11 walking: 819 and 811 frames at 25 fps
    assert window_starts(819, 811) == [(1, 402), (2, 374), (1, 63), (2, 156), (1, 305), (2, 121), (1, 332), (2, 414)]
    # by hand: one RandomState, sub-sequence 1 then 2 in each of the 4 iterations, high bound exclusive
    rng = np.random.RandomState(1234567890)
    expected = []
    for _ in range(4):
        expected.append((1, rng.randint(16, 1138 - 150)))
        expected.append((2, rng.randint(16, 1102 - 150)))
    assert window_starts(1138, 1102) == expected
    assert window_starts(1138, 1102)[4:] == [(1, 835), (2, 305), (1, 955), (2, 121)]
    # deterministic, and a different seed gives different windows
    assert window_starts(1000, 900) == window_starts(1000, 900)
    assert window_starts(1000, 900, seed=1) != window_starts(1000, 900)


def test_window_starts_256_extends_the_8():
    w256 = window_starts(1138, 1102, n_windows=256)
    assert len(w256) == 256 and w256[:8] == window_starts(1138, 1102)
    assert [s for s, _ in w256] == [1, 2] * 128
    assert all(16 <= start < (1138 if s == 1 else 1102) - 150 for s, start in w256)
    # the smallest legal sequence has exactly one possible start
    assert set(window_starts(167, 167, n_windows=16)) == {(1, 16), (2, 16)}
    with pytest.raises(ValueError, match="too short"):
        window_starts(166, 500)
    with pytest.raises(ValueError, match="even"):
        window_starts(500, 500, n_windows=7)


def test_protocol_windows_frames():
    seq1 = np.arange(300)[:, None] * np.ones((1, 99))
    seq2 = -np.arange(280)[:, None] * np.ones((1, 99))
    obs, fut = protocol_windows(seq1, seq2, 8)
    assert obs.shape == (8, 10, 99) and fut.shape == (8, 25, 99)
    for w, (sub, start) in enumerate(window_starts(300, 280)):
        sign = 1 if sub == 1 else -1
        np.testing.assert_array_equal(obs[w, :, 0], sign * np.arange(start + 40, start + 50))
        np.testing.assert_array_equal(fut[w, :, 0], sign * np.arange(start + 50, start + 75))


# ------------------------------------------------------------------ metrics


def test_euler_error_matches_a_literal_port_of_the_reference():
    seq = smooth_expmaps(400, seed=5)[::2]
    obs, fut = protocol_windows(seq, seq[::-1].copy(), 8)
    pred = zero_velocity_forecaster(obs) + np.random.default_rng(6).normal(0, 0.05, size=fut.shape)
    # to 1e-6: the reference's expmap2rotmat divides by |r| + eps32 (see expmap_to_euler)
    np.testing.assert_allclose(euler_error(pred, fut), _martinez_euler_error(pred, fut), atol=1e-6)
    np.testing.assert_allclose(euler_error(fut, fut), 0.0, atol=1e-12)
    err = euler_error(zero_velocity_forecaster(obs), fut)
    assert err.shape == (25,) and err[0] > 0


def test_euler_error_ignores_root_and_still_columns():
    seq = smooth_expmaps(400, seed=7)[::2]
    obs, fut = protocol_windows(seq, seq, 8)
    pred = fut.copy()
    pred[..., :6] += 5.0  # root position and rotation are not scored
    pred[..., 3 * 11 : 3 * 11 + 3] = 0.2  # a joint that is still in the ground truth is not scored
    np.testing.assert_allclose(euler_error(pred, fut), 0.0, atol=1e-12)


def test_forward_kinematics_matches_the_project_skeleton_fk():
    from vidforecast.datasets.expmap import H36M_SKELETON
    from vidforecast.datasets.source import SourceMotion, source_forward_kinematics

    frames = smooth_expmaps(20, seed=8)
    ours = h36m_positions_mm(frames)
    local = np.swapaxes(aa_to_matrix(frames[:, 3:].reshape(20, 32, 3)), -1, -2)  # expmap.py's convention
    local[:, 0] = np.eye(3)
    motion = SourceMotion(H36M_SKELETON, local, np.zeros((20, 3)), 25.0, to_yup=np.eye(3))
    np.testing.assert_allclose(ours, source_forward_kinematics(motion)[0] * 1000, atol=1e-6)
    # the joints the 3D protocol ignores are fixed or coincide with their twin
    for j in (0, 1, 6, 11):
        assert np.ptp(ours[:, j], axis=0).max() < 1e-9
    for j, twin in JOINTS_COPIED_3D.items():
        np.testing.assert_allclose(ours[:, j], ours[:, twin], atol=1e-9)
    assert sorted(JOINTS_USED_3D + JOINTS_IGNORED_3D) == list(range(32))


def test_mpjpe_3d_conventions():
    seq = smooth_expmaps(400, seed=9)[::2]
    obs, fut = protocol_windows(seq, seq, 8)
    pred = zero_velocity_forecaster(obs)
    lit, used = mpjpe_3d(pred, fut), mpjpe_3d(pred, fut, joints="used22")
    # literature: (sum over the 22 + their 6 copies) / 32
    d = np.linalg.norm(h36m_positions_mm(pred) - h36m_positions_mm(fut), axis=-1)
    twins = list(JOINTS_COPIED_3D.values())
    expected = (d[..., list(JOINTS_USED_3D)].sum(-1) + d[..., twins].sum(-1)).mean(0) / 32
    np.testing.assert_allclose(lit, expected, rtol=1e-12)
    np.testing.assert_allclose(used, d[..., list(JOINTS_USED_3D)].mean(axis=(0, 2)), rtol=1e-12)
    pred_root = pred.copy()
    pred_root[..., :6] += 3.0  # the root is zeroed before the kinematics
    np.testing.assert_allclose(mpjpe_3d(pred_root, fut), lit, rtol=1e-12)
    np.testing.assert_allclose(mpjpe_3d(fut, fut), 0.0, atol=1e-9)
    with pytest.raises(ValueError):
        mpjpe_3d(pred[..., :98], fut[..., :98])


# ------------------------------------------------------------------ runner


@pytest.fixture
def tiny_subject(tmp_path: Path) -> Path:
    return make_tiny_subject(tmp_path)


def test_load_subject(tiny_subject: Path):
    data = load_subject(tiny_subject)
    assert set(data) == {"walking", "eating", "smoking", "greeting"}
    seq1, seq2 = data["smoking"]
    assert seq1.shape == (210, 99) and seq2.shape == (220, 99)  # every second of 420 / 440 frames
    raw = smooth_expmaps(420, seed=21)
    np.testing.assert_allclose(seq1, raw[::2], atol=1e-6)
    with pytest.raises(InputError, match="is not a folder"):
        load_subject(tiny_subject / "nope")


@pytest.mark.parametrize("protocol", ["h36m-euler", "h36m-3d"])
def test_evaluate_protocol_on_a_tiny_subject(tiny_subject: Path, protocol: str):
    def jitter(observed):
        return zero_velocity_forecaster(observed) + 0.01

    result = evaluate_protocol(protocol, tiny_subject, {"zero-velocity": zero_velocity_forecaster, "jitter": jitter})
    result = json.loads(json.dumps(result, allow_nan=False))  # JSON-serialisable, no NaN
    assert {"protocol", "subject", "horizons_ms", "actions", "mean", "missing"} <= set(result)
    assert result["protocol"] == protocol and result["subject"] == "S99"
    assert result["horizons_ms"] == [80, 160, 320, 400, 560, 1000]
    assert result["n_windows"] == (8 if protocol == "h36m-euler" else 256)
    assert list(result["actions"]) == ["walking", "eating", "smoking"]
    assert result["missing"] == [a for a in ACTIONS if a not in ("walking", "eating", "smoking")]
    assert "discussion" in result["missing"] and "greeting" in result["missing"]
    for rows in result["actions"].values():
        assert set(rows) == {"zero-velocity", "jitter"}
        for values in rows.values():
            assert len(values) == 6 and all(np.isfinite(values)) and all(v > 0 for v in values)
    for name in ("zero-velocity", "jitter"):
        expected = np.mean([result["actions"][a][name] for a in result["actions"]], axis=0)
        np.testing.assert_allclose(result["mean"][name], expected, rtol=1e-12)
    out = io.StringIO()
    from rich.console import Console

    print_table(result, console=Console(file=out, width=120))
    text = out.getvalue()
    assert "WALKING" in text and "MEAN" in text and "1000" in text and "missing" in text and "discussion" in text


def test_evaluate_protocol_rejects_bad_input(tiny_subject: Path):
    with pytest.raises(ValueError, match="unknown protocol"):
        evaluate_protocol("h36m-xyz", tiny_subject, {"zv": zero_velocity_forecaster})
    with pytest.raises(ValueError, match="returned"):
        evaluate_protocol("h36m-euler", tiny_subject, {"short": lambda o: o})


# ------------------------------------------------------------------ the real data (slow)


@pytest.mark.slow
def test_zero_velocity_on_s11_matches_the_literature_protocol():
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is absent")
    subject = SHARED_DATA / "h36m" / "S11"
    zv = {"zero-velocity": zero_velocity_forecaster}
    euler = evaluate_protocol("h36m-euler", subject, zv)
    np.testing.assert_allclose(
        euler["actions"]["walking"]["zero-velocity"], [0.48, 0.77, 1.17, 1.27, 1.34, 1.41], atol=0.01
    )
    np.testing.assert_allclose(
        euler["actions"]["eating"]["zero-velocity"], [0.40, 0.66, 0.77, 0.86, 1.00, 1.32], atol=0.01
    )
    assert "sittingdown" in euler["missing"] and "sittingdown" not in euler["actions"]

    xyz = evaluate_protocol("h36m-3d", subject, zv)
    mean = np.array(xyz["mean"]["zero-velocity"])
    print("\nS11 zero-velocity, h36m-euler mean (rad):", np.round(euler["mean"]["zero-velocity"], 3).tolist())
    print("S11 zero-velocity, h36m-3d mean (mm):", np.round(mean, 1).tolist())
    assert np.all(np.isfinite(mean)) and np.all(np.diff(mean) > 0)
    assert xyz["missing"] == euler["missing"]
