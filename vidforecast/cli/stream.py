"""The ``stream`` command: the causal engine's forecasts as JSON lines, as another process (a robot's
controller) would read them. Registered on the main app by :func:`register`; the work is
:func:`vidforecast.stream.run.stream_video`."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from vidforecast.cli.common import CAMERA_UP_OPTS, FORECAST_OPTS, Backend, console, fail, parse_up
from vidforecast.core.errors import InputError


def stream(
    video: Path = typer.Argument(..., help="The video (its FrankMocap outputs beside it, or estimated on the CPU)."),
    mocap: Path | None = typer.Option(None, help="FrankMocap output folder (default: searched beside the video)."),
    weights: Path | None = typer.Option(None, help="Weights file (default: the shipped weights)."),
    backend: Backend = FORECAST_OPTS["backend"],
    focal: float | None = FORECAST_OPTS["focal"],
    pitch: float | None = CAMERA_UP_OPTS["pitch"],
    roll: float | None = CAMERA_UP_OPTS["roll"],
    up: str | None = CAMERA_UP_OPTS["up"],
    level: bool = CAMERA_UP_OPTS["level"],
    person: list[int] | None = FORECAST_OPTS["person"],
    realtime: bool = typer.Option(False, "--realtime", help="Pace the frames at the video's own frame rate."),
    live: bool = typer.Option(
        False,
        "--live",
        help="Estimate each frame's people on the CPU as the frame is read (BlazePose), as with a camera: "
        "no outputs folder read or written.",
    ),
    hold_still: bool = FORECAST_OPTS["hold_still"],
) -> None:
    """Print one JSON line per forecast (the fields of a JSON forecast entry, plus "person") as each frame's
    detections are pushed into the causal stream engine: every line uses only the frames up to its own."""
    from vidforecast.run.options import RunOptions
    from vidforecast.stream.run import stream_video

    opts = RunOptions(
        mocap_dir=mocap,
        weights=weights,
        backend=backend.value,
        focal_px=focal,
        up=parse_up(up),
        pitch_deg=pitch,
        roll_deg=roll,
        level=level,
        persons=tuple(person) if person else None,
        quiet=True,
        hold_still=hold_still,
    )
    try:
        stream_video(video, opts, sys.stdout, realtime, console, live)
    except BrokenPipeError:  # the reader stopped (`| head`): not an error of ours
        sys.stderr.close()
    except InputError as err:
        fail(str(err))


def register(app: typer.Typer) -> None:
    app.command("stream")(stream)
