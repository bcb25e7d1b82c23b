"""People who stood still are forecast standing still (issue 12): the forecast is eased toward the
last frame seen held (zero-velocity) by how little the person moved while observed.

On the CC BY clip in ``../shared/video`` most forecasts are of people standing at a table. The
2CH-TR, trained on mocap where people act, changes their pose at once: its median 2D error at 0.4 s
was 1.38% of the box height there against zero-velocity's 1.05 (``vidforecast score``'s still
group), while on the people who moved it was well ahead (11.1 against 16.0). Holding the last frame
when the observation shows no motion takes the better of the two on each.

The motion (:func:`observed_motion_pct`) is read from the observed pixels only, so the engine and the
offline run can use it, from the first to the last frame seen (frames filled in a gap or after the
last detection, which the model made up, are not evidence), in % of the box height, as the larger
of two: the pelvis' move across the image (``score``'s still/moving split uses this one alone), and
the joints' mean move around the pelvis: turning, bending, and walking toward or away from the
camera, which hardly moves the pelvis' pixel but scales the body about it (walking at 1.4 m/s
straight at a camera 4 m away moves the joints about 5% of the box height around the pelvis in the
observation). Measured on the CC BY clip against the pelvis alone: 2D medians 1.24 / 1.59% at 0.4 /
1.0 s against 1.21 / 1.57 (zero-velocity 1.21 / 1.57), the price of not holding still people who
turn; the box height's own change, also tried, is too noisy there (1.29 / 1.68).

The motion is scaled from the span seen to the whole observation, so that a person seen for part
of it (coming out from behind something, or late in a gap) is not taken for still; with under
``MIN_SEEN_SPAN`` grid steps seen there is no evidence either way, and the model's forecast stands.

The weight of the model's forecast is 0 at or below ``from_pct_box``, 1 at or above ``to_pct_box``
and linear between; the rest goes to the last frame seen: poses slerped per joint, translation
linear, then the joints and their pixels made again (those of a forecast held whole are the last
frame seen's). The model and its ``evaluate`` figures are unchanged: this is a stage after it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vidforecast.core import skeleton as smpl
from vidforecast.core.rotations import slerp_aa
from vidforecast.forecast.predict import PersonForecasts
from vidforecast.geometry.camera import Intrinsics, project


@dataclass(frozen=True)
class StillGate:
    """Observed motion (% of the box height, :func:`observed_motion_pct`) below which a forecast is the
    last frame seen held, and above which it is the model's as made. ``score`` calls a person whose
    pelvis moved under 2% still."""

    from_pct_box: float = 2.0
    to_pct_box: float = 4.0

    def __post_init__(self):
        if not 0 <= self.from_pct_box < self.to_pct_box:
            raise ValueError(f"need 0 <= from_pct_box < to_pct_box, got {self.from_pct_box}, {self.to_pct_box}")

    def as_dict(self) -> dict:
        return {"from_pct_box": self.from_pct_box, "to_pct_box": self.to_pct_box}


DEFAULT_GATE = StillGate()  # what run, the stream engine and stream use unless told --no-hold-still


def seen_ends(filled: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, N) filled flags -> (K,) the first and the last observed frame not filled (where every
    frame is filled, the first and the last)."""
    seen = ~np.asarray(filled, bool)
    n, any_seen = seen.shape[1], seen.any(1)
    first = np.where(any_seen, seen.argmax(1), 0)
    last = np.where(any_seen, n - 1 - seen[:, ::-1].argmax(1), n - 1)
    return first, last


MIN_SEEN_SPAN = 3  # grid steps (120 ms) from the first to the last frame seen; fewer is too little to call still


def _ends(joints_px: np.ndarray, filled: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, N, 24, 2) -> the (K, 24, 2) pixels of each forecast's first and last frame seen, and the
    (K,) grid steps between them."""
    if filled is None:
        return joints_px[:, 0], joints_px[:, -1], np.full(len(joints_px), joints_px.shape[1] - 1)
    first, last = seen_ends(filled)
    rows = np.arange(len(joints_px))
    span = np.where((~np.asarray(filled, bool)).any(1), last - first, 0)  # nothing seen: no span, no evidence
    return joints_px[rows, first], joints_px[rows, last], span


def _moves_pct(joints_px: np.ndarray, filled: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(K,) the pelvis' move across the image and the joints' mean move around the pelvis, from the
    first to the last frame seen, in % of the last one's box height (the 24 joints' vertical extent),
    scaled to the whole observation (a walker seen for 120 ms of it has moved a third as far); NaN
    where under ``MIN_SEEN_SPAN`` steps were seen (late in a gap: no evidence either way)."""
    a, b, span = _ends(joints_px, filled)
    height = np.maximum(np.ptp(b[..., 1], axis=-1), 1e-9)
    pelvis = np.linalg.norm(b[:, 0] - a[:, 0], axis=-1)
    around = np.linalg.norm((b - b[:, :1]) - (a - a[:, :1]), axis=-1).mean(-1)
    scale = np.where(span >= MIN_SEEN_SPAN, 100.0 * (joints_px.shape[1] - 1) / np.maximum(span, 1), np.nan)
    return scale * pelvis / height, scale * around / height


def pelvis_motion_pct(joints_px: np.ndarray, filled: np.ndarray | None = None) -> np.ndarray:
    """(K, N, 24, 2) observed pixels -> (K,) the pelvis' move from the first to the last frame seen,
    in % of the box height (``score``'s still/moving split)."""
    return _moves_pct(joints_px, filled)[0]


def observed_motion_pct(joints_px: np.ndarray, filled: np.ndarray | None = None) -> np.ndarray:
    """(K, N, 24, 2) observed pixels, (K, N) filled flags -> (K,) the motion seen, in % of the box
    height: the larger of the pelvis' move and the joints' mean move around it (module docstring)."""
    return np.maximum(*_moves_pct(joints_px, filled))


def model_weight(joints_px: np.ndarray, gate: StillGate, filled: np.ndarray | None = None) -> np.ndarray:
    """(K,) the share of each forecast that is the model's (module docstring)."""
    span = gate.to_pct_box - gate.from_pct_box
    w = np.clip((observed_motion_pct(joints_px, filled) - gate.from_pct_box) / span, 0.0, 1.0)
    return np.where(np.isnan(w), 1.0, w)  # too little seen to tell: the model's forecast as made


EASE_CHUNK = 64  # forecasts eased at a time: a long track's slerp and forward kinematics at once took 150 MB
NAMES = ("pose_aa", "translation_m", "joints_m", "joints_px")  # a forecast's arrays, and observed_* alike


def hold_still(p: PersonForecasts, gate: StillGate, intr: Intrinsics) -> PersonForecasts:
    """``p`` with each forecast eased toward its last frame seen held, by :func:`model_weight`.

    In place: ``p``'s forecast arrays are changed and ``p`` is returned (a long track's forecasts
    are most of a run's memory, and a copy of them doubled its peak)."""
    w = model_weight(p.observed_joints_px, gate, p.observed_filled)
    still, part = w <= 0.0, (w > 0.0) & (w < 1.0)
    if not (still.any() or part.any()):  # every forecast the model's as made (people moving)
        return p
    last = seen_ends(p.observed_filled)[1]
    held = np.flatnonzero(still)
    for name in NAMES:
        getattr(p, name)[held] = getattr(p, f"observed_{name}")[held, last[held]][:, None]  # over the forecast
    eased = np.flatnonzero(part)
    for start in range(0, len(eased), EASE_CHUNK):
        _ease(p, eased[start : start + EASE_CHUNK], w, last, intr)
    return p


def _ease(p: PersonForecasts, idx: np.ndarray, w: np.ndarray, last: np.ndarray, intr: Intrinsics) -> None:
    """The forecasts ``idx`` of ``p``, in place, a share ``w`` of the way from their last frame seen
    held to the model's: poses slerped per joint, translation linear, joints and pixels made again."""
    n, n_future = len(idx), p.pose_aa.shape[1]
    k = w[idx][:, None, None]
    held_pose = p.observed_pose_aa[idx, last[idx]].reshape(n, 1, 24, 3)
    held_trans = p.observed_translation_m[idx, last[idx]][:, None]
    pose = slerp_aa(
        np.broadcast_to(held_pose, (n, n_future, 24, 3)), p.pose_aa[idx].reshape(n, n_future, 24, 3), k
    ).reshape(n, n_future, 72)
    trans = held_trans + k * (p.translation_m[idx] - held_trans)
    joints = smpl.forward_kinematics_np(pose, trans)
    p.pose_aa[idx], p.translation_m[idx] = pose, trans
    p.joints_m[idx], p.joints_px[idx] = joints, project(joints, intr)
