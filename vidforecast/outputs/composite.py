"""Putting a drawn overlay onto a video frame: alpha compositing and text labels, with OpenCV.

Kept apart from the renderer: compositing works on plain uint8 arrays and needs no OpenGL, so
frames can be composited (and tested) where pyrender is not installed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

BGR = tuple[int, int, int]
# One colour per track id, in turn: the id label over the video and the track's paths on the top-down
# map (topdown_map.py) take the same one, so a path on the map is found in the video by its colour.
# None is red or green, the skeletons' colours, and all read on the video and on the map's dark ground.
TRACK_COLOURS_BGR: tuple[BGR, ...] = (
    (255, 191, 0),  # sky blue
    (255, 0, 255),  # magenta
    (0, 215, 255),  # gold
    (0, 140, 255),  # orange
    (180, 105, 255),  # pink
    (255, 255, 0),  # cyan
)


def track_colour_bgr(track_id: int) -> BGR:
    """The colour of track ``track_id`` (its label and its map paths)."""
    return TRACK_COLOURS_BGR[int(track_id) % len(TRACK_COLOURS_BGR)]


@dataclass
class OverlayCrop:
    """The part of an RGBA overlay that can hold drawing: ``rgba`` (h, w, 4) uint8 whose top-left
    pixel is at column ``x0``, row ``y0`` of the frame. Everything outside it is transparent."""

    x0: int
    y0: int
    rgba: np.ndarray

    def full(self, width: int, height: int) -> np.ndarray:
        """The whole overlay, (height, width, 4) uint8."""
        out = np.zeros((height, width, 4), np.uint8)
        h, w = self.rgba.shape[:2]
        out[self.y0 : self.y0 + h, self.x0 : self.x0 + w] = self.rgba
        return out


def _check_fits(frame: np.ndarray, crop: OverlayCrop, is_crop: bool) -> None:
    """Raise ValueError unless ``crop`` is an RGBA uint8 overlay inside the BGR uint8 ``frame``."""
    over = crop.rgba
    if frame.ndim != 3 or frame.shape[2] != 3 or over.ndim != 3 or over.shape[2] != 4:
        raise ValueError(f"frame must be (H, W, 3) and overlay (h, w, 4), got {frame.shape} and {over.shape}")
    if not is_crop and over.shape[:2] != frame.shape[:2]:
        raise ValueError(f"a full overlay must have the frame's size, got {frame.shape} and {over.shape}")
    if (
        crop.x0 < 0
        or crop.y0 < 0
        or crop.y0 + over.shape[0] > frame.shape[0]
        or crop.x0 + over.shape[1] > frame.shape[1]
    ):
        raise ValueError(
            f"overlay crop {over.shape[1]}x{over.shape[0]} at ({crop.x0}, {crop.y0}) "
            f"does not fit a frame of {frame.shape[1]}x{frame.shape[0]}"
        )
    if frame.dtype != np.uint8 or over.dtype != np.uint8:
        raise ValueError(f"frame and overlay must be uint8, got {frame.dtype} and {over.dtype}")


def composite(frame_bgr: np.ndarray, overlay: np.ndarray | OverlayCrop) -> np.ndarray:
    """Alpha-composite an RGBA uint8 overlay (the frame's size, or an :class:`OverlayCrop` inside
    it) onto a BGR uint8 frame; returns a new BGR uint8 frame."""
    frame = np.asarray(frame_bgr)
    crop = overlay if isinstance(overlay, OverlayCrop) else OverlayCrop(0, 0, np.asarray(overlay))
    over = crop.rgba
    _check_fits(frame, crop, isinstance(overlay, OverlayCrop))
    out = frame.copy()
    alpha = np.ascontiguousarray(over[..., 3])
    bx, by, bw, bh = cv2.boundingRect(alpha)  # of the pixels drawn on
    if bw == 0 or bh == 0:
        return out
    a = alpha[by : by + bh, bx : bx + bw]
    fg = cv2.cvtColor(np.ascontiguousarray(over[by : by + bh, bx : bx + bw]), cv2.COLOR_RGBA2BGR)
    box = np.s_[crop.y0 + by : crop.y0 + by + bh, crop.x0 + bx : crop.x0 + bx + bw]
    if cv2.countNonZero(cv2.inRange(a, 1, 254)) == 0:  # opaque skeletons (the usual case): a masked copy
        out[box] = cv2.copyTo(fg, a, out[box])
        return out
    a16 = a[..., None].astype(np.uint16)
    out[box] = ((fg.astype(np.uint16) * a16 + frame[box].astype(np.uint16) * (255 - a16) + 127) // 255).astype(np.uint8)
    return out


LABEL_BOX_BGR: BGR = (20, 20, 20)
LABEL_BOX_ALPHA = 0.8  # the box under an id label: dark enough for every track colour, the video still seen through


def label_box(
    frame_shape: tuple[int, ...], text: str, centre_px: tuple[float, float]
) -> tuple[tuple[int, int], tuple[int, int, int, int], float, int]:
    """Where :func:`draw_label` writes ``text`` in a frame of ``frame_shape``: the text's origin (its
    baseline's left end), its backing box (x0, y0, x1, y1, inclusive), cv2's font scale and thickness."""
    h, w = frame_shape[:2]
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, max(0.45, h / 900)
    thick = max(2, int(round(scale * 2)))  # 1-px strokes lose their colour to the video's chroma subsampling
    (tw, th), base = cv2.getTextSize(text, font, scale, thick)
    pad = max(2, int(round(th * 0.35)))
    x = int(np.clip(centre_px[0] - tw / 2, pad + 1, max(pad + 1, w - tw - pad - 2)))
    y = int(np.clip(centre_px[1] + th / 2, th + pad + 1, h - base - pad - 2))
    box = (x - pad, y - th - pad, x + tw + pad, y + base + pad // 2)
    return (x, y), box, scale, thick


def draw_label(
    frame_bgr: np.ndarray, text: str, centre_px: tuple[float, float], colour_bgr: BGR = (255, 255, 255)
) -> None:
    """Write ``text`` in ``colour_bgr`` (a track's, :func:`track_colour_bgr`) on a dark box, centred on a
    pixel, in place; kept inside the frame, skipped if the pixel is not finite.

    Why a box and not an outline alone: a 1-px dark outline round thin text is lost on what is dark
    already (hair, a dark coat), where magenta or blue text then reads as a smudge; on the box every
    track colour has the same dark ground, whatever is behind it."""
    if not np.all(np.isfinite(centre_px)):
        return
    (x, y), (x0, y0, x1, y1), scale, thick = label_box(frame_bgr.shape, text, centre_px)
    roi = frame_bgr[max(0, y0) : y1 + 1, max(0, x0) : x1 + 1]
    roi[:] = cv2.addWeighted(roi, 1.0 - LABEL_BOX_ALPHA, np.full_like(roi, LABEL_BOX_BGR), LABEL_BOX_ALPHA, 0.0)
    cv2.putText(frame_bgr, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, colour_bgr, thick, cv2.LINE_AA)
