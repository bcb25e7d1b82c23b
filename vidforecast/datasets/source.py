"""What every motion reader returns: a source skeleton and its motion, in its own conventions.

A reader turns a file into a :class:`SourceMotion`; :func:`source_forward_kinematics` gives
joint positions and global rotations in one y-up world frame in metres, which is all the
retargeting stage needs from any skeleton.
"""

from __future__ import annotations

import lzma
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vidforecast.core.errors import InputError


@dataclass(frozen=True)
class SourceSkeleton:
    """A kinematic tree in the source's own conventions.

    name: identifies the skeleton family (``"h36m32"``, ``"cmu38"``, ``"bvh"``, ``"asf"``); the
        retargeting tables are keyed by it and by joint names.
    joint_names: (J,) unique names; joints are in topological order (parent before child).
    parents: (J,) int, parent index, -1 for the root (index 0).
    offsets_m: (J, 3) rest offset of each joint from its parent, metres, in the parent's
        local frame (the root's entry is ignored).
    """

    name: str
    joint_names: tuple[str, ...]
    parents: np.ndarray
    offsets_m: np.ndarray

    def index(self, joint_name: str) -> int:
        return self.joint_names.index(joint_name)


@dataclass
class SourceMotion:
    """One clip of motion on a :class:`SourceSkeleton`.

    local_rotations: (F, J, 3, 3) parent-relative rotations (column vectors); for the root,
        its rotation in the source world frame.
    root_position_m: (F, 3) root joint position in the source world frame, metres.
    to_yup: (3, 3) rotation taking the source world frame to the common world frame
        (y up; facing direction unspecified).
    fps: frames per second of the recording.
    """

    skeleton: SourceSkeleton
    local_rotations: np.ndarray
    root_position_m: np.ndarray
    fps: float
    to_yup: np.ndarray = field(default_factory=lambda: np.eye(3))
    source_path: str = ""

    @property
    def n_frames(self) -> int:
        return int(self.local_rotations.shape[0])


def source_forward_kinematics(motion: SourceMotion) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (F, J, 3) metres and global rotations (F, J, 3, 3), in the y-up world.

    ``G_j = G_parent @ L_j`` and ``p_j = p_parent + G_parent @ offset_j``.
    """
    skel = motion.skeleton
    n_frames, n_joints = motion.local_rotations.shape[:2]
    glob = np.empty((n_frames, n_joints, 3, 3))
    pos = np.empty((n_frames, n_joints, 3))
    glob[:, 0] = motion.to_yup @ motion.local_rotations[:, 0]
    pos[:, 0] = motion.root_position_m @ motion.to_yup.T
    for j in range(1, n_joints):
        p = int(skel.parents[j])
        glob[:, j] = glob[:, p] @ motion.local_rotations[:, j]
        pos[:, j] = pos[:, p] + glob[:, p] @ skel.offsets_m[j]
    return pos, glob


def read_bytes(path: str | Path) -> bytes:
    """A file's bytes, decompressed if it is ``.xz``; InputError if it cannot be read."""
    path = Path(path)
    try:
        return lzma.open(path).read() if path.suffix == ".xz" else path.read_bytes()
    except (lzma.LZMAError, EOFError) as err:
        raise InputError(path, f"is not a readable .xz file ({err})") from err
    except OSError as err:
        raise InputError(path, f"cannot be read ({err.strerror or err})") from err


def open_text(path: str | Path) -> str:
    """Read a text file, plain or ``.xz``-compressed, as UTF-8 (latin-1 fallback)."""
    raw = read_bytes(path)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def stem_without_xz(path: str | Path) -> str:
    """``walking_1.txt.xz`` -> ``walking_1``."""
    name = Path(path).name
    if name.endswith(".xz"):
        name = name[:-3]
    return Path(name).stem
