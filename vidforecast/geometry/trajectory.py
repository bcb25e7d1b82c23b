"""A track as SMPL motion: camera frame in metres, then the model's y-up world, then 25 fps.

Frames, in order:

- **camera frame** (OpenCV axes: x right, y down, z forward; metres): :func:`trajectory_of` turns
  each detection's weak-perspective camera into the pelvis position (:mod:`vidforecast.geometry.camera`)
  and its crop-relative global orientation into the camera-frame one.
- **world frame** (the model's: y up, SMPL facing +z at identity orientation; metres): for a
  **level** camera the world is the camera turned by 180 degrees about x: ``v_world = R_CW @ v_camera``
  with ``R_CW = diag(1, -1, -1)`` (y down -> y up, z forward -> z backward, x unchanged; the camera
  sits at the world origin looking along -z). A camera that looks down or is rolled gets its own
  turn from the clip's up direction (:mod:`vidforecast.geometry.camera_up`), so people stand upright in the
  world. :func:`camera_to_world` applies it to the global orientation (``R_world = R_CW @ R_camera``)
  and to the translation.
- **25 fps** (:data:`vidforecast.core.motion.FPS`): :func:`resample_to` slerps the rotations and
  interpolates the translation linearly onto the video's 25 fps timeline.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from vidforecast.core.motion import FPS, SAMPLE_SLACK_S, grid_span
from vidforecast.core.rotations import rotate_aa, rotate_by_matrix, slerp_aa
from vidforecast.geometry.camera import (
    Intrinsics,
    crop_geometry,
    crop_ray_aa,
    pelvis_pixel,
    pelvis_translation,
    smooth_scale,
)
from vidforecast.tracking.tracker import Track

R_CW = np.diag([1.0, -1.0, -1.0])  # camera -> world (a rotation by 180 degrees about x); its own inverse


@dataclass
class Trajectory:
    """One track as motion in the camera frame, at the video's frame rate (its own frames).

    track_id: the :class:`~vidforecast.tracking.tracker.Track`'s id.
    frames: (K,) int64 video frame indices.
    times_s: (K,) float64 seconds, frames / video fps.
    pose_aa: (K, 72) float64 SMPL axis-angle; global orientation (first 3) in the CAMERA frame
        (OpenCV axes), corrected for the crop's viewing ray; the 23 body joints as FrankMocap gave them.
    translation_m: (K, 3) float64 pelvis (SMPL joint 0) position, camera frame, metres, with the
        depth smoothed over time.
    betas: (K, 10) float32 SMPL shape, per detection.
    focal_known: False when the focal length was a guess (``Intrinsics.default`` without one):
        then depth (z) is scaled by f_true / f_guess, and so is motion toward or away from the
        camera; lateral positions x, y hardly depend on f (x = z (u - cx) / f).
    """

    track_id: int
    frames: np.ndarray
    times_s: np.ndarray
    pose_aa: np.ndarray
    translation_m: np.ndarray
    betas: np.ndarray
    focal_known: bool = True

    def __len__(self) -> int:
        return int(self.frames.shape[0])


@dataclass
class DetectionGeometry:
    """What the camera model reads from K detections of one track (pixels; ``px_per_m`` in pixels per metre).

    centres (K, 2), sides (K,): the crops (:func:`~vidforecast.geometry.camera.crop_geometry`); cams (K, 3): the
    weak-perspective cameras; px_per_m (K,): the body's scale s * b, whose inverse depth is; cut (K,):
    the box reaches the image's left or right edge (:func:`cut_by_frame_edge`); pelvis_px (K, 2);
    pose_aa (K, 72): camera-frame SMPL pose, the global orientation turned by the crop's viewing ray.
    """

    centres: np.ndarray
    sides: np.ndarray
    cams: np.ndarray
    px_per_m: np.ndarray
    cut: np.ndarray
    pelvis_px: np.ndarray
    pose_aa: np.ndarray

    def row(self, k: int) -> DetectionGeometry:
        """Detection ``k``'s geometry alone (K = 1)."""
        return DetectionGeometry(*(getattr(self, f.name)[k : k + 1] for f in fields(self)))

    def translation_m(self, px_per_m: np.ndarray, intr: Intrinsics) -> np.ndarray:
        """(K, 3) camera-frame pelvis positions for the body scales ``px_per_m`` (e.g. smoothed ones)."""
        cams = self.cams.copy()
        cams[:, 0] = np.asarray(px_per_m, dtype=np.float64) / self.sides
        return pelvis_translation(cams, self.centres, self.sides, self.pelvis_px, intr).reshape(-1, 3)


def detection_geometry(dets: list, intr: Intrinsics) -> DetectionGeometry:
    """The per-detection arrays of :class:`DetectionGeometry`, for ``trajectory_of`` and the stream engine."""
    geometry = [crop_geometry(d) for d in dets]
    centres = np.array([g[0] for g in geometry]).reshape(-1, 2)
    sides = np.array([g[1] for g in geometry], dtype=np.float64)
    cams = np.array([d.camera_wp for d in dets], dtype=np.float64).reshape(-1, 3)
    cut = cut_by_frame_edge(np.array([d.bbox_xywh for d in dets], dtype=np.float64).reshape(-1, 4), intr)
    pose = np.array([d.pose_aa for d in dets], dtype=np.float64).reshape(-1, 72)
    if len(dets):
        pose[:, :3] = rotate_aa(crop_ray_aa(centres, intr).reshape(-1, 3), pose[:, :3])
    pelvis_px = np.array([pelvis_pixel(d) for d in dets]).reshape(-1, 2)
    return DetectionGeometry(centres, sides, cams, cams[:, 0] * sides, cut, pelvis_px, pose)


def smoothed_scale(
    px_per_m: np.ndarray,
    cut: np.ndarray,
    times_s: np.ndarray,
    smooth_window_s: float,
    only_last: bool = False,
    slope_t: float = 0.0,
) -> np.ndarray:
    """(K,) body scales (``DetectionGeometry.px_per_m``) smoothed over time
    (:func:`~vidforecast.geometry.camera.smooth_scale`, ``only_last`` and ``slope_t`` as there), those of
    boxes ``cut`` by the frame's edge taken from the others (unless every one is cut)."""
    px_per_m = np.array(px_per_m, dtype=np.float64)
    cut = np.asarray(cut, dtype=bool)
    if cut.any() and not cut.all():
        px_per_m[cut] = np.nan  # the box of a half-visible body says little of its size: from the neighbours
    if len(px_per_m) > 1 and (smooth_window_s > 0 or np.isnan(px_per_m).any()):
        px_per_m = smooth_scale(
            px_per_m, times_s, smooth_window_s, only_last=only_last, slope_t=slope_t
        )  # 0: fills gaps
    return px_per_m


def trajectory_of(
    track: Track, fps: float, intr: Intrinsics, focal_known: bool, smooth_window_s: float = 0.3
) -> Trajectory:
    """The camera-frame trajectory of one track.

    Per detection: crop centre and side (:func:`~vidforecast.geometry.camera.crop_geometry`); global
    orientation ``R_ray @ R_crop`` (:func:`~vidforecast.geometry.camera.crop_ray_aa`); pelvis on the
    ray through its projected pixel at depth ``2 f / (s b) + J0_z``
    (:func:`~vidforecast.geometry.camera.pelvis_translation`). Depth jitter comes from the product s * b
    (the body's scale in pixels per metre; s alone partly undoes the detector's box jitter), so
    that product is smoothed over the track's times (:func:`~vidforecast.geometry.camera.smooth_scale`,
    ``smooth_window_s``, centred; 0 turns smoothing off). Detections whose box reaches the image's
    left or right edge (a person entering or leaving) take their depth from the track's other
    detections (interpolated in time by the smoother, held at the ends), unless every one of them is cut.
    """
    if not fps > 0:
        raise ValueError(f"fps must be positive, not {fps}")
    dets = track.detections
    frames = np.asarray(track.frames, dtype=np.int64)
    times = frames / float(fps)
    geo = detection_geometry(dets, intr)
    return Trajectory(
        track_id=int(track.id),
        frames=frames,
        times_s=times,
        pose_aa=geo.pose_aa,
        translation_m=geo.translation_m(smoothed_scale(geo.px_per_m, geo.cut, times, smooth_window_s), intr),
        betas=np.array([d.betas for d in dets], dtype=np.float32).reshape(-1, 10),
        focal_known=bool(focal_known),
    )


EDGE_FRACTION = 0.01  # of the image's larger side: a box this close to an edge is cut off by it


def cut_by_frame_edge(boxes_xywh: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(K, 4) boxes -> (K,) bool, True where the box reaches the image's left or right edge: a body
    entering or leaving, cut down its length. The bottom edge is left alone: a person near the
    camera often has their feet out of the frame for long stretches, torso and head in full view,
    and holding their depth then would stop them walking toward the camera."""
    edge = EDGE_FRACTION * max(intr.width, intr.height)
    x, _, w, _ = np.asarray(boxes_xywh, dtype=np.float64).reshape(-1, 4).T
    return (x <= edge) | (x + w >= intr.width - edge)


def _change_frame(pose_aa, translation_m, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pose = np.array(pose_aa, dtype=np.float64)
    trans = np.asarray(translation_m, dtype=np.float64)
    if pose.shape[-1] != 72 or trans.shape[-1] != 3 or pose.shape[:-1] != trans.shape[:-1]:
        raise ValueError(f"pose_aa (..., 72) and translation_m (..., 3) do not match: {pose.shape}, {trans.shape}")
    pose[..., :3] = rotate_by_matrix(rot, pose[..., :3])
    return pose, trans @ rot.T


def camera_to_world(pose_aa, translation_m, r_cw: np.ndarray = R_CW) -> tuple[np.ndarray, np.ndarray]:
    """Camera frame (OpenCV) -> the model's y-up world (module docstring); ``r_cw`` for a camera
    that is not level (:meth:`vidforecast.geometry.camera_up.CameraUp.camera_to_world`).

    pose_aa (..., 72): only the global orientation changes, ``R_world = R_CW @ R_camera``;
    translation_m (..., 3): ``R_CW @ t``. Returns new arrays (float64).
    """
    return _change_frame(pose_aa, translation_m, r_cw)


def world_to_camera(pose_aa, translation_m, r_cw: np.ndarray = R_CW) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`camera_to_world` (``r_cw`` is a rotation: its inverse is its transpose)."""
    return _change_frame(pose_aa, translation_m, np.asarray(r_cw).T)


@dataclass
class Resampled:
    """A trajectory on a regular grid of the video's timeline.

    times_s: (M,) grid times, seconds, multiples of 1 / fps_out (so tracks share a timeline).
    pose_aa: (M, 72) slerped per joint. translation_m: (M, 3) linear in time.
    observed: (M,) bool, False for grid points inside a gap of the track longer than
        max_gap_s (their values are interpolated across the gap all the same: a placeholder
        for the model's occlusion recovery to replace).
    fps: the grid's rate.

    A forecast window (10 grid points) with at least one observed point is forecast, its unobserved
    points recovered by the model from the observed ones in the window (``forecast.recover``). A
    window with none, wholly inside a gap the tracker bridged (up to 1 s), makes no forecast
    (``pipeline.forecast_track``): the recovery would have nothing to start from (it fills zeros:
    a pelvis at the camera), and the interpolated placeholders are made from the first detection
    after the gap, so a forecast from them would be told where the person is going to be.
    """

    times_s: np.ndarray
    pose_aa: np.ndarray
    translation_m: np.ndarray
    observed: np.ndarray
    fps: float = FPS


def resample_to(pose_aa, translation_m, times_s, fps_out: float = FPS, max_gap_s: float = 0.4) -> Resampled:
    """Resample (K, 72) poses and (K, 3) translations sampled at ``times_s`` onto a 1/fps_out grid.

    The grid is every multiple of 1 / fps_out from the first sample time to the last (both within
    1e-9 s). Rotations: per-joint slerp (:func:`~vidforecast.core.rotations.slerp_aa`) between the two
    neighbouring samples; translation: linear. Any frame (camera or world) works, rotations and
    translations just have to be in the same one.
    """
    pose = np.asarray(pose_aa, dtype=np.float64)
    trans = np.asarray(translation_m, dtype=np.float64)
    t = np.asarray(times_s, dtype=np.float64).reshape(-1)
    if pose.shape != (t.size, 72) or trans.shape != (t.size, 3):
        raise ValueError(
            f"expected pose_aa ({t.size}, 72) and translation_m ({t.size}, 3), got {pose.shape} and {trans.shape}"
        )
    if not fps_out > 0:
        raise ValueError(f"fps_out must be positive, not {fps_out}")
    if t.size and np.any(np.diff(t) <= 0):
        raise ValueError("times_s must be strictly increasing")
    if t.size == 0:
        return Resampled(np.zeros(0), np.zeros((0, 72)), np.zeros((0, 3)), np.zeros(0, dtype=bool), fps_out)
    eps = SAMPLE_SLACK_S
    first, last = grid_span(float(t[0]), float(t[-1]), fps_out)
    grid = np.arange(first, last + 1) / fps_out
    if grid.size == 0:
        return Resampled(grid, np.zeros((0, 72)), np.zeros((0, 3)), np.zeros(0, dtype=bool), fps_out)
    query = np.clip(grid, t[0], t[-1])
    if t.size == 1:
        return Resampled(
            grid, np.repeat(pose, grid.size, 0), np.repeat(trans, grid.size, 0), np.ones(grid.size, dtype=bool), fps_out
        )
    hi = np.clip(np.searchsorted(t, query, side="left"), 1, t.size - 1)
    lo = hi - 1
    w = (query - t[lo]) / (t[hi] - t[lo])
    out_pose = slerp_aa(pose[lo].reshape(-1, 24, 3), pose[hi].reshape(-1, 24, 3), w[:, None]).reshape(-1, 72)
    out_trans = trans[lo] + (trans[hi] - trans[lo]) * w[:, None]
    # a grid point is observed when it sits on a sample or between two samples at most max_gap_s apart
    on_sample = (np.abs(query - t[lo]) <= eps) | (np.abs(query - t[hi]) <= eps)
    observed = on_sample | (t[hi] - t[lo] <= max_gap_s + eps)
    return Resampled(grid, out_pose, out_trans, observed, fps_out)
