"""``vidforecast run``: the mission sentence, in order.

read the video -> load its FrankMocap outputs -> track people -> global translation (camera
frame) -> the camera's up direction -> upright world at 25 fps -> 2CH-TR forecast at every grid
time with 400 ms of history -> render the observed (red) and forecast (green) skeletons over
the frames -> annotated video and JSON.

Everything the user gave is checked first (output folders, the renderer, the video, the
weights), so a bad input is one sentence before any work, never a failure after it.

The forecaster over one track, and its timing, are in :mod:`vidforecast.track_forecast`.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from vidforecast.camera import Intrinsics
from vidforecast.camera_up import LEVEL_UP, CameraUp, estimate_up, up_from_pitch_roll
from vidforecast.errors import InputError, display_path
from vidforecast.forecast import PersonForecasts
from vidforecast.inputs.frankmocap import MocapFrames, load_mocap
from vidforecast.inputs.mocap_places import OUTPUT_TAIL
from vidforecast.io_utils import (
    atomic_path,
    check_not_overwriting,
    check_output_file,
    claim_outputs,
    ensure_writable_folder,
    release_output,
)
from vidforecast.model import ARCHITECTURE_NAMES, ForecastModel, ModelConfig, architecture_of
from vidforecast.motion import FPS
from vidforecast.outputs.export import write_forecasts
from vidforecast.run_summary import ClipSummary, PersonSummary, video_notes
from vidforecast.still_gate import DEFAULT_GATE, StillGate
from vidforecast.track_forecast import forecast_track
from vidforecast.tracking import Track, track
from vidforecast.trajectory import Trajectory, trajectory_of
from vidforecast.video import VideoInfo, probe
from vidforecast.wording import count, unknown_persons

# The window the forecasts' JSON schema holds (P = 75: SMPL pose + translation, N = 10, T' = 25).
RUN_MODEL_SHAPE = ModelConfig()
SPAN_SLACK_S = 1e-6  # frame times are fractions: a track of exactly 0.36 s stays


@dataclass
class RunOptions:
    """What ``run`` makes. ``every``: draw every k-th observed/forecast frame; ``json_every``: keep
    every k-th distinct forecast in the JSON."""

    out_video: Path | None = None
    json_out: Path | None = None
    mocap_dir: Path | None = None
    focal_px: float | None = None
    weights: Path | None = None
    persons: tuple[int, ...] | None = None
    every: int = 5
    json_every: int = 1
    show_ids: bool = True
    draw_map: bool = True  # the top-down map inset in the video, where the frame has room
    quiet: bool = False
    estimator: str = "auto"  # where detections come from without --mocap: auto | frankmocap | mediapipe
    # the camera's up direction (``camera_up``): given as a vector in camera axes, or as pitch/roll
    # in degrees, or assumed level; else estimated from the people
    up: tuple[float, float, float] | None = None
    pitch_deg: float | None = None
    roll_deg: float | None = None
    level: bool = False
    # what runs the forecaster: torch | onnx | auto (onnx where installed; onnx_model.resolve_backend).
    # Not auto by default yet: a batch interrupted while ONNX Runtime's threads ran once aborted (SIGABRT)
    backend: str = "torch"
    online: bool = False  # the causal stream engine (vidforecast.stream) instead of whole tracks at once
    model: str = "2chtr"  # the shipped forecaster used without --weights: a key of RUN_WEIGHTS
    hold_still: bool = True  # people who stood still are forecast still (vidforecast.still_gate)

    @property
    def still_gate(self) -> StillGate | None:
        return DEFAULT_GATE if self.hold_still else None


def default_output(video: Path, out_dir: Path | None = None, suffix: str = ".mp4") -> Path:
    """``<stem>_forecast.mp4`` (or ``suffix``) in ``out_dir``, else beside the video: the one place
    output names are made, so ``run`` and ``batch`` name a clip's outputs alike."""
    video = Path(video)
    return (Path(out_dir) if out_dir is not None else video.parent) / f"{video.stem}{OUTPUT_TAIL}{suffix}"


def _check_options(opts: RunOptions) -> None:
    """The numbers of ``opts`` are in range (the CLI's own checks, for callers of :func:`run_clip`)."""
    for flag, k in (("--every", opts.every), ("--json-every", opts.json_every)):
        if k < 1:
            raise InputError(None, f"{flag} must be at least 1 (got {k})")
    if opts.focal_px is not None and not (math.isfinite(opts.focal_px) and opts.focal_px > 0):
        raise InputError(None, f"--focal must be a finite number of pixels above 0 (got {opts.focal_px})")
    for flag, deg in (("--pitch", opts.pitch_deg), ("--roll", opts.roll_deg)):
        if deg is not None and not (math.isfinite(deg) and abs(deg) < 90):
            raise InputError(None, f"{flag} must be a number of degrees between -90 and 90 (got {deg})")
    if opts.up is not None and not (np.all(np.isfinite(opts.up)) and np.linalg.norm(opts.up) > 1e-6):
        raise InputError(None, f"--up must be a finite direction, not zero (got {','.join(map(str, opts.up))})")
    tilt = opts.pitch_deg is not None or opts.roll_deg is not None
    chosen = [
        name for name, on in (("--up", opts.up is not None), ("--pitch/--roll", tilt), ("--level", opts.level)) if on
    ]
    if len(chosen) > 1:
        raise InputError(None, f"give only one of --up, --pitch/--roll and --level (got {' and '.join(chosen)})")


def _check_outputs(opts: RunOptions, video: Path | None = None) -> None:
    """Fail before the work, not after it: the options are in range, no output is an input or a
    folder or a special file (/dev/null, a FIFO), the output folders are writable, when a video is
    wanted the renderer works, and no other run is writing the same outputs (their advisory locks
    are held from here until each is renamed into place)."""
    _check_options(opts)
    outs = [(Path(o), flag) for o, flag in ((opts.out_video, "--out"), (opts.json_out, "--json")) if o is not None]
    check_not_overwriting(outs, [(video, "the input video"), (opts.weights, "the weights file")])
    for out, flag in outs:
        check_output_file(out, flag)
        ensure_writable_folder(out)
    if opts.out_video is not None:
        from vidforecast.outputs.overlay import require_renderer

        require_renderer("pass --no-video to forecast without drawing")
    claim_outputs([out for out, _ in outs])


def _load_model(opts: RunOptions, model: ForecastModel | None) -> tuple[ForecastModel, Path]:
    """The model (``model`` if given, e.g. by ``bench``) and its weights file, checked for the
    run's window before any FrankMocap pickle is read."""
    from vidforecast.onnx_model import resolve_backend
    from vidforecast.weights import load_model, run_weights

    weights = Path(opts.weights) if opts.weights else run_weights(opts.model)
    backend = resolve_backend(opts.backend)
    if model is None and backend == "onnx":  # the same weights, exported once to a cache, in ONNX Runtime
        from vidforecast.onnx_model import cached_forecaster

        return cached_forecaster(weights, expect=RUN_MODEL_SHAPE), weights
    return model or load_model(weights, expect=RUN_MODEL_SHAPE), weights


def _find_or_estimate(video: Path, opts: RunOptions, console: Console) -> Path:
    """FrankMocap's outputs beside the video, or the CPU estimator's (made now if needed)."""
    from vidforecast.inputs.estimate import mocap_folder

    return mocap_folder(video, opts.estimator, console, opts.quiet)


def _is_estimated(folder: Path) -> bool:
    from vidforecast.inputs.estimate import is_estimated

    return is_estimated(folder)


def _tracks(mocap: MocapFrames, info: VideoInfo, persons: tuple[int, ...] | None) -> tuple[list[Track], list[str]]:
    """The people of the clip with stable ids, only those asked for, and a note on those dropped.

    Tracks too short for one forecast (under 400 ms from first to last detection) are dropped
    before the ids are given, so a passing false detection uses up no id.
    """
    min_span_s = (RUN_MODEL_SHAPE.n_observed - 1) / FPS - SPAN_SLACK_S
    found = track(mocap, info.fps)
    kept = [t for t in found if (t.frames[-1] - t.frames[0]) / info.fps >= min_span_s]
    n_short = len(found) - len(kept)
    plural = "s" if n_short > 1 else ""
    notes = [f"dropped {n_short} track{plural} under 400 ms (too short to forecast)"] if n_short else []
    if not kept and mocap.frames:  # people were seen (the tracker drops one-frame tracks without a word)
        seen = max(len(found), max(len(people) for people in mocap.frames.values()))
        notes = [f"{count(seen, 'person')} seen, too briefly to forecast (under 400 ms)"]
    tracks = [replace(t, id=k) for k, t in enumerate(kept)]
    if persons is None:
        return tracks, notes
    if (note := unknown_persons(persons, [t.id for t in tracks])) is not None:
        notes.append(note)
    return [t for t in tracks if t.id in persons], notes


def given_up(opts: RunOptions) -> CameraUp | None:
    """The up direction the user gave (``--up``, ``--pitch``/``--roll``, ``--level``), or None."""
    if opts.up is not None:
        return CameraUp(np.asarray(opts.up, dtype=np.float64) / np.linalg.norm(opts.up), "--up")
    if opts.pitch_deg is not None or opts.roll_deg is not None:
        return CameraUp(up_from_pitch_roll(opts.pitch_deg or 0.0, opts.roll_deg or 0.0), "--pitch/--roll")
    if opts.level:
        return CameraUp(LEVEL_UP, "level", note="--level")
    return None


def camera_up_of(trajectories: list[Trajectory], opts: RunOptions) -> CameraUp:
    """The up direction the user gave, else the clip's own (:func:`~vidforecast.camera_up.estimate_up`)."""
    return given_up(opts) or estimate_up([t.pose_aa for t in trajectories])


def _forecast_all(
    model: ForecastModel, tracks: list[Track], info: VideoInfo, intr: Intrinsics, opts: RunOptions
) -> tuple[list[PersonForecasts], list[str], CameraUp]:
    """Every track's forecasts, notes (each track too short to forecast, each forecast dropped) and
    the camera's up direction they were made with."""
    persons, notes = [], []
    trajectories = [trajectory_of(tr, info.fps, intr, opts.focal_px is not None) for tr in tracks]
    up = camera_up_of(trajectories, opts)
    r_cw = up.camera_to_world()
    for tr, traj in zip(tracks, trajectories):
        n_notes = len(notes)
        p = forecast_track(model, tr, traj, info, intr, r_cw, notes, opts.still_gate)
        if p is not None:
            persons.append(p)
        elif len(notes) == n_notes:
            notes.append(f"person {tr.id} skipped: under {model.config.n_observed} frames of history at 25 fps")
    return persons, notes, up


def _forecast(
    model: ForecastModel,
    mocap: MocapFrames,
    info: VideoInfo,
    intr: Intrinsics,
    opts: RunOptions,
    summary: ClipSummary,
) -> tuple[list[PersonForecasts], CameraUp]:
    """Track and forecast offline (each whole track at once), or online (``--online``: the causal
    stream engine, frame by frame); the people, notes and stage times go on ``summary``."""
    if opts.online:
        from vidforecast.stream_run import forecast_online

        with summary.stage("forecast"):
            online = forecast_online(model, mocap, info, opts.focal_px, given_up(opts), opts.persons, opts.still_gate)
        summary.notes += online.notes
        summary.people = [
            PersonSummary(p.person_id, online.detections[p.person_id], p.n_forecasts) for p in online.persons
        ]
        return online.persons, online.up
    with summary.stage("track"):
        tracks, notes = _tracks(mocap, info, opts.persons)
    summary.notes += notes
    with summary.stage("forecast"):
        persons, notes, up = _forecast_all(model, tracks, info, intr, opts)
    summary.notes += notes
    forecasts = {p.person_id: p.n_forecasts for p in persons}
    summary.people = [PersonSummary(t.id, len(t.frames), forecasts.get(t.id, 0)) for t in tracks]
    return persons, up


def _render(
    video: Path,
    opts: RunOptions,
    info: VideoInfo,
    intr: Intrinsics,
    persons: list[PersonForecasts],
    up: CameraUp,
    console: Console,
) -> None:
    """The annotated video, with a progress bar unless ``quiet``; its map's ground is the run's ``up``."""
    from vidforecast.outputs.overlay import render_video

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=True, disable=opts.quiet) as progress:
        render_video(
            Path(video),
            Path(opts.out_video),
            info,
            intr,
            persons,
            opts.every,
            progress,
            opts.show_ids,
            opts.draw_map,
            up.up_camera,
        )


def _write_json(
    video: Path,
    opts: RunOptions,
    info: VideoInfo,
    intr: Intrinsics,
    made_by: tuple[ForecastModel, Path],
    persons: list[PersonForecasts],
    up: CameraUp,
) -> None:
    """The forecasts' JSON document, with what made them: the video, the camera and the model
    (``made_by``: the forecaster and its weights file)."""
    from vidforecast.onnx_model import OnnxForecaster
    from vidforecast.weights import sha256_of

    model, weights = made_by
    write_forecasts(
        Path(opts.json_out),
        video={
            "path": display_path(video),
            "fps": info.fps,
            "width": info.width,
            "height": info.height,
            "frames": info.n_frames,
        },
        camera={
            "fx": intr.fx,
            "fy": intr.fy,
            "cx": intr.cx,
            "cy": intr.cy,
            "focal_source": "--focal" if opts.focal_px else "default sqrt(W^2 + H^2)",
            **up.as_dict(),
        },
        model={
            "name": ARCHITECTURE_NAMES[architecture_of(model.config)],
            "backend": "onnx" if isinstance(model, OnnxForecaster) else "torch",
            "hold_still": opts.still_gate.as_dict() if opts.still_gate else None,
            "weights": str(weights),
            "sha256": sha256_of(weights),
        },
        forecast_fps=FPS,
        persons=persons,
        every=opts.json_every,
        atomic=False,  # opts.json_out is run's temporary file, renamed after the video (_run_checked)
    )


def run_clip(
    video: Path, opts: RunOptions, console: Console | None = None, model: ForecastModel | None = None
) -> ClipSummary:
    """Run every stage on one video; raises :class:`InputError` on bad input (nothing half-written)."""
    console = console or Console(stderr=True)
    start = time.perf_counter()
    _check_outputs(opts, Path(video))
    try:
        return _run_checked(video, opts, console, model, start)
    except BaseException:  # the outputs' locks go with the run, not with the process (batch, a caller's loop)
        for out in (opts.out_video, opts.json_out):
            if out is not None:
                release_output(Path(out))
        raise


@dataclass
class Inputs:
    """What a run reads before it forecasts: the video's facts, the forecaster and its weights file,
    the detections of the frames that decode, and notes on what was left out."""

    info: VideoInfo
    model: ForecastModel
    weights: Path
    mocap: MocapFrames
    notes: list[str]


def load_inputs(video: Path, opts: RunOptions, console: Console, model: ForecastModel | None = None) -> Inputs:
    """The video probed, the model loaded and the detections found, given or estimated (``run``,
    ``run --online`` and ``stream`` alike)."""
    info = probe(video)
    model, weights = _load_model(opts, model)
    folder = opts.mocap_dir or _find_or_estimate(Path(video), opts, console)
    # detections made from the whole file load; only the frames that decode are forecast
    claimed = max(info.container_frames or 0, info.n_frames)
    mocap = load_mocap(folder, claimed, allow_empty=_is_estimated(folder))
    mocap = replace(
        mocap, frames={f: d for f, d in mocap.frames.items() if f < info.n_frames}, n_frames_hint=info.n_frames
    )
    notes = video_notes(info)
    if not mocap.frames:
        notes.append(f"nobody was found in {video}")
    notes += [f"skipped {Path(folder) / name}: {reason}" for name, reason in mocap.skipped]
    return Inputs(info, model, weights, mocap, notes)


def _run_checked(
    video: Path, opts: RunOptions, console: Console, model: ForecastModel | None, start: float
) -> ClipSummary:
    summary = ClipSummary(video=str(video))
    with summary.stage("load"):
        inputs = load_inputs(video, opts, console, model)
    summary.notes += inputs.notes
    info, model, weights, mocap = inputs.info, inputs.model, inputs.weights, inputs.mocap
    intr = Intrinsics.default(info.width, info.height, opts.focal_px)
    persons, up = _forecast(model, mocap, info, intr, opts, summary)
    summary.persons = len(persons)
    summary.frames_forecast = int(sum(len(p.frames) for p in persons))
    summary.video_s = info.n_frames / info.fps
    # The JSON is written first under a temporary name and renamed only after the video is complete
    # (the video renames itself when its writer closes): a step that fails leaves neither new file.
    with atomic_path(Path(opts.json_out)) if opts.json_out is not None else contextlib.nullcontext() as json_tmp:
        if json_tmp is not None:
            with summary.stage("json"):
                _write_json(video, replace(opts, json_out=json_tmp), info, intr, (model, weights), persons, up)
        if opts.out_video is not None:
            with summary.stage("render"):
                _render(video, opts, info, intr, persons, up, console)
    summary.wall_s = time.perf_counter() - start
    return summary
