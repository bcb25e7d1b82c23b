"""Where else to look for people than BlazePose's detector finds them: small, distant, back-facing.

The detector looks for a face and torso filling much of its 224-px input, so on a frame of a room
or a street seen from high up it misses most people. Two kinds of proposal widen its reach; each is
only a place to look: the landmark model runs on it, and it starts a track only when the model's
pose presence is high and the skeleton fills the proposal (:func:`skeleton_fits`).

- zoom tiles (:func:`zoom_tiles`): the detector on a grid of overlapping square tiles smaller
  than the frame, so a person 50 px tall fills a fair part of its input; the grid is gone
  through a few tiles a frame, in turn;
- motion (:class:`MotionProposer`): for a still camera, a background model's foreground
  (OpenCV's MOG2) in connected blobs, each blob's box made person-shaped; a blob wider than a
  person (people side by side) gives a window per person's width along it;
- HOG (:class:`HogProposer`): OpenCV's HOG people detector on the frame upscaled, only where
  ``cv2.HOGDescriptor`` exists (the opencv-contrib wheel has it, opencv-python-headless 5 not).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from vidforecast.inputs.blazepose_models import LandmarkResult, Roi

# a motion blob this much taller than wide or more is one person; wider blobs hold several
PERSON_ASPECT = 2.2
MIN_BLOB_PX = 24  # blobs shorter than this (frame pixels) are noise
MOTION_SCALE = 0.5  # the background model runs on the frame at half size: a quarter of the work
ROI_PER_BOX_HEIGHT = 1.25  # a person's landmark ROI side over their box height (as BlazePose's ROIs are)


def zoom_tiles(width: int, height: int, side: int, overlap: float = 0.5) -> list[tuple[int, int, int]]:
    """Square tiles (x0, y0, side) covering the frame in a grid, overlapping by ``overlap``;
    none when ``side`` is not smaller than the frame's short side."""
    side = int(side)
    if side <= 0 or side >= min(width, height):
        return []

    def starts(length: int) -> list[int]:
        n = math.ceil((length - side) / (side * (1 - overlap))) + 1
        return [round(k * (length - side) / (n - 1)) for k in range(n)] if n > 1 else [0]

    return [(x, y, side) for y in starts(height) for x in starts(width)]


def roi_of_box(box: np.ndarray) -> Roi:
    """An upright landmark ROI around a person box (left, top, width, height)."""
    x, y, w, h = (float(v) for v in box)
    return Roi(x + w / 2, y + h / 2, max(h, w) * ROI_PER_BOX_HEIGHT, 0.0)


def landmark_box(result: LandmarkResult, min_visibility: float = 0.5) -> np.ndarray:
    """(4,) left, top, width, height around the landmarks seen (all of them if none is)."""
    seen = result.visibility >= min_visibility
    px = result.image_px[seen] if seen.any() else result.image_px
    lo, hi = px.min(0), px.max(0)
    return np.concatenate([lo, hi - lo])


def box_iou(a: np.ndarray, b: np.ndarray) -> float:
    x1, y1 = max(a[0], b[0]), max(a[1], b[1])
    x2, y2 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(x2 - x1, 0.0) * max(y2 - y1, 0.0)
    union = a[2] * a[3] + b[2] * b[3] - inter
    return float(inter / union) if union > 0 else 0.0


def inside_fraction(a: np.ndarray, b: np.ndarray) -> float:
    """The fraction of box a's area inside box b (both left, top, width, height)."""
    x1, y1 = max(a[0], b[0]), max(a[1], b[1])
    x2, y2 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    return float(max(x2 - x1, 0.0) * max(y2 - y1, 0.0) / max(a[2] * a[3], 1e-9))


def skeleton_fits(result: LandmarkResult, box: np.ndarray, min_iou: float) -> bool:
    """Whether the skeleton found in a proposal is the proposal's person: its box overlaps the
    proposal's, and its height is within a factor of 2 of the proposal's (not a part of a person,
    not a person beside a blob)."""
    sk = landmark_box(result)
    return box_iou(sk, box) >= min_iou and 0.5 <= sk[3] / max(float(box[3]), 1e-9) <= 2.0


class MotionProposer:
    """Person-shaped boxes around what moves in front of a still camera (see the module docstring).

    Call on every frame (the background model learns from each); boxes in frame pixels.
    """

    def __init__(self, history: int = 250) -> None:
        self._mog = cv2.createBackgroundSubtractorMOG2(history=history, varThreshold=25, detectShadows=True)
        self._kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
        self._frames = 0

    def __call__(self, frame_bgr: np.ndarray) -> list[np.ndarray]:
        small = cv2.resize(frame_bgr, None, fx=MOTION_SCALE, fy=MOTION_SCALE, interpolation=cv2.INTER_AREA)
        mask = self._mog.apply(small)
        self._frames += 1
        if self._frames < 3:  # nothing learnt yet: the whole frame is foreground
            return []
        fg: np.ndarray = np.where(mask == 255, 255, 0).astype(np.uint8)  # 127: shadows, not people
        fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, self._kernel)
        fg = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, self._kernel, iterations=2)
        n, _, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
        boxes = []
        for x, y, w, h, _area in stats[1:n]:
            x, y, w, h = (v / MOTION_SCALE for v in (x, y, w, h))
            if h < MIN_BLOB_PX:
                continue
            width = h / PERSON_ASPECT
            if w <= 1.5 * width:
                boxes.append(np.array([x + w / 2 - width / 2, y, width, h]))
                continue
            # several people side by side: a person-wide window every half person's width
            for cx in np.arange(x + width / 2, x + w - width / 2 + 1e-9, width / 2):
                boxes.append(np.array([cx - width / 2, y, width, h]))
        return boxes


class HogProposer:
    """OpenCV's HOG people detector (Dalal-Triggs' default SVM) on the frame upscaled ``zoom`` times."""

    def __init__(self, zoom: float = 2.0) -> None:
        if not hasattr(cv2, "HOGDescriptor"):
            raise RuntimeError("this OpenCV has no HOGDescriptor (opencv-contrib-python-headless has)")
        self._hog = cv2.HOGDescriptor()
        self._hog.setSVMDetector(cv2.HOGDescriptor.getDefaultPeopleDetector())
        self.zoom = zoom

    @staticmethod
    def available() -> bool:
        return hasattr(cv2, "HOGDescriptor")

    def __call__(self, frame_bgr: np.ndarray) -> list[np.ndarray]:
        big = cv2.resize(frame_bgr, None, fx=self.zoom, fy=self.zoom, interpolation=cv2.INTER_LINEAR)
        rects, _ = self._hog.detectMultiScale(big, winStride=(8, 8), padding=(8, 8), scale=1.05)
        return [np.asarray(r, float) / self.zoom for r in rects]
