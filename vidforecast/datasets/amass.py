"""AMASS reader: SMPL-H (or SMPL / SMPL-X body) ``.npz`` motion -> :class:`SmplMotion`, y-up.

AMASS stores, per frame, ``poses`` (axis-angle, global orientation first) and ``trans`` in
a z-up world, metres.  ``trans`` is not the pelvis: the body model rotates about its pelvis
rest joint ``J0`` and adds ``trans``, so the pelvis sits at ``trans + J0``.
"""

from __future__ import annotations

import contextlib
import io
import zipfile
from pathlib import Path

import numpy as np

from vidforecast.core.errors import InputError
from vidforecast.core.motion import SmplMotion
from vidforecast.core.rotations import aa_to_matrix, matrix_to_aa
from vidforecast.datasets.source import read_bytes, stem_without_xz
from vidforecast.geometry.camera import SMPL_PELVIS_REST_M

# The pelvis rest position J0 of the mean (zero-beta) body is camera.SMPL_PELVIS_REST_M (metres,
# the body model's own y-up frame; see there for its source).  The reference npz
# ``smplh52_skeleton_hisrepitself_simlpe.npz`` cannot give it: its ``p3d0`` is pelvis-relative
# (``p3d0[0, 0]`` is exactly 0).  The true J0 moves with betas and gender by about a centimetre:
# a constant offset of the whole trajectory, which the model's lack of a body-model file at
# runtime makes us accept.

# AMASS is z-up: a rotation of -90 degrees about x takes +z to +y (and +y to -z).
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

_N_BODY = 22  # SMPL joints 0-21 (pelvis .. wrists) are shared by SMPL, SMPL-H and SMPL-X


def read_amass(path: str | Path) -> SmplMotion:
    """Read an AMASS ``.npz`` (or ``.npz.xz``) into a y-up :class:`SmplMotion`.

    Needs ``poses`` (F, 156) SMPL-H, (F, 72) SMPL or any (F, >=66), ``trans`` (F, 3) metres,
    and ``mocap_framerate`` or ``mocap_frame_rate``; ``betas`` and ``gender`` are not used.
    Returns pose_aa (F, 72) float32 and the pelvis position translation_m (F, 3) float32.
    Raises :class:`InputError` on a missing key, a wrong shape or non-finite values.
    """
    data = _load_npz(path)
    for key in ("poses", "trans"):
        if key not in data:
            raise InputError(path, f"has no {key!r} array (keys: {', '.join(sorted(data)) or 'none'})")
    poses = np.asarray(data["poses"], dtype=np.float64)
    trans = np.asarray(data["trans"], dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] < 3 * _N_BODY or poses.shape[0] == 0:
        raise InputError(
            path, f"'poses' has shape {poses.shape}, expected (frames, 156), (frames, 72) or (frames, at least 66)"
        )
    if trans.shape != (poses.shape[0], 3):
        raise InputError(path, f"'trans' has shape {trans.shape}, expected ({poses.shape[0]}, 3)")
    rate_key = next((k for k in ("mocap_framerate", "mocap_frame_rate") if k in data), None)
    if rate_key is None:
        raise InputError(path, "has no frame rate ('mocap_framerate' or 'mocap_frame_rate')")
    try:
        fps = float(np.asarray(data[rate_key]).reshape(()))
    except (TypeError, ValueError):
        raise InputError(path, f"{rate_key!r} is not a single number") from None
    if not np.all(np.isfinite(poses)) or not np.all(np.isfinite(trans)):
        raise InputError(path, "'poses' or 'trans' holds NaN or infinite values")
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(path, f"has frame rate {fps}, which is not a positive number")

    pose_aa = np.zeros((poses.shape[0], 72))
    pose_aa[:, : 3 * _N_BODY] = poses[:, : 3 * _N_BODY]
    if poses.shape[1] == 72:
        pose_aa[:, 66:] = poses[:, 66:]  # a true SMPL file: joints 22, 23 are its hands
    # Otherwise SMPL joints 22, 23 (hands) stay zero: SMPL-H and SMPL-X replace that single
    # hand joint with finger chains (and SMPL-X puts jaw/eyes at 22-24), so no value maps onto it.
    pose_aa[:, :3] = matrix_to_aa(Z_UP_TO_Y_UP @ aa_to_matrix(poses[:, :3]))
    pelvis = (trans + SMPL_PELVIS_REST_M) @ Z_UP_TO_Y_UP.T
    return SmplMotion(
        pose_aa=pose_aa.astype(np.float32), translation_m=pelvis.astype(np.float32), fps=fps, name=stem_without_xz(path)
    )


def _load_npz(path: str | Path) -> dict[str, np.ndarray]:
    """All arrays of a plain or ``.xz``-compressed npz (object arrays are refused, not unpickled)."""
    path = Path(path)
    raw = read_bytes(path)
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            out = {}
            for key in npz.files:
                # a pickled object array (some files' 'gender') raises ValueError; not needed here
                with contextlib.suppress(ValueError):
                    out[key] = npz[key]
            return out
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as err:
        raise InputError(path, f"is not a readable .npz file ({err})") from err
