"""The ``vidforecast`` command line: a thin layer over the stages; each command's work lives in its module."""

from __future__ import annotations

import json
import signal
import sys
from enum import Enum
from pathlib import Path

import typer
from rich.console import Console

from vidforecast.cli.common import (
    CAMERA_UP_OPTS,
    FORECAST_OPTS,
    Backend,
    console,
    fail,
    parse_up,
    tables_console,
    write_json_atomic,
)
from vidforecast.cli.export import register as register_export
from vidforecast.cli.model import EvalProtocol, TrainModel, TrainTask, register
from vidforecast.cli.stream import register as register_stream
from vidforecast.core.errors import InputError

app = typer.Typer(add_completion=False, no_args_is_help=True, help=__doc__)


class Estimator(str, Enum):
    """Where ``run``'s detections come from without --mocap (vidforecast.inputs.estimate.SOURCES)."""

    AUTO = "auto"
    FRANKMOCAP = "frankmocap"
    MEDIAPIPE = "mediapipe"


class RunModel(str, Enum):
    """``run --model``: which shipped forecaster (the keys of ``vidforecast.forecast.weights.RUN_WEIGHTS``)."""

    TWO_CHANNEL = "2chtr"
    SIMLPE = "simlpe"


MAX_PEOPLE_OPT = typer.Option(
    16,
    "--max-people",
    min=1,
    help="The CPU estimator tracks at most this many people at once (each costs about 24 ms a frame on "
    "2 cores); more people in view are left out until one of them leaves.",
)
ESTIMATOR_OPT = typer.Option(
    Estimator.AUTO,
    help="auto: FrankMocap outputs when found beside the video, else estimate on the CPU (BlazePose); "
    "frankmocap: only FrankMocap outputs; mediapipe: always the CPU estimator.",
)
register(app)
register_export(app)
register_stream(app)
__all__ = ["EvalProtocol", "TrainModel", "TrainTask", "app", "main"]


RUN_OPTS = {
    **FORECAST_OPTS,
    "every": typer.Option(5, min=1, help="Draw every k-th observed and forecast frame."),
    "json_every": typer.Option(1, min=1, help="Keep every k-th distinct forecast (25 fps grid time) in the JSON."),
    "online": typer.Option(
        False,
        "--online",
        help="Forecast causally, frame by frame, as a robot would (the stream engine: each forecast uses only "
        "the detections up to its frame); the default sees each whole track.",
    ),
    "model": typer.Option(
        RunModel.TWO_CHANNEL,
        "--model",
        help="2chtr: the 2CH-TR (default); simlpe: the siMLPe peer's SMPL weights, "
        "weights/simlpe_smpl_trans.safetensors (trained with the 2CH-TR's first stage's recipe and "
        "time; docs/results.md). --weights overrides either.",
    ),
    "draw_map": typer.Option(
        True, "--map/--no-map", help="Draw a top-down map of where people go and will go (where the frame has room)."
    ),
}


@app.command()
def run(
    video: Path = typer.Argument(..., help="The video (any format OpenCV reads)."),
    out: Path | None = typer.Option(None, "--out", help="Annotated video to write (H.264 .mp4)."),
    mocap: Path | None = typer.Option(None, help="FrankMocap output folder (default: searched beside the video)."),
    json_out: Path | None = typer.Option(
        None, "--json", help="Also export the forecasts as JSON (see `vidforecast schema`)."
    ),
    focal: float | None = RUN_OPTS["focal"],
    weights: Path | None = typer.Option(None, help="Weights file (default: the shipped weights of --model)."),
    no_video: bool = typer.Option(False, "--no-video", help="Forecast only; write no video."),
    person: list[int] | None = RUN_OPTS["person"],
    every: int = RUN_OPTS["every"],
    json_every: int = RUN_OPTS["json_every"],
    ids: bool = typer.Option(True, "--ids/--no-ids", help="Write each person's track id above their head."),
    quiet: bool = typer.Option(False, help="No progress bars."),
    estimator: Estimator = ESTIMATOR_OPT,
    pitch: float | None = CAMERA_UP_OPTS["pitch"],
    roll: float | None = CAMERA_UP_OPTS["roll"],
    up: str | None = CAMERA_UP_OPTS["up"],
    level: bool = CAMERA_UP_OPTS["level"],
    backend: Backend = RUN_OPTS["backend"],
    online: bool = RUN_OPTS["online"],
    draw_map: bool = RUN_OPTS["draw_map"],
    model: RunModel = RUN_OPTS["model"],
    hold_still: bool = RUN_OPTS["hold_still"],
    max_people: int = MAX_PEOPLE_OPT,
) -> None:
    """Forecast the next second of every person in VIDEO (from its FrankMocap outputs, or estimated on the CPU)."""
    from vidforecast.run.options import RunOptions, default_output
    from vidforecast.run.pipeline import run_clip

    opts = RunOptions(
        out_video=None if no_video else out or default_output(video),
        json_out=json_out,
        mocap_dir=mocap,
        focal_px=focal,
        weights=weights,
        persons=tuple(person) if person else None,
        every=every,
        json_every=json_every,
        quiet=quiet,
        show_ids=ids,
        estimator=estimator.value,
        up=parse_up(up),
        pitch_deg=pitch,
        roll_deg=roll,
        level=level,
        backend=backend.value,
        online=online,
        draw_map=draw_map,
        model=model.value,
        hold_still=hold_still,
        max_people=max_people,
    )
    try:
        s = run_clip(video, opts, console)
    except InputError as err:
        fail(str(err))
    for line in s.lines([p for p in (opts.out_video, json_out) if p]):
        console.print(line, highlight=False, soft_wrap=True)


@app.command()
def estimate(
    video: Path = typer.Argument(..., help="The video (any format OpenCV reads)."),
    out: Path | None = typer.Option(
        None, "--out", help="Folder for the outputs (default: <video dir>/<stem>/mocap/, where `run` looks first)."
    ),
    quiet: bool = typer.Option(False, help="No progress bar."),
    max_people: int = MAX_PEOPLE_OPT,
) -> None:
    """Estimate every person's pose on the CPU (BlazePose) and write FrankMocap-format outputs for `run`."""
    from vidforecast.core.wording import count
    from vidforecast.inputs.blazepose import EstimatorConfig, estimator_problem
    from vidforecast.inputs.estimate import default_estimate_dir, estimate_with_progress

    problem = estimator_problem()
    if problem is not None:
        fail(problem)
    try:
        config = EstimatorConfig(max_people=max_people)
        s = estimate_with_progress(video, out or default_estimate_dir(video), console, quiet, config)
    except InputError as err:
        fail(str(err))
    console.print(
        f"{count(s.frames, 'frame')}, a person in {s.frames_with_people}, {count(s.person_frames, 'person-frame')}, "
        f"{s.ms_per_frame:.1f} ms per frame; wrote {s.mocap_dir}",
        highlight=False,
        soft_wrap=True,
    )


@app.command()
def score(
    forecasts: Path = typer.Argument(..., help="A forecast JSON of `vidforecast run --json` (schema 2.0)."),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the scores as JSON here."),
    truth: Path | None = typer.Option(
        None,
        help="Score against another run's observations of the same clip (e.g. an offline run's, for an --online "
        "one: both then face the same targets); people are matched by where they were.",
    ),
) -> None:
    """Score a run's forecasts against what the same run observed later, beside zero-velocity and damped
    constant velocity (no ground truth needed)."""
    from vidforecast.evaluation.score import print_score_tables, score_file

    try:
        result = score_file(forecasts, truth)
        print_score_tables(result, tables_console())
        if json_out:
            write_json_atomic(json_out, result)
    except InputError as err:
        fail(str(err))


@app.command()
def batch(
    in_dir: Path = typer.Argument(..., help="Folder of videos, each with its FrankMocap outputs beside it."),
    out: Path = typer.Option(..., "--out", help="Output folder."),
    jobs: int | None = typer.Option(
        None, min=1, help="Clips processed in parallel (local: default 1; ray: default one per CPU of the cluster)."
    ),
    json_out: bool = typer.Option(False, "--json", help="Also export each clip's forecasts as JSON."),
    force: bool = typer.Option(False, help="Redo clips already made from the same inputs, weights and options."),
    weights: Path | None = typer.Option(None, help="Weights file (default: the shipped weights)."),
    quiet: bool = typer.Option(False, help="No progress bars."),
    estimator: Estimator = ESTIMATOR_OPT,
    engine: str = typer.Option(
        "local",
        help="local: this machine (a pool with --jobs > 1); ray: each clip a Ray task (pip install "
        "vidforecast\\[ray]; inputs and outputs on a filesystem every machine shares).",
    ),
    address: str | None = typer.Option(
        None, help="With --engine ray: the cluster's address (default: RAY_ADDRESS, else a local Ray for the run)."
    ),
    timeout_s: float | None = typer.Option(
        None, help="A clip running longer than this many seconds is stopped and reported (default: no limit)."
    ),
) -> None:
    """Run every video in IN_DIR; a failing clip does not stop the others; exit 0 only if all succeeded."""
    from vidforecast.batch.runner import print_batch_table, run_batch

    try:
        rows = run_batch(
            in_dir,
            out,
            jobs=jobs,
            json_out=json_out,
            force=force,
            weights=weights,
            quiet=quiet,
            console=console,
            estimator=estimator.value,
            engine=engine,
            address=address,
            timeout_s=timeout_s,
        )
    except InputError as err:
        fail(str(err))
    print_batch_table(rows, tables_console())
    if any(r.status == "failed" for r in rows):
        raise typer.Exit(1)


@app.command()
def schema() -> None:
    """Print the JSON Schema of the forecast export."""
    from vidforecast.outputs.export import schema as load_schema

    print(json.dumps(load_schema(), indent=2))


@app.command()
def info() -> None:
    """Version, model configurations, default weights and what this machine can do."""
    from vidforecast.run.info import print_info

    print_info(Console())


def _terminated(signum: int, _frame) -> None:
    """SIGTERM (a job scheduler, ``kill``, a container stopping) ends a run the way Ctrl-C does: the
    exception unwinds every open output, whose temporary file is removed, and the exit code is 128 + 15."""
    raise SystemExit(128 + signum)


def main() -> None:
    signal.signal(signal.SIGTERM, _terminated)
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)
    except OSError as err:  # a full disk, a quota, a file grown past its limit, met mid-write
        where = f"{err.filename}: " if err.filename else ""
        console.print(
            f"[red]error:[/red] {where}writing failed ({err.strerror or err}); the outputs were not written "
            "(their temporary files are removed, files that were there are untouched)",
            highlight=False,
            soft_wrap=True,
        )
        sys.exit(1)


if __name__ == "__main__":
    main()
