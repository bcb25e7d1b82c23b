"""People who stood still are forecast standing still (issue 12): the forecast is eased toward the
last observed frame held (zero-velocity) by how little the person moved in its 400 ms of observation.

On the CC BY clip in ``../shared/video`` 79% of the forecasts are of people standing at a table. The
2CH-TR, trained on mocap where people act, changes their pose at once: its median 2D error at 0.4 s
was 1.38% of the box height there against zero-velocity's 1.05 (``vidforecast score``'s still
group), while on the people who moved it was well ahead (11.1 against 16.0). Holding the last frame
when the observation shows no motion takes the better of the two on each: the motion is the one
``score`` sorts by (the pelvis' pixel distance from the first to the last observed frame, in % of
the box height), a measure of the observation only, so the engine and the offline run can use it.

The weight of the model's forecast is 0 at or below ``from_pct_box``, 1 at or above ``to_pct_box``
and linear between; the rest goes to the last observed frame: poses slerped per joint, translation
linear, then the joints and their pixels made again (those of a forecast held whole are the last
observed frame's). The model and its ``evaluate`` figures are unchanged: this is a stage after it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vidforecast import skeleton as smpl
from vidforecast.camera import Intrinsics, project
from vidforecast.forecast import PersonForecasts
from vidforecast.rotations import slerp_aa


@dataclass(frozen=True)
class StillGate:
    """Observed motion (% of the box height in 400 ms) below which a forecast is the last frame held,
    and above which it is the model's as made. ``score`` calls a person under 2% still."""

    from_pct_box: float = 2.0
    to_pct_box: float = 4.0

    def __post_init__(self):
        if not 0 <= self.from_pct_box < self.to_pct_box:
            raise ValueError(f"need 0 <= from_pct_box < to_pct_box, got {self.from_pct_box}, {self.to_pct_box}")

    def as_dict(self) -> dict:
        return {"from_pct_box": self.from_pct_box, "to_pct_box": self.to_pct_box}


DEFAULT_GATE = StillGate()  # what run, the stream engine and stream use unless told --no-hold-still


def observed_motion_pct(joints_px: np.ndarray) -> np.ndarray:
    """(K, N, 24, 2) observed pixels -> (K,) the pelvis' distance from the first to the last observed
    frame, in % of the last frame's box height (the 24 joints' vertical extent)."""
    height = np.ptp(joints_px[:, -1, :, 1], axis=-1)
    moved = np.linalg.norm(joints_px[:, -1, 0] - joints_px[:, 0, 0], axis=-1)
    return 100.0 * moved / np.maximum(height, 1e-9)


def model_weight(joints_px: np.ndarray, gate: StillGate) -> np.ndarray:
    """(K,) the share of each forecast that is the model's (module docstring)."""
    span = gate.to_pct_box - gate.from_pct_box
    return np.clip((observed_motion_pct(joints_px) - gate.from_pct_box) / span, 0.0, 1.0)


NAMES = ("pose_aa", "translation_m", "joints_m", "joints_px")  # a forecast's arrays, and observed_* alike


def hold_still(p: PersonForecasts, gate: StillGate, intr: Intrinsics) -> PersonForecasts:
    """``p`` with each forecast eased toward its last observed frame held, by :func:`model_weight`.

    In place: ``p``'s forecast arrays are changed and ``p`` is returned (a long track's forecasts
    are most of a run's memory, and a copy of them doubled its peak)."""
    w = model_weight(p.observed_joints_px, gate)
    still, part = w <= 0.0, (w > 0.0) & (w < 1.0)
    for name in NAMES:
        getattr(p, name)[still] = getattr(p, f"observed_{name}")[still, -1:]  # broadcast over the forecast
    if part.any():
        n, n_future = int(part.sum()), p.pose_aa.shape[1]
        k = w[part][:, None, None]
        held_pose, held_trans = p.observed_pose_aa[part, -1:], p.observed_translation_m[part, -1:]
        pose = slerp_aa(
            np.broadcast_to(held_pose.reshape(n, 1, 24, 3), (n, n_future, 24, 3)),
            p.pose_aa[part].reshape(n, n_future, 24, 3),
            k,
        ).reshape(n, n_future, 72)
        trans = held_trans + k * (p.translation_m[part] - held_trans)
        joints = smpl.forward_kinematics_np(pose, trans)
        p.pose_aa[part], p.translation_m[part] = pose, trans
        p.joints_m[part], p.joints_px[part] = joints, project(joints, intr)
    return p
