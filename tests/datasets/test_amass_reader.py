import io
import lzma
from pathlib import Path

import numpy as np
import pytest

from vidforecast.core.errors import InputError
from vidforecast.core.rotations import aa_to_matrix
from vidforecast.datasets.amass import read_amass
from vidforecast.geometry.camera import SMPL_PELVIS_REST_M


def write_npz(path: Path, **arrays) -> Path:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(lzma.compress(buf.getvalue()) if path.suffix == ".xz" else buf.getvalue())
    return path


def amass_arrays(n_frames: int = 5, n_pose: int = 156, seed: int = 0, rate_key: str = "mocap_framerate"):
    rng = np.random.default_rng(seed)
    poses = rng.normal(scale=0.3, size=(n_frames, n_pose))
    poses[:, :3] = [np.pi / 2, 0.0, 0.0]  # Rx(+90): how AMASS stands a y-up body model up along +z
    trans = np.stack([np.arange(n_frames) * 0.1, np.full(n_frames, 2.0), np.full(n_frames, 0.9)], axis=1)
    return {
        "poses": poses,
        "trans": trans,
        rate_key: np.array(120.0),
        "betas": np.zeros(16),
        "gender": np.array("male"),
    }


@pytest.mark.parametrize(
    "name,rate_key", [("clip_poses.npz", "mocap_framerate"), ("clip_poses.npz.xz", "mocap_frame_rate")]
)
def test_reads_smplh_and_converts_z_up_to_y_up(tmp_path, name, rate_key):
    arrays = amass_arrays(rate_key=rate_key)
    motion = read_amass(write_npz(tmp_path / name, **arrays))
    assert motion.fps == 120.0 and motion.name == "clip_poses" and motion.n_frames == 5
    assert motion.pose_aa.shape == (5, 72) and motion.pose_aa.dtype == np.float32
    assert motion.translation_m.dtype == np.float32
    # Body joints 1-21 unchanged, SMPL hands (22, 23) zero for SMPL-H input.
    assert np.allclose(motion.pose_aa[:, 3:66], arrays["poses"][:, 3:66], atol=1e-6)
    assert np.all(motion.pose_aa[:, 66:] == 0)
    # The standing body (spine along +z in AMASS) has its spine along +y after conversion.
    root = aa_to_matrix(motion.pose_aa[:, :3].astype(np.float64))
    assert np.allclose(root @ [0.0, 1.0, 0.0], [0.0, 1.0, 0.0], atol=1e-6)
    assert np.allclose(root, np.eye(3), atol=1e-6)
    # Pelvis = trans + J0, then z-up -> y-up: (x, y, z) -> (x, z, -y).
    pelvis = arrays["trans"] + SMPL_PELVIS_REST_M
    assert np.allclose(motion.translation_m, np.stack([pelvis[:, 0], pelvis[:, 2], -pelvis[:, 1]], 1), atol=1e-6)


def test_global_orientation_is_premultiplied_by_the_fix(tmp_path):
    arrays = amass_arrays(seed=1)
    arrays["poses"][:, :3] = np.random.default_rng(2).normal(size=(5, 3))
    motion = read_amass(write_npz(tmp_path / "a.npz", **arrays))
    fix = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=float)  # -90 degrees about x
    expected = fix @ aa_to_matrix(arrays["poses"][:, :3])
    assert np.allclose(aa_to_matrix(motion.pose_aa[:, :3].astype(np.float64)), expected, atol=1e-5)


def test_smpl_72_keeps_its_hands(tmp_path):
    arrays = amass_arrays(n_pose=72)
    motion = read_amass(write_npz(tmp_path / "smpl.npz", **arrays))
    assert np.allclose(motion.pose_aa[:, 66:], arrays["poses"][:, 66:], atol=1e-6)


@pytest.mark.parametrize(
    "change,message",
    [
        (lambda a: a.pop("poses"), "no 'poses'"),
        (lambda a: a.pop("trans"), "no 'trans'"),
        (lambda a: a.pop("mocap_framerate"), "no frame rate"),
        (lambda a: a.update(poses=a["poses"][:, :60]), "'poses' has shape"),
        (lambda a: a.update(trans=a["trans"][:3]), "'trans' has shape"),
        (lambda a: a["poses"].__setitem__((2, 7), np.nan), "NaN"),
    ],
)
def test_bad_input_is_an_input_error(tmp_path, change, message):
    arrays = amass_arrays()
    change(arrays)
    with pytest.raises(InputError, match=rf"bad\.npz.*{message}"):
        read_amass(write_npz(tmp_path / "bad.npz", **arrays))


def test_not_an_npz_is_an_input_error(tmp_path):
    (tmp_path / "junk.npz").write_text("hello")
    with pytest.raises(InputError, match="not a readable .npz"):
        read_amass(tmp_path / "junk.npz")
