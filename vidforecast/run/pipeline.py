"""``vidforecast run``: the mission sentence, in order.

read the video -> load its FrankMocap outputs -> track people -> global translation (camera
frame) -> the camera's up direction -> upright world at 25 fps -> 2CH-TR forecast at every grid
time with 400 ms of history -> render the observed (red) and forecast (green) skeletons over
the frames -> annotated video and JSON.

Everything the user gave is checked first (output folders, the renderer, the video, the
weights), so a bad input is one sentence before any work, never a failure after it.

The forecaster over one track, and its timing, are in :mod:`vidforecast.forecast.track_forecast`.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import replace
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from vidforecast.core.errors import display_path
from vidforecast.core.files import (
    atomic_path,
    check_not_overwriting,
    check_output_file,
    claim_outputs,
    ensure_writable_folder,
    release_output,
)
from vidforecast.core.motion import FPS
from vidforecast.core.video import VideoInfo
from vidforecast.core.wording import count, unknown_persons
from vidforecast.forecast.model import ARCHITECTURE_NAMES, ForecastBackend, architecture_of
from vidforecast.forecast.predict import PersonForecasts
from vidforecast.forecast.track_forecast import forecast_track
from vidforecast.geometry.camera import Intrinsics
from vidforecast.geometry.camera_up import CameraUp, estimate_up
from vidforecast.geometry.trajectory import Trajectory, trajectory_of
from vidforecast.inputs.frankmocap import MocapFrames
from vidforecast.outputs.export import write_forecasts
from vidforecast.outputs.mot import mot_written
from vidforecast.run.inputs import RUN_MODEL_SHAPE, load_inputs
from vidforecast.run.options import RunOptions, check_options, given_up
from vidforecast.run.summary import ClipSummary, PersonSummary
from vidforecast.tracking.tracker import Track, track

SPAN_SLACK_S = 1e-6  # frame times are fractions: a track of exactly 0.36 s stays


def _check_outputs(opts: RunOptions, video: Path | None = None) -> None:
    """Fail before the work, not after it: the options are in range, no output is an input or a
    folder or a special file (/dev/null, a FIFO), the output folders are writable, when a video is
    wanted the renderer works, and no other run is writing the same outputs (their advisory locks
    are held from here until each is renamed into place)."""
    check_options(opts)
    given = ((opts.out_video, "--out"), (opts.json_out, "--json"), (opts.mot_out, "--mot"))
    outs = [(Path(o), flag) for o, flag in given if o is not None]
    check_not_overwriting(outs, [(video, "the input video"), (opts.weights, "the weights file")])
    for out, flag in outs:
        check_output_file(out, flag)
        ensure_writable_folder(out)
    if opts.out_video is not None:
        from vidforecast.outputs.overlay import require_renderer

        require_renderer("pass --no-video to forecast without drawing")
    claim_outputs([out for out, _ in outs])


def _tracks(mocap: MocapFrames, info: VideoInfo, persons: tuple[int, ...] | None) -> tuple[list[Track], list[str]]:
    """The people of the clip with stable ids, only those asked for, and a note on those dropped.

    Tracks too short for one forecast (their first and last detections under 0.36 s apart: 10 frames
    at 25 fps) are dropped
    before the ids are given, so a passing false detection uses up no id.
    """
    min_span_s = (RUN_MODEL_SHAPE.n_observed - 1) / FPS - SPAN_SLACK_S
    found = track(mocap, info.fps)
    kept = [t for t in found if (t.frames[-1] - t.frames[0]) / info.fps >= min_span_s]
    n_short = len(found) - len(kept)
    plural = "s" if n_short > 1 else ""
    short = f"dropped {n_short} track{plural} shorter than 10 frames at 25 fps (too short to forecast)"
    notes = [short] if n_short else []
    if not kept and mocap.frames:  # people were seen (the tracker drops one-frame tracks without a word)
        seen = max(len(found), max(len(people) for people in mocap.frames.values()))
        notes = [f"{count(seen, 'person')} seen, too briefly to forecast (under 10 frames at 25 fps)"]
    tracks = [replace(t, id=k) for k, t in enumerate(kept)]
    if persons is None:
        return tracks, notes
    if (note := unknown_persons(persons, [t.id for t in tracks])) is not None:
        notes.append(note)
    return [t for t in tracks if t.id in persons], notes


def camera_up_of(trajectories: list[Trajectory], opts: RunOptions) -> CameraUp:
    """The up direction the user gave, else the clip's own (:func:`~vidforecast.geometry.camera_up.estimate_up`)."""
    return given_up(opts) or estimate_up([t.pose_aa for t in trajectories])


def _forecast_all(
    model: ForecastBackend, tracks: list[Track], info: VideoInfo, intr: Intrinsics, opts: RunOptions
) -> tuple[list[PersonForecasts], list[str], CameraUp]:
    """Every track's forecasts, notes (each track too short to forecast, each forecast dropped) and
    the camera's up direction they were made with."""
    persons: list[PersonForecasts] = []
    notes: list[str] = []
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
    model: ForecastBackend,
    mocap: MocapFrames,
    info: VideoInfo,
    intr: Intrinsics,
    opts: RunOptions,
    summary: ClipSummary,
) -> tuple[list[PersonForecasts], CameraUp, list[Track]]:
    """Track and forecast offline (each whole track at once), or online (``--online``: the causal
    stream engine, frame by frame); the people, notes and stage times go on ``summary``."""
    if opts.online:
        from vidforecast.stream.run import forecast_online

        with summary.stage("forecast"):
            online = forecast_online(model, mocap, info, opts.focal_px, given_up(opts), opts.persons, opts.still_gate)
        summary.notes += online.notes
        summary.people = [
            PersonSummary(p.person_id, online.detections[p.person_id], p.n_forecasts) for p in online.persons
        ]
        return online.persons, online.up, []
    with summary.stage("track"):
        tracks, notes = _tracks(mocap, info, opts.persons)
    summary.notes += notes
    with summary.stage("forecast"):
        persons, notes, up = _forecast_all(model, tracks, info, intr, opts)
    summary.notes += notes
    forecasts = {p.person_id: p.n_forecasts for p in persons}
    summary.people = [PersonSummary(t.id, len(t.frames), forecasts.get(t.id, 0)) for t in tracks]
    return persons, up, tracks


def _render(
    video: Path,
    opts: RunOptions,
    info: VideoInfo,
    intr: Intrinsics,
    persons: list[PersonForecasts],
    up: CameraUp,
    console: Console,
) -> list[str]:
    """The annotated video, with a progress bar unless ``quiet``; its map's ground is the run's ``up``.
    Returns the notes on it (no map where the frame is too small for one)."""
    from vidforecast.outputs.overlay import map_note, render_video

    assert opts.out_video is not None  # called only when a video is wanted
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
    note = map_note(persons, info) if opts.draw_map else None
    return [note] if note else []


def _write_json(
    video: Path,
    opts: RunOptions,
    info: VideoInfo,
    intr: Intrinsics,
    made_by: tuple[ForecastBackend, Path],
    persons: list[PersonForecasts],
    up: CameraUp,
) -> None:
    """The forecasts' JSON document, with what made them: the video, the camera and the model
    (``made_by``: the forecaster and its weights file)."""
    from vidforecast.forecast.onnx_model import OnnxForecaster
    from vidforecast.forecast.weights import sha256_of

    assert opts.json_out is not None  # called only when a JSON is wanted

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
    video: Path, opts: RunOptions, console: Console | None = None, model: ForecastBackend | None = None
) -> ClipSummary:
    """Run every stage on one video; raises :class:`InputError` on bad input (nothing half-written)."""
    console = console or Console(stderr=True)
    start = time.perf_counter()
    _check_outputs(opts, Path(video))
    try:
        return _run_checked(video, opts, console, model, start)
    except BaseException:  # the outputs' locks go with the run, not with the process (batch, a caller's loop)
        for out in (opts.out_video, opts.json_out, opts.mot_out):
            if out is not None:
                release_output(Path(out))
        raise


def _run_checked(
    video: Path, opts: RunOptions, console: Console, model: ForecastBackend | None, start: float
) -> ClipSummary:
    summary = ClipSummary(video=str(video))
    with summary.stage("load"):
        inputs = load_inputs(video, opts, console, model)
    summary.notes += inputs.notes
    info, model, weights, mocap = inputs.info, inputs.model, inputs.weights, inputs.mocap
    intr = Intrinsics.default(info.width, info.height, opts.focal_px)
    persons, up, tracks = _forecast(model, mocap, info, intr, opts, summary)
    summary.camera = up.summary()
    summary.persons = len(persons)
    summary.frames_forecast = int(sum(len(p.frames) for p in persons))
    summary.video_s = info.n_frames / info.fps
    # The JSON and the tracks are written first under temporary names and renamed only after the video is
    # complete (the video renames itself when its writer closes): a step that fails leaves no new file.
    json_ctx = atomic_path(Path(opts.json_out)) if opts.json_out is not None else contextlib.nullcontext()
    with mot_written(opts.mot_out, tracks), json_ctx as json_tmp:
        if json_tmp is not None:
            with summary.stage("json"):
                _write_json(video, replace(opts, json_out=json_tmp), info, intr, (model, weights), persons, up)
        if opts.out_video is not None:
            with summary.stage("render"):
                summary.notes += _render(video, opts, info, intr, persons, up, console)
    summary.wall_s = time.perf_counter() - start
    return summary
