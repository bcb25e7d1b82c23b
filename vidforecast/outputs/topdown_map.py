"""The top-down map: the ground plane seen from above, the camera at the bottom centre looking up.

Why: the translation forecast barely shows in the overlay (a person walking toward the camera moves
a few pixels); seen from above it is a path.

**Ground plane**: the upright world ``run`` forecasts in (:func:`vidforecast.geometry.camera_up.rotation_from_up`
of the camera's up direction): y up, x the camera's x made horizontal, z pointing back toward the
camera. Height is dropped; the map's right is world +x and its up is world -z, so the camera looks
up the picture and a person walking away from it moves up the map, toward it down. A camera that
looks down or is rolled still gives level ground: people walk on a flat map.

Two pictures are made of the same pieces (:class:`MapView`, :func:`map_background`,
:func:`draw_path`, :func:`draw_forecast`): the inset ``run`` draws in a corner of every frame
(:class:`MapInset`: each person's last 2 s of path and their forecast second, points every 0.2 s:
the model gives one forecast, no spread) and the whole clip's paths of ``export --map``
(:func:`clip_map`). The static part (grid, field of view, camera, scale bar) is drawn once; per
frame only a blend of that background and a few polylines of points computed once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from vidforecast.core import skeleton as smpl
from vidforecast.outputs.composite import BGR, track_colour_bgr
from vidforecast.outputs.inset_place import inset_rect

if TYPE_CHECKING:
    from vidforecast.forecast.predict import PersonForecasts

FPS = 25.0  # the forecasts' grid
PAST_STEPS = int(round(2.0 * FPS))  # the inset's path behind each person: 2 s
HEAD_JOINT = smpl.JOINT_NAMES.index("head")
DOT_EVERY = 5  # forecast points drawn every 5 grid steps: 0.2 s
INSET_ASPECTS = (0.8, 1.5)  # width / height: the ground's own shape, within these
LABEL_ROOM_OF_HEIGHT = 0.08  # the id label above a head (overlay.LABEL_ABOVE_HEAD_M), in frame heights
INSET_ALPHA = 0.78  # the background's opacity over the video
MARGIN_OF_HEIGHT = 0.06  # space kept free round the map's edges, in map heights
ROOM = 1.12  # the ground shown beyond the people's farthest: their forecasts and labels
OUTLIER_OF_P95 = 3.0  # a distance beyond 3x the 95th percentile is a wild estimate, not what to fit
MIN_DEPTH_M, MIN_HALF_WIDTH_M = 2.0, 1.0  # the least ground a map shows (a person standing at the camera)
NICE_STEPS_M = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0)
SHIFT = 2  # cv2 sub-pixel bits: points at quarter pixels, so slow paths are not staircases
BACKGROUND_BGR: BGR = (34, 32, 30)
GRID_BGR: BGR = (62, 60, 58)
FOV_BGR: BGR = (100, 100, 100)
TEXT_BGR: BGR = (225, 225, 225)
OUTLINE_BGR: BGR = (10, 10, 10)
FONT = cv2.FONT_HERSHEY_SIMPLEX


def ground_xz_m(points_camera_m: np.ndarray, r_cw: np.ndarray) -> np.ndarray:
    """(..., 3) camera-frame points (OpenCV axes, metres) -> (..., 2) their ground position (world x, z)."""
    world = np.asarray(points_camera_m, dtype=np.float64) @ np.asarray(r_cw, dtype=np.float64).T
    return world[..., [0, 2]]


def edge_rays_xz(fx_px: float, cx_px: float, width_px: int, r_cw: np.ndarray) -> np.ndarray:
    """(2, 2) unit ground directions of the image's left and right edges (mid-height): the field of view."""
    rays = np.array([[(u - cx_px) / fx_px, 0.0, 1.0] for u in (0.0, float(width_px))])
    xz = ground_xz_m(rays, r_cw)
    return xz / np.maximum(np.linalg.norm(xz, axis=1, keepdims=True), 1e-9)


@dataclass(frozen=True)
class MapView:
    """Ground metres -> map pixels: a map ``width_px`` x ``height_px``, ``px_per_m`` pixels a metre,
    the camera at pixel ``camera_px`` (column, row), world +x to the right and -z up."""

    width_px: int
    height_px: int
    px_per_m: float
    camera_px: tuple[float, float]

    def to_px(self, ground_xz_m: np.ndarray) -> np.ndarray:
        """(..., 2) ground metres -> (..., 2) map pixels (column, row), float."""
        g = np.asarray(ground_xz_m, dtype=np.float64)
        cu, cv = self.camera_px
        return np.stack([cu + g[..., 0] * self.px_per_m, cv + g[..., 1] * self.px_per_m], axis=-1)

    def points(self, ground_xz_m: np.ndarray) -> np.ndarray:
        """(..., 2) int32 map pixels at 1 / 2**SHIFT pixel, for cv2's drawing with ``shift=SHIFT``; far-off
        points are clamped (cv2 clips the lines), non-finite ones are the caller's to drop."""
        px = np.clip(self.to_px(ground_xz_m), -1e5, 1e5)
        return np.rint(px * (1 << SHIFT)).astype(np.int32)


def ground_extent_m(ground_xz_m: np.ndarray) -> tuple[float, float]:
    """(depth, half width) in metres a map of ``ground_xz_m`` (N, 2) shows: the farthest ahead of the camera
    and to its side, but at most 3 times the 95th percentile (one wild estimate does not shrink everyone;
    people leaving to one side, a few percent of the clip, stay), with room beyond; at least 2 m x 2 m."""
    g = np.asarray(ground_xz_m, dtype=np.float64).reshape(-1, 2)
    g = g[np.isfinite(g).all(axis=1)]
    ahead, aside = (
        min(d.max(), OUTLIER_OF_P95 * np.percentile(d, 95)) * ROOM if len(d) else 0.0 for d in (-g[:, 1], abs(g[:, 0]))
    )
    return max(MIN_DEPTH_M, float(ahead)), max(MIN_HALF_WIDTH_M, float(aside))


def fit_view(ground_xz_m: np.ndarray, width_px: int, height_px: int) -> MapView:
    """The view that shows ``ground_xz_m`` (N, 2) (:func:`ground_extent_m`), the camera at the bottom centre."""
    depth, half = ground_extent_m(ground_xz_m)
    margin = MARGIN_OF_HEIGHT * height_px
    scale = min((height_px - 2.5 * margin) / depth, (width_px / 2 - margin) / half)
    return MapView(int(width_px), int(height_px), float(scale), (width_px / 2.0, height_px - 1.5 * margin))


def text_scale(view: MapView) -> float:
    """cv2's font scale for a map's labels: readable in a small inset, not shouting on a large picture."""
    return float(np.clip(view.height_px / 400, 0.3, 0.55))


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float, colour: BGR) -> None:
    thick = max(1, int(round(scale * 2.2)))
    cv2.putText(img, text, org, FONT, scale, OUTLINE_BGR, thick + 2, cv2.LINE_AA)
    cv2.putText(img, text, org, FONT, scale, colour, thick, cv2.LINE_AA)


def _grid(img: np.ndarray, view: MapView, step_m: float) -> None:
    """Lines every ``step_m`` metres, through the camera."""
    s, (cu, cv) = step_m * view.px_per_m, view.camera_px
    if not s >= 2.0:  # lines closer than 2 px would fill the map (and a map of absurd extent would never end)
        return
    for k in range(-int(cu / s) - 1, int((view.width_px - cu) / s) + 2):
        u = int(round(cu + k * s))
        cv2.line(img, (u, 0), (u, view.height_px), GRID_BGR, 1)
    for k in range(-1, int(cv / s) + 2):
        v = int(round(cv - k * s))
        cv2.line(img, (0, v), (view.width_px, v), GRID_BGR, 1)


def scale_bar_px(view: MapView) -> tuple[float, float, int]:
    """The scale bar's (and the grid's) step in metres, its length in pixels, and its row: the longest of
    0.25, 0.5, 1, 2, 5, ... m up to a third of the map wide."""
    step = ([s for s in NICE_STEPS_M if s * view.px_per_m <= view.width_px / 3] or [NICE_STEPS_M[0]])[-1]
    return step, step * view.px_per_m, int(round(view.height_px - 0.5 * MARGIN_OF_HEIGHT * view.height_px)) - 2


def map_background(view: MapView, edge_rays: np.ndarray | None) -> np.ndarray:
    """The static map, (H, W, 3) uint8 BGR: ground, grid, the camera's field of view, the camera, and
    the scale bar (bottom left, its length exactly its metres at ``view.px_per_m``)."""
    img = np.full((view.height_px, view.width_px, 3), BACKGROUND_BGR, np.uint8)
    step, bar_px, row = scale_bar_px(view)
    _grid(img, view, step)
    cu, cv = view.camera_px
    reach = 4.0 * (view.width_px + view.height_px)
    for ray in [] if edge_rays is None else edge_rays:
        end = (int(round(cu + ray[0] * reach)), int(round(cv + ray[1] * reach)))
        cv2.line(img, (int(round(cu)), int(round(cv))), end, FOV_BGR, 1, cv2.LINE_AA)
    r = max(4.0, view.height_px / 40)
    tri = np.array([[cu, cv - r], [cu - 0.8 * r, cv + 0.6 * r], [cu + 0.8 * r, cv + 0.6 * r]])
    cv2.fillPoly(img, [np.rint(tri * (1 << SHIFT)).astype(np.int32)], TEXT_BGR, cv2.LINE_AA, SHIFT)
    x0 = int(round(MARGIN_OF_HEIGHT * view.height_px * 0.5)) + 2
    x1 = x0 + int(round(bar_px))
    tick = max(2, view.height_px // 60)
    cv2.line(img, (x0, row), (x1, row), TEXT_BGR, max(1, view.height_px // 150))
    for x in (x0, x1):
        cv2.line(img, (x, row - tick), (x, row), TEXT_BGR, 1)
    scale = text_scale(view)
    _text(img, f"{step:g} m", (x0, row - tick - 3), scale, TEXT_BGR)
    cv2.rectangle(img, (0, 0), (view.width_px - 1, view.height_px - 1), FOV_BGR, 1)
    return img


def _polyline(img: np.ndarray, pts: np.ndarray, colour: BGR, thickness: int) -> None:
    """(N, 2) points of :meth:`MapView.points` joined by one anti-aliased polyline, in place."""
    if len(pts) >= 2:
        cv2.polylines(img, [pts], False, colour, thickness, cv2.LINE_AA, SHIFT)


def _dots(img: np.ndarray, pts: np.ndarray, colour: BGR, radius_px: float) -> None:
    r = int(round(radius_px * (1 << SHIFT)))
    for u, v in pts.tolist():
        cv2.circle(img, (u, v), r, colour, -1, cv2.LINE_AA, SHIFT)


def _position(img: np.ndarray, pt: np.ndarray, colour: BGR, text: str, radius_px: int, scale: float) -> None:
    """A filled dot with a dark rim at point ``pt`` (of :meth:`MapView.points`) and ``text`` beside it:
    to its right, or to its left where the right would run off the map."""
    u, v = (int(x) for x in pt)
    cv2.circle(img, (u, v), (radius_px + 1) << SHIFT, OUTLINE_BGR, -1, cv2.LINE_AA, SHIFT)
    cv2.circle(img, (u, v), radius_px << SHIFT, colour, -1, cv2.LINE_AA, SHIFT)
    (tw, _), _ = cv2.getTextSize(text, FONT, scale, max(1, int(round(scale * 2.2))))
    x = (u >> SHIFT) + radius_px + 2
    if x + tw > img.shape[1]:
        x = (u >> SHIFT) - radius_px - 2 - tw
    _text(img, text, (x, (v >> SHIFT) - radius_px - 1), scale, colour)


def draw_path(img: np.ndarray, view: MapView, ground_xz_m: np.ndarray, colour: BGR, thickness: int) -> None:
    """A path (N, 2) ground metres as a polyline, in place; non-finite points break it."""
    g = np.asarray(ground_xz_m, dtype=np.float64).reshape(-1, 2)
    ok = np.asarray(np.isfinite(g).all(axis=1))
    pts = view.points(np.where(ok[:, None], g, 0.0))
    for run in np.split(np.arange(len(g)), np.flatnonzero(~ok)):
        _polyline(img, pts[run[ok[run]]], colour, thickness)


def past_colour(colour: BGR) -> BGR:
    """A track's colour halfway to the map's ground: its past, so that its forecast (full colour) stands out."""
    b, g, r = (int(round((c + k) / 2)) for c, k in zip(colour, BACKGROUND_BGR))
    return b, g, r


def forecast_points(view: MapView, start_xz_m: np.ndarray, forecast_xz_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 26, 2) points of the line from the last observed position (..., 2) through the 25 forecast
    ones (..., 25, 2), and (..., 5, 2) of the dots every 0.2 s; a forecast with a non-finite value is
    put at its start (drawn as nothing)."""
    start = np.asarray(start_xz_m, dtype=np.float64)[..., None, :]
    line = np.concatenate([start, np.asarray(forecast_xz_m, dtype=np.float64)], axis=-2)
    ok = np.isfinite(line).all(axis=(-1, -2), keepdims=True)
    line = np.where(ok, line, np.nan_to_num(start))
    pts = view.points(line)
    return pts, pts[..., DOT_EVERY::DOT_EVERY, :]


def draw_forecast(
    img: np.ndarray, view: MapView, start_xz_m: np.ndarray, forecast_xz_m: np.ndarray, colour: BGR, dot_px: float
) -> None:
    """A forecast path: a thin line from the last observed position through the 25 forecast ones, and
    a dot every 0.2 s (5 dots, the last at 1 s), in place."""
    line, dots = forecast_points(view, start_xz_m, forecast_xz_m)
    _polyline(img, line, colour, 1)
    _dots(img, dots, colour, dot_px)


# --- the inset of `run` ------------------------------------------------------------------------


def observed_path(
    observed_time_s: np.ndarray, observed_translation_m: np.ndarray, r_cw: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A person's observed pelvis path from their forecasts' observed windows: (N,) grid steps, each
    once, in order, and (N, 2) ground metres."""
    steps = np.rint(np.asarray(observed_time_s, dtype=np.float64) * FPS).astype(np.int64).ravel()
    steps_once, first = np.unique(steps, return_index=True)
    return steps_once, ground_xz_m(np.asarray(observed_translation_m).reshape(-1, 3)[first], r_cw)


@dataclass
class InsetTrack:
    """What the inset draws of one person, in map points (:meth:`MapView.points`): their observed path
    (N grid steps), and per forecast row its step, its forecast line (K, 26, 2) and dots (K, 5, 2)."""

    label: str
    colour: BGR
    path_steps: np.ndarray
    path_pts: np.ndarray
    row_steps: np.ndarray
    forecast_pts: np.ndarray
    dot_pts: np.ndarray


@dataclass
class MapInset:
    """The map in a corner of every frame (top-left pixel ``x0``, ``y0``): the static background
    blended at :data:`INSET_ALPHA`, then each shown person's last 2 s and forecast second. Everything
    is in map points already, so a frame costs a blend and a few cv2 calls."""

    x0: int
    y0: int
    view: MapView
    background_bgr: np.ndarray
    tracks: list[InsetTrack]

    def draw(self, frame_bgr: np.ndarray, shown: list[tuple[int, int]]) -> None:
        """Draw onto ``frame_bgr`` in place; ``shown``: (track index, forecast row) of each person there."""
        v = self.view
        roi = frame_bgr[self.y0 : self.y0 + v.height_px, self.x0 : self.x0 + v.width_px]
        roi[:] = cv2.addWeighted(self.background_bgr, INSET_ALPHA, roi, 1.0 - INSET_ALPHA, 0.0)
        thick, scale = max(1, int(round(v.height_px / 75))), text_scale(v)
        for i, k in shown:
            t = self.tracks[i]
            now = int(t.row_steps[k])
            a, b = np.searchsorted(t.path_steps, [now - PAST_STEPS, now], side="right")
            if b <= a:
                continue
            steps = t.path_steps[a:b]
            cuts = np.flatnonzero(steps[1:] - steps[:-1] > 1) + 1  # a gap in the track breaks the path
            for lo, hi in zip([0, *cuts], [*cuts, b - a]):
                _polyline(roi, t.path_pts[a + lo : a + hi], past_colour(t.colour), thick)
            _polyline(roi, t.forecast_pts[k], t.colour, 1)
            _dots(roi, t.dot_pts[k], t.colour, 0.8 + 0.3 * thick)
            _position(roi, t.path_pts[b - 1], t.colour, t.label, thick + 1, scale)


def people_boxes(persons: list[PersonForecasts], height: int) -> tuple[np.ndarray, int]:
    """(N, 4) pixel boxes (x0, y0, x1, y1) round each forecast's person as drawn: the newest observed
    frame's joints and the id label above the head; and the number of distinct grid times they are at."""
    label = np.array([0.0, -LABEL_ROOM_OF_HEIGHT * height])
    boxes, times = [np.empty((0, 4))], set()
    for p in persons:
        j = np.asarray(p.observed_joints_px, dtype=np.float64)[:, -1]  # (K, 24, 2)
        pts = np.concatenate([j, j[:, HEAD_JOINT : HEAD_JOINT + 1] + label], axis=1)
        half = np.array([LABEL_ROOM_OF_HEIGHT * height, 0.0])  # the label is wider than the head
        boxes.append(np.concatenate([pts.min(axis=1) - half, pts.max(axis=1) + half], axis=1))
        times.update(np.rint(np.asarray(p.time_s, dtype=np.float64) * FPS).astype(np.int64).tolist())
    return np.concatenate(boxes), len(times)


def build_inset(
    persons: list[PersonForecasts],
    width: int,
    height: int,
    fx_px: float,
    cx_px: float,
    r_cw: np.ndarray,
    detail: np.ndarray | None = None,
) -> MapInset | None:
    """The :class:`MapInset` for ``persons`` (``PersonForecasts``, in the frame order the overlay uses)
    in a ``width`` x ``height`` video, in the corner with the least going on (the people's boxes and
    the video's image ``detail``: :mod:`vidforecast.outputs.inset_place`), or None where the frame has
    no room for one."""
    paths = []
    for p in persons:
        steps, xz = observed_path(p.observed_time_s, p.observed_translation_m, r_cw)
        ok = np.isfinite(xz).all(axis=1)  # run drops non-finite forecasts before drawing; kept safe all the same
        paths.append((steps[ok], xz[ok]))
    all_xz = np.concatenate([xz for _, xz in paths]) if paths else np.empty((0, 2))
    depth, half = ground_extent_m(all_xz)
    boxes, n_times = people_boxes(persons, height)
    rect = inset_rect(width, height, float(np.clip(2 * half / depth, *INSET_ASPECTS)), boxes, n_times, detail)
    if rect is None:
        return None
    x0, y0, w, h = rect
    view = fit_view(all_xz, w, h)
    tracks = []
    for p, (steps, xz) in zip(persons, paths):
        row_steps = np.rint(np.asarray(p.time_s, dtype=np.float64) * FPS).astype(np.int64)
        start = ground_xz_m(np.asarray(p.observed_translation_m)[:, -1], r_cw)
        line, dots = forecast_points(view, start, ground_xz_m(p.translation_m, r_cw))
        colour = track_colour_bgr(p.person_id)
        tracks.append(InsetTrack(str(p.person_id), colour, steps, view.points(xz), row_steps, line, dots))
    return MapInset(x0, y0, view, map_background(view, edge_rays_xz(fx_px, cx_px, width, r_cw)), tracks)


# --- the whole clip, for `export --map` --------------------------------------------------------


@dataclass(frozen=True)
class ClipPath:
    """One person's whole clip for :func:`clip_map`: the observed path (N, 2) at every grid step, True
    where a step was interpolated across a gap, and the forecasts drawn: (start (2,), forecast (25, 2))."""

    person_id: int
    path_xz_m: np.ndarray
    interpolated: np.ndarray
    forecasts: list[tuple[np.ndarray, np.ndarray]]


def _arrow_at_end(img: np.ndarray, view: MapView, path_xz_m: np.ndarray, colour: BGR, thick: int) -> None:
    """An arrowhead where the path ends, pointing the way the person last went (none if they stood)."""
    end = view.to_px(path_xz_m[-1])
    back = view.to_px(path_xz_m[max(0, len(path_xz_m) - 8)])  # 0.3 s back
    length = float(np.linalg.norm(end - back))
    if length < 3 or not np.isfinite(length):
        return
    a, b = (tuple(int(v) for v in np.rint(q * (1 << SHIFT))) for q in (back, end))
    cv2.arrowedLine(img, a, b, colour, thick, cv2.LINE_AA, SHIFT, min(1.0, 6.0 * thick / length))


def _header(lines: list[str], width: int, scale: float = 0.55) -> np.ndarray:
    """The picture's caption: ``lines`` of text on the map's ground, a strip ``width`` wide."""
    step = int(round(34 * scale))
    img = np.full((step * len(lines) + step // 2, width, 3), BACKGROUND_BGR, np.uint8)
    for n, line in enumerate(lines):  # no outline: on a long line cv2's thicker outline runs ahead of the text
        cv2.putText(img, line, (12, step * (n + 1)), FONT, scale, TEXT_BGR, 1, cv2.LINE_AA)
    return img


def clip_map(paths: list[ClipPath], edge_rays: np.ndarray | None, lines: list[str], height_px: int = 720) -> np.ndarray:
    """The whole clip on one picture, (H, W, 3) uint8 BGR: ``lines`` of caption above the map; on it each
    person's observed path (thin across gaps), their id at its start and an arrowhead at its end, and
    their forecasts (a dot every 0.2 s). As wide as the ground shown needs, 1 to 1.8 times the height."""
    xz = np.concatenate([p.path_xz_m for p in paths]) if paths else np.empty((0, 2))
    depth, half = ground_extent_m(xz)
    map_h = height_px - len(_header(lines, 1))  # the map under the caption
    caption_w = max((cv2.getTextSize(line, FONT, 0.55, 1)[0][0] + 24 for line in lines), default=0)
    width = max(caption_w, int(round(float(np.clip(2 * half / depth, 1.0, 1.8)) * map_h)))
    view = fit_view(xz, width, map_h)
    img = map_background(view, edge_rays)
    thick = max(2, map_h // 240)
    for p in paths:
        colour = track_colour_bgr(p.person_id)
        seen = np.where(p.interpolated[:, None], np.nan, p.path_xz_m)
        draw_path(img, view, p.path_xz_m, past_colour(colour), 1)  # the whole track, gaps included, thin
        draw_path(img, view, seen, past_colour(colour), thick)
        for start, fut in p.forecasts:
            draw_forecast(img, view, start, fut, colour, 0.5 + 0.6 * thick)
        if len(p.path_xz_m):
            _arrow_at_end(img, view, p.path_xz_m, past_colour(colour), thick)
            _position(img, view.points(p.path_xz_m[0]), colour, f"id {p.person_id}", thick + 2, text_scale(view))
    return np.concatenate([_header(lines, width), img])
