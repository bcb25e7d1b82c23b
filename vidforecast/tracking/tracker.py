"""Link FrankMocap's per-frame detections into tracks with stable ids.

FrankMocap does no tracking: it re-sorts the people of every frame by bbox area, so the
position of a detection in its frame's list says nothing about who it is. :func:`track` links
them frame by frame with the Hungarian method (``scipy.optimize.linear_sum_assignment``) on a
cost that mixes

- where the box is: the distance between the detection's box centre and the track's box,
  predicted at this frame with a constant velocity fitted to the track's recent boxes (so two
  people crossing each other keep going their own ways), in units of the box size;
- the box's overlap with that prediction (1 - IoU) and its change of size (|log| of the ratio);
- the body: the mean rotation angle between the 24 joint rotations of the detection and of the
  track's last detection (people facing different ways, or in different poses, differ).

A track that misses frames keeps its prediction and may take a detection up to ``max_gap_s``
after its last one; for such a track the distance is also measured to its last box (the
person may have stopped while hidden), plus a penalty, and the smaller one counts. Pairs beyond
the gates (distance, size change; they widen with the time unseen, see :class:`TrackerConfig`)
or above ``max_cost`` are never linked; an unlinked detection starts a new track. Tracks with
fewer than ``min_frames`` detections (a spurious one-frame detection) are dropped. Ids count
from 0 in order of first appearance (frame, then FrankMocap's list order within the frame),
after dropping.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from vidforecast.core.rotations import aa_to_matrix
from vidforecast.inputs.frankmocap import Detection, MocapFrames

# cost of a pair that must never be linked (beyond a gate or above max_cost)
_INFEASIBLE = 1e6
# at most this many recent boxes feed a track's constant-velocity prediction
_PREDICT_MAX_BOXES = 8
# box sides are clamped to this (pixels) so that a degenerate box still has a size
_MIN_BOX_SIDE_PX = 1.0
# slack (frames) on the gap test, so that a gap of exactly max_gap_s frames stays open
_FRAME_EPS = 1e-9


@dataclass(frozen=True)
class TrackerConfig:
    """The tracker's tunables, with the defaults :func:`track` uses.

    The first eight are :func:`track`'s keyword arguments (see there). The gates widen with the
    time a track has been unseen, because a hidden person goes on moving and its box on changing:

    dist_gate: largest centre distance (in box sizes) from the prediction for a track seen in
        the previous frame; a pair further apart is never linked.
    dist_gate_per_s: how much ``dist_gate`` widens per second unseen.
    size_ratio_gate: largest ratio between the box sizes of a pair when no frame was missed
        (the detector's boxes of one person rarely jump by more between frames).
    size_gate_per_s: how much the |log size ratio| gate widens per second unseen.
    w_gap: cost per second unseen, so that a track seen just before wins over a long-hidden one.
    """

    max_gap_s: float = 1.0
    min_frames: int = 3
    max_cost: float = 2.0
    history_s: float = 0.5
    w_iou: float = 0.5
    w_size: float = 0.5
    w_pose: float = 0.5
    stop_penalty: float = 0.25
    dist_gate: float = 0.35
    dist_gate_per_s: float = 1.0
    size_ratio_gate: float = 1.4
    size_gate_per_s: float = 0.5
    w_gap: float = 0.2


@dataclass
class Track:
    """One person over time.

    id: 0, 1, ... in order of first appearance.
    frames: (K,) int64 video frame indices, sorted, one per detection.
    detections: the K detections, in the order of ``frames``.
    """

    id: int
    frames: np.ndarray
    detections: list[Detection]

    def __len__(self) -> int:
        return len(self.detections)


@dataclass
class _Open:
    """A track being built: its boxes feed the prediction, its last pose the pose term."""

    order: int  # creation order, for numbering
    rotmats: np.ndarray  # (24, 3, 3) of the last detection
    frames: list[float] = field(default_factory=list)  # video frame indices (a live source's may be fractional)
    boxes: list[np.ndarray] = field(default_factory=list)  # (cx, cy, w, h)
    detections: list[Detection] = field(default_factory=list)

    def add(self, frame: float, det: Detection, box: np.ndarray, rotmats: np.ndarray) -> None:
        """Extend the track by one detection (frames arrive in increasing order)."""
        self.frames.append(frame)
        self.boxes.append(box)
        self.detections.append(det)
        self.rotmats = rotmats

    def predict(self, frame: float, fps: float, history_s: float) -> np.ndarray:
        """Box (cx, cy, w, h) at ``frame``: a line through the recent centres, the last size held.

        The size is not extrapolated: a few noisy boxes of a small false detection would otherwise
        predict it grown to a person's size after a gap, and a real person could then take over
        its track (seen: a 54 -> 69 px box predicted at 164 px after 7 frames).
        """
        f = np.asarray(self.frames[-_PREDICT_MAX_BOXES:], dtype=np.float64)
        keep = f >= f[-1] - history_s * fps
        f = f[keep]
        boxes = np.asarray(self.boxes[-_PREDICT_MAX_BOXES:])[keep]
        if len(f) < 2:
            return boxes[-1].copy()
        fm = f.mean()
        d, centres = f - fm, boxes[:, :2]
        mean_centre = centres.mean(0)
        slope = (d[:, None] * (centres - mean_centre)).sum(0) / (d * d).sum()
        return np.concatenate([mean_centre + slope * (frame - fm), boxes[-1, 2:]])


def _box(det: Detection) -> np.ndarray:
    """(cx, cy, w, h) of a detection's bbox: centres move smoothly, corners do not when the size changes."""
    x, y, w, h = np.asarray(det.bbox_xywh, dtype=np.float64)
    w, h = max(w, _MIN_BOX_SIDE_PX), max(h, _MIN_BOX_SIDE_PX)
    return np.array([x + w / 2, y + h / 2, w, h])


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two (cx, cy, w, h) boxes, for the overlap term of the cost."""
    ax0, ay0, ax1, ay1 = a[0] - a[2] / 2, a[1] - a[3] / 2, a[0] + a[2] / 2, a[1] + a[3] / 2
    bx0, by0, bx1, by1 = b[0] - b[2] / 2, b[1] - b[3] / 2, b[0] + b[2] / 2, b[1] + b[3] / 2
    iw = max(0.0, min(ax1, bx1) - max(ax0, bx0))
    ih = max(0.0, min(ay1, by1) - max(ay0, by0))
    inter = iw * ih
    return inter / (a[2] * a[3] + b[2] * b[3] - inter)


def _pose_angle(r1: np.ndarray, r2: np.ndarray) -> float:
    """Mean geodesic angle (rad) between two sets of (24, 3, 3) rotations."""
    cos = (np.einsum("jab,jab->j", r1, r2) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)).mean())


def _size(box: np.ndarray) -> float:
    """A box's size, its longer side: stable when a limb sticks out sideways or the person bends."""
    return float(max(box[2], box[3]))


def _rotmats(det: Detection) -> np.ndarray:
    """(24, 3, 3) joint rotations of a detection, for the pose term of the cost."""
    return aa_to_matrix(np.asarray(det.pose_aa, dtype=np.float64).reshape(24, 3))


def _pair_cost(
    tr: _Open, pred: np.ndarray, frame: float, gap_s: float, box: np.ndarray, rots: np.ndarray, cfg: TrackerConfig
) -> float:
    """Cost of linking the detection (``box``, ``rots``) to ``tr`` predicted at ``pred``.

    :data:`_INFEASIBLE` for a pair beyond the gates or above ``max_cost``.
    """
    norm = 0.5 * (_size(pred) + _size(box))
    dist = np.linalg.norm(box[:2] - pred[:2]) / norm
    size_change = abs(np.log(_size(box) / _size(pred)))
    if frame - tr.frames[-1] > 1:  # missed frames: maybe it stopped while hidden
        last = tr.boxes[-1]
        norm_last = 0.5 * (_size(last) + _size(box))
        stopped = np.linalg.norm(box[:2] - last[:2]) / norm_last + cfg.stop_penalty
        if stopped < dist:
            dist = stopped
            size_change = min(size_change, abs(np.log(_size(box) / _size(last))))
    if (
        dist > cfg.dist_gate + cfg.dist_gate_per_s * gap_s
        or size_change > np.log(cfg.size_ratio_gate) + cfg.size_gate_per_s * gap_s
    ):
        return _INFEASIBLE
    c = (
        dist
        + cfg.w_iou * (1.0 - _iou(pred, box))
        + cfg.w_size * size_change
        + cfg.w_pose * _pose_angle(tr.rotmats, rots)
        + cfg.w_gap * gap_s
    )
    return c if c <= cfg.max_cost else _INFEASIBLE


def _cost_matrix(
    open_tracks: list[_Open],
    frame: float,
    boxes: list[np.ndarray],
    rots: list[np.ndarray],
    fps: float,
    cfg: TrackerConfig,
) -> np.ndarray:
    """(open tracks, detections) link costs at ``frame``, :data:`_INFEASIBLE` where not allowed."""
    cost = np.full((len(open_tracks), len(boxes)), _INFEASIBLE)
    for i, tr in enumerate(open_tracks):
        gap_s = (frame - tr.frames[-1]) / fps
        pred = tr.predict(frame, fps, cfg.history_s)
        for j, box in enumerate(boxes):
            cost[i, j] = _pair_cost(tr, pred, frame, gap_s, box, rots[j], cfg)
    return cost


def _assign(
    open_tracks: list[_Open],
    cost: np.ndarray,
    frame: float,
    dets: list[Detection],
    boxes: list[np.ndarray],
    rots: list[np.ndarray],
) -> dict[int, _Open]:
    """Extend the open tracks by the cheapest one-to-one links; detection index -> the track it joined."""
    taken: dict[int, _Open] = {}
    if open_tracks:
        rows, cols = linear_sum_assignment(cost)
        for i, j in zip(rows, cols):
            if cost[i, j] < _INFEASIBLE:
                open_tracks[i].add(frame, dets[j], boxes[j], rots[j])
                taken[j] = open_tracks[i]
    return taken


def _numbered(tracks: list[_Open], min_frames: int) -> list[Track]:
    """The tracks long enough to keep, numbered by first appearance (frame, then creation order)."""
    kept = sorted((t for t in tracks if len(t.frames) >= min_frames), key=lambda t: (t.frames[0], t.order))
    return [
        Track(id=k, frames=np.asarray(t.frames, dtype=np.int64), detections=list(t.detections))
        for k, t in enumerate(kept)
    ]


class OnlineTracker:
    """The tracker one frame at a time: what :func:`track` runs over a clip, and the stream engine
    (:mod:`vidforecast.stream.engine`) live. ``frame`` is the video frame index (times are frame / fps; a
    live source may give fractional ones). ``keep_history=False`` keeps only what the linking uses
    (the last boxes, the last pose) and forgets closed tracks, so memory stays flat on a long stream."""

    def __init__(self, fps: float, cfg: TrackerConfig | None = None, keep_history: bool = True):
        if not fps > 0:
            raise ValueError(f"fps must be positive, not {fps}")
        self.fps, self.cfg, self.keep_history = fps, cfg or TrackerConfig(), keep_history
        self.open: list[_Open] = []
        self.closed: list[_Open] = []
        self.n_made = 0

    def step(self, frame: float, dets: list[Detection]) -> list[_Open]:
        """Link one frame's detections to the open tracks (closing those unseen for longer than the
        gap); the track each detection joined or started, in the order of ``dets``."""
        cfg, fps = self.cfg, self.fps
        still: list[_Open] = []
        closed = self.closed if self.keep_history else []
        for tr in self.open:
            (still if frame - tr.frames[-1] <= cfg.max_gap_s * fps + _FRAME_EPS else closed).append(tr)
        self.open = still
        if not dets:
            return []
        boxes = [_box(d) for d in dets]
        rots = [_rotmats(d) for d in dets]
        cost = _cost_matrix(self.open, frame, boxes, rots, fps, cfg)
        joined = _assign(self.open, cost, frame, dets, boxes, rots)
        for j, det in enumerate(dets):
            if j not in joined:
                tr = _Open(order=self.n_made, rotmats=rots[j])
                self.n_made += 1
                tr.add(frame, det, boxes[j], rots[j])
                self.open.append(tr)
                joined[j] = tr
        if not self.keep_history:
            for tr in joined.values():
                del tr.frames[:-_PREDICT_MAX_BOXES], tr.boxes[:-_PREDICT_MAX_BOXES], tr.detections[:-1]
        return [joined[j] for j in range(len(dets))]


def track(
    mocap: MocapFrames,
    fps: float,
    max_gap_s: float = TrackerConfig.max_gap_s,
    min_frames: int = TrackerConfig.min_frames,
    max_cost: float = TrackerConfig.max_cost,
    history_s: float = TrackerConfig.history_s,
    w_iou: float = TrackerConfig.w_iou,
    w_size: float = TrackerConfig.w_size,
    w_pose: float = TrackerConfig.w_pose,
    stop_penalty: float = TrackerConfig.stop_penalty,
) -> list[Track]:
    """Tracks of the people in ``mocap`` (see the module docstring for the method).

    fps: the video's frame rate (frame indices / fps = seconds).
    max_gap_s: a track that has not been seen for longer than this is closed; a person who
        comes back later gets a new id.
    min_frames: shorter tracks are dropped (spurious detections); 1 keeps everything.
    max_cost: pairs costing more are not linked (the cost is about 0 for a smooth track;
        a box one box-size away from its prediction costs 1 or more).
    history_s: how far back the constant-velocity prediction looks.
    w_iou, w_size, w_pose: weights of (1 - IoU), |log size ratio| and the mean joint angle (rad)
        next to the centre distance in box sizes.
    stop_penalty: added to the distance from the last box (the "stopped while hidden"
        hypothesis) of a track that missed frames, so that the prediction wins ties (two people
        who cross while both are hidden).
    The gates and the gap cost are :class:`TrackerConfig`'s defaults.
    """
    cfg = TrackerConfig(
        max_gap_s=max_gap_s,
        min_frames=min_frames,
        max_cost=max_cost,
        history_s=history_s,
        w_iou=w_iou,
        w_size=w_size,
        w_pose=w_pose,
        stop_penalty=stop_penalty,
    )
    tracker = OnlineTracker(fps, cfg)
    for frame in sorted(mocap.frames):
        tracker.step(frame, mocap.frames[frame])
    return _numbered(tracker.closed + tracker.open, cfg.min_frames)
