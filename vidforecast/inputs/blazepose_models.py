"""The two BlazePose models of MediaPipe's legacy "pose" solution, run on the LiteRT interpreter.

The mediapipe wheel ships the models; its graphs (``pose_detection_cpu.pbtxt``,
``pose_detection_to_roi.pbtxt``, ``pose_landmark_by_roi_cpu.pbtxt``, ``pose_landmarks_to_roi.pbtxt``)
are re-implemented here in numpy and OpenCV, so that ``mediapipe`` itself is never imported (its
runtime pulls in far more than two small models need):

- pose_detection.tflite: 1x224x224x3 in [-1, 1] -> (1, 2254, 12) box (cx, cy, w, h) and 4 keypoints
  (x, y) relative to SSD anchors in 224-px units, and (1, 2254, 1) score logits;
- pose_landmark_full.tflite: 1x256x256x3 in [0, 1] -> 39 x (x, y, z, visibility logit, presence
  logit) in crop pixels, the pose presence probability, 39 heatmaps of 64x64, and 39 x (x, y, z)
  world coordinates (metres, origin mid-hip) in the crop's rotated frame.

Everything here is in frame pixels. The LiteRT import sits in the constructors, so this module
imports on a machine without ``ai_edge_litert``.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from ai_edge_litert.interpreter import Interpreter


@dataclass(frozen=True)
class SsdAnchorsOptions:
    """MediaPipe's SsdAnchorsCalculatorOptions for pose_detection (pose_detection_cpu.pbtxt).

    fixed_anchor_size makes every anchor 1x1, so only the centres matter (min_scale and max_scale,
    kept for reference, would set sizes). aspect_ratios [1.0] plus the interpolated scale give 2
    anchors per cell per layer; layers with the same stride share a grid, cell by cell.
    """

    num_layers: int = 5
    min_scale: float = 0.1484375
    max_scale: float = 0.75
    input_size_height: int = 224
    input_size_width: int = 224
    anchor_offset_x: float = 0.5
    anchor_offset_y: float = 0.5
    strides: tuple[int, ...] = (8, 16, 32, 32, 32)
    anchors_per_cell_per_layer: int = 2


# TensorsToDetectionsCalculatorOptions and NonMaxSuppressionCalculatorOptions of pose_detection_cpu.pbtxt
DETECTOR_INPUT_SIZE = 224
DETECTOR_BOX_SCALE = 224.0  # x_scale = y_scale = w_scale = h_scale
DETECTOR_SCORE_CLIPPING_THRESH = 100.0
DETECTOR_MIN_SCORE_THRESH = 0.5
DETECTOR_MIN_SUPPRESSION_THRESHOLD = 0.3
DETECTOR_NUM_KEYPOINTS = 4
# pose_detection_to_roi.pbtxt / pose_landmarks_to_roi.pbtxt: AlignmentPointsRectsCalculator and
# RectTransformationCalculator. The graph compiled into mediapipe 0.10.21 scales the landmark ROI by
# 1.25 like the detection ROI (the public pbtxt says 1.5, which grows the ROI frame after frame).
ROI_TARGET_ANGLE = math.pi / 2
ROI_SCALE = 1.25
# pose_landmark_by_roi_cpu.pbtxt
LANDMARK_INPUT_SIZE = 256
NUM_LANDMARKS = 33  # then 2 auxiliary ones: 33 hip centre, 34 full-body scale point (for the next ROI)
NUM_RAW_LANDMARKS = 39
HEATMAP_KERNEL_SIZE = 7  # RefineLandmarksFromHeatmapCalculatorOptions
HEATMAP_MIN_CONFIDENCE_TO_REFINE = 0.5


def _sigmoid(x: np.ndarray) -> np.ndarray:
    """The models give logits; clipped so that exp never overflows."""
    return 1.0 / (1.0 + np.exp(-np.clip(x, -80.0, 80.0)))


def ssd_anchors(opts: SsdAnchorsOptions = SsdAnchorsOptions()) -> np.ndarray:
    """Anchor centres (N, 2) (x, y) normalised to the detector input, in the model's output order."""
    out = []
    i = 0
    while i < opts.num_layers:
        j = i
        while j < opts.num_layers and opts.strides[j] == opts.strides[i]:
            j += 1
        rows = math.ceil(opts.input_size_height / opts.strides[i])
        cols = math.ceil(opts.input_size_width / opts.strides[i])
        ys, xs = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        centres = np.stack([(xs + opts.anchor_offset_x) / cols, (ys + opts.anchor_offset_y) / rows], -1)
        out.append(np.repeat(centres.reshape(-1, 2), opts.anchors_per_cell_per_layer * (j - i), axis=0))
        i = j
    return np.concatenate(out)


@dataclass(frozen=True)
class Detection:
    """One detector output in frame pixels.

    keypoints: (4, 2) 0 hip centre, 1 full-body scale/rotation point, 2 shoulder centre, 3 upper-body
    scale point. box: (xmin, ymin, w, h), only used for the suppression's overlaps.
    """

    score: float
    box: np.ndarray
    keypoints: np.ndarray


@dataclass(frozen=True)
class Roi:
    """A square, rotated crop in frame pixels; rotation in radians (MediaPipe's sign)."""

    cx: float
    cy: float
    side: float
    rotation: float

    def corners(self) -> np.ndarray:
        """(4, 2) corners in cv2.boxPoints order: bottom-left, top-left, top-right, bottom-right."""
        return cv2.boxPoints(((self.cx, self.cy), (self.side, self.side), math.degrees(self.rotation)))


def points_to_roi(centre: np.ndarray, scale_point: np.ndarray) -> Roi:
    """AlignmentPointsRects (rotate so that centre -> scale point points up) + RectTransformation."""
    dx, dy = float(scale_point[0] - centre[0]), float(scale_point[1] - centre[1])
    rotation = ROI_TARGET_ANGLE - math.atan2(-dy, dx)
    rotation -= 2 * math.pi * math.floor((rotation + math.pi) / (2 * math.pi))  # into [-pi, pi)
    return Roi(float(centre[0]), float(centre[1]), 2.0 * math.hypot(dx, dy) * ROI_SCALE, rotation)


def detection_to_roi(det: Detection) -> Roi:
    """The landmark model's first ROI for a detection: hip centre to full-body scale point."""
    return points_to_roi(det.keypoints[0], det.keypoints[1])


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Overlaps of box a (4,) with boxes b (N, 4), all (xmin, ymin, w, h)."""
    x1, y1 = np.maximum(a[0], b[:, 0]), np.maximum(a[1], b[:, 1])
    x2, y2 = np.minimum(a[0] + a[2], b[:, 0] + b[:, 2]), np.minimum(a[1] + a[3], b[:, 1] + b[:, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    union = a[2] * a[3] + b[:, 2] * b[:, 3] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def weighted_nms(boxes: np.ndarray, keypoints: np.ndarray, scores: np.ndarray) -> list[Detection]:
    """NonMaxSuppression, WEIGHTED: a kept detection has the top score of its overlapping candidates
    and their score-weighted mean box and keypoints (steadier than the top one alone)."""
    order = np.argsort(-scores)
    boxes, keypoints, scores = boxes[order], keypoints[order], scores[order]
    alive = np.ones(len(scores), bool)
    out = []
    for i in range(len(scores)):
        if not alive[i]:
            continue
        idx = np.nonzero(alive)[0]
        cand = idx[_iou(boxes[i], boxes[idx]) > DETECTOR_MIN_SUPPRESSION_THRESHOLD]
        cand = cand if len(cand) else np.array([i])
        w = scores[cand][:, None]
        box = (boxes[cand] * w).sum(0) / w.sum()
        kps = (keypoints[cand].reshape(len(cand), -1) * w).sum(0) / w.sum()
        out.append(Detection(float(scores[i]), box, kps.reshape(-1, 2)))
        alive[cand] = False
        alive[i] = False
    return out


@contextmanager
def _native_stderr_silenced() -> Iterator[None]:
    """Silence what native code writes to file descriptor 2 inside the block.

    LiteRT's C++ runtime prints an INFO line ("Created TensorFlow Lite XNNPACK delegate") on every
    interpreter it makes, which no setting turns off; a failure still raises a Python exception.
    """
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _interpreter(model: Path, threads: int) -> Interpreter:
    # imported here, so that importing this module needs no LiteRT (estimator_problem reports it instead)
    from ai_edge_litert.interpreter import Interpreter

    with _native_stderr_silenced():
        interp = Interpreter(model_path=str(model), num_threads=threads)
        interp.allocate_tensors()
    return interp


class PoseDetector:
    """The BlazePose person detector on a whole image (it scores one dominant person per image)."""

    def __init__(self, model: Path, threads: int) -> None:
        self._it = _interpreter(model, threads)
        self._input = self._it.get_input_details()[0]["index"]
        outs = self._it.get_output_details()
        # by shape, not by order: (1, 2254, 12) regressors, (1, 2254, 1) score logits
        self._regressors = next(o["index"] for o in outs if o["shape"][-1] == 4 + 2 * DETECTOR_NUM_KEYPOINTS)
        self._logits = next(o["index"] for o in outs if o["shape"][-1] == 1)
        self._anchors = ssd_anchors()

    def __call__(self, bgr: np.ndarray) -> list[Detection]:
        """Detections (score >= DETECTOR_MIN_SCORE_THRESH) in pixels of ``bgr``."""
        h, w = bgr.shape[:2]
        side = float(max(w, h))
        # ImageToTensor with keep_aspect_ratio: the image centred in a black square, INTER_LINEAR
        s = DETECTOR_INPUT_SIZE / side
        x0, y0 = (side - w) / 2, (side - h) / 2
        warp = np.array([[s, 0, x0 * s], [0, s, y0 * s]], np.float32)
        size = (DETECTOR_INPUT_SIZE, DETECTOR_INPUT_SIZE)
        square = cv2.warpAffine(bgr, warp, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        tensor = square[None, :, :, ::-1].astype(np.float32) / 127.5 - 1.0  # RGB in [-1, 1]
        self._it.set_tensor(self._input, tensor)
        self._it.invoke()
        reg = self._it.get_tensor(self._regressors)[0]
        logits = self._it.get_tensor(self._logits)[0, :, 0]
        scores = _sigmoid(np.clip(logits, -DETECTOR_SCORE_CLIPPING_THRESH, DETECTOR_SCORE_CLIPPING_THRESH))
        keep = scores >= DETECTOR_MIN_SCORE_THRESH
        if not keep.any():
            return []
        # anchor-relative, 224-px units -> letterboxed square pixels -> image pixels
        r, a = reg[keep] / DETECTOR_BOX_SCALE, self._anchors[keep]
        centre = r[:, :2] + a
        boxes = np.concatenate([centre - r[:, 2:4] / 2, r[:, 2:4]], 1) * side - [x0, y0, 0, 0]
        kps = (r[:, 4:].reshape(-1, DETECTOR_NUM_KEYPOINTS, 2) + a[:, None]) * side - [x0, y0]
        return weighted_nms(boxes, kps, scores[keep])


@dataclass(frozen=True)
class LandmarkResult:
    """The landmark model's output for one ROI, in frame pixels."""

    image_px: np.ndarray  # (33, 2)
    visibility: np.ndarray  # (33,)
    world_m: np.ndarray  # (33, 3) metres, origin mid-hip, axes of the image (ROI rotation undone)
    presence: float
    roi: Roi  # the crop it came from
    next_roi: Roi  # from the auxiliary landmarks: where to look in the next frame


def refine_from_heatmap(xy: np.ndarray, heatmaps: np.ndarray) -> np.ndarray:
    """RefineLandmarksFromHeatmap: replace each crop-normalised (x, y) by the sigmoid-weighted mean
    of its 7x7 heatmap window, when that window is confident enough (sharper than the regression)."""
    hh, hw, n = heatmaps.shape
    d = np.arange(HEATMAP_KERNEL_SIZE) - (HEATMAP_KERNEL_SIZE - 1) // 2
    col, row = np.floor(xy[:, 0] * hw).astype(int), np.floor(xy[:, 1] * hh).astype(int)
    inside = (col >= 0) & (col < hw) & (row >= 0) & (row < hh)
    cols, rows = col[:, None] + d, row[:, None] + d  # (n, k)
    valid = ((rows >= 0) & (rows < hh))[:, :, None] & ((cols >= 0) & (cols < hw))[:, None, :]
    window = heatmaps[
        np.clip(rows, 0, hh - 1)[:, :, None], np.clip(cols, 0, hw - 1)[:, None, :], np.arange(n)[:, None, None]
    ]
    window = np.where(valid, _sigmoid(window), 0.0)  # (n, k, k)
    total = window.sum((1, 2))
    ok = inside & (window.max((1, 2)) >= HEATMAP_MIN_CONFIDENCE_TO_REFINE) & (total > 0)
    out = xy.copy()
    out[ok, 0] = (window * cols[:, None, :]).sum((1, 2))[ok] / total[ok] / hw
    out[ok, 1] = (window * rows[:, :, None]).sum((1, 2))[ok] / total[ok] / hh
    return out


class PoseLandmarker:
    """The BlazePose full landmark model on a rotated square ROI."""

    def __init__(self, model: Path, threads: int) -> None:
        self._it = _interpreter(model, threads)
        self._input = self._it.get_input_details()[0]["index"]
        by_shape = {tuple(d["shape"][1:]): d["index"] for d in self._it.get_output_details()}
        self._landmarks = by_shape[(NUM_RAW_LANDMARKS * 5,)]
        self._presence = by_shape[(1,)]
        self._heatmaps = next(i for s, i in by_shape.items() if len(s) == 3 and s[-1] == NUM_RAW_LANDMARKS)
        self._world = by_shape[(NUM_RAW_LANDMARKS * 3,)]

    def __call__(self, bgr: np.ndarray, roi: Roi) -> LandmarkResult:
        n = LANDMARK_INPUT_SIZE
        # ImageToTensor on a rotated rect: the ROI's corners warped onto the square, BORDER_ZERO
        dst = np.array([[0, n], [0, 0], [n, 0], [n, n]], np.float32)
        warp = cv2.getPerspectiveTransform(roi.corners().astype(np.float32), dst)
        crop = cv2.warpPerspective(bgr, warp, (n, n), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        self._it.set_tensor(self._input, crop[None, :, :, ::-1].astype(np.float32) / 255.0)  # RGB in [0, 1]
        self._it.invoke()
        presence = float(self._it.get_tensor(self._presence).reshape(-1)[0])  # already a probability
        raw = self._it.get_tensor(self._landmarks).reshape(NUM_RAW_LANDMARKS, 5)
        xy = refine_from_heatmap(raw[:, :2] / n, self._it.get_tensor(self._heatmaps)[0])
        # LandmarkProjection / WorldLandmarkProjection: rotate by the ROI's rotation, into the frame
        c, s = math.cos(roi.rotation), math.sin(roi.rotation)
        rot = np.array([[c, -s], [s, c]])
        px = (xy - 0.5) @ rot.T * roi.side + [roi.cx, roi.cy]
        world = self._it.get_tensor(self._world).reshape(NUM_RAW_LANDMARKS, 3)[:NUM_LANDMARKS].astype(np.float64)
        world[:, :2] = world[:, :2] @ rot.T
        return LandmarkResult(
            image_px=px[:NUM_LANDMARKS].astype(np.float64),
            visibility=_sigmoid(raw[:NUM_LANDMARKS, 3].astype(np.float64)),
            world_m=world,
            presence=presence,
            roi=roi,
            next_roi=points_to_roi(px[NUM_LANDMARKS], px[NUM_LANDMARKS + 1]),
        )
