"""The ``stream`` command: the causal engine's forecasts as JSON lines, as another process (a robot's
controller) would read them. Registered on the main app by :func:`register`; the work is
:func:`vidforecast.stream.run.stream_video`."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from vidforecast.cli.common import console, fail
from vidforecast.cli.options import with_run_options
from vidforecast.core.errors import InputError
from vidforecast.run.options import STREAM, RunOptions


@with_run_options(STREAM, quiet=True)
def stream(
    video: Path = typer.Argument(..., help="The video (its FrankMocap outputs beside it, or estimated on the CPU)."),
    realtime: bool = typer.Option(False, "--realtime", help="Pace the frames at the video's own frame rate."),
    live: bool = typer.Option(
        False,
        "--live",
        help="Estimate each frame's people on the CPU as the frame is read (BlazePose), as with a camera: "
        "no outputs folder read or written.",
    ),
    *,
    opts: RunOptions,
) -> None:
    """Print each forecast as a JSON line as soon as its frame is read, as a robot's controller would read them.

    Each line holds the fields of a JSON forecast entry, plus "person"; the frames' detections are
    pushed into the causal stream engine, so every line uses only the frames up to its own."""
    from vidforecast.stream.run import stream_video

    try:
        stream_video(video, opts, sys.stdout, realtime, console, live)
    except BrokenPipeError:  # the reader stopped (`| head`): not an error of ours
        sys.stderr.close()
    except InputError as err:
        fail(str(err))


def register(app: typer.Typer) -> None:
    app.command("stream")(stream)
