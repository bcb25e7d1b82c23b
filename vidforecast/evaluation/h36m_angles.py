"""The ``"h36m-euler"`` metric: Martinez et al.'s Euler-angle error (the 2CH-TR paper's tables).

Jain et al. 2016 (S-RNN), as ported by Martinez et al. 2017 (una-dinosauria/human-motion-prediction):
every exp-map triplet (columns 3..98, root rotation included, the loop
``for k in np.arange(3, 97, 3)``) -> ``expmap2rotmat`` -> ``rotmat2euler``; columns 0..5 set
to 0 in prediction and truth; per window, the columns whose standard deviation over that
window's 25 ground-truth future frames exceeds 1e-4 are kept (``src/baselines.py``,
``running_average``: ``np.std(dec_out[i], 0) > 1e-4``); the Euclidean norm over those columns
per frame; the mean over the 8 windows. Radians.

The Euler conversions live here rather than in :mod:`vidforecast.core.rotations`: their convention
(``R.T = Rz(E3) Ry(E2) Rx(E1)``, from Jain's Matlab code) is this metric's definition and
nothing else in the project uses it; general Euler orders go through scipy directly.
The exp-map <-> matrix maps are :func:`vidforecast.core.rotations.aa_to_matrix` and
:func:`~vidforecast.core.rotations.matrix_to_aa` (exact Rodrigues; see :func:`expmap_to_euler`).
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from vidforecast.core.rotations import aa_to_matrix, matrix_to_aa
from vidforecast.evaluation.h36m_data import FIRST_ROTATION_COLUMN, N_ROTATIONS, check_columns, check_pair

STD_THRESHOLD = 1e-4  # Martinez / Jain: Euler columns with a smaller std are left out
GIMBAL_LOCK_COS = 1e-6  # below this cos(E2), rotmat_to_euler switches to a stable conversion
ROOT_COLUMNS = 6  # root position and rotation: zeroed in prediction and truth (translate.py)


def rotmat_to_euler(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 3) Euler angles (E1, E2, E3), radians.

    Martinez et al.'s ``rotmat2euler`` (Jain's ``RotMat2Euler.m``), vectorised:
    ``E2 = -asin(R[0,2])``, ``E1 = atan2(R[1,2], R[2,2])``, ``E3 = atan2(R[0,1], R[0,0])``
    (their division of both atan2 arguments by ``cos E2 >= 0`` changes nothing), i.e.
    ``R.T = Rz(E3) Ry(E2) Rx(E1)`` -- scipy's extrinsic ``"xyz"`` angles of ``R.T``;
    E2 in [-pi/2, pi/2], E1 and E3 in (-pi, pi].

    Near gimbal lock (``cos E2 < 1e-6``) those formulas take E1 and E3 from entries of size
    ``cos E2`` and return noise; there we use scipy's stable conversion, which sets E3 to 0 at
    the lock. (The reference's own special case, taken only when ``R[0,2]`` is exactly +-1,
    returns ``E1 = atan2(R[0,1], R[0,2])``, which is 0 or pi whatever the rotation, so it is
    not reproduced. No frame of the release comes within 1e-6 of the lock: both give the same
    numbers on the data.)
    """
    rot = np.asarray(rot, dtype=np.float64)
    e2 = -np.arcsin(np.clip(rot[..., 0, 2], -1.0, 1.0))
    e1 = np.arctan2(rot[..., 1, 2], rot[..., 2, 2])
    e3 = np.arctan2(rot[..., 0, 1], rot[..., 0, 0])
    out = np.stack([e1, e2, e3], axis=-1)
    locked = np.hypot(rot[..., 0, 0], rot[..., 0, 1]) < GIMBAL_LOCK_COS
    if np.any(locked):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # scipy's "Gimbal lock detected"
            out[locked] = Rotation.from_matrix(np.swapaxes(rot[locked], -1, -2)).as_euler("xyz")
    return out


def euler_to_rotmat(euler: np.ndarray) -> np.ndarray:
    """(..., 3) Euler angles (E1, E2, E3) of :func:`rotmat_to_euler` -> (..., 3, 3) matrices.

    ``R = (Rz(E3) Ry(E2) Rx(E1)).T``.
    """
    euler = np.asarray(euler, dtype=np.float64)
    flat = euler.reshape(-1, 3)
    mats = Rotation.from_euler("xyz", flat).as_matrix().transpose(0, 2, 1)
    return mats.reshape(euler.shape[:-1] + (3, 3))


def expmap_to_euler(r: np.ndarray) -> np.ndarray:
    """(..., 3) exp-map -> (..., 3) Euler angles: ``rotmat2euler(expmap2rotmat(r))``.

    Martinez's ``expmap2rotmat`` is Rodrigues' formula, ``R = I + sin(t) K + (1 - cos(t)) K^2``
    with ``K`` the cross-product matrix of the axis, but it divides by ``|r| + eps32`` to get
    the axis, which shrinks it by up to 1.2e-7 / |r| (matrices off by at most 3.3e-7, not
    quite orthogonal, at small angles); we use the exact map (:func:`~vidforecast.core.rotations.aa_to_matrix`).
    The difference moves the protocol errors by less than 1e-6, so the project's one exp-map
    conversion serves here too.
    """
    return rotmat_to_euler(aa_to_matrix(r))


def euler_to_expmap(euler: np.ndarray) -> np.ndarray:
    """(..., 3) Euler angles -> (..., 3) exp-map (angle in [0, pi]), the inverse of :func:`expmap_to_euler`."""
    return matrix_to_aa(euler_to_rotmat(euler))


def euler_channels(frames: np.ndarray) -> np.ndarray:
    """(..., 99) H3.6M exp-map frames -> (..., 99) the Euler form the error is computed on.

    Columns 3..98 (32 triplets: root rotation and the 31 joints) become Euler angles; columns
    0..5 (root position and rotation) are then set to zero, as in Martinez's ``translate.py``.
    """
    frames = np.asarray(frames, dtype=np.float64)
    check_columns(frames)
    lead = frames.shape[:-1]
    out = np.empty_like(frames)
    triplets = frames[..., FIRST_ROTATION_COLUMN:].reshape(lead + (N_ROTATIONS, 3))
    out[..., FIRST_ROTATION_COLUMN:] = expmap_to_euler(triplets).reshape(lead + (3 * N_ROTATIONS,))
    out[..., :ROOT_COLUMNS] = 0.0
    return out


def euler_error(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Martinez / Jain Euler-angle error: (W, T', 99) exp-map pred and truth -> (T',) radians.

    Per window: :func:`euler_channels` of both (Euler angles, columns 0..5 zeroed); keep the
    columns whose std over the window's T' ground-truth frames is > 1e-4; per frame the L2
    norm of the difference over those columns. Returns the mean over the W windows.
    """
    pred, truth = check_pair(pred, truth)
    pe, te = euler_channels(pred), euler_channels(truth)
    used = np.std(te, axis=1, keepdims=True) > STD_THRESHOLD  # (W, 1, 99)
    err = np.sqrt(np.sum(np.where(used, (pe - te) ** 2, 0.0), axis=-1))  # (W, T')
    return err.mean(axis=0)
