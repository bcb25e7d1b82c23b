"""The stream engine over a clip: ``run --online`` (the forecasts gathered into the same
:class:`~vidforecast.forecast.predict.PersonForecasts` the offline forecaster makes, so that the renderer,
the JSON export and ``score`` take either) and ``vidforecast stream`` (one JSON line per forecast
as each frame is pushed).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np
from rich.console import Console

from vidforecast.core.errors import InputError
from vidforecast.core.video import VideoInfo, probe, read_frames
from vidforecast.core.wording import count, unknown_persons
from vidforecast.forecast.model import ForecastBackend
from vidforecast.forecast.predict import PersonForecasts
from vidforecast.forecast.still_gate import DEFAULT_GATE, StillGate
from vidforecast.geometry.camera_up import CameraUp
from vidforecast.inputs.frankmocap import Detection, MocapFrames
from vidforecast.outputs.export import frame_ranges
from vidforecast.run.inputs import load_inputs, load_model
from vidforecast.run.options import RunOptions, check_options, given_up
from vidforecast.run.summary import video_notes
from vidforecast.stream.engine import ForecastStream, StreamForecast
from vidforecast.stream.online_track import DEPTH_WINDOW_S


@dataclass
class OnlineRun:
    """What the engine made of a clip: ``persons`` (only those asked for), notes, the up direction it
    ended with, and person id -> detections in their track."""

    persons: list[PersonForecasts]
    notes: list[str]
    up: CameraUp
    detections: dict[int, int] = field(default_factory=dict)


def gather(person_id: int, shown: list[StreamForecast]) -> PersonForecasts:
    """One person's stream forecasts, in frame order, as one :class:`PersonForecasts`: each distinct
    forecast once (a grid step's forecast remade when a late detection filled its window: the later
    one), every frame pointing at the one it showed last."""
    rows: dict[int, int] = {}  # grid step -> row
    kept: list[PersonForecasts] = []
    frames, frame_row = [], []
    for s in shown:
        step = int(s.forecast.steps[0])
        if step in rows:
            kept[rows[step]] = s.forecast
        else:
            rows[step] = len(kept)
            kept.append(s.forecast)
        frames.append(s.frame)
        frame_row.append(rows[step])
    arrays = {name: np.concatenate([getattr(p, name) for p in kept]) for name in PersonForecasts.PER_FORECAST}
    return PersonForecasts(person_id, np.array(frames), np.array(frame_row), **arrays)


def forecast_online(
    model: ForecastBackend,
    mocap: MocapFrames,
    info: VideoInfo,
    focal_px: float | None,
    up: CameraUp | None,
    persons: tuple[int, ...] | None = None,
    gate: StillGate | None = DEFAULT_GATE,
    depth_window_s: float = DEPTH_WINDOW_S,
) -> OnlineRun:
    """Push every video frame's detections, in order, into one :class:`ForecastStream`."""
    stream = ForecastStream(model, info.fps, info.width, info.height, focal_px, up, depth_window_s, gate)
    shown: dict[int, list[StreamForecast]] = {}
    for frame in range(info.n_frames):
        for f in stream.push(mocap.frames.get(frame, []), frame / info.fps, frame):
            shown.setdefault(f.person_id, []).append(f)
    notes = [
        f"{count(len(frames), 'forecast')} dropped (frames {frame_ranges(np.array(frames))}): {why}"
        for why, frames in stream.dropped.items()
    ]
    ids = sorted(shown)
    if (note := unknown_persons(persons, ids)) is not None:
        notes.append(note)
    if persons is not None:
        ids = [i for i in ids if i in persons]
    kept = {i: stream.detections.get(i, 0) for i in ids}
    return OnlineRun([gather(i, shown[i]) for i in ids], notes, stream.up.up, kept)


def stream_video(
    video: Path,
    opts: RunOptions,
    out: TextIO,
    realtime: bool = False,
    console: Console | None = None,
    live: bool = False,
) -> int:
    """``vidforecast stream``: the engine over VIDEO's detections (found, given or estimated as for
    ``run``; ``live``: estimated frame by frame as the video is read, nothing written), one JSON line
    per forecast on ``out`` as each frame is pushed; ``realtime`` paces the frames at the video's own
    rate, as a live source would deliver them. Returns the lines written."""
    console = console or Console(stderr=True)
    check_options(opts)
    info, model, frames = (_live_source if live else _folder_source)(video, opts, console)
    stream = ForecastStream(
        model, info.fps, info.width, info.height, opts.focal_px, given_up(opts), gate=opts.still_gate
    )
    start, lines = time.perf_counter(), 0
    for frame, detections in frames:
        if realtime and (wait := start + frame / info.fps - time.perf_counter()) > 0:
            time.sleep(wait)
        for f in stream.push(detections, frame / info.fps, frame):
            if opts.persons is None or f.person_id in opts.persons:
                out.write(json.dumps(f.as_json(), separators=(",", ":")) + "\n")
                lines += 1
        out.flush()
    if (note := unknown_persons(opts.persons, sorted(stream.detections))) is not None:
        _note(console, note)
    return lines


def _note(console: Console, text: str) -> None:
    console.print(f"[yellow]note[/yellow] {text}", highlight=False)


Frames = Iterator[tuple[int, list[Detection]]]


def _folder_source(video: Path, opts: RunOptions, console: Console) -> tuple[VideoInfo, ForecastBackend, Frames]:
    """The detections of a folder (FrankMocap's, given, or the estimator's, made first if needed)."""
    inputs = load_inputs(video, opts, console)
    for note in inputs.notes:
        _note(console, note)
    mocap = inputs.mocap
    return inputs.info, inputs.model, ((f, mocap.frames.get(f, [])) for f in range(inputs.info.n_frames))


def _live_source(video: Path, opts: RunOptions, console: Console) -> tuple[VideoInfo, ForecastBackend, Frames]:
    """Each frame's detections made as the frame is read (:class:`~vidforecast.inputs.live.LiveEstimator`);
    the notes ``stream`` prints of a folder's video, and "nobody was found" once the video has ended."""
    from vidforecast.inputs.live import LiveEstimator

    if opts.mocap_dir is not None:
        raise InputError(
            opts.mocap_dir, "is given with --live, which estimates each frame as it is read; give --mocap or --live"
        )
    info = probe(video, opts.fps)
    model, _ = load_model(opts, None)
    estimator = LiveEstimator(info.width, info.height, str(video))
    for note in video_notes(info):
        _note(console, note)

    def frames() -> Frames:
        anyone, frame = False, -1
        for frame, image in enumerate(read_frames(video)):
            if frame >= info.n_frames:  # frames past those probed: the clock has no place for them
                break
            detections = estimator(image, info.fps, frame)
            anyone = anyone or bool(detections)
            yield frame, detections
        for rest in range(frame + 1, info.n_frames):  # fewer decoded than probed: empty, as a folder's would be
            yield rest, []
        if not anyone:
            _note(console, f"nobody was found in {video}")

    return info, model, frames()
