"""From forecasts to drawn frames: the observed past in red, the forecast second in graded green.

What ``run`` draws over each video frame, for every person with a forecast there: the last
observed 400 ms (every ``every``-th frame) in red, the forecast 1 s (every ``every``-th step)
from light to dark green, in front of the observed and thinner (a still person's forecast lies on
the observed skeleton: it shows green edged in red), and the person's track id, in the track's
colour on a dark box, above the head of the newest observed skeleton. The skeletons are drawn by
:class:`~vidforecast.outputs.render.SkeletonRenderer` and composited with
:func:`~vidforecast.outputs.composite.composite`; decoding and encoding overlap
the drawing (:mod:`vidforecast.outputs.overlap`). Where the frame has room, a top-down map of the
ground in a corner (:mod:`vidforecast.outputs.topdown_map`) shows each person's path and forecast path.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vidforecast.core import skeleton as smpl
from vidforecast.core.errors import InputError
from vidforecast.geometry.camera import Intrinsics, project
from vidforecast.outputs.composite import composite, draw_label, track_colour_bgr
from vidforecast.outputs.render import RGBA, Skeleton, SkeletonRenderer, renderer_available

if TYPE_CHECKING:  # types only: this module draws, it loads no model
    from rich.progress import Progress

    from vidforecast.core.video import VideoInfo
    from vidforecast.forecast.predict import PersonForecasts
    from vidforecast.outputs.composite import OverlayCrop
    from vidforecast.outputs.topdown_map import MapInset

OBSERVED_RGBA: RGBA = (0.90, 0.08, 0.08, 1.0)
# forecast skeletons: light green at the first shown future step -> dark green at the last (1 s)
FORECAST_LIGHT_RGBA: RGBA = (0.55, 1.00, 0.45, 1.0)
FORECAST_DARK_RGBA: RGBA = (0.00, 0.42, 0.05, 1.0)
# Where a forecast lies on the observed skeleton (a person standing still: the forecast is the last
# frame seen, held), the green would be hidden inside the red. So the forecast is drawn in front: each
# forecast skeleton is moved this much toward the camera along its joints' rays (the same pixels,
# nearer), and thinner than the observed, which shows round it as a red rim: a still person reads
# as a green skeleton edged in red, "seen here, will stay here".
FORECAST_NEARER_M = 0.15
OBSERVED_RADIUS_SCALE, FORECAST_RADIUS_SCALE = 1.0, 0.75
HEAD_JOINT = smpl.JOINT_NAMES.index("head")
LABEL_ABOVE_HEAD_M = np.array([0.0, -0.25, 0.0])  # camera y is down: 25 cm above the head joint
N_OBSERVED, N_FUTURE = 10, 25  # the forecasts' window (the schema's); observed falls back to it with no person


def _rgba(values: np.ndarray) -> tuple[float, float, float, float]:
    r, g, b, a = (float(x) for x in values)
    return r, g, b, a


def require_renderer(advice: str) -> None:
    """Raise :class:`InputError` unless offscreen rendering works here, before any work is done:
    without this, a missing pyrender or OSMesa shows up as a traceback after the forecasts."""
    ok, reason = renderer_available()
    if not ok:
        raise InputError(None, f"no working renderer to draw the video ({reason}); {advice}")


def forecast_colours(n_future_shown: int) -> list[RGBA]:
    """Colours for the forecast skeletons shown, nearest future first: light green -> dark green.

    The observed past is drawn in :data:`OBSERVED_RGBA` (red).
    """
    if n_future_shown <= 0:
        return []
    light, dark = np.array(FORECAST_LIGHT_RGBA), np.array(FORECAST_DARK_RGBA)
    if n_future_shown == 1:
        return [_rgba(dark)]
    t = np.linspace(0.0, 1.0, n_future_shown)[:, None]
    return [_rgba(row) for row in (1 - t) * light + t * dark]


@dataclass(frozen=True)
class DrawnSteps:
    """Which steps of each forecast are drawn (every ``every``-th, ending on the newest observed
    frame and on the last forecast step where possible), and the forecast steps' colours."""

    observed: list[int]
    future: list[int]
    colours: list[RGBA]

    @classmethod
    def every(cls, k: int, n_observed: int = N_OBSERVED, n_future: int = N_FUTURE) -> DrawnSteps:
        future = list(range(k - 1, n_future, k)) or [n_future - 1]
        observed = list(range(n_observed - 1, -1, -k))[::-1]
        return cls(observed, future, forecast_colours(len(future)))


def nearer(joints_m: np.ndarray, by_m: float) -> np.ndarray:
    """(..., 3) camera-frame points moved ``by_m`` toward the camera along their rays (at most halfway
    there): they project to the same pixels and are drawn in front of what was at their depth."""
    p = np.asarray(joints_m, dtype=np.float64)
    dist = np.linalg.norm(p, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return p * np.clip(1.0 - by_m / dist, 0.5, 1.0)


def _observed_joints(p: PersonForecasts, rows: list[int]) -> np.ndarray:
    """(forecasts, len(rows), 24, 3) camera-frame joints of the observed frames drawn, all at once."""
    n = len(p.observed_pose_aa)
    pose = p.observed_pose_aa[:, rows].reshape(-1, 72)
    trans = p.observed_translation_m[:, rows].reshape(-1, 3)
    return smpl.forward_kinematics_np(pose, trans).reshape(n, len(rows), 24, 3)


@dataclass
class FrameDrawer:
    """Draws the forecasts shown at each video frame; the per-person lookups are built once."""

    persons: list[PersonForecasts]
    steps: DrawnSteps
    intr: Intrinsics
    show_ids: bool = True
    inset: MapInset | None = None  # the top-down map, over the skeletons
    by_frame: list[dict[int, int]] = field(init=False)
    observed: list[np.ndarray] = field(init=False)
    _last_key: tuple | None = field(init=False, default=None)
    _overlay: OverlayCrop | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        # frame -> the row of the forecast it shows: each distinct forecast is held once, however
        # many frames show it (a per-frame copy of a long clip's forecasts would double run's memory)
        self.by_frame = [
            dict(zip(np.asarray(p.frames).tolist(), np.asarray(p.frame_forecast).tolist())) for p in self.persons
        ]
        self.observed = [_observed_joints(p, self.steps.observed) for p in self.persons]

    def _skeletons(self, shown: list[tuple[int, int]]) -> list[Skeleton]:
        """Each shown (person, forecast row)'s observed skeletons in red, then its forecast in greens,
        thinner and in front (:data:`FORECAST_NEARER_M`)."""
        skeletons: list[Skeleton] = []
        for i, k in shown:
            skeletons += [(j, OBSERVED_RGBA, OBSERVED_RADIUS_SCALE) for j in self.observed[i][k]]
            future = nearer(self.persons[i].joints_m[k, self.steps.future], FORECAST_NEARER_M)
            skeletons += [(j, c, FORECAST_RADIUS_SCALE) for j, c in zip(future, self.steps.colours)]
        return skeletons

    def draw(self, f: int, frame: np.ndarray, renderer: SkeletonRenderer) -> np.ndarray:
        """Video frame ``f`` with the skeletons (and ids) of every person forecast there."""
        shown = [(i, index[f]) for i, index in enumerate(self.by_frame) if f in index]
        # Video frames between two 25 fps forecast times show the same forecasts: the
        # same drawing (1 frame in 6 at 30 fps, every other one at 50 or 60 fps).
        key = tuple((i, float(self.persons[i].forecast_time_s[k, 0])) for i, k in shown)
        if key != self._last_key:
            skeletons = self._skeletons(shown)
            self._overlay = renderer.render_crop(skeletons) if skeletons else None
            self._last_key = key
        out = composite(frame, self._overlay) if self._overlay is not None else frame
        if self.inset is not None:  # under the labels: an id stays readable where its person is under the map
            self.inset.draw(out, shown)
        if self.show_ids:
            for i, k in shown:  # above the head of the last observed skeleton
                head = self.observed[i][k][-1][HEAD_JOINT] + LABEL_ABOVE_HEAD_M
                pid = self.persons[i].person_id
                draw_label(out, f"id {pid}", tuple(project(head, self.intr)), track_colour_bgr(pid))
        return out


def map_inset(
    persons: list[PersonForecasts],
    info: VideoInfo,
    intr: Intrinsics,
    up_camera: np.ndarray | None,
    frames: list[np.ndarray] | None = None,
) -> MapInset | None:
    """The top-down map for ``persons`` (the renderer's layout), None where the frame has no room or
    there is nobody to show; in the corner with the least going on (the people, and the image detail of
    ``frames`` sampled from the video: :mod:`vidforecast.outputs.inset_place`).

    Its ground is the world of ``up_camera`` (world up in camera axes: the one the forecasts were made
    in); without one, the up direction the people's own observed poses give, as ``run`` estimates it.
    """
    from vidforecast.geometry.camera_up import estimate_up, rotation_from_up
    from vidforecast.outputs.inset_place import image_detail
    from vidforecast.outputs.topdown_map import build_inset

    if not persons:
        return None
    if up_camera is None:
        up_camera = estimate_up([np.asarray(p.observed_pose_aa)[:, -1] for p in persons]).up_camera
    detail = image_detail(frames or [])
    return build_inset(persons, info.width, info.height, intr.fx, intr.cx, rotation_from_up(up_camera), detail)


def map_note(persons: list[PersonForecasts], info: VideoInfo) -> str | None:
    """What ``run`` says when it draws no map though asked to: the frame is too small for one."""
    from vidforecast.outputs.inset_place import no_room_note

    return no_room_note(info.width, info.height) if persons else None


def render_video(
    video: Path,
    out: Path,
    info: VideoInfo,
    intr: Intrinsics,
    persons: list[PersonForecasts],
    every: int,
    progress: Progress | None,
    show_ids: bool = True,
    draw_map: bool = True,
    up_camera: np.ndarray | None = None,
) -> None:
    """Write ``out``: every frame of ``video`` with the forecasts shown at it drawn over it, and the
    top-down map where ``draw_map`` and the frame has room (:func:`map_inset`)."""
    from vidforecast.core.video import VideoWriter, read_frames, sample_frames
    from vidforecast.outputs.inset_place import DETAIL_FRAMES
    from vidforecast.outputs.overlap import WriteBehind, read_ahead

    n_observed = persons[0].observed_pose_aa.shape[1] if persons else N_OBSERVED
    inset = None
    if draw_map and persons and map_note(persons, info) is None:
        inset = map_inset(persons, info, intr, up_camera, sample_frames(video, DETAIL_FRAMES, info.n_frames))
    drawer = FrameDrawer(persons, DrawnSteps.every(every, n_observed), intr, show_ids, inset)
    task = progress.add_task("render", total=info.n_frames) if progress else None
    with (
        SkeletonRenderer(intr, smpl.PARENTS) as renderer,
        VideoWriter(out, info.fps, info.width, info.height) as writer,
        WriteBehind(writer.write) as write,
    ):
        # exactly the frames probed: a file still being written has more by now, which the forecasts do not cover
        for f, frame in enumerate(read_ahead(itertools.islice(read_frames(video), info.n_frames))):
            write.put(drawer.draw(f, frame, renderer))
            if task is not None and progress is not None:
                progress.advance(task)
