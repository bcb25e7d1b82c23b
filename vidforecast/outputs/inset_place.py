"""Where ``run`` puts the top-down map: its size, and the corner of the frame with the least going on.

Why not simply the corner with the fewest people: a video has more than its people. The bundled
sample's caption sits top left, the corner its people pass least, and a corner of the floor where
no one walks is still busy with its boards. So each corner is scored by the share of its area,
over the clip, that holds something, whichever it is:

- **people**: each forecast shown covers the box round its person's joints and id label (the
  newest observed frame); their overlap with the corner, summed over the clip and divided by its
  grid times, is the share of the corner's area a person fills, on average;
- **image detail**: where edges (Canny) are dense, in frames sampled across the clip: text, logos,
  texture (a block over 12% edge pixels), not the few long lines of a window's frame or a wall's
  corner; the share of the corner's pixels in such blocks, on average over the frames.

The corner with the lower sum wins (top right, then top left, bottom right, bottom left among
equals). The map is 30% of the frame's shorter side high (a portrait frame's height would make it
cover a standing subject), and is left out where that is under 96 pixels: :func:`no_room_note`.
"""

from __future__ import annotations

import cv2
import numpy as np

INSET_OF_SHORT_SIDE = 0.3
INSET_MAX_WIDTH_OF_FRAME = 0.4
MIN_INSET_PX = 96  # smaller than this the map says nothing readable: it is left out
MIN_SHORT_SIDE_PX = int(np.ceil(MIN_INSET_PX / INSET_OF_SHORT_SIDE))  # 320
DETAIL_FRAMES = 8  # frames sampled across the clip for its image detail
DETAIL_WIDTH_PX = 640  # edges are found at most this wide: a 4K frame's grain is no detail
CANNY_LOW, CANNY_HIGH = 50, 150
# Detail is where edges are dense: a block of 20 px (at the 640 px working width) over 12% edge pixels.
# Text and texture are (the sample's caption, floorboards); a few long lines (a window's frame, a wall's
# corner) are not, and a map over them hides nothing one reads.
DETAIL_BLOCK_PX, DENSE_EDGES = 20, 0.12


def no_room_note(width: int, height: int) -> str | None:
    """What ``run`` says where a ``width`` x ``height`` frame has no room for the map, else None."""
    if min(width, height) >= MIN_SHORT_SIDE_PX:
        return None
    side = "high" if height <= width else "wide"
    return f"no map: the frame is under {MIN_SHORT_SIDE_PX} px {side}"


def inset_size(width: int, height: int, aspect: float) -> tuple[int, int] | None:
    """(w, h) of the map in a ``width`` x ``height`` frame: 30% of the shorter side high, ``aspect``
    times as wide, at most 40% of the frame's width (a narrower ``aspect`` where that would make it
    under 96 px high); None where the frame is too small (:func:`no_room_note`)."""
    if no_room_note(width, height) is not None:
        return None
    h = INSET_OF_SHORT_SIDE * min(width, height)
    w = min(aspect * h, INSET_MAX_WIDTH_OF_FRAME * width)
    h = max(min(h, w / aspect), MIN_INSET_PX)
    return int(round(w)), int(round(h))


def image_detail(frames: list[np.ndarray]) -> np.ndarray | None:
    """(H, W) float32 in 0..1: per pixel, the share of ``frames`` (BGR uint8, one size) in which it lies
    where edges are dense (text, a logo, texture: over :data:`DENSE_EDGES` of a block's pixels an
    edge); None without frames."""
    if not frames:
        return None
    h, w = frames[0].shape[:2]
    scale = min(1.0, DETAIL_WIDTH_PX / w)
    size = (max(1, int(round(w * scale))), max(1, int(round(h * scale))))
    total = np.zeros(size[::-1], np.float32)
    for frame in frames:
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
        edges = cv2.Canny(cv2.resize(grey, size, interpolation=cv2.INTER_AREA), CANNY_LOW, CANNY_HIGH)
        total += cv2.blur((edges > 0).astype(np.float32), (DETAIL_BLOCK_PX, DETAIL_BLOCK_PX)) > DENSE_EDGES
    return cv2.resize(total / len(frames), (w, h), interpolation=cv2.INTER_LINEAR)


def corners(width: int, height: int, w: int, h: int) -> list[tuple[int, int]]:
    """Top-left pixels of a ``w`` x ``h`` map in each corner: top right, top left, bottom right, bottom left."""
    m = max(4, int(round(0.02 * min(width, height))))
    return [(width - w - m, m), (m, m), (width - w - m, height - h - m), (m, height - h - m)]


def people_share(boxes: np.ndarray, n_times: int, x0: int, y0: int, w: int, h: int) -> float:
    """The share of the rectangle (x0, y0, w, h) that the people's boxes (N, 4: x0, y0, x1, y1 pixels)
    cover, on average over ``n_times`` times."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    b = b[np.isfinite(b).all(axis=1)]
    if not len(b) or n_times <= 0:
        return 0.0
    ix = np.clip(np.minimum(b[:, 2], x0 + w) - np.maximum(b[:, 0], x0), 0.0, None)
    iy = np.clip(np.minimum(b[:, 3], y0 + h) - np.maximum(b[:, 1], y0), 0.0, None)
    return float((ix * iy).sum() / (w * h * n_times))


def inset_rect(
    width: int,
    height: int,
    aspect: float,
    people_boxes: np.ndarray | None = None,
    n_times: int = 1,
    detail: np.ndarray | None = None,
) -> tuple[int, int, int, int] | None:
    """(x0, y0, w, h) of the map (:func:`inset_size`) in the corner with the least going on: the least
    share of its area covered by the people's boxes over ``n_times`` times plus its share of image
    ``detail`` (:func:`image_detail`); None where the frame has no room."""
    size = inset_size(width, height, aspect)
    if size is None:
        return None
    w, h = size
    boxes = np.empty((0, 4)) if people_boxes is None else people_boxes

    def cost(c: tuple[int, int]) -> float:
        busy = people_share(boxes, n_times, c[0], c[1], w, h)
        if detail is not None:
            busy += float(detail[c[1] : c[1] + h, c[0] : c[0] + w].mean())
        return busy

    x0, y0 = min(corners(width, height, w, h), key=cost)  # min keeps the first of equals: top right
    return x0, y0, w, h
