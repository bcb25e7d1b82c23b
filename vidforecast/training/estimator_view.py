"""Mocap poses as the CPU estimator would report them: the same body, its joint layout.

The CPU estimator (``inputs/blazepose_smpl.py``) solves SMPL rotations from BlazePose's landmarks
with the position-based retargeting (``datasets/retarget.py`` :func:`pose_from_positions`) and
its own joint map: no hand landmarks, so the wrists stay straight; the chest on the trunk line
three quarters of the way up; the neck at mid-shoulder; the pelvis at mid-hip. Retargeted mocap
has other end joints (Human3.6M and CMU bend the wrists, Bandai-Namco turns the collars). A model
trained on mocap alone meets estimator poses it has never seen (wrists exactly straight for
seconds) and "corrects" them: a person standing still at a table had their elbows moved by 23-33
mm in the first forecast frame.

:func:`estimator_view` re-solves a pose through that joint map from the joint positions of the pose
itself: the same bones where the estimator sees them, the estimator's rotations where it does not.
"""

from __future__ import annotations

import numpy as np

from vidforecast.core import skeleton as smpl
from vidforecast.core.rotations import matrix_to_aa
from vidforecast.datasets.retarget import pose_from_positions, with_virtual_joints
from vidforecast.inputs.blazepose_smpl import BLAZEPOSE, VIRTUAL_JOINTS, virtual_joint_weights

# The SMPL joints standing for BlazePose's landmarks (the SMPL joint sits where the landmark does),
# under the landmarks' names, so that BlazePose's own virtual joints and map apply unchanged.
_LANDMARK_OF_SMPL = {
    **{f"{side}_{j}": f"{side}_{j}" for side in ("left", "right") for j in ("hip", "knee", "ankle")},
    **{f"{side}_{j}": f"{side}_{j}" for side in ("left", "right") for j in ("shoulder", "elbow", "wrist")},
    "left_foot": "left_foot_index",
    "right_foot": "right_foot_index",
    "head": "left_ear",  # the two ears' mean is BlazePose's head point: both at SMPL's head joint
}
_LANDMARKS = [*_LANDMARK_OF_SMPL.values(), "right_ear"]
_SMPL_COLUMNS = [smpl.JOINT_NAMES.index(k) for k in _LANDMARK_OF_SMPL] + [smpl.JOINT_NAMES.index("head")]
_WEIGHTS = virtual_joint_weights(_LANDMARKS)


def estimator_view(pose_aa: np.ndarray) -> np.ndarray:
    """(..., 72) SMPL axis-angle poses -> the same poses through the estimator's joint map (..., 72)."""
    pose = np.asarray(pose_aa, dtype=np.float64)
    flat = pose.reshape(-1, 72)
    joints = smpl.forward_kinematics_np(flat)  # (F, 24, 3), root at the origin
    points, names = with_virtual_joints(joints[:, _SMPL_COLUMNS], _LANDMARKS, _WEIGHTS, list(VIRTUAL_JOINTS))
    local = pose_from_positions(points, names, BLAZEPOSE).local_rotations
    return matrix_to_aa(local).reshape(pose.shape)
