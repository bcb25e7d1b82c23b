from pathlib import Path

import numpy as np
import pytest
from helpers import write_text

from vidforecast.core.errors import InputError
from vidforecast.datasets.bvh import read_bvh
from vidforecast.datasets.source import source_forward_kinematics

# Root: 6 channels with X Z Y rotation order; Spine: 6 channels whose positions repeat the
# offset (as Bandai-Namco writes them); Head: 3 channels in the order X Z Y.
HIERARCHY = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Xrotation Zrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 20 0
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    JOINT Head
    {
      OFFSET 0 20 0
      CHANNELS 3 Xrotation Zrotation Yrotation
      End Site
      {
        OFFSET 0 15 0
      }
    }
  }
  JOINT LeftUpLeg
  {
    OFFSET 10 -5 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT LeftLeg
    {
      OFFSET 0 -45 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      End Site
      {
        OFFSET 0 -45 0
      }
    }
  }
}
"""
# Frame 1: root at (0, 100, 0) cm turned Ry(90); Spine Rz(90); Head X=90, Z=90 -> Rx @ Rz.
FRAMES = [
    "1 100 2  0 0 0   0 20 0  0 0 0   0 0 0   0 0 0   0 0 0",
    "0 100 0  0 0 90  0 20 0  90 0 0  90 90 0  0 0 0   0 0 0",
]


def write_bvh(path: Path, hierarchy: str = HIERARCHY, frames=FRAMES, n_frames=None, frame_time="0.0333333"):
    n = len(frames) if n_frames is None else n_frames
    text = hierarchy + f"MOTION\nFrames: {n}\nFrame Time: {frame_time}\n" + "\n".join(frames) + "\n"
    return write_text(path, text)


@pytest.mark.parametrize("name", ["clip.bvh", "clip.bvh.xz"])
def test_structure_frames_and_fps(tmp_path, name):
    motion = read_bvh(write_bvh(tmp_path / name), unit_m=0.01)
    skel = motion.skeleton
    assert skel.joint_names == ("Hips", "Spine", "Head", "Head_end", "LeftUpLeg", "LeftLeg", "LeftLeg_end")
    assert skel.parents.tolist() == [-1, 0, 1, 2, 0, 4, 5]
    assert np.allclose(skel.offsets_m[3], [0, 0.15, 0]) and np.allclose(skel.offsets_m[1], [0, 0.2, 0])
    assert motion.n_frames == 2 and motion.fps == 30.0
    assert motion.local_rotations.shape == (2, 7, 3, 3)
    assert np.allclose(motion.to_yup, np.eye(3))


def test_forward_kinematics_matches_hand_computed_positions(tmp_path):
    motion = read_bvh(write_bvh(tmp_path / "clip.bvh"), unit_m=0.01)
    pos, _ = source_forward_kinematics(motion)
    # Rest frame: everything straight up from the root at (1, 100, 2) cm.
    assert np.allclose(pos[0, :4], np.array([[1, 100, 2], [1, 120, 2], [1, 140, 2], [1, 155, 2]]) / 100)
    # Frame 1 by hand: Ry(90) (x,y,z)->(z,y,-x), Rz(90) (x,y,z)->(-y,x,z), Rx(90) (x,y,z)->(x,-z,y).
    # Spine: Ry90 (0,20,0) = (0,20,0). Head: Ry90 Rz90 (0,20,0) = Ry90 (-20,0,0) = (0,0,20).
    # Head_end: Ry90 Rz90 Rx90 Rz90 (0,15,0) = Ry90 Rz90 Rx90 (-15,0,0) = Ry90 Rz90 (-15,0,0) = (0,-15,0).
    expected = np.array([[0, 100, 0], [0, 120, 0], [0, 120, 20], [0, 105, 20]]) / 100
    assert np.allclose(pos[1, :4], expected, atol=1e-9)
    # Legs untouched but turned with the root: the left hip (10,-5,0) -> (0,-5,-10).
    assert np.allclose(pos[1, 4], np.array([0, 95, -10]) / 100, atol=1e-9)


def test_unit_is_guessed_from_the_skeleton_size(tmp_path):
    motion = read_bvh(write_bvh(tmp_path / "clip.bvh"))
    assert np.allclose(motion.skeleton.offsets_m[1], [0, 0.2, 0])  # centimetres
    assert np.allclose(motion.root_position_m[0], [0.01, 1.0, 0.02])


def test_static_root_above_the_animated_hips_is_folded_into_it(tmp_path):
    """Bandai-Namco layout: ROOT stays at the origin, its only child Hips carries the path."""
    hierarchy = """HIERARCHY
ROOT joint_Root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Hips
  {
    OFFSET 0 90 0
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 80 0
    }
  }
}
"""
    frames = [f"0 0 0 0 0 0  {x} 90 {2 * x} 0 0 {10 * x}" for x in range(5)]
    motion = read_bvh(write_bvh(tmp_path / "bn.bvh", hierarchy, frames), unit_m=0.01)
    assert motion.skeleton.joint_names == ("Hips", "Hips_end")
    assert np.allclose(motion.root_position_m[:, 0], np.arange(5) / 100)
    assert np.allclose(motion.root_position_m[:, 2], 2 * np.arange(5) / 100)
    pos, _ = source_forward_kinematics(motion)
    assert np.allclose(pos[:, 1, 1], 1.7)


def test_truncated_file_names_the_file_and_counts(tmp_path):
    path = write_bvh(tmp_path / "short.bvh", n_frames=3)
    with pytest.raises(InputError, match=r"short\.bvh.*truncated.*3.*2"):
        read_bvh(path)


def test_line_with_wrong_value_count_names_the_line(tmp_path):
    path = write_bvh(tmp_path / "bad.bvh", frames=[FRAMES[0], FRAMES[1] + " 7"])
    n_line = HIERARCHY.count("\n") + 5  # MOTION, Frames, Frame Time, first frame, then this one
    with pytest.raises(InputError, match=rf"line {n_line} has 22 values.*21 channels"):
        read_bvh(path)


def test_unbalanced_braces_and_unknown_channels_are_input_errors(tmp_path):
    missing_close = HIERARCHY.rsplit("}", 1)[0]
    with pytest.raises(InputError, match="unbalanced braces.*Hips.*line 2"):
        read_bvh(write_bvh(tmp_path / "open.bvh", missing_close))
    with pytest.raises(InputError, match="unbalanced braces"):
        read_bvh(write_bvh(tmp_path / "extra.bvh", HIERARCHY + "}\n"))
    with pytest.raises(InputError, match="unknown channel name 'Wrotation'"):
        read_bvh(
            write_bvh(
                tmp_path / "chan.bvh",
                HIERARCHY.replace(
                    "Xrotation Zrotation Yrotation\n      End", "Wrotation Zrotation Yrotation\n      End"
                ),
            )
        )
    with pytest.raises(InputError, match="no MOTION"):
        (tmp_path / "none.bvh").write_text(HIERARCHY)
        read_bvh(tmp_path / "none.bvh")


def _leg_length(motion, knee: str, ankle: str) -> float:
    """Thigh + shank: the offsets of the knee and the ankle joints."""
    skel = motion.skeleton
    return float(sum(np.linalg.norm(skel.offsets_m[skel.index(j)]) for j in (knee, ankle)))


@pytest.mark.slow
def test_real_bandai_namco_walk(shared_data):
    motion = read_bvh(shared_data / "bandai_namco/dataset-1/dataset-1_walk_normal_001.bvh.xz")
    names = motion.skeleton.joint_names
    assert motion.fps == 30.0 and names[0] == "Hips" and len(names) == 26  # 21 joints + 5 End Sites
    assert 0.7 < _leg_length(motion, "LowerLeg_L", "Foot_L") < 1.0
    pos, _ = source_forward_kinematics(motion)
    head, feet = pos[:, names.index("Head"), 1], pos[:, [names.index("Foot_L"), names.index("Foot_R")], 1]
    assert np.all(head > feet.max(axis=1) + 1.0)  # y is up
    assert np.linalg.norm(pos[-1, 0, [0, 2]] - pos[0, 0, [0, 2]]) > 2.0  # walks several metres


@pytest.mark.slow
def test_real_cmu_bvh(shared_data):
    motion = read_bvh(shared_data / "cmu/asfamc/01_01.bvh.xz")
    names = motion.skeleton.joint_names
    assert motion.fps == 120.0 and len(names) == 38
    assert 0.7 < _leg_length(motion, "LeftLeg", "LeftFoot") < 1.0
    pos, _ = source_forward_kinematics(motion)
    head, feet = pos[:, names.index("Head"), 1], pos[:, [names.index("LeftFoot"), names.index("RightFoot")], 1]
    assert np.all(head > feet.max(axis=1) + 1.0)
