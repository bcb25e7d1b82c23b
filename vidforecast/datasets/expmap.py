"""Readers for the two exponential-map text formats of the motion-forecasting literature.

* Human3.6M exp-map release (Fragkiadaki et al. 2015; ``S*/<action>_<1,2>.txt``): 50 fps, 99
  comma-separated values a frame: root displacement increment (3, mm), root rotation increment
  (3), then the 31 other joints' parent-relative exp-maps (Martinez et al. 2017 skeleton).
* CMU mocap as exp-map text (Li et al. 2018; ``cmu/expmap/{train,test}/<action>/*.txt``): 120
  fps, 117 values a frame: absolute root position (3, ASF length units) then 38 exp-maps, the
  first being the absolute root rotation.

Both files are written for the row-vector forward kinematics of Martinez et al.
(``xyz = offset @ R_parent + xyz_parent``, ``R = expmap2rotmat(r) @ R_parent``), where
``expmap2rotmat`` is Rodrigues' formula. Transposing that gives the column-vector form used by
:func:`~vidforecast.datasets.source.source_forward_kinematics`: the local rotation of a joint
is ``expmap2rotmat(r).T``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vidforecast.core.errors import InputError
from vidforecast.core.rotations import aa_to_matrix, rotation_between
from vidforecast.datasets.asfamc import CMU_FPS, CMU_UNIT_M
from vidforecast.datasets.source import (
    SourceMotion,
    SourceSkeleton,
    open_text,
    source_forward_kinematics,
)

H36M_FPS = 50.0
# Checked on the data: one step (ankle-separation period) takes 28-40 frames in the walking
# clips of S1-S11, i.e. 0.56-0.8 s, a normal cadence only at 50 fps.
# CMU_FPS (120, from asfamc): checked on the data, walking steps take 64-73 frames (100-110
# steps/min at 120 fps), and the root then moves 1.0-1.4 m/s, the normal walking speed for
# these units.
# CMU_UNIT_M (from asfamc): the ASF length unit, ``:units length 0.45``, i.e. 1/0.45 inch =
# 5.644 cm. Both the root position column and the skeleton table below are in it (a stance foot
# stays put only then).

# Human3.6M 32-joint tree. Parents and offsets (mm, in the parent's frame, rest pose y-up and
# facing +z) from una-dinosauria/human-motion-prediction, src/forward_kinematics.py,
# ``_some_variables()`` (parents there are 1-based). Names are those of the Human3.6M
# metadata; the six end points called "Site" there get unique names here.
_H36M_TABLE: tuple[tuple[str, int, tuple[float, float, float]], ...] = (
    ("Hips", -1, (0, 0, 0)),
    ("RightUpLeg", 0, (-132.948591, 0, 0)),
    ("RightLeg", 1, (0, -442.894612, 0)),
    ("RightFoot", 2, (0, -454.206447, 0)),
    ("RightToeBase", 3, (0, 0, 162.767078)),
    ("RightToeSite", 4, (0, 0, 74.999437)),
    ("LeftUpLeg", 0, (132.948826, 0, 0)),
    ("LeftLeg", 6, (0, -442.894413, 0)),
    ("LeftFoot", 7, (0, -454.20659, 0)),
    ("LeftToeBase", 8, (0, 0, 162.767426)),
    ("LeftToeSite", 9, (0, 0, 74.999948)),
    ("Spine", 0, (0, 0.1, 0)),
    ("Spine1", 11, (0, 233.383263, 0)),
    ("Neck", 12, (0, 257.077681, 0)),
    ("Head", 13, (0, 121.134938, 0)),
    ("HeadSite", 14, (0, 115.002227, 0)),
    ("LeftShoulder", 12, (0, 257.077681, 0)),
    ("LeftArm", 16, (0, 151.034226, 0)),
    ("LeftForeArm", 17, (0, 278.882773, 0)),
    ("LeftHand", 18, (0, 251.733451, 0)),
    ("LeftHandThumb", 19, (0, 0, 0)),
    ("LeftHandThumbSite", 20, (0, 0, 99.999627)),
    ("L_Wrist_End", 19, (0, 100.000188, 0)),
    ("L_Wrist_EndSite", 22, (0, 0, 0)),
    ("RightShoulder", 12, (0, 257.077681, 0)),
    ("RightArm", 24, (0, 151.031437, 0)),
    ("RightForeArm", 25, (0, 278.892924, 0)),
    ("RightHand", 26, (0, 251.72868, 0)),
    ("RightHandThumb", 27, (0, 0, 0)),
    ("RightHandThumbSite", 28, (0, 0, 99.999888)),
    ("R_Wrist_End", 27, (0, 137.499922, 0)),
    ("R_Wrist_EndSite", 30, (0, 0, 0)),
)

# CMU 38-joint tree. Parents and offsets (ASF length units, rest pose y-up, facing +z) from
# wei-mao-2019/LearnTrajDep, utils/forward_kinematics.py, ``_some_variables_cmu()`` (the same
# table as chaneyddtt/Convolutional-Sequence-to-Sequence-Model-for-Human-Dynamics,
# src/forward_kinematics_cmu.py; both multiply it by 70, which we do not).
# Names: joint j carries the rotation of the ASF bone that starts at it, so its offset is the
# vector (direction * length) of its parent's bone; the offsets match the ASF bone vectors in
# that order (lhipjoint, lfemur, ltibia, lfoot, ltoes, ...). "*_end" are the bone tips. The
# table gives zero length to the two bones that branch, thorax and lwrist/rwrist: the neck
# and clavicles start at the thorax joint, thumb and hand at the wrist joint.
_CMU_TABLE: tuple[tuple[str, int, tuple[float, float, float]], ...] = (
    ("root", -1, (0, 0, 0)),
    ("lhipjoint", 0, (0, 0, 0)),
    ("lfemur", 1, (1.65674, -1.80282, 0.62477)),
    ("ltibia", 2, (2.5972, -7.13576, 0)),
    ("lfoot", 3, (2.49236, -6.8477, 0)),
    ("ltoes", 4, (0.19704, -0.54136, 2.14581)),
    ("ltoes_end", 5, (0, 0, 1.11249)),
    ("rhipjoint", 0, (0, 0, 0)),
    ("rfemur", 7, (-1.6107, -1.80282, 0.62476)),
    ("rtibia", 8, (-2.59502, -7.12977, 0)),
    ("rfoot", 9, (-2.4678, -6.78024, 0)),
    ("rtoes", 10, (-0.23024, -0.63258, 2.13368)),
    ("rtoes_end", 11, (0, 0, 1.11569)),
    ("lowerback", 0, (0, 0, 0)),
    ("upperback", 13, (0.01961, 2.0545, -0.14112)),
    ("thorax", 14, (0.01021, 2.06436, -0.05921)),
    ("lowerneck", 15, (0, 0, 0)),
    ("upperneck", 16, (0.00713, 1.56711, 0.14968)),
    ("head", 17, (0.03429, 1.56041, -0.10006)),
    ("head_end", 18, (0.01305, 1.6256, -0.05265)),
    ("lclavicle", 15, (0, 0, 0)),
    ("lhumerus", 20, (3.54205, 0.90436, -0.17364)),
    ("lradius", 21, (4.86513, 0, 0)),
    ("lwrist", 22, (3.35554, 0, 0)),
    ("lhand", 23, (0, 0, 0)),
    ("lfingers", 24, (0.66117, 0, 0)),
    ("lfingers_end", 25, (0.53306, 0, 0)),
    ("lthumb", 23, (0, 0, 0)),
    ("lthumb_end", 27, (0.5412, 0, 0.5412)),
    ("rclavicle", 15, (0, 0, 0)),
    ("rhumerus", 29, (-3.49802, 0.75994, -0.32616)),
    ("rradius", 30, (-5.02649, 0, 0)),
    ("rwrist", 31, (-3.36431, 0, 0)),
    ("rhand", 32, (0, 0, 0)),
    ("rfingers", 33, (-0.73041, 0, 0)),
    ("rfingers_end", 34, (-0.58887, 0, 0)),
    ("rthumb", 32, (0, 0, 0)),
    ("rthumb_end", 36, (-0.59786, 0, 0.59786)),
)


def _skeleton(name: str, table, metres_per_unit: float) -> SourceSkeleton:
    return SourceSkeleton(
        name=name,
        joint_names=tuple(row[0] for row in table),
        parents=np.array([row[1] for row in table], dtype=np.int64),
        offsets_m=np.array([row[2] for row in table], dtype=np.float64) * metres_per_unit,
    )


H36M_SKELETON = _skeleton("h36m32", _H36M_TABLE, 1e-3)
CMU_SKELETON = _skeleton("cmu38", _CMU_TABLE, CMU_UNIT_M)

H36M_COLUMNS = 3 + 3 * len(_H36M_TABLE)  # 99
CMU_COLUMNS = 3 + 3 * len(_CMU_TABLE)  # 117


def _read_table(path: str | Path, n_columns: int) -> np.ndarray:
    """Comma-separated floats, one frame a line (blank lines skipped) -> (F, n_columns) float64."""
    rows: list[list[str]] = []
    line_numbers: list[int] = []
    for number, line in enumerate(open_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.split(",")
        if len(fields) != n_columns:
            raise InputError(path, f"line {number} has {len(fields)} comma-separated columns, expected {n_columns}")
        rows.append(fields)
        line_numbers.append(number)
    if not rows:
        raise InputError(path, "contains no motion frames (the file is empty)")
    try:
        table = np.array(rows, dtype=np.float64)
    except ValueError:
        # Slow path, only to name the culprit.
        for number, fields in zip(line_numbers, rows):
            for field in fields:
                try:
                    float(field)
                except ValueError:
                    raise InputError(path, f"line {number} has a non-numeric value {field.strip()!r}") from None
        raise
    finite = np.isfinite(table).all(axis=1)
    if not finite.all():
        number = line_numbers[int(np.argmin(finite))]
        raise InputError(path, f"line {number} contains a NaN or infinite value")
    return table


def _local_rotations(expmaps: np.ndarray) -> np.ndarray:
    """(F, J*3) Martinez-style exp-maps -> (F, J, 3, 3) column-vector local rotations.

    The files hold ``r`` with ``R_row = expmap2rotmat(r)``; the column-vector rotation is its
    transpose.
    """
    n_frames = expmaps.shape[0]
    mats = aa_to_matrix(expmaps.reshape(n_frames, -1, 3))
    return np.swapaxes(mats, -1, -2)


def read_h36m_expmap_array(path: str | Path) -> np.ndarray:
    """The raw (F, 99) float64 values of a Human3.6M exp-map file, at its 50 fps.

    This is what the benchmark protocols consume (they zero columns 0-5 themselves).
    """
    return _read_table(path, H36M_COLUMNS)


def read_h36m_expmap(path: str | Path) -> SourceMotion:
    """Read a Human3.6M exp-map file (plain or ``.xz``) as a 50 fps :class:`SourceMotion`.

    The root channels are per-frame increments (as Martinez et al.'s
    ``revert_coordinate_space`` undoes them): columns 3-5 are the exp-map of the rotation
    from the previous root orientation (row vectors: ``R_t = R_diff,t R_(t-1)``), columns 0-2
    the displacement in mm in the previous root's axes (``T_t = T_(t-1) + R_(t-1)^T d_t``).
    We compose them from identity at the origin, so the source world frame is the first
    frame's pelvis frame, tilted by that frame's pelvis pitch (up to 22 degrees on this
    release, which puts the floor of a walking clip 1.35 m lower at one end than the other);
    ``to_yup`` levels it with the floor fitted under the feet (see :func:`_floor_alignment`;
    4 of the 176 files, mostly seated clips, keep the identity).
    """
    raw = read_h36m_expmap_array(path)
    local = _local_rotations(raw[:, 3:])
    n_frames = raw.shape[0]
    root_rot = np.empty((n_frames, 3, 3))
    root_pos = np.empty((n_frames, 3))
    rot, pos = np.eye(3), np.zeros(3)
    for t in range(n_frames):
        # Column vectors: G_t = G_(t-1) @ R_diff,t^T and T_t = T_(t-1) + G_(t-1) @ d_t.
        pos = pos + rot @ (raw[t, :3] * 1e-3)
        rot = rot @ local[t, 0]
        root_rot[t], root_pos[t] = rot, pos
    local[:, 0] = root_rot
    motion = SourceMotion(H36M_SKELETON, local, root_pos, H36M_FPS, source_path=str(path))
    feet = [H36M_SKELETON.index(n) for n in ("RightFoot", "RightToeBase", "LeftFoot", "LeftToeBase")]
    positions, _ = source_forward_kinematics(motion)
    motion.to_yup = _floor_alignment(positions[:, feet])
    return motion


def read_cmu_expmap(path: str | Path) -> SourceMotion:
    """Read a CMU exp-map text file (plain or ``.xz``) as a 120 fps :class:`SourceMotion`.

    Unlike Human3.6M, the root channels are absolute (checked on the data: the root rotation
    changes smoothly by under 0.01 rad a frame around a steady heading, and the root position
    is the AMC ``TX TY TZ`` in x, y, z order: the stance foot stays put only in that order).
    The source world is the ASF frame, already y-up, so ``to_yup`` is the identity.

    Every file of the release starts with a calibration row (zero root rotation, root
    position copied from the next row, legs straight and arms level); it is not motion
    (a 1.3-1.9 rad jump to the next row), so it is dropped when recognised.
    """
    raw = _read_table(path, CMU_COLUMNS)
    if len(raw) > 1 and not raw[0, 3:6].any() and np.array_equal(raw[0, :3], raw[1, :3]):
        raw = raw[1:]
    return SourceMotion(
        CMU_SKELETON,
        _local_rotations(raw[:, 3:]),
        raw[:, :3] * CMU_UNIT_M,
        CMU_FPS,
        to_yup=np.eye(3),
        source_path=str(path),
    )


def _floor_alignment(
    feet: np.ndarray,
    prior_spread_m: float = 0.05,
    max_tilt_deg: float = 35.0,
    min_inliers: float = 0.7,
) -> np.ndarray:
    """Rotation (3, 3) taking the fitted floor normal to +y; identity when the fit is unreliable.

    feet: (F, K, 3) foot joint positions, metres, in a roughly y-up source frame.
    Each frame's lowest foot joint is a floor contact; a plane is fitted to those points with
    Cauchy weights (2 cm scale) and a prior towards +y worth a 5 cm spread of contacts, so a
    subject standing still keeps the prior in the directions the contacts do not span. On the
    walking clips this flattens the lowest foot from up to 1.35 m of height range to 1-3 cm.
    Fits tilting more than ``max_tilt_deg`` or with under ``min_inliers`` of contacts within
    3 cm of the plane (seated clips, where the lowest foot is often off the floor) are refused.
    """
    prior = np.array([0.0, 1.0, 0.0])
    up = prior
    weights = np.ones(len(feet))
    frames = np.arange(len(feet))
    for _ in range(8):
        contacts = feet[frames, np.argmin(feet @ up, axis=1)]
        centre = weights @ contacts / weights.sum()
        centred = contacts - centre
        scatter = (weights[:, None] * centred).T @ centred
        scatter += weights.sum() * prior_spread_m**2 * (np.eye(3) - np.outer(prior, prior))
        up = np.linalg.eigh(scatter)[1][:, 0]
        up = up if up @ prior > 0 else -up
        residual = centred @ up
        weights = 1.0 / (1.0 + (residual / 0.02) ** 2)
    tilt_deg = np.degrees(np.arccos(np.clip(up @ prior, -1.0, 1.0)))
    if tilt_deg > max_tilt_deg or np.mean(np.abs(residual) < 0.03) < min_inliers:
        return np.eye(3)
    return rotation_between(up, prior)
