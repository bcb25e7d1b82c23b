"""Per-frame detection recall and precision against MOTChallenge ground-truth boxes.

In each frame, detections are matched one-to-one to the ground-truth boxes to be found (``conf`` 1)
by the Hungarian algorithm on IoU, a pair counting only at IoU >= ``min_iou``. A matched box is
found; an unmatched one is missed; an unmatched detection is a false one, unless it overlaps an
ignored box (``conf`` 0: a person mostly hidden or outside the image) by ``min_iou``, when it is
neither. Recall is also given by ground-truth box height. Identities are not scored here.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

MIN_IOU = 0.3
HEIGHT_BINS = ((0.0, 40.0), (40.0, 60.0), (60.0, 80.0), (80.0, 120.0), (120.0, float("inf")))


def height_label(lo: float, hi: float) -> str:
    return f"<{hi:g}" if lo == 0 else (f">{lo:g}" if hi == float("inf") else f"{lo:g}-{hi:g}")


@dataclass(frozen=True)
class FrameTruth:
    """One frame's ground truth: boxes (N, 4) left, top, width, height (0-based pixels), ids (N,),
    care (N,) bool (conf 1: to be found)."""

    boxes: np.ndarray
    ids: np.ndarray
    care: np.ndarray


def read_mot(path: str | Path) -> dict[int, FrameTruth]:
    """A MOTChallenge gt.txt (1-based frames and pixels) -> {0-based frame: FrameTruth}."""
    rows = np.loadtxt(path, delimiter=",", ndmin=2)
    out: dict[int, FrameTruth] = {}
    for frame in np.unique(rows[:, 0]).astype(int):
        r = rows[rows[:, 0] == frame]
        out[frame - 1] = FrameTruth(r[:, 2:6] - [1.0, 1.0, 0.0, 0.0], r[:, 1].astype(int), r[:, 6] > 0)
    return out


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) IoU of boxes a (N, 4) and b (M, 4), both left, top, width, height."""
    a, b = np.asarray(a, float).reshape(-1, 4), np.asarray(b, float).reshape(-1, 4)
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 0] + a[:, None, 2], b[None, :, 0] + b[None, :, 2])
    y2 = np.minimum(a[:, None, 1] + a[:, None, 3], b[None, :, 1] + b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


@dataclass
class BoxScore:
    """Counts over the frames scored."""

    found: int = 0
    missed: int = 0
    false: int = 0
    ignored: int = 0  # detections on ignored boxes: neither found nor false
    frames: int = 0
    by_height: dict[str, list[int]] = field(default_factory=lambda: {height_label(*b): [0, 0] for b in HEIGHT_BINS})

    @property
    def recall(self) -> float:
        return self.found / max(self.found + self.missed, 1)

    @property
    def precision(self) -> float:
        return self.found / max(self.found + self.false, 1)

    def recall_at(self, label: str) -> float:
        found, total = self.by_height[label]
        return found / max(total, 1)

    def recall_over(self, min_height: float) -> float:
        """Recall of the boxes at least ``min_height`` px tall (summed over the bins above it)."""
        bins = [height_label(*b) for b in HEIGHT_BINS if b[0] >= min_height]
        found = sum(self.by_height[k][0] for k in bins)
        return found / max(sum(self.by_height[k][1] for k in bins), 1)

    def row(self) -> dict[str, float | int]:
        out: dict[str, float | int] = {
            "recall": round(self.recall, 3),
            "precision": round(self.precision, 3),
            "found": self.found,
            "missed": self.missed,
            "false": self.false,
        }
        out.update({f"recall {k}": round(self.recall_at(k), 3) for k in self.by_height})
        out.update({f"n {k}": v[1] for k, v in self.by_height.items()})
        out["recall >60"] = round(self.recall_over(60.0), 3)
        return out


def score_frame(score: BoxScore, truth: FrameTruth | None, detections: np.ndarray, min_iou: float = MIN_IOU) -> None:
    """Add one frame's counts to ``score``: detections (M, 4) left, top, width, height."""
    det = np.asarray(detections, float).reshape(-1, 4)
    score.frames += 1
    if truth is None:
        score.false += len(det)
        return
    care_boxes, other = truth.boxes[truth.care], truth.boxes[~truth.care]
    iou = iou_matrix(care_boxes, det)
    rows, cols = linear_sum_assignment(-iou) if iou.size else (np.array([], int), np.array([], int))
    good = iou[rows, cols] >= min_iou
    found_gt, used = set(rows[good].tolist()), set(cols[good].tolist())
    heights = care_boxes[:, 3]
    for lo, hi in HEIGHT_BINS:
        in_bin = np.nonzero((heights >= lo) & (heights < hi))[0]
        entry = score.by_height[height_label(lo, hi)]
        entry[0] += sum(1 for g in in_bin if g in found_gt)
        entry[1] += len(in_bin)
    score.found += len(found_gt)
    score.missed += len(care_boxes) - len(found_gt)
    rest = [c for c in range(len(det)) if c not in used]
    on_ignored = iou_matrix(det[rest], other).max(axis=1, initial=0.0) >= min_iou if rest else np.zeros(0, bool)
    score.ignored += int(on_ignored.sum())
    score.false += int((~on_ignored).sum())


def score_boxes(
    truth: Mapping[int, FrameTruth],
    detections: Mapping[int, np.ndarray],
    frames: Iterable[int] | None = None,
    min_iou: float = MIN_IOU,
) -> BoxScore:
    """Score every frame of ``frames`` (default: those of ``detections``); a frame with no entry in
    ``detections`` has no detections."""
    score = BoxScore()
    for f in sorted(detections) if frames is None else frames:
        score_frame(score, truth.get(f), detections.get(f, np.zeros((0, 4))), min_iou)
    return score
