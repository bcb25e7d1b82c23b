"""The SMPL 24-joint skeleton: tree, mean-shape rest offsets and batched forward kinematics.

The project never ships or needs SMPL model files: the skeleton is the SMPL mean shape's
joint tree. A user who has their own SMPL model can get shape-specific rest joints from
``betas`` with :func:`user_rest_joints`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation
from smplx.lbs import batch_rigid_transform, batch_rodrigues

from vidforecast.core.errors import InputError

JOINT_NAMES: tuple[str, ...] = (
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hand",
    "right_hand",
)
N_JOINTS = 24
PARENTS = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21])

# Parent-relative rest offsets of the SMPL mean shape, metres, y up, the body facing +z with
# its left side at +x. Provenance: Stanford-TML/EDGE vis.py (MIT), identical to motion-studio
# 0.1.3 motion_utils.SMPL_OFFSETS_YUP (MIT); derived from the SMPL mean shape (shipped to this
# project as shared/data/smpl_reference/smpl24_offsets_edge.json).
REST_OFFSETS_M = np.array(
    [
        (0.00000000, 0.00000000, 0.00000000),
        (0.05858135, -0.08228004, -0.01766408),
        (-0.06030973, -0.09051332, -0.01354254),
        (0.00443945, 0.12440352, -0.03838522),
        (0.04345142, -0.38646945, 0.00803700),
        (-0.04325663, -0.38368791, -0.00484304),
        (0.00448844, 0.13795640, 0.02682033),
        (-0.01479032, -0.42687458, -0.03742800),
        (0.01905555, -0.42004550, -0.03456167),
        (-0.00226458, 0.05603239, 0.00285505),
        (0.04105436, -0.06028581, 0.12204243),
        (-0.03483987, -0.06210566, 0.13032329),
        (-0.01339020, 0.21163553, -0.03346758),
        (0.07170245, 0.11399969, -0.01889817),
        (-0.08295366, 0.11247234, -0.02370739),
        (0.01011321, 0.08893734, 0.05040987),
        (0.12292141, 0.04520509, -0.01904600),
        (-0.11322832, 0.04685326, -0.00847207),
        (0.25533190, -0.01564902, -0.02294649),
        (-0.26012748, -0.01436928, -0.03126873),
        (0.26570925, 0.01269811, -0.00737473),
        (-0.26910836, 0.00679372, -0.00602676),
        (0.08669055, -0.01063603, -0.01559429),
        (-0.08875370, -0.00865157, -0.01010708),
    ]
)


def rest_joints(offsets_m: np.ndarray = REST_OFFSETS_M) -> np.ndarray:
    """(24, 3) rest joint positions relative to the pelvis, metres."""
    joints = np.zeros((N_JOINTS, 3))
    for j in range(1, N_JOINTS):
        joints[j] = joints[PARENTS[j]] + offsets_m[j]
    return joints


REST_JOINTS_M = rest_joints()
# hip -> knee -> ankle, mean of both legs: scales source trajectories to SMPL proportions
LEG_LENGTH_M = float(np.linalg.norm(REST_OFFSETS_M[[4, 5, 7, 8]], axis=1).sum() / 2)


@dataclass
class PosedSkeleton:
    """Forward-kinematics result.

    joints_m: (..., 24, 3) joint positions, metres, in the frame of the translation.
    global_rotations: (..., 24, 3, 3) each joint's rotation in that frame.
    """

    joints_m: torch.Tensor
    global_rotations: torch.Tensor


def forward_kinematics(
    pose_aa: torch.Tensor,
    translation_m: torch.Tensor | None = None,
    rest_joints_m: torch.Tensor | np.ndarray | None = None,
) -> PosedSkeleton:
    """Joint positions and global rotations from SMPL pose parameters.

    pose_aa: (..., 72) axis-angle, global orientation first.
    translation_m: (..., 3) pelvis position (metres); None puts the pelvis at the origin.
    rest_joints_m: (24, 3) or (..., 24, 3) rest joints (pelvis-relative); default mean shape.
    """
    batch_shape = pose_aa.shape[:-1]
    flat = pose_aa.reshape(-1, N_JOINTS, 3)
    n = flat.shape[0]
    rot = batch_rodrigues(flat.reshape(-1, 3)).reshape(n, N_JOINTS, 3, 3)
    if rest_joints_m is None:
        rest_joints_m = REST_JOINTS_M
    rest = torch.as_tensor(rest_joints_m, dtype=pose_aa.dtype, device=pose_aa.device)
    rest = rest - rest[..., :1, :]
    rest = rest.expand(batch_shape + (N_JOINTS, 3)).reshape(n, N_JOINTS, 3)
    parents = torch.as_tensor(PARENTS, device=pose_aa.device)
    joints, transforms = batch_rigid_transform(rot, rest, parents, dtype=pose_aa.dtype)
    if translation_m is not None:
        joints = joints + translation_m.reshape(n, 1, 3)
    return PosedSkeleton(
        joints_m=joints.reshape(batch_shape + (N_JOINTS, 3)),
        global_rotations=transforms[..., :3, :3].reshape(batch_shape + (N_JOINTS, 3, 3)),
    )


def _depth_levels(parents: np.ndarray) -> list[np.ndarray]:
    """The joints grouped by their depth in the tree (the root alone first): each group's parents
    are all in earlier groups, so a group is posed in one batched step."""
    depth = np.zeros(len(parents), dtype=int)
    for j in range(1, len(parents)):
        depth[j] = depth[parents[j]] + 1
    return [np.flatnonzero(depth == d) for d in range(1, depth.max() + 1)]


_LEVELS = _depth_levels(PARENTS)  # 8 levels for SMPL's 23 non-root joints


def _chains(parents: np.ndarray) -> np.ndarray:
    """(J, J) 0/1: row j marks the bones (named by their child joint) on the way from the root to j."""
    chains = np.zeros((len(parents), len(parents)))
    for j in range(1, len(parents)):
        chains[j] = chains[parents[j]]
        chains[j, j] = 1.0
    return chains


_CHAINS = _chains(PARENTS)
_BONES_M = REST_JOINTS_M - REST_JOINTS_M[PARENTS.clip(0)]  # each joint's offset from its parent at rest
# Only a joint's parents' global rotations place it: the deepest level's own (the hands') are never used.
_TURNED_LEVELS = [level for level in _LEVELS if np.isin(level, PARENTS).any()]


def forward_kinematics_np(pose_aa: np.ndarray, translation_m: np.ndarray | None = None) -> np.ndarray:
    """Numpy form of :func:`forward_kinematics` (mean shape): (..., 72) [+ (..., 3)] -> (..., 24, 3)
    joint positions in metres. The global rotations a tree level at a time, then every bone turned
    by its parent's and summed along each joint's chain in two batched products: on the few poses
    of one forecast a torch call per joint costs more than the arithmetic (the stream engine's
    per-frame budget). A NaN or inf anywhere in a pose makes all of that pose's joints NaN (the
    chains' product takes every bone); inputs and forecasts are checked finite before and after."""
    pose = np.asarray(pose_aa, dtype=np.float64)
    batch_shape = pose.shape[:-1]
    rot = Rotation.from_rotvec(pose.reshape(-1, 3)).as_matrix().reshape(-1, N_JOINTS, 3, 3)
    glob = rot.copy()  # the root's global rotation is its own; the levels below are turned in order
    for level in _TURNED_LEVELS:
        glob[:, level] = glob[:, PARENTS[level]] @ rot[:, level]
    bones = np.einsum("nkab,kb->nka", glob[:, PARENTS[1:]], _BONES_M[1:])
    joints = np.einsum("jk,nka->nja", _CHAINS[:, 1:], bones)
    if translation_m is not None:
        joints = joints + np.asarray(translation_m, dtype=np.float64).reshape(-1, 1, 3)
    return joints.reshape(batch_shape + (N_JOINTS, 3))


def user_rest_joints(model_path: str | Path, betas: np.ndarray | None = None, gender: str = "neutral") -> np.ndarray:
    """(24, 3) pelvis-relative rest joints of the user's own SMPL model for ``betas``.

    Optional: needs the user's licensed SMPL model file (``.pkl`` or ``.npz``), or a folder
    holding ``smpl/SMPL_<GENDER>.pkl`` as smplx expects.
    """
    import smplx

    path = Path(model_path)
    if not path.exists():
        raise InputError(path, "does not exist; pass the path of your own SMPL model file (SMPL_NEUTRAL.pkl or .npz)")
    if path.is_file() and path.suffix not in (".pkl", ".npz"):
        raise InputError(path, "is not an SMPL model file (expected a .pkl or .npz from the SMPL website)")
    try:
        model = smplx.create(str(path), model_type="smpl", gender=gender, num_betas=10)
    except Exception as err:  # smplx reports a missing file as "Unknown model type"
        raise InputError(path, f"could not be loaded as an SMPL model ({type(err).__name__}: {err})") from err
    b = torch.zeros(1, 10) if betas is None else torch.as_tensor(np.asarray(betas, np.float32).reshape(1, -1)[:, :10])
    with torch.no_grad():
        out = model(betas=b, return_verts=False)
    joints = out.joints[0, :N_JOINTS].numpy().astype(np.float64)
    return joints - joints[:1]
