"""The ``vidforecast`` command line: a thin layer over the stages; each command's work lives in its module."""

from __future__ import annotations

import inspect
import json
import signal
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from typer.core import TyperGroup

from vidforecast.batch import Engine
from vidforecast.cli.common import (
    console,
    fail,
    tables_console,
    write_json_atomic,
)
from vidforecast.cli.export import register as register_export
from vidforecast.cli.model import EvalProtocol, TrainModel, TrainTask, register
from vidforecast.cli.options import with_run_options
from vidforecast.cli.stream import register as register_stream
from vidforecast.cli.tracks import register as register_tracks
from vidforecast.core.errors import InputError
from vidforecast.run.options import BATCH, ESTIMATE, RUN, RunOptions, default_output

# --help's panels, in this order, and each panel's commands in theirs: what a user runs first comes first
PANELS = {
    "Forecast": ("run", "estimate", "batch", "stream"),
    "Score and export": ("score", "score-tracks", "export"),
    "Reference": ("schema", "info"),
    "Models and data": ("data", "train", "evaluate", "bench", "results", "export-model"),
}
ORDER = [name for names in PANELS.values() for name in names]


class CommandsInOrder(TyperGroup):
    """The commands in :data:`ORDER` (typer lists them as they were registered, the model commands first)."""

    def list_commands(self, ctx: Any) -> list[str]:  # typer's own click Context
        names = super().list_commands(ctx)
        return sorted(names, key=lambda n: ORDER.index(n) if n in ORDER else len(ORDER))


app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    cls=CommandsInOrder,
    help="Forecast where each person in a video moves over the next second; score, export and stream the "
    "forecasts, and train and evaluate the forecaster.",
)


register(app)
register_export(app)
register_stream(app)
register_tracks(app)
__all__ = ["EvalProtocol", "TrainModel", "TrainTask", "app", "main"]


@app.command()
@with_run_options(RUN)
def run(
    video: Path = typer.Argument(..., help="The video (any format OpenCV reads)."),
    out: Path | None = typer.Option(None, "--out", help="Annotated video to write (H.264 .mp4)."),
    json_out: Path | None = typer.Option(
        None, "--json", help="Also export the forecasts as JSON (see `vidforecast schema`)."
    ),
    no_video: bool = typer.Option(False, "--no-video", help="Forecast only; write no video."),
    mot: Path | None = typer.Option(
        None, "--mot", help="Also write the tracks as a MOTChallenge file (frame,id,left,top,width,height,conf,...)."
    ),
    *,
    opts: RunOptions,
) -> None:
    """Forecast the next second of every person in VIDEO (from its FrankMocap outputs, or estimated on the CPU)."""
    from vidforecast.run.pipeline import run_clip

    if no_video and json_out is None and mot is None:  # said before the minutes of work that would be thrown away
        fail("--no-video writes no video, so give --json FILE or --mot FILE, or there is nothing to write.")
    if out is None and not no_video:
        out = default_output(video)
    opts = replace(opts, out_video=None if no_video else out, json_out=json_out, mot_out=mot)
    try:
        s = run_clip(video, opts, console)
    except InputError as err:
        fail(str(err))
    for line in s.lines([p for p in (opts.out_video, json_out, mot) if p]):
        console.print(line, highlight=False, soft_wrap=True)


@app.command()
@with_run_options(ESTIMATE)
def estimate(
    video: Path = typer.Argument(..., help="The video (any format OpenCV reads)."),
    out: Path | None = typer.Option(
        None,
        "--out",
        help="Folder for the outputs (default: the user cache, $VIDFORECAST_CACHE/mocap/ or "
        "~/.cache/vidforecast/mocap/, one folder per video content, where `run` looks).",
    ),
    quiet: bool = typer.Option(False, help="No progress bar."),
    *,
    opts: RunOptions,
) -> None:
    """Estimate every person's pose on the CPU (BlazePose) and write FrankMocap-format outputs for `run`."""
    from vidforecast.core.wording import count
    from vidforecast.inputs.blazepose import EstimatorConfig, estimator_problem
    from vidforecast.inputs.estimate import default_estimate_dir, estimate_with_progress

    problem = estimator_problem()
    if problem is not None:
        fail(problem)
    try:
        config = EstimatorConfig(max_people=opts.max_people)
        s = estimate_with_progress(video, out or default_estimate_dir(video), console, quiet, opts.fps, config)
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
    gt: Path | None = typer.Option(
        None,
        "--gt",
        help="Score each forecast pelvis against MOTChallenge ground-truth boxes (gt.txt) instead: where each "
        "person really was.",
    ),
    plot: Path | None = typer.Option(
        None,
        "--plot",
        help="Also draw a PNG: the median error against the horizon, one panel per measure (2D % box, pelvis "
        "3D m, root-relative mm), a line per forecaster.",
    ),
) -> None:
    """Score a run's forecasts against what the same run observed later, or against true boxes (--gt).

    Beside the forecasts of the run's model: zero-velocity, damped constant velocity and the
    least-squares line, on the same windows and targets; no ground truth is needed without --gt. Exit 1,
    with one sentence, when no forecast has a later observation to compare with (a clip too short, or
    its people unseen later).
    """
    from vidforecast.cli.common import check_png_target, write_png
    from vidforecast.evaluation.ground_truth import print_truth_tables, score_against_boxes
    from vidforecast.evaluation.score import nothing_compared, print_score_tables, score_file

    try:
        if gt is not None and (truth is not None or plot is not None):
            raise InputError(None, "--gt scores against ground-truth boxes alone: give it without --truth and --plot")
        if gt is not None:
            result = score_against_boxes(forecasts, gt)
            print_truth_tables(result, tables_console())
            if json_out:
                write_json_atomic(json_out, result)
            return
        if plot is not None:
            check_png_target(plot, "--plot", [(forecasts, "the forecasts file"), (truth, "the --truth file")])
        result = score_file(forecasts, truth)
        if (nothing := nothing_compared(result)) is not None:
            fail(nothing)
        print_score_tables(result, tables_console())
        if json_out:
            write_json_atomic(json_out, result)
        if plot is not None:
            from vidforecast.evaluation.score_plot import score_plot

            write_png(plot, score_plot(result))
            console.print(f"wrote {plot}", highlight=False, soft_wrap=True)
    except InputError as err:
        fail(str(err))


@app.command()
@with_run_options(BATCH)
def batch(
    in_dir: Path = typer.Argument(
        ..., help="Folder of videos (each with FrankMocap outputs beside it, or estimated on the CPU as by `run`)."
    ),
    out: Path = typer.Option(..., "--out", help="Output folder."),
    jobs: int | None = typer.Option(
        None, min=1, help="Clips processed in parallel (local: default 1; ray: default one per CPU of the cluster)."
    ),
    json_out: bool = typer.Option(False, "--json", help="Also export each clip's forecasts as JSON."),
    force: bool = typer.Option(False, help="Redo clips already made from the same inputs, weights and options."),
    engine: Engine = typer.Option(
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
    *,
    opts: RunOptions,
) -> None:
    """Run every video in IN_DIR with the options `run` takes.

    A failing clip does not stop the others; exit 0 only if all succeeded."""
    from vidforecast.batch.runner import print_batch_table, run_batch

    try:
        rows = run_batch(
            in_dir,
            out,
            opts,
            jobs=jobs,
            json_out=json_out,
            force=force,
            console=console,
            engine=engine.value,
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
    """Show the version, the model configurations, the default weights and what this machine can do."""
    from vidforecast.run.info import print_info

    print_info(Console())


def reflowed(doc: str | None) -> str | None:
    """A docstring as --help shows it well: each paragraph one line, so rich wraps it at the terminal's width
    (in rich markup mode typer keeps the docstring's own line breaks, which cut sentences short mid-line)."""
    if doc is None:
        return None
    return "\n\n".join(" ".join(p.split()) for p in inspect.cleandoc(doc).split("\n\n"))


def _tidy_help(typer_app: typer.Typer, panels: bool = True) -> None:
    """Every command's help reflowed and, on the main app, put in its panel of :data:`PANELS`."""
    panel_of = {name: panel for panel, names in PANELS.items() for name in names}
    for info in typer_app.registered_commands:
        callback = info.callback
        name = info.name or (callback.__name__.replace("_", "-") if callback is not None else "")
        info.help = reflowed(info.help or (callback.__doc__ if callback is not None else None))
        if panels:
            info.rich_help_panel = panel_of.get(name)
    for group in typer_app.registered_groups:
        sub = group.typer_instance
        if sub is None:
            continue
        group.help = reflowed(group.help or sub.info.help)
        if panels:
            group.rich_help_panel = panel_of.get(group.name or "")
        _tidy_help(sub, panels=False)


_tidy_help(app)


def _terminated(signum: int, _frame) -> None:
    """SIGTERM (a job scheduler, ``kill``, a container stopping) and SIGHUP (the terminal closed) end a run
    the way Ctrl-C does: the exception unwinds every open output, whose temporary file is removed, and the
    exit code is 128 + the signal's number."""
    raise SystemExit(128 + signum)


# what a failed allocation says outside MemoryError: torch's CPU allocator, a library's mapping, OSMesa
_OUT_OF_MEMORY = ("out of memory", "can't allocate memory", "cannot allocate memory", "failed to map segment")


def _out_of_memory(err: BaseException) -> bool:
    """Whether ``err`` is a failed allocation: MemoryError, torch's OutOfMemoryError or a RuntimeError,
    ImportError or OSError saying so (a loader mapping a library, an allocator)."""
    if isinstance(err, MemoryError) or type(err).__name__ == "OutOfMemoryError":
        return True
    text = str(err).lower()
    return isinstance(err, (RuntimeError, ImportError, OSError)) and any(s in text for s in _OUT_OF_MEMORY)


def main() -> None:
    signal.signal(signal.SIGTERM, _terminated)
    if hasattr(signal, "SIGHUP") and signal.getsignal(signal.SIGHUP) is not signal.SIG_IGN:  # nohup ignores it
        signal.signal(signal.SIGHUP, _terminated)
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)
    except Exception as err:
        if _out_of_memory(err):  # the unwinding has removed the temporary files and freed what they held
            console.print(
                "[red]error:[/red] the run ran out of memory and stopped; nothing was written (temporary files "
                "are removed, files that were there are untouched); free memory, or try a shorter or smaller video",
                highlight=False,
                soft_wrap=True,
            )
            sys.exit(1)
        if not isinstance(err, OSError):
            raise
        # a full disk, a quota, a file grown past its limit, met mid-write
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
