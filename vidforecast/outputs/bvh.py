"""BVH export of a run's SMPL motion (``vidforecast export FORECASTS.json --bvh OUT_DIR``).

Why BVH: every animation tool (Blender, MotionBuilder, Maya, Unity and Unreal importers) reads it,
and it carries exactly what the forecasts hold: one skeleton, joint rotations and a root path.

**Skeleton**: the SMPL mean-shape tree (:mod:`vidforecast.core.skeleton`), SMPL's 24 joint names, each
joint's OFFSET its rest position relative to its parent (``REST_JOINTS_M``), so every bone has
the length and rest direction the forecaster's skeleton has. The rest pose is SMPL's T-pose,
facing +z with the left side at +x. Leaves get an End Site for display only (the head's top, the
toe tips, the finger tips: approximate, not SMPL joints), so that tools draw a bone for the head,
feet and hands.

**Channels**: the root (``pelvis``) has ``Xposition Yposition Zposition Zrotation Xrotation
Yrotation``, every other joint ``Zrotation Xrotation Yrotation``: intrinsic Euler angles in
degrees, composed in the order listed (``L = Rz @ Rx @ Ry``, as the project's reader and Blender
read BVH). Each angle is unwrapped along time (adding 360 degrees to one angle leaves the rotation
unchanged), so tools that interpolate Euler curves between frames do not spin a joint round.

**Units**: metres (BVH has no unit field; Blender's importer with its default scale 1.0 then
shows the person at their real size, and :func:`vidforecast.datasets.bvh.read_bvh` guesses metres).

**World frame** (BVH cannot say it in the file): y up, x the camera's right made horizontal,
z = x * y, i.e. pointing from the scene toward the camera, the camera at the origin. It is the
camera frame of the forecast JSON (OpenCV: x right, y down, z forward) turned by the level-camera
turn ``diag(1, -1, -1)`` (:data:`vidforecast.geometry.trajectory.R_CW`), or, when the JSON's ``camera``
records ``up_camera`` (world up in camera axes), by :func:`vidforecast.geometry.camera_up.rotation_from_up`
of it, so people stand upright under a camera that looks down. Blender's importer with its
defaults (forward -Z, up Y) maps BVH y to Blender's Z: the person stands on Blender's XY plane
seen from the camera's side when looking along Blender's +Y (the front view).

**Frames**: the forecasts' 25 fps grid, ``Frame Time: 0.04``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from vidforecast.core import skeleton as smpl
from vidforecast.core.errors import InputError
from vidforecast.geometry.camera_up import rotation_from_up
from vidforecast.geometry.trajectory import R_CW, camera_to_world
from vidforecast.outputs.export import SCHEMA_VERSION, read_json, validate_sampled

ROTATION_ORDER = "ZXY"  # CHANNELS Zrotation Xrotation Yrotation; scipy's upper case = intrinsic
ROTATION_CHANNELS = " ".join(f"{axis}rotation" for axis in ROTATION_ORDER)
ROOT_CHANNELS = f"Xposition Yposition Zposition {ROTATION_CHANNELS}"
N_OBSERVED, N_FUTURE = 10, 25  # the forecast JSON's windows
# a person's observed track is built on every grid step between their first forecast and their last (the gaps
# interpolated): at about 4 KB a step while it is written, longer tracks are refused
MAX_TRACK_STEPS = 90_000
# Display-only End Sites (metres, in the leaf's rest frame): the head's top lies about 0.12 m above
# SMPL's head joint (a mean-shape stature of about 1.7 m); toes about 6 cm before the foot joint
# (the ball of the foot); finger tips about 8 cm beyond the hand joint (the knuckles), along the arm.
_HEAD_TOP_M = (0.0, 0.12, 0.0)
_TOE_M = (0.0, 0.0, 0.06)
_FINGER_TIP_M = 0.08


# --- writing ---------------------------------------------------------------------------------


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {j: [] for j in range(smpl.N_JOINTS)}
    for j in range(1, smpl.N_JOINTS):
        kids[int(smpl.PARENTS[j])].append(j)
    return kids


def file_order() -> list[int]:
    """SMPL joint indices in the order the HIERARCHY lists them (depth first, children in SMPL
    order): the order of the MOTION columns, which is not SMPL's own order."""
    kids, order, stack = _children(), [], [0]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(kids[j]))
    return order


def _end_site(j: int) -> tuple[float, float, float]:
    """The display End Site of leaf joint ``j`` (head top, toe tip or finger tip)."""
    name = smpl.JOINT_NAMES[j]
    if name == "head":
        return _HEAD_TOP_M
    if name.endswith("_foot"):
        return _TOE_M
    bone = smpl.REST_OFFSETS_M[j]  # a hand: carry on along the wrist -> hand bone
    x, y, z = (float(v) for v in _FINGER_TIP_M * bone / np.linalg.norm(bone))
    return x, y, z


def _vec(v) -> str:
    return " ".join(f"{float(x):.6f}" for x in v)


def hierarchy_text() -> str:
    """The HIERARCHY section: the SMPL mean-shape tree in metres (module docstring)."""
    kids, lines = _children(), ["HIERARCHY"]

    def joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {smpl.JOINT_NAMES[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {_vec(smpl.REST_OFFSETS_M[j])}")
        channels = f"6 {ROOT_CHANNELS}" if j == 0 else f"3 {ROTATION_CHANNELS}"
        lines.append(f"{pad}\tCHANNELS {channels}")
        for c in kids[j]:
            joint(c, depth + 1)
        if not kids[j]:
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {_vec(_end_site(j))}", f"{pad}\t}}"])
        lines.append(f"{pad}}}")

    joint(0, 0)
    return "\n".join(lines) + "\n"


def euler_degrees(pose_aa: np.ndarray) -> np.ndarray:
    """(F, 72) axis-angle -> (F, 24, 3) Euler angles in degrees, in ROTATION_ORDER, unwrapped along time.

    At gimbal lock (the X angle at +-90 degrees) scipy sets one angle to zero and warns; the angles
    still compose to the same rotation, which is all a BVH needs, so the warning is silenced.
    """
    pose = np.asarray(pose_aa, dtype=np.float64).reshape(-1, smpl.N_JOINTS, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        angles = Rotation.from_rotvec(pose.reshape(-1, 3)).as_euler(ROTATION_ORDER, degrees=True)
    return np.unwrap(angles.reshape(pose.shape), period=360.0, axis=0)


def world_turn(up_camera: np.ndarray | None) -> np.ndarray:
    """(3, 3) camera -> BVH world: the JSON's recorded up direction when it has one, else a level camera."""
    return R_CW if up_camera is None else rotation_from_up(np.asarray(up_camera, dtype=np.float64))


def bvh_text(pose_aa: np.ndarray, translation_m: np.ndarray, up_camera: np.ndarray | None, fps: float = 25.0) -> str:
    """A whole BVH file of camera-frame SMPL motion: pose_aa (F, 72), translation_m (F, 3) the pelvis in
    metres (the JSON's frame, OpenCV axes), turned into the y-up world of the module docstring."""
    pose, trans = camera_to_world(pose_aa, translation_m, world_turn(up_camera))
    angles = euler_degrees(pose)[:, file_order()]  # (F, 24, 3) in column order
    rows = np.concatenate([trans, angles.reshape(len(pose), -1)], axis=1)
    body = "\n".join(" ".join(f"{v:.6f}" for v in row) for row in rows)
    return f"{hierarchy_text()}MOTION\nFrames: {len(rows)}\nFrame Time: {1.0 / fps:.6f}\n{body}\n"


# --- reading the forecast JSON ---------------------------------------------------------------


@dataclass(frozen=True)
class Window:
    """One forecast of a person (camera frame): its grid step and time, the 10 observed frames it was
    made from (the last one at ``time_s``) and the 25 it forecasts."""

    step: int
    time_s: float
    observed_pose_aa: np.ndarray  # (10, 72)
    observed_translation_m: np.ndarray  # (10, 3)
    pose_aa: np.ndarray  # (25, 72)
    translation_m: np.ndarray  # (25, 3)


@dataclass(frozen=True)
class ForecastRun:
    """What the export needs of a forecast JSON: each person's forecasts in step order, the clip's
    length, the grid rate and the camera's recorded up direction (None: level camera)."""

    path: Path
    forecast_fps: float
    duration_s: float
    up_camera: np.ndarray | None
    persons: dict[int, list[Window]]


def _load_json(path: Path) -> dict:
    doc = read_json(path, "forecast export", "export")
    version = doc["schema_version"]
    if not isinstance(version, str):  # 2.0 written as a number reads back as the same text
        kind = type(version).__name__
        raise InputError(path, f'has schema_version {version!r}, a {kind}; it must be the string "{SCHEMA_VERSION}"')
    if version != SCHEMA_VERSION:
        raise InputError(
            path,
            f"has schema_version {doc['schema_version']!r}, not the {SCHEMA_VERSION} that export reads; "
            "re-run `vidforecast run VIDEO --json FILE`",
        )
    return doc


def _array(path: Path, person: int, entry: dict, keys: tuple[str, str], shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.asarray(entry[keys[0]][keys[1]], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        a = np.empty(0)
    if a.shape != shape or not np.isfinite(a).all():
        where = f"person {person}, forecast {entry.get('id')}: {'.'.join(keys)}"
        raise InputError(path, f"does not follow the forecast schema ({where} is missing or not {shape} numbers)")
    return a


def _window(path: Path, person: int, e: dict) -> Window:
    try:
        step, time_s = int(e["id"]), float(e["time_s"])
    except (KeyError, TypeError, ValueError):
        raise InputError(
            path,
            f"does not follow the forecast schema (person {person}: a forecast lacks its id or time_s)",
        ) from None
    return Window(
        step=step,
        time_s=time_s,
        observed_pose_aa=_array(path, person, e, ("observed", "pose_aa"), (N_OBSERVED, 72)),
        observed_translation_m=_array(path, person, e, ("observed", "translation_m"), (N_OBSERVED, 3)),
        pose_aa=_array(path, person, e, ("forecast", "pose_aa"), (N_FUTURE, 72)),
        translation_m=_array(path, person, e, ("forecast", "translation_m"), (N_FUTURE, 3)),
    )


def _up_camera(path: Path, camera: dict) -> np.ndarray | None:
    if "up_camera" not in camera:
        return None
    up = np.asarray(camera["up_camera"], dtype=np.float64)
    if not np.isfinite(up).all() or np.linalg.norm(up) < 1e-6:
        raise InputError(path, f"records camera.up_camera {camera['up_camera']}, which is no direction")
    return up


def read_forecasts(path: Path) -> ForecastRun:
    """The poses and translations of a forecast JSON (schema 2.0); InputError, one sentence naming the
    file, if it is not JSON, not a vidforecast forecast export or of another schema_version."""
    path = Path(path)
    doc = _load_json(path)
    validate_sampled(path, doc)
    persons: dict[int, list[Window]] = {}
    for p in doc["persons"]:
        pid = int(p["id"])
        if pid in persons:
            raise InputError(path, f"holds person {pid} twice")
        windows = sorted((_window(path, pid, e) for e in p["forecasts"]), key=lambda w: w.step)
        if len({w.step for w in windows}) != len(windows):
            raise InputError(path, f"holds two forecasts of person {pid} with the same id")
        if windows and windows[-1].step - windows[0].step + N_OBSERVED > MAX_TRACK_STEPS:
            raise InputError(
                path,
                f"holds forecasts of person {pid} from grid step {windows[0].step} to {windows[-1].step}, more than "
                f"the {MAX_TRACK_STEPS:,} steps (1 hour at 25 fps) of one observed track that export writes",
            )
        persons[pid] = windows
    video = doc["video"]
    return ForecastRun(
        path=path,
        forecast_fps=float(doc["forecast_fps"]),
        duration_s=video["frames"] / float(video["fps"]),
        up_camera=_up_camera(path, doc["camera"]),
        persons=persons,
    )


# --- the motions written ---------------------------------------------------------------------


@dataclass(frozen=True)
class Track:
    """A person's observed motion on the grid, camera frame: steps ``first_step`` .. ``first_step + N - 1``.

    interpolated: (N,) True where no observed window covers the step (a gap in the track, or thinned
    forecasts more than 10 steps apart): slerped per joint, the pelvis linear, between its neighbours.
    """

    first_step: int
    pose_aa: np.ndarray  # (N, 72)
    translation_m: np.ndarray  # (N, 3)
    interpolated: np.ndarray  # (N,) bool


def observed_track(windows: list[Window]) -> Track:
    """Each grid step's observed frame once, in time order. A step lies in up to 10 windows; its frame is
    taken from the earliest, where it is the newest (the forecast made at that step, when there is one)."""
    known: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for w in sorted(windows, key=lambda w: -w.step):  # earlier windows overwrite later ones
        for i in range(N_OBSERVED):
            known[w.step - N_OBSERVED + 1 + i] = (w.observed_pose_aa[i], w.observed_translation_m[i])
    steps = np.array(sorted(known))
    pose = np.stack([known[s][0] for s in steps])
    trans = np.stack([known[s][1] for s in steps])
    grid = np.arange(steps[0], steps[-1] + 1)
    missing = ~np.isin(grid, steps)
    if missing.any():
        pose, trans = _interpolate(steps, pose, trans, grid)
    return Track(int(steps[0]), pose, trans, missing)


def _interpolate(steps: np.ndarray, pose: np.ndarray, trans: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, ...]:
    """Pose (slerp per joint) and pelvis (linear) at every step of ``grid`` from those at ``steps``."""
    rot = pose.reshape(len(steps), smpl.N_JOINTS, 3)
    out = np.stack([Slerp(steps, Rotation.from_rotvec(rot[:, j]))(grid).as_rotvec() for j in range(smpl.N_JOINTS)], 1)
    t = np.stack([np.interp(grid, steps, trans[:, k]) for k in range(3)], axis=1)
    return out.reshape(len(grid), 72), t


def window_at(windows: list[Window], t: float, fps: float) -> Window | None:
    """The forecast shown at time ``t``: the one made at the last grid time at or before ``t``, or None
    where the person has none then (before their first, after their last or inside a gap of the track).
    The search reaches back one forecast spacing (more than one step in a file thinned by --json-every)."""
    grid = math.floor(t * fps + 1e-6)
    earlier = [w for w in windows if w.step <= grid]
    if not earlier:
        return None
    spacing = int(np.diff([w.step for w in windows]).min()) if len(windows) > 1 else 1
    return earlier[-1] if grid - earlier[-1].step < max(spacing, 1) else None


def forecast_motion(w: Window) -> tuple[np.ndarray, np.ndarray]:
    """The 10 observed frames followed by the 25 forecast ones: pose (35, 72), pelvis (35, 3)."""
    return np.concatenate([w.observed_pose_aa, w.pose_aa]), np.concatenate([w.observed_translation_m, w.translation_m])
