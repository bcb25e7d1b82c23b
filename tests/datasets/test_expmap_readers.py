"""Tests of the Human3.6M and CMU exp-map readers.

The fast tests write small files of random values and compare the readers + the project's
forward kinematics with faithful re-implementations of the upstream row-vector code.
The slow tests read real clips from ../shared/data and skip when it is absent.
"""

from __future__ import annotations

import copy
import lzma
from pathlib import Path

import numpy as np
import pytest
from helpers import write_text

from vidforecast.core.errors import InputError
from vidforecast.datasets.expmap import (
    CMU_SKELETON,
    CMU_UNIT_M,
    H36M_SKELETON,
    _floor_alignment,
    read_cmu_expmap,
    read_h36m_expmap,
    read_h36m_expmap_array,
)
from vidforecast.datasets.source import SourceMotion, source_forward_kinematics

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"

# ---------------------------------------------------------------------------------------------
# Reference: una-dinosauria/human-motion-prediction, src/data_utils.py and
# src/forward_kinematics.py (``expmap2rotmat``, ``rotmat2quat``, ``quat2expmap``,
# ``revert_coordinate_space``, ``_some_variables``), and the ``fkl`` of
# wei-mao-2019/LearnTrajDep, utils/forward_kinematics.py. LearnTrajDep's ``fkl`` is Martinez's
# with one fix kept here: Martinez adds ``angles[rotInd[i]]`` (exp-map values, radians) to each
# bone offset in mm and reads the root position from the root's rotation channels; LearnTrajDep
# adds only ``angles[0:3]`` at the root. The tables are copied verbatim, so that they also check
# the module's transcription.
# ---------------------------------------------------------------------------------------------

_EPS32 = np.finfo(np.float32).eps


def _ref_expmap2rotmat(r):
    theta = np.linalg.norm(r)
    r0 = np.divide(r, theta + _EPS32)
    r0x = np.array([0, -r0[2], r0[1], 0, 0, -r0[0], 0, 0, 0]).reshape(3, 3)
    r0x = r0x - r0x.T
    return np.eye(3, 3) + np.sin(theta) * r0x + (1 - np.cos(theta)) * (r0x).dot(r0x)


def _ref_rotmat2quat(R):
    rotdiff = R - R.T
    r = np.zeros(3)
    r[0] = -rotdiff[1, 2]
    r[1] = rotdiff[0, 2]
    r[2] = -rotdiff[0, 1]
    sintheta = np.linalg.norm(r) / 2
    r0 = np.divide(r, np.linalg.norm(r) + _EPS32)
    costheta = (np.trace(R) - 1) / 2
    theta = np.arctan2(sintheta, costheta)
    q = np.zeros(4)
    q[0] = np.cos(theta / 2)
    q[1:] = r0 * np.sin(theta / 2)
    return q


def _ref_quat2expmap(q):
    sinhalftheta = np.linalg.norm(q[1:])
    coshalftheta = q[0]
    r0 = np.divide(q[1:], (np.linalg.norm(q[1:]) + _EPS32))
    theta = 2 * np.arctan2(sinhalftheta, coshalftheta)
    theta = np.mod(theta + 2 * np.pi, 2 * np.pi)
    if theta > np.pi:
        theta = 2 * np.pi - theta
        r0 = -r0
    return r0 * theta


def _ref_revert_coordinate_space(channels, R0, T0):
    n, d = channels.shape
    channels_rec = copy.copy(channels)
    R_prev = R0
    T_prev = T0
    rootRotInd = np.arange(3, 6)
    for ii in range(n):
        R_diff = _ref_expmap2rotmat(channels[ii, rootRotInd])
        R = R_diff.dot(R_prev)
        channels_rec[ii, rootRotInd] = _ref_quat2expmap(_ref_rotmat2quat(R))
        T = T_prev + ((R_prev.T).dot(np.reshape(channels[ii, :3], [3, 1]))).reshape(-1)
        channels_rec[ii, :3] = T
        T_prev = T
        R_prev = R
    return channels_rec


def _ref_fkl(angles, parent, offset, expmapInd):
    njoints = len(parent)
    xyzStruct = [{} for _ in range(njoints)]
    for i in np.arange(njoints):
        thisPosition = np.array(angles[0:3]) if i == 0 else np.zeros(3)
        r = angles[expmapInd[i]]
        thisRotation = _ref_expmap2rotmat(r)
        if parent[i] == -1:
            xyzStruct[i]["rotation"] = thisRotation
            xyzStruct[i]["xyz"] = np.reshape(offset[i, :], (1, 3)) + thisPosition
        else:
            xyzStruct[i]["xyz"] = (offset[i, :] + thisPosition).dot(xyzStruct[parent[i]]["rotation"]) + xyzStruct[
                parent[i]
            ]["xyz"]
            xyzStruct[i]["rotation"] = thisRotation.dot(xyzStruct[parent[i]]["rotation"])
    return np.array([xyzStruct[i]["xyz"] for i in range(njoints)]).squeeze()


def _ref_some_variables():
    parent = (
        np.array(
            [
                0,
                1,
                2,
                3,
                4,
                5,
                1,
                7,
                8,
                9,
                10,
                1,
                12,
                13,
                14,
                15,
                13,
                17,
                18,
                19,
                20,
                21,
                20,
                23,
                13,
                25,
                26,
                27,
                28,
                29,
                28,
                31,
            ]
        )
        - 1
    )
    offset = np.array(
        [
            0.000000,
            0.000000,
            0.000000,
            -132.948591,
            0.000000,
            0.000000,
            0.000000,
            -442.894612,
            0.000000,
            0.000000,
            -454.206447,
            0.000000,
            0.000000,
            0.000000,
            162.767078,
            0.000000,
            0.000000,
            74.999437,
            132.948826,
            0.000000,
            0.000000,
            0.000000,
            -442.894413,
            0.000000,
            0.000000,
            -454.206590,
            0.000000,
            0.000000,
            0.000000,
            162.767426,
            0.000000,
            0.000000,
            74.999948,
            0.000000,
            0.100000,
            0.000000,
            0.000000,
            233.383263,
            0.000000,
            0.000000,
            257.077681,
            0.000000,
            0.000000,
            121.134938,
            0.000000,
            0.000000,
            115.002227,
            0.000000,
            0.000000,
            257.077681,
            0.000000,
            0.000000,
            151.034226,
            0.000000,
            0.000000,
            278.882773,
            0.000000,
            0.000000,
            251.733451,
            0.000000,
            0.000000,
            0.000000,
            0.000000,
            0.000000,
            0.000000,
            99.999627,
            0.000000,
            100.000188,
            0.000000,
            0.000000,
            0.000000,
            0.000000,
            0.000000,
            257.077681,
            0.000000,
            0.000000,
            151.031437,
            0.000000,
            0.000000,
            278.892924,
            0.000000,
            0.000000,
            251.728680,
            0.000000,
            0.000000,
            0.000000,
            0.000000,
            0.000000,
            0.000000,
            99.999888,
            0.000000,
            137.499922,
            0.000000,
            0.000000,
            0.000000,
            0.000000,
        ]
    )  # noqa: E501
    expmapInd = np.split(np.arange(4, 100) - 1, 32)
    return parent, offset.reshape(-1, 3), expmapInd


def _ref_some_variables_cmu():
    parent = (
        np.array(
            [
                0,
                1,
                2,
                3,
                4,
                5,
                6,
                1,
                8,
                9,
                10,
                11,
                12,
                1,
                14,
                15,
                16,
                17,
                18,
                19,
                16,
                21,
                22,
                23,
                24,
                25,
                26,
                24,
                28,
                16,
                30,
                31,
                32,
                33,
                34,
                35,
                33,
                37,
            ]
        )
        - 1
    )
    offset = 70 * np.array(
        [
            0,
            0,
            0,
            0,
            0,
            0,
            1.65674000000000,
            -1.80282000000000,
            0.624770000000000,
            2.59720000000000,
            -7.13576000000000,
            0,
            2.49236000000000,
            -6.84770000000000,
            0,
            0.197040000000000,
            -0.541360000000000,
            2.14581000000000,
            0,
            0,
            1.11249000000000,
            0,
            0,
            0,
            -1.61070000000000,
            -1.80282000000000,
            0.624760000000000,
            -2.59502000000000,
            -7.12977000000000,
            0,
            -2.46780000000000,
            -6.78024000000000,
            0,
            -0.230240000000000,
            -0.632580000000000,
            2.13368000000000,
            0,
            0,
            1.11569000000000,
            0,
            0,
            0,
            0.0196100000000000,
            2.05450000000000,
            -0.141120000000000,
            0.0102100000000000,
            2.06436000000000,
            -0.0592100000000000,
            0,
            0,
            0,
            0.00713000000000000,
            1.56711000000000,
            0.149680000000000,
            0.0342900000000000,
            1.56041000000000,
            -0.100060000000000,
            0.0130500000000000,
            1.62560000000000,
            -0.0526500000000000,
            0,
            0,
            0,
            3.54205000000000,
            0.904360000000000,
            -0.173640000000000,
            4.86513000000000,
            0,
            0,
            3.35554000000000,
            0,
            0,
            0,
            0,
            0,
            0.661170000000000,
            0,
            0,
            0.533060000000000,
            0,
            0,
            0,
            0,
            0,
            0.541200000000000,
            0,
            0.541200000000000,
            0,
            0,
            0,
            -3.49802000000000,
            0.759940000000000,
            -0.326160000000000,
            -5.02649000000000,
            0,
            0,
            -3.36431000000000,
            0,
            0,
            0,
            0,
            0,
            -0.730410000000000,
            0,
            0,
            -0.588870000000000,
            0,
            0,
            0,
            0,
            0,
            -0.597860000000000,
            0,
            0.597860000000000,
        ]
    )  # noqa: E501
    expmapInd = np.split(np.arange(4, 118) - 1, 38)
    return parent, offset.reshape(-1, 3), expmapInd


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------


def _write(path: Path, values: np.ndarray) -> Path:
    text = "".join(",".join(f"{v:.7f}" for v in row) + "\n" for row in values)
    return write_text(path, text)


def _random_h36m(n_frames: int, seed: int = 0) -> np.ndarray:
    """(F, 99) values in the file's layout: small root increments, large joint rotations."""
    rng = np.random.default_rng(seed)
    values = np.empty((n_frames, 99))
    values[:, 0:3] = rng.normal(0.0, 15.0, (n_frames, 3))  # mm per frame
    values[:, 3:6] = rng.normal(0.0, 0.05, (n_frames, 3))  # rad per frame
    values[:, 6:] = rng.uniform(-1.2, 1.2, (n_frames, 93))
    return values


def _random_cmu(n_frames: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    values = np.empty((n_frames, 117))
    values[:, 0:3] = rng.uniform(-30.0, 30.0, (n_frames, 3))  # ASF units
    values[:, 3:] = rng.uniform(-1.2, 1.2, (n_frames, 114))
    return values


def _bone_lengths(positions: np.ndarray, parents: np.ndarray) -> np.ndarray:
    return np.linalg.norm(positions[:, 1:] - positions[:, parents[1:]], axis=-1)


# ---------------------------------------------------------------------------------------------
# Fast tests
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("skel, n_joints", [(H36M_SKELETON, 32), (CMU_SKELETON, 38)])
def test_skeleton_tables(skel, n_joints):
    assert len(skel.joint_names) == n_joints == len(set(skel.joint_names))
    assert skel.parents.shape == (n_joints,) and skel.offsets_m.shape == (n_joints, 3)
    assert skel.parents[0] == -1
    assert all(0 <= skel.parents[j] < j for j in range(1, n_joints))  # topological order


def test_skeleton_names_and_units():
    h = H36M_SKELETON
    assert h.name == "h36m32" and h.joint_names[:5] == ("Hips", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase")
    # Thigh of 0.443 m and shin of 0.454 m: offsets are metres.
    assert np.isclose(np.linalg.norm(h.offsets_m[h.index("RightLeg")]), 0.442894612)
    assert h.parents[h.index("LeftHand")] == h.index("LeftForeArm")
    assert h.offsets_m[h.index("RightUpLeg"), 0] < 0 < h.offsets_m[h.index("LeftUpLeg"), 0]
    c = CMU_SKELETON
    assert c.name == "cmu38" and c.parents[c.index("ltibia")] == c.index("lfemur")
    assert np.isclose(np.linalg.norm(c.offsets_m[c.index("ltibia")]), 7.5940 * 0.0254 / 0.45, atol=1e-4)
    assert c.parents[c.index("lthumb")] == c.index("lwrist")


@pytest.mark.parametrize("suffix", [".txt", ".txt.xz"])
def test_h36m_reader_shapes(tmp_path, suffix):
    values = _random_h36m(7)
    path = _write(tmp_path / f"walking_1{suffix}", values)
    raw = read_h36m_expmap_array(path)
    assert raw.shape == (7, 99) and raw.dtype == np.float64
    np.testing.assert_allclose(raw, values, atol=5e-8)
    motion = read_h36m_expmap(path)
    assert motion.skeleton is H36M_SKELETON and motion.fps == 50.0
    assert motion.local_rotations.shape == (7, 32, 3, 3) and motion.root_position_m.shape == (7, 3)
    assert motion.source_path == str(path)
    np.testing.assert_allclose(motion.to_yup @ motion.to_yup.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(motion.to_yup), 1.0)


def test_h36m_bone_lengths(tmp_path):
    motion = read_h36m_expmap(_write(tmp_path / "a.txt", _random_h36m(5)))
    positions, _ = source_forward_kinematics(motion)
    expected = np.linalg.norm(H36M_SKELETON.offsets_m[1:], axis=-1)
    np.testing.assert_allclose(
        _bone_lengths(positions, H36M_SKELETON.parents), np.broadcast_to(expected, (5, 31)), atol=1e-12
    )


def test_h36m_matches_reference_fkl(tmp_path):
    """Reader + source FK == Martinez's revert_coordinate_space + fkl, up to to_yup."""
    values = _random_h36m(12, seed=3)
    path = _write(tmp_path / "a.txt", values)
    motion = read_h36m_expmap(path)
    positions, _ = source_forward_kinematics(motion)
    source_frame_mm = positions @ motion.to_yup * 1000.0  # row form of to_yup.T @ p

    raw = read_h36m_expmap_array(path)
    parent, offset, expmap_ind = _ref_some_variables()
    channels = _ref_revert_coordinate_space(raw, np.eye(3), np.zeros(3))
    reference = np.stack([_ref_fkl(channels[t], parent, offset, expmap_ind) for t in range(len(raw))])
    np.testing.assert_allclose(source_frame_mm, reference, atol=1e-3)  # 1 micrometre
    # The root composition matters: the root moved and turned.
    assert np.linalg.norm(reference[-1, 0] - reference[0, 0]) > 10.0


def test_h36m_first_frame_is_the_origin(tmp_path):
    values = _random_h36m(4)
    values[0, :6] = 0.0  # as in every file of the release
    motion = read_h36m_expmap(_write(tmp_path / "a.txt", values))
    np.testing.assert_allclose(motion.root_position_m[0], 0.0)
    np.testing.assert_allclose(motion.local_rotations[0, 0], np.eye(3), atol=1e-12)


@pytest.mark.parametrize("suffix", [".txt", ".txt.xz"])
def test_cmu_reader_shapes_and_bones(tmp_path, suffix):
    values = _random_cmu(6)
    motion = read_cmu_expmap(_write(tmp_path / f"walking_1{suffix}", values))
    assert motion.skeleton is CMU_SKELETON and motion.fps == 120.0
    assert motion.local_rotations.shape == (6, 38, 3, 3) and motion.root_position_m.shape == (6, 3)
    np.testing.assert_allclose(motion.to_yup, np.eye(3))
    np.testing.assert_allclose(motion.root_position_m, values[:, :3] * CMU_UNIT_M, atol=1e-8)
    positions, _ = source_forward_kinematics(motion)
    expected = np.linalg.norm(CMU_SKELETON.offsets_m[1:], axis=-1)
    np.testing.assert_allclose(
        _bone_lengths(positions, CMU_SKELETON.parents), np.broadcast_to(expected, (6, 37)), atol=1e-12
    )


def test_cmu_matches_reference_fkl(tmp_path):
    """Reader + source FK == LearnTrajDep's CMU table with the fkl above (root absolute).

    The upstream CMU fkl reads the root position as columns (2, 1, 0); the data says (0, 1, 2)
    (see the module), and the benchmarks zero the root anyway, so the reference uses 0-2.
    """
    values = _random_cmu(5, seed=4)
    path = _write(tmp_path / "a.txt", values)
    motion = read_cmu_expmap(path)
    positions, _ = source_forward_kinematics(motion)
    raw = np.loadtxt(path, delimiter=",")
    parent, offset, expmap_ind = _ref_some_variables_cmu()
    scaled = raw.copy()
    scaled[:, :3] *= 70.0  # the upstream table is 70 x ASF units
    reference = np.stack([_ref_fkl(scaled[t], parent, offset, expmap_ind) for t in range(len(raw))])
    # The reference's float32 eps in expmap2rotmat costs ~1e-6 relative: 2e-3 units = 1.6 um.
    np.testing.assert_allclose(positions / CMU_UNIT_M * 70.0, reference, atol=2e-3)


def test_cmu_calibration_row_is_dropped(tmp_path):
    values = _random_cmu(4)
    values[0, 3:6] = 0.0
    values[0, :3] = values[1, :3]
    motion = read_cmu_expmap(_write(tmp_path / "a.txt", values))
    assert motion.n_frames == 3
    np.testing.assert_allclose(motion.root_position_m, values[1:, :3] * CMU_UNIT_M, atol=1e-8)


def test_floor_alignment_levels_a_tilted_floor():
    rng = np.random.default_rng(0)
    tilt = np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]])
    feet = np.zeros((400, 2, 3))
    feet[:, :, [0, 2]] = rng.uniform(-1.5, 1.5, (400, 2, 2))
    feet[:, 1, 1] = rng.uniform(0.05, 0.4, 400)  # the other foot in the air
    feet = feet @ tilt.T
    to_yup = _floor_alignment(feet)
    # The prior towards +y biases the fit by about (5 cm / contact spread)^2 of the tilt: < 0.1 deg.
    assert np.degrees(np.arccos(np.clip(to_yup[1] @ tilt[:, 1], -1, 1))) < 0.1
    assert np.ptp((feet @ to_yup.T)[:, 0, 1]) < 0.01
    # A subject standing still gives contacts along a line at most: the prior (+y) stays.
    still = np.zeros((100, 2, 3))
    still[:, 1, 0] = 0.25
    np.testing.assert_allclose(_floor_alignment(still), np.eye(3), atol=1e-9)


@pytest.mark.parametrize("reader, n_columns", [(read_h36m_expmap, 99), (read_cmu_expmap, 117)])
def test_wrong_column_count(tmp_path, reader, n_columns):
    rows = np.zeros((3, n_columns))
    path = _write(tmp_path / "bad.txt.xz", rows)
    with lzma.open(path, "rt") as f:
        text = f.read().splitlines()
    text[1] = text[1] + ",0.5"
    with lzma.open(path, "wt") as f:
        f.write("\n".join(text) + "\n")
    with pytest.raises(InputError) as err:
        reader(path)
    message = str(err.value)
    assert str(path) in message and "line 2" in message
    assert f"{n_columns + 1} comma-separated columns" in message and f"expected {n_columns}" in message


@pytest.mark.parametrize("reader, n_columns", [(read_h36m_expmap, 99), (read_cmu_expmap, 117)])
@pytest.mark.parametrize(
    "bad, words", [("abc", "non-numeric value 'abc'"), ("nan", "NaN or infinite"), ("inf", "NaN or infinite")]
)
def test_bad_values(tmp_path, reader, n_columns, bad, words):
    lines = [",".join(["0.1"] * n_columns)] * 3
    lines[2] = ",".join(["0.1"] * (n_columns - 1) + [bad])
    path = tmp_path / "bad.txt"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as err:
        reader(path)
    assert str(path) in str(err.value) and "line 3" in str(err.value) and words in str(err.value)


@pytest.mark.parametrize("reader", [read_h36m_expmap, read_cmu_expmap, read_h36m_expmap_array])
def test_empty_file(tmp_path, reader):
    path = tmp_path / "empty.txt"
    path.write_text("\n \n")
    with pytest.raises(InputError, match="no motion frames") as err:
        reader(path)
    assert str(path) in str(err.value)


# ---------------------------------------------------------------------------------------------
# Slow tests on the real data
# ---------------------------------------------------------------------------------------------


def _real(relative: str) -> Path:
    path = DATA / relative
    if not path.exists():
        pytest.skip("../shared/data is absent" if not DATA.exists() else f"{relative} is absent")
    return path


def _step_period_s(positions: np.ndarray, left: int, right: int, fps: float) -> float:
    """Time of one step: period of the distance between the ankles (two peaks a stride)."""
    separation = np.linalg.norm(positions[:, left] - positions[:, right], axis=-1)
    separation = separation - separation.mean()
    auto = np.correlate(separation, separation, "full")[len(separation) - 1 :]
    lo, hi = int(0.3 * fps), int(1.5 * fps)
    return (lo + int(np.argmax(auto[lo:hi]))) / fps


def _check_walk(motion: SourceMotion, head: str, ankles: tuple[str, str], feet: list[str]) -> dict[str, float]:
    skel = motion.skeleton
    positions, rotations = source_forward_kinematics(motion)
    root = positions[:, 0]
    feet_idx = [skel.index(n) for n in feet]
    step = np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=-1) * motion.fps
    foot_speed = np.linalg.norm(np.diff(positions[:, feet_idx], axis=0), axis=-1) * motion.fps
    # No spinning: mean rate of change of the heading (the root's +z, the toes' direction,
    # projected on the floor).
    forward = rotations[:, 0, :, 2]
    heading = np.unwrap(np.arctan2(forward[:, 0], forward[:, 2]))
    lowest = positions[:, feet_idx, 1].min(axis=1)
    return {
        "speed": float(step.mean()),
        "height": float(np.median(positions[:, skel.index(head), 1] - positions[:, feet_idx, 1].mean(axis=1))),
        "stance_speed": float(np.median(foot_speed.min(axis=1))),
        "turn_rate": float(np.abs(np.diff(heading)).mean() * motion.fps),
        "floor_range": float(np.subtract(*np.percentile(lowest, [95, 5]))),
        "step_s": _step_period_s(positions, skel.index(ankles[0]), skel.index(ankles[1]), motion.fps),
    }


@pytest.mark.slow
def test_h36m_s11_walking():
    motion = read_h36m_expmap(_real("h36m/S11/walking_1.txt.xz"))
    assert motion.n_frames == 1637
    stats = _check_walk(
        motion, "HeadSite", ("LeftFoot", "RightFoot"), ["RightFoot", "RightToeBase", "LeftFoot", "LeftToeBase"]
    )
    # S11 walks laps of the capture volume at 0.93 m/s (S1-S9: 0.6-1.0 m/s), so the bound is 0.8.
    assert 0.8 < stats["speed"] < 2.0, stats
    assert 1.3 < stats["height"] < 1.9, stats  # HeadSite above the feet: 1.51 m
    # Increments composed right: the stance foot stays put (0.05 m/s vs 0.3-1.0 m/s when any
    # convention is flipped) and the levelled floor is flat (2 cm vs 0.47 m unlevelled).
    assert stats["stance_speed"] < 0.15 and stats["floor_range"] < 0.05, stats
    assert stats["turn_rate"] < 1.5, stats  # laps of the capture volume: 0.85 rad/s
    # 50 fps: one step takes 0.6 s (30 frames), a normal cadence.
    assert 0.45 < stats["step_s"] < 0.8, stats


@pytest.mark.slow
def test_cmu_walking():
    path = _real("cmu/expmap/test/walking/walking_1.txt.xz")
    motion = read_cmu_expmap(path)
    assert motion.n_frames == 358  # 359 rows less the calibration row
    stats = _check_walk(motion, "head_end", ("lfoot", "rfoot"), ["lfoot", "ltoes", "rfoot", "rtoes"])
    assert 1.0 < stats["speed"] < 2.0, stats  # 1.29 m/s with 120 fps and 5.644 cm units
    assert 1.3 < stats["height"] < 1.9, stats  # head_end above the feet: 1.37 m
    assert stats["stance_speed"] < 0.3 and stats["floor_range"] < 0.06, stats
    assert stats["turn_rate"] < 1.5, stats  # a straight walk
    # 120 fps: one step takes 0.56 s (67 frames); at 60 fps it would be a 1.1 s step.
    assert 0.45 < stats["step_s"] < 0.8, stats
