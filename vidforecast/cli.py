"""The ``vidforecast`` command line: a thin layer over the stages; each command's work lives in its module."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from vidforecast.errors import InputError

app = typer.Typer(add_completion=False, no_args_is_help=True, help=__doc__)
data_app = typer.Typer(no_args_is_help=True, help="Motion data: check, convert to the training cache, look at it.")
app.add_typer(data_app, name="data")
console = Console(stderr=True)


def _tables() -> Console:
    """Console for result tables: full width even when the output is a file or a pipe."""
    return Console() if sys.stdout.isatty() else Console(width=160)


def _fail(message: str) -> None:
    console.print(f"[red]error:[/red] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(1)


def _write_json_atomic(path: Path, doc: dict) -> None:
    from vidforecast.io_utils import write_text_atomic

    write_text_atomic(path, json.dumps(doc, indent=2) + "\n")


def _convert(
    data_dir: Path, json_out: Path | None, limit: int, workers: int, cache_dir: Path | None, write: bool
) -> None:
    from vidforecast.datasets.check import run_check

    try:
        reports = run_check(
            data_dir, limit=limit, workers=workers or None, console=console, cache_dir=cache_dir, write=write
        )
    except InputError as err:
        _fail(str(err))
    if json_out:
        _write_json_atomic(json_out, {"datasets": [r.as_json() for r in reports]})
    if any(r.failed for r in reports):
        raise typer.Exit(1)


DATA_DIR_ARG = typer.Argument(..., help="The shared data folder, or one data set's folder (e.g. .../h36m).")
JSON_OPT = typer.Option(None, "--json", help="Also write the table as JSON here.")
WORKERS_OPT = typer.Option(0, help="Worker processes (0: all CPU cores).")


@data_app.command("check")
def data_check(
    data_dir: Path = DATA_DIR_ARG,
    json_out: Path | None = JSON_OPT,
    limit: int = typer.Option(0, help="Use at most this many files per data set (0: all)."),
    workers: int = WORKERS_OPT,
) -> None:
    """Retarget every data set found in DATA_DIR to SMPL and report its size and retargeting error."""
    _convert(data_dir, json_out, limit, workers, None, write=False)


@data_app.command("build")
def data_build(
    data_dir: Path = DATA_DIR_ARG,
    cache_dir: Path | None = typer.Option(
        None, help="Where the cache goes (default $VIDFORECAST_CACHE or ~/.cache/vidforecast/retargeted)."
    ),
    json_out: Path | None = JSON_OPT,
    workers: int = WORKERS_OPT,
) -> None:
    """Convert every data set in DATA_DIR into the 25 fps SMPL training cache (one .npz per split)."""
    _convert(data_dir, json_out, 0, workers, cache_dir, write=True)


@data_app.command("show")
def data_show(
    motion_file: Path = typer.Argument(
        ..., help="A motion file (BVH, H3.6M/CMU exp-map text, AMC, AMASS npz; .xz too)."
    ),
    out: Path = typer.Option(Path("retarget.png"), "--out", help="PNG strip to write."),
    frames: int = typer.Option(6, help="How many frames to show."),
) -> None:
    """Draw the source skeleton beside its SMPL retargeting, a few frames side by side, as a PNG."""
    from vidforecast.datasets.preview import render_retarget_strip

    try:
        render_retarget_strip(motion_file, out, n_frames=frames)
    except InputError as err:
        _fail(str(err))
    console.print(f"wrote {out}")


@app.command()
def train(
    config: str = typer.Option("small", help="Model configuration (see `vidforecast info`)."),
    steps: int = typer.Option(20000, help="Optimizer steps (an upper bound when --minutes is given)."),
    minutes: float | None = typer.Option(None, help="Fit the number of steps to this time budget."),
    batch: int = typer.Option(256, help="Windows per step."),
    lr: float = typer.Option(1e-3, help="Peak learning rate (warm-up, then cosine decay)."),
    seed: int = typer.Option(0, help="Random seed (data sampling, occlusions, initialisation)."),
    cache_dir: Path | None = typer.Option(None, help="The retargeted cache (`vidforecast data build`)."),
    datasets: str = typer.Option(
        "h36m,bandai_namco,cmu_expmap,cmu_asfamc", help="Cached data sets to train on (their train splits)."
    ),
    out: Path = typer.Option(Path("runs/2chtr_smpl_trans.safetensors"), help="Where the trained weights go."),
    checkpoint: Path = typer.Option(Path("runs/train_checkpoint.pt"), help="Periodic checkpoint for --resume."),
    resume: bool = typer.Option(False, help="Continue from --checkpoint."),
    extend_to: int | None = typer.Option(
        None,
        help="With --resume: go on to this many steps in all (the schedule re-spans them; a warm restart if the run had finished).",
    ),
    quiet: bool = typer.Option(False, help="No progress bar."),
    task: str = typer.Option(
        "smpl", help="smpl (SMPL pose + translation, P = 75) or h36m-expmap (Human3.6M's raw 99 values)."
    ),
    h36m: Path | None = typer.Option(None, help="Human3.6M folder (S1 ... S9) for --task h36m-expmap."),
    share: list[str] = typer.Option(
        [],
        help="NAME=FRACTION: draw this share of each batch from one data set (repeatable); the rest in proportion to size.",
    ),
    mirror: bool = typer.Option(True, help="Mirror half of the training windows left <-> right."),
) -> None:
    """Train the 2CH-TR on the retargeted cache or on Human3.6M exp-maps (CUDA when present, else all CPU cores)."""
    from vidforecast.training.run import run_training

    shares = {}
    for item in share:
        name, _, value = item.partition("=")
        try:
            shares[name] = float(value)
        except ValueError:
            _fail(f"--share '{item}' is not NAME=FRACTION (e.g. cmu_expmap=0.15)")
    try:
        run_training(
            config=config,
            steps=steps,
            minutes=minutes,
            batch=batch,
            lr=lr,
            seed=seed,
            cache_dir=cache_dir,
            datasets=[d for d in datasets.split(",") if d],
            out=out,
            checkpoint=checkpoint,
            resume=resume,
            console=console,
            quiet=quiet,
            task=task,
            h36m_dir=h36m,
            shares=shares,
            extend_to=extend_to,
            mirror=mirror,
        )
    except InputError as err:
        _fail(str(err))


@app.command()
def evaluate(
    weights: Path | None = typer.Option(
        None, help="Weights file (default: the shipped weights of the protocol's model)."
    ),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the tables as JSON here."),
    cache_dir: Path | None = typer.Option(
        None, help="The retargeted cache holding the held-out *_test.npz splits (smpl protocol)."
    ),
    update_card: bool = typer.Option(False, help="Write the tables into the weights' model card."),
    protocol: str = typer.Option("smpl", help="smpl (held-out SMPL + translation splits), h36m-euler or h36m-3d."),
    data: Path | None = typer.Option(None, help="Human3.6M subject folder for the h36m protocols (e.g. .../h36m/S11)."),
) -> None:
    """Held-out errors of 2CH-TR against zero-velocity (and damped constant velocity), clean and occluded;
    or the Human3.6M benchmark protocols on one subject."""
    from vidforecast.weights import DEFAULT_WEIGHTS, H36M_WEIGHTS, load_model

    if protocol.startswith("h36m"):
        from vidforecast.evaluation import protocols as h36m

        if protocol not in h36m.PROTOCOLS:
            _fail(f"unknown protocol '{protocol}': use smpl, {', '.join(h36m.PROTOCOLS)}")
        if data is None:
            _fail(f"--protocol {protocol} needs --data SUBJECT_DIR (a folder of <action>_<1,2>.txt files)")
        forecasters = {"zero-velocity": h36m.zero_velocity_forecaster}
        path = weights or H36M_WEIGHTS
        try:
            if weights is not None or H36M_WEIGHTS.exists():
                forecasters = {"2CH-TR": h36m.model_forecaster(load_model(path)), **forecasters}
            else:
                console.print(
                    f"[yellow]note[/yellow] {H36M_WEIGHTS} is not there yet: zero-velocity only", soft_wrap=True
                )
            result = h36m.evaluate_protocol(protocol, data, forecasters)
        except InputError as err:
            _fail(str(err))
        h36m.print_table(result, _tables())
    else:
        from vidforecast.evaluation.evaluate import evaluate as run_eval
        from vidforecast.evaluation.report import print_tables

        path = weights or DEFAULT_WEIGHTS
        try:
            result = run_eval(load_model(path), cache_dir)
        except InputError as err:
            _fail(str(err))
        print_tables(result, _tables())
    if json_out:
        _write_json_atomic(json_out, result)
    if update_card:
        from vidforecast.evaluation.report import store_in_card

        store_in_card(path, result, key="evaluation" if protocol == "smpl" else f"evaluation_{protocol}")


@app.command()
def bench(
    json_out: Path | None = typer.Option(None, "--json", help="Also write the figures as JSON here."),
    repeats: int = typer.Option(300, help="Timed forecasts per measurement."),
    pipeline: bool = typer.Option(True, help="Also time `run` on a generated 720p, 30 fps clip with two people."),
    weights: Path | None = typer.Option(None, help="Weights for the pipeline timing (default: the shipped weights)."),
    update_card: bool = typer.Option(False, help="Write the figures into the weights' model card."),
) -> None:
    """Latency (batch 1, one thread and all threads) and batch-256 throughput of every configuration,
    and the real-time factor of `run` with and without rendering."""
    from vidforecast.bench import bench_all, bench_pipeline

    result = bench_all(repeats)
    table = Table(
        title=f"2CH-TR forecast timing on this CPU ({result['threads_all']} threads, torch {result['torch']})"
    )
    for col in (
        "config",
        "params",
        "batch 1, 1 thread: median ms",
        "p90 ms",
        "batch 1, all threads: median ms",
        "p90 ms",
        "batch 256: forecasts/s",
    ):
        table.add_column(col, justify="right")
    for name, r in result["configs"].items():
        l1, la = r["latency_ms"]["batch1_threads1"], r["latency_ms"]["batch1_all_threads"]
        label = name + (" (default)" if name == result["default"] else "")
        table.add_row(
            label,
            f"{r['params']:,}",
            f"{l1['median']:.3f}",
            f"{l1['p90']:.3f}",
            f"{la['median']:.3f}",
            f"{la['p90']:.3f}",
            f"{r['batch256_forecasts_per_s']:,.0f}",
        )
    _tables().print(table)
    if pipeline:
        try:
            result["pipeline"] = p = bench_pipeline(weights=weights)
        except InputError as err:
            _fail(str(err))
        table = Table(
            title=f"vidforecast run on a generated 1280x720, 30 fps clip, 2 people: ms per video frame, "
            f"medians of {p['repeats']} interleaved runs ('render' = decode + draw + composite + encode)"
        )
        stages = list(p["with_video"]["ms_per_frame"])
        for col in ("mode", "real-time factor", "runs", *stages):
            table.add_column(col, justify="right")
        for mode in ("with_video", "no_video"):
            r = p[mode]
            table.add_row(
                mode.replace("_", " "),
                f"{r['realtime_factor']:.2f}",
                " ".join(f"{x:.2f}" for x in r["realtime_factor_runs"]),
                *(f"{r['ms_per_frame'].get(k, 0):.2f}" for k in stages),
            )
        _tables().print(table)
    if json_out:
        _write_json_atomic(json_out, result)
    if update_card:
        from vidforecast.evaluation.report import store_in_card
        from vidforecast.weights import DEFAULT_WEIGHTS

        store_in_card(weights or DEFAULT_WEIGHTS, result, key="benchmark")


@app.command()
def run(
    video: Path = typer.Argument(..., help="The video (any format OpenCV reads)."),
    out: Path | None = typer.Option(None, "--out", help="Annotated video to write (H.264 .mp4)."),
    mocap: Path | None = typer.Option(None, help="FrankMocap output folder (default: searched beside the video)."),
    json_out: Path | None = typer.Option(
        None, "--json", help="Also export the forecasts as JSON (see `vidforecast schema`)."
    ),
    focal: float | None = typer.Option(None, help="Focal length in pixels (default sqrt(W^2 + H^2))."),
    weights: Path | None = typer.Option(None, help="Weights file (default: the shipped weights)."),
    no_video: bool = typer.Option(False, "--no-video", help="Forecast only; write no video."),
    person: list[int] | None = typer.Option(None, "--person", help="Only these track ids (repeatable)."),
    every: int = typer.Option(5, help="Draw every k-th observed and forecast frame."),
    json_every: int = typer.Option(1, help="Keep every k-th forecast in the JSON."),
    ids: bool = typer.Option(True, "--ids/--no-ids", help="Write each person's track id above their head."),
    quiet: bool = typer.Option(False, help="No progress bars."),
) -> None:
    """Forecast the next second of every person in VIDEO from its FrankMocap outputs."""
    from vidforecast.pipeline import RunOptions, run_clip

    if out is None and not no_video:
        out = video.with_name(video.stem + "_forecast.mp4")
    opts = RunOptions(
        out_video=None if no_video else out,
        json_out=json_out,
        mocap_dir=mocap,
        focal_px=focal,
        weights=weights,
        persons=tuple(person) if person else None,
        every=every,
        json_every=json_every,
        quiet=quiet,
        show_ids=ids,
    )
    try:
        s = run_clip(video, opts, console)
    except InputError as err:
        _fail(str(err))
    for note in s.notes:
        console.print(f"[yellow]note[/yellow] {note}", highlight=False, soft_wrap=True)
    wrote = ", ".join(str(p) for p in (opts.out_video, json_out) if p)
    console.print(
        f"{s.persons} persons tracked, {s.frames_forecast} frames forecast, {s.wall_s:.1f} s wall for "
        f"{s.video_s:.1f} s of video (real-time factor {s.realtime_factor:.2f})"
        + (f"; wrote {wrote}" if wrote else ""),
        highlight=False,
        soft_wrap=True,
    )


@app.command()
def batch(
    in_dir: Path = typer.Argument(..., help="Folder of videos, each with its FrankMocap outputs beside it."),
    out: Path = typer.Option(..., "--out", help="Output folder."),
    jobs: int = typer.Option(1, help="Clips processed in parallel."),
    json_out: bool = typer.Option(False, "--json", help="Also export each clip's forecasts as JSON."),
    force: bool = typer.Option(False, help="Redo clips whose outputs are newer than their inputs."),
    weights: Path | None = typer.Option(None, help="Weights file (default: the shipped weights)."),
    quiet: bool = typer.Option(False, help="No progress bars."),
) -> None:
    """Run every video in IN_DIR; a failing clip does not stop the others; exit 0 only if all succeeded."""
    from vidforecast.batch import print_batch_table, run_batch

    try:
        rows = run_batch(
            in_dir, out, jobs=jobs, json_out=json_out, force=force, weights=weights, quiet=quiet, console=console
        )
    except InputError as err:
        _fail(str(err))
    print_batch_table(rows, _tables())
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
    from vidforecast.info import print_info

    print_info(Console())


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)
