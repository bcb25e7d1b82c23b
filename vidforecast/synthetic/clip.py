"""Synthetic demo clips: SMPL-driven mannequins filmed by a pinhole camera, with FrankMocap outputs.

Nothing here is a real person or an SMPL mesh. People are mannequins (:mod:`.mannequin`: spheres
and cylinders on the SMPL mean-shape skeleton) driven by SMPL motions
(:class:`vidforecast.core.motion.SmplMotion`, y-up world, pelvis translation; :mod:`.motions`) and
filmed by a level pinhole camera (:mod:`.scene`). The same ground truth, with estimator-like
noise (:mod:`.detections`, whose docstring says what each prediction holds), is written as
FrankMocap ``--save_pred_pkl`` outputs (:mod:`vidforecast.inputs.frankmocap_writer`), so the whole
pipeline can run on the clip, and the truth is kept beside it (``ground_truth.npz``, see
:data:`GROUND_TRUTH_README`) for checking what the pipeline recovers.

Files and gaps
    Besides the people a detector would miss (:mod:`.detections`), ``no_detection_frames`` write
    no file at all and ``none_entry_frames`` {frame: person} write that person's entry as
    ``None`` (a failed regression, its bbox zeros). List position in a file is not an identity:
    ``ground_truth.npz`` ``det_index`` maps it. ``img_cropped`` and ``faces`` are left out by
    default (``placeholders=False`` of the writer): FrankMocap always writes them, but they are
    about 0.3 MB a person, no reader here needs them, and ``faces`` would only be a placeholder
    (SMPL's topology is not ours to ship).

All randomness comes from one ``numpy.random.default_rng(seed)``: the same inputs and seed give
the same files.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

import numpy as np

from vidforecast.core.motion import SmplMotion
from vidforecast.datasets.convert import resample_motion
from vidforecast.geometry.trajectory import R_CW
from vidforecast.inputs.frankmocap_writer import write_frame
from vidforecast.synthetic.detections import (
    NOT_IN_VIEW,
    EstimatorNoise,
    FrameResult,
    PersonTruth,
    frame_detections,
    person_truth,
)
from vidforecast.synthetic.mannequin import DEFAULT_COLOURS, MannequinColours, MannequinPainter
from vidforecast.synthetic.motions import FPS_TOLERANCE
from vidforecast.synthetic.scene import SceneCamera, background, draw_label, draw_shadow

NO_FILE = "no_file"  # the reason of a person in a frame of no_detection_frames

GROUND_TRUTH_README = (
    "Synthetic clip ground truth (vidforecast.synthetic.make_clip). F frames, P people (motion order). "
    "Camera frame = OpenCV axes (x right, y down, z forward), metres; camera-frame point = R_cw.T @ "
    "(p_world - camera_position_world), world y up. pelvis_cam (F,P,3) SMPL joint 0; pose_cam (F,P,72) SMPL "
    "axis-angle with the global orientation in the camera frame (not crop-relative); joints_cam (F,P,24,3) "
    "mean-shape SMPL joints; NaN where the person is not in the scene. present: in the scene; in_view: enough "
    "of the box in the image; detected: a full entry was written; none_entry: written as None; det_index: "
    "position in that frame's pred_output_list (-1: none). Frames with no file have detected False."
)


@dataclass
class ClipResult:
    """What :func:`make_clip` made: sizes, counts and where the files are."""

    n_frames: int
    fps: float
    size: tuple[int, int]
    n_files: int
    n_detections: int  # entries written, None entries included
    reasons: dict[str, int] = field(default_factory=dict)  # why people were not detected, counted
    seconds: float = 0.0
    video: Path | None = None
    mocap_dir: Path | None = None
    ground_truth: Path | None = None


@dataclass(frozen=True)
class _Options:
    """How the predictions are made and written: the noise, the gaps asked for, the format's choices."""

    noise: EstimatorNoise
    no_detection: frozenset[int]
    none_entry: dict[int, int]  # frame -> person written as None
    crop_relative_orientation: bool
    placeholders: bool


@dataclass
class _Clip:
    """One :func:`make_clip` call's inputs, worked out once: the scene, the people at the clip's
    rate and in the camera frame, where the files go, and the options."""

    cam: SceneCamera
    fps: float
    motions: list[SmplMotion]
    truths: list[PersonTruth]
    n_frames: int
    mocap_dir: Path
    image_root: str
    options: _Options


@dataclass
class _Record:
    """What the frames held, per frame and person (for ``ground_truth.npz``) and counted."""

    det_index: np.ndarray  # (F, P) int8: position in the frame's list, -1 none
    detected: np.ndarray  # (F, P) bool: a full entry
    none_entry: np.ndarray  # (F, P) bool: a None entry
    in_view: np.ndarray  # (F, P) bool
    reasons: dict[str, int] = field(default_factory=dict)
    n_files: int = 0
    n_entries: int = 0

    @staticmethod
    def empty(n_frames: int, n_people: int) -> _Record:
        shape = (n_frames, n_people)
        return _Record(np.full(shape, -1, np.int8), np.zeros(shape, bool), np.zeros(shape, bool), np.zeros(shape, bool))

    def add(self, i: int, res: FrameResult) -> None:
        for p in range(self.in_view.shape[1]):
            self.in_view[i, p] = res.reasons.get(p) not in NOT_IN_VIEW
        for k, p in enumerate(res.order):
            self.det_index[i, p] = k
            self.detected[i, p] = res.persons[k] is not None
            self.none_entry[i, p] = res.persons[k] is None
        for why in res.reasons.values():
            self.reasons[why] = self.reasons.get(why, 0) + 1


class _Film:
    """The clip's video: the backdrop, a shadow and a mannequin per person present, the label.

    A context manager: the video is finished when the frames are all written, abandoned (no
    partial file) when writing fails; the renderers are released either way.
    """

    def __init__(self, path: str | Path, clip: _Clip, colours: list[MannequinColours], label: str | None) -> None:
        from vidforecast.core.video import VideoWriter

        self.clip, self.colours, self.label = clip, colours, label
        self.painter = MannequinPainter(clip.cam)
        try:
            self.bg = background(clip.cam)
            self.writer = VideoWriter(path, clip.fps, clip.cam.width, clip.cam.height)
        except BaseException:
            self.painter.close()
            raise

    def __enter__(self) -> _Film:
        return self

    def __exit__(self, exc_type: type | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        try:
            if exc_type is None:
                try:
                    self.writer.close()
                except BaseException:
                    self.writer.abort()
                    raise
            else:
                self.writer.abort()
        finally:
            self.painter.close()

    def add_frame(self, i: int) -> None:
        img = self.bg.copy()
        people = []
        for p, tr in enumerate(self.clip.truths):
            if tr.present[i]:
                pel_w = np.asarray(self.clip.motions[p].translation_m[i], dtype=np.float64)
                draw_shadow(img, self.clip.cam, pel_w[[0, 2]])
                people.append((tr.joints_cam[i], self.colours[p % len(self.colours)]))
        img = self.painter.paint(img, people)
        if self.label:
            draw_label(img, self.label)
        self.writer.write(img)


def _at_rate(motion: SmplMotion, fps: float) -> SmplMotion:
    """The motion at the clip's rate; itself when already there (resampling is not an exact no-op)."""
    return motion if abs(float(motion.fps) - float(fps)) < FPS_TOLERANCE else resample_motion(motion, fps)


def _clip_of(
    out_video: str | Path | None,
    out_mocap_dir: str | Path,
    motions: list[SmplMotion],
    fps: float,
    size: tuple[int, int],
    camera: SceneCamera | None,
    n_frames: int | None,
    image_root: str | None,
    options: _Options,
) -> _Clip:
    """The camera (checked against the size), the people at the clip's rate and as camera-frame
    truth, the frame count, the mocap folder (created) and the image root the files name."""
    width, height = int(size[0]), int(size[1])
    cam = camera or SceneCamera(width, height)
    if (cam.width, cam.height) != (width, height):
        raise ValueError(f"camera is {cam.width}x{cam.height}, the clip {width}x{height}")
    motions = [_at_rate(m, fps) for m in motions]
    if not motions:
        raise ValueError("make_clip needs at least one motion")
    n = int(n_frames or max(m.n_frames for m in motions))
    truths = [person_truth(m, cam, n) for m in motions]
    mocap_dir = Path(out_mocap_dir)
    mocap_dir.mkdir(parents=True, exist_ok=True)
    stem = Path(out_video).stem if out_video is not None else mocap_dir.parent.name or "clip"
    return _Clip(cam, fps, motions, truths, n, mocap_dir, image_root or f"/synthetic/{stem}/frames", options)


def _frame(clip: _Clip, i: int, rng: np.random.Generator) -> FrameResult:
    """Frame i's detections; none at all (every undetected person NO_FILE) in a no-file frame."""
    opt = clip.options
    res = frame_detections(
        clip.truths, i, clip.cam, opt.noise, rng, opt.none_entry.get(i), opt.crop_relative_orientation
    )
    if i in opt.no_detection:
        for p in range(len(clip.truths)):
            if p not in res.reasons:
                res.reasons[p] = NO_FILE
        res = FrameResult([], [], res.reasons)
    return res


def _write_frames(
    clip: _Clip,
    rng: np.random.Generator,
    film: _Film | None,
    progress: Callable[[int, int], None] | None,
) -> _Record:
    """Every frame: its prediction file (if it holds anyone), its video frame, its record."""
    record = _Record.empty(clip.n_frames, len(clip.truths))
    for i in range(clip.n_frames):
        res = _frame(clip, i, rng)
        record.add(i, res)
        if res.persons:
            write_frame(
                clip.mocap_dir, i, res.persons, f"{clip.image_root}/{i:05d}.jpg", placeholders=clip.options.placeholders
            )
            record.n_files += 1
            record.n_entries += len(res.persons)
        if film is not None:
            film.add_frame(i)
        if progress is not None:
            progress(i, clip.n_frames)
    return record


def _write_ground_truth(ground_truth: str | Path | None, clip: _Clip, record: _Record) -> Path | None:
    """``ground_truth.npz``: the camera, the camera-frame truth and the record (GROUND_TRUTH_README).

    ground_truth: the path; "auto" beside the mocap folder; None: none written (returns None).
    """
    if ground_truth is None:
        return None
    path = clip.mocap_dir.parent / "ground_truth.npz" if ground_truth == "auto" else Path(ground_truth)
    k = clip.cam.intrinsics
    truths = clip.truths
    np.savez_compressed(
        path,
        fps=np.float64(clip.fps),
        width=np.int64(clip.cam.width),
        height=np.int64(clip.cam.height),
        focal_px=np.float64(k.fx),
        principal_point=np.array([k.cx, k.cy]),
        camera_position_world=np.asarray(clip.cam.position_m, dtype=np.float64),
        R_cw=R_CW,
        pelvis_cam=np.stack([t.pelvis_cam for t in truths], axis=1).astype(np.float32),
        pose_cam=np.stack([t.pose_cam for t in truths], axis=1).astype(np.float32),
        joints_cam=np.stack([t.joints_cam[:, :24] for t in truths], axis=1).astype(np.float32),
        present=np.stack([t.present for t in truths], axis=1),
        in_view=record.in_view,
        detected=record.detected,
        none_entry=record.none_entry,
        det_index=record.det_index,
        names=np.array([m.name for m in clip.motions]),
        readme=np.array(GROUND_TRUTH_README),
    )
    return path


def make_clip(
    out_video: str | Path | None,
    out_mocap_dir: str | Path,
    motions: list[SmplMotion],
    fps: float = 30.0,
    size: tuple[int, int] = (960, 540),
    seed: int = 0,
    *,
    n_frames: int | None = None,
    camera: SceneCamera | None = None,
    noise: EstimatorNoise | None = None,
    no_detection_frames: Iterable[int] = (),
    none_entry_frames: dict[int, int] | None = None,
    colours: list[MannequinColours] | None = None,
    ground_truth: str | Path | None = "auto",
    label: str | None = "SYNTHETIC SAMPLE",
    image_root: str | None = None,
    crop_relative_orientation: bool = True,
    placeholders: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> ClipResult:
    """Render a synthetic clip and write its FrankMocap-format predictions and ground truth.

    motions: one SMPL motion per person, y-up world, any fps (resampled to ``fps``); a person
    is in the scene for the motion's frames (from frame 0). size: (width, height). n_frames:
    default the longest motion. out_video None: no video (predictions and truth only).
    out_mocap_dir receives ``%05d_prediction_result.pkl`` for every frame with a detection.
    ground_truth: the ``.npz`` path; "auto" puts ``ground_truth.npz`` beside the mocap folder,
    None writes none. image_root: the folder stored in ``image_path`` (FrankMocap stores the
    absolute path of each extracted frame); default ``/synthetic/<video stem>/frames``.
    The camera is :mod:`.scene`'s, the predictions, noise and gaps :mod:`.detections`'.
    """
    t0 = time.monotonic()
    options = _Options(
        noise or EstimatorNoise(),
        frozenset(int(f) for f in no_detection_frames),
        dict(none_entry_frames or {}),
        crop_relative_orientation,
        placeholders,
    )
    clip = _clip_of(out_video, out_mocap_dir, motions, fps, size, camera, n_frames, image_root, options)
    rng = np.random.default_rng(seed)
    if out_video is None:
        record = _write_frames(clip, rng, None, progress)
    else:
        with _Film(out_video, clip, list(colours or DEFAULT_COLOURS), label) as film:
            record = _write_frames(clip, rng, film, progress)
    gt_path = _write_ground_truth(ground_truth, clip, record)
    return ClipResult(
        n_frames=clip.n_frames,
        fps=float(fps),
        size=(clip.cam.width, clip.cam.height),
        n_files=record.n_files,
        n_detections=record.n_entries,
        reasons=record.reasons,
        seconds=time.monotonic() - t0,
        video=Path(out_video) if out_video is not None else None,
        mocap_dir=clip.mocap_dir,
        ground_truth=gt_path,
    )
