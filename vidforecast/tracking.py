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
person may have stopped while hidden), plus a penalty, and the smaller one counts. Pairs beyond the gates
(distance, size change) or above ``max_cost`` are never linked; an unlinked detection starts a
new track. Tracks with fewer than ``min_frames`` detections (a spurious one-frame detection)
are dropped. Ids count from 0 in order of first appearance (frame, then FrankMocap's list
order within the frame), after dropping.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from vidforecast.inputs.frankmocap import Detection, MocapFrames
from vidforecast.rotations import aa_to_matrix

_INFEASIBLE = 1e6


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
    order: int  # creation order, for numbering
    frames: list[int] = field(default_factory=list)
    boxes: list[np.ndarray] = field(default_factory=list)  # (cx, cy, w, h)
    detections: list[Detection] = field(default_factory=list)
    rotmats: np.ndarray | None = None  # (24, 3, 3) of the last detection

    def add(self, frame: int, det: Detection, box: np.ndarray, rotmats: np.ndarray) -> None:
        self.frames.append(frame)
        self.boxes.append(box)
        self.detections.append(det)
        self.rotmats = rotmats

    def predict(self, frame: int, fps: float, history_s: float) -> np.ndarray:
        """Box (cx, cy, w, h) at ``frame``: a line through the recent centres and log sizes."""
        f = np.asarray(self.frames[-8:], dtype=np.float64)
        keep = f >= f[-1] - history_s * fps
        f = f[keep]
        boxes = np.asarray(self.boxes[-8:])[keep]
        if len(f) < 2:
            return boxes[-1].copy()
        y = np.c_[boxes[:, :2], np.log(np.maximum(boxes[:, 2:], 1e-6))]
        fm = f.mean()
        slope = ((f - fm)[:, None] * (y - y.mean(0))).sum(0) / ((f - fm) ** 2).sum()
        pred = y.mean(0) + slope * (frame - fm)
        return np.r_[pred[:2], np.exp(pred[2:])]


def _box(det: Detection) -> np.ndarray:
    x, y, w, h = np.asarray(det.bbox_xywh, dtype=np.float64)
    w, h = max(w, 1.0), max(h, 1.0)
    return np.array([x + w / 2, y + h / 2, w, h])


def _iou(a: np.ndarray, b: np.ndarray) -> float:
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
    return float(max(box[2], box[3]))


def track(
    mocap: MocapFrames,
    fps: float,
    max_gap_s: float = 1.0,
    min_frames: int = 3,
    max_cost: float = 2.0,
    history_s: float = 0.5,
    w_iou: float = 0.5,
    w_size: float = 0.5,
    w_pose: float = 0.5,
    stop_penalty: float = 0.25,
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
    """
    if not fps > 0:
        raise ValueError(f"fps must be positive, not {fps}")
    max_gap_frames = max_gap_s * fps
    open_tracks: list[_Open] = []
    closed: list[_Open] = []
    n_made = 0
    for frame in sorted(mocap.frames):
        dets = mocap.frames[frame]
        still = []
        for tr in open_tracks:
            (still if frame - tr.frames[-1] <= max_gap_frames + 1e-9 else closed).append(tr)
        open_tracks = still
        if not dets:
            continue
        boxes = [_box(d) for d in dets]
        rots = [aa_to_matrix(np.asarray(d.pose_aa, dtype=np.float64).reshape(24, 3)) for d in dets]
        cost = np.full((len(open_tracks), len(dets)), _INFEASIBLE)
        for i, tr in enumerate(open_tracks):
            gap_s = (frame - tr.frames[-1]) / fps
            pred = tr.predict(frame, fps, history_s)
            last = tr.boxes[-1]
            for j, box in enumerate(boxes):
                norm = 0.5 * (_size(pred) + _size(box))
                dist = np.linalg.norm(box[:2] - pred[:2]) / norm
                size_change = abs(np.log(_size(box) / _size(pred)))
                if frame - tr.frames[-1] > 1:  # missed frames: maybe it stopped while hidden
                    norm_last = 0.5 * (_size(last) + _size(box))
                    stopped = np.linalg.norm(box[:2] - last[:2]) / norm_last + stop_penalty
                    if stopped < dist:
                        dist = stopped
                        size_change = min(size_change, abs(np.log(_size(box) / _size(last))))
                if dist > 0.35 + 1.0 * gap_s or size_change > np.log(1.4) + 0.5 * gap_s:
                    continue
                c = (
                    dist
                    + w_iou * (1.0 - _iou(pred, box))
                    + w_size * size_change
                    + w_pose * _pose_angle(tr.rotmats, rots[j])
                    + 0.2 * gap_s
                )
                if c <= max_cost:
                    cost[i, j] = c
        taken = set()
        if open_tracks:
            rows, cols = linear_sum_assignment(cost)
            for i, j in zip(rows, cols):
                if cost[i, j] < _INFEASIBLE:
                    open_tracks[i].add(frame, dets[j], boxes[j], rots[j])
                    taken.add(j)
        for j, det in enumerate(dets):
            if j not in taken:
                tr = _Open(order=n_made)
                n_made += 1
                tr.add(frame, det, boxes[j], rots[j])
                open_tracks.append(tr)
    kept = sorted(
        (t for t in closed + open_tracks if len(t.frames) >= min_frames), key=lambda t: (t.frames[0], t.order)
    )
    return [
        Track(id=k, frames=np.asarray(t.frames, dtype=np.int64), detections=list(t.detections))
        for k, t in enumerate(kept)
    ]
