"""The ``"h36m-3d"`` metric: MPJPE of the 32-joint Human3.6M skeleton, millimetres.

Mao et al. 2020 "History repeats itself" (wei-mao-2019/HisRepItself) and Guo et al. 2023
siMLPe (dulucas/siMLPe), on the 256 windows of ``find_indices_256``: root position and rotation
zeroed (siMLPe ``H36MEval._preprocess``: ``pose_info[:, :2] = 0``), forward kinematics of the
32-joint skeleton (Martinez's ``_some_variables`` offsets, millimetres), per-frame mean joint
distance, mean over windows.

The papers call it "MPJPE over 22 joints": the model predicts the 22 joints
:data:`JOINTS_USED_3D`, the others come from the ground truth (0, 1, 6, 11: fixed once the
root is zeroed) or copy a coincident joint (16, 20, 23, 24, 28, 31 <- 13, 19, 22, 13, 27, 30,
``joint_to_ignore`` / ``joint_equal``), and the code then averages over all **32** joints
(``torch.mean(torch.norm(pred - gt, dim=3), dim=2)`` in siMLPe ``exps/baseline_h36m/test.py``
``regress_pred`` and HisRepItself ``main_h36m_3d_eval.py``). For a forecaster of exp-maps this
is exactly the mean over the 32 forward-kinematics joints, which is the default here;
``joints="used22"`` gives the plain mean over the 22.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from vidforecast.core.rotations import aa_to_matrix
from vidforecast.datasets.expmap import H36M_SKELETON
from vidforecast.evaluation.h36m_data import FIRST_ROTATION_COLUMN, N_ROTATIONS, check_columns, check_pair

MM_PER_M = 1000.0

# Joint bookkeeping (indices into the 32-joint tree of H36M_SKELETON).
JOINTS_IGNORED_3D = (0, 1, 6, 11, 16, 20, 23, 24, 28, 31)  # HisRepItself/LearnTrajDep joint_to_ignore
JOINTS_USED_3D = (2, 3, 4, 5, 7, 8, 9, 10, 12, 13, 14, 15, 17, 18, 19, 21, 22, 25, 26, 27, 29, 30)
JOINTS_COPIED_3D = {16: 13, 20: 19, 23: 22, 24: 13, 28: 27, 31: 30}  # joint_to_ignore -> joint_equal


def h36m_positions_mm(frames: np.ndarray) -> np.ndarray:
    """(..., 99) exp-map frames -> (..., 32, 3) joint positions, millimetres, root zeroed.

    Martinez's ``fkl`` (row vectors): ``R_j = expmap2rotmat(r_j) @ R_parent``,
    ``p_j = offset_j @ R_parent + p_parent``, with columns 0..5 (root position and rotation)
    set to zero first, as the 3D protocol does.
    """
    frames = np.asarray(frames, dtype=np.float64)
    check_columns(frames)
    lead = frames.shape[:-1]
    local = aa_to_matrix(frames[..., FIRST_ROTATION_COLUMN:].reshape(lead + (N_ROTATIONS, 3)))
    local[..., 0, :, :] = np.eye(3)  # zeroed root rotation
    offsets = H36M_SKELETON.offsets_m * MM_PER_M
    parents = H36M_SKELETON.parents
    glob = np.empty(lead + (N_ROTATIONS, 3, 3))
    pos = np.empty(lead + (N_ROTATIONS, 3))
    glob[..., 0, :, :] = local[..., 0, :, :]
    pos[..., 0, :] = offsets[0]  # zeroed root position (+ its zero offset)
    for j in range(1, N_ROTATIONS):
        p = int(parents[j])
        pos[..., j, :] = np.einsum("k,...kl->...l", offsets[j], glob[..., p, :, :]) + pos[..., p, :]
        glob[..., j, :, :] = local[..., j, :, :] @ glob[..., p, :, :]
    return pos


def mpjpe_3d(pred: np.ndarray, truth: np.ndarray, joints: Literal["literature", "used22"] = "literature") -> np.ndarray:
    """3D-protocol MPJPE: (W, T', 99) exp-map pred and truth -> (T',) millimetres.

    Forward kinematics with the root zeroed (:func:`h36m_positions_mm`), per-joint distance,
    mean over joints, then over windows. ``joints="literature"`` averages over all 32 joints,
    which is what HisRepItself / siMLPe compute for their "22-joint" MPJPE (the 4 fixed joints
    contribute 0, the 6 duplicated joints repeat their twin's error; see the module docstring);
    ``"used22"`` averages over :data:`JOINTS_USED_3D` only.
    """
    pred, truth = check_pair(pred, truth)
    dist = np.linalg.norm(h36m_positions_mm(pred) - h36m_positions_mm(truth), axis=-1)  # (W, T', 32)
    if joints == "used22":
        dist = dist[..., list(JOINTS_USED_3D)]
    elif joints != "literature":
        raise ValueError(f"joints must be 'literature' or 'used22', got {joints!r}")
    return dist.mean(axis=(0, 2))
