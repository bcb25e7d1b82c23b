"""The model and data commands: ``data check|build|show``, ``train``, ``evaluate``, ``bench``, ``results``.

Registered on the main app by :func:`register`; like every command, each one's work lives in its module
and is imported when the command runs.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path

import typer

from vidforecast.cli.common import console, fail, tables_console, write_json_atomic
from vidforecast.core.errors import InputError

data_app = typer.Typer(no_args_is_help=True, help="Motion data: check, convert to the training cache, look at it.")


def _convert(
    data_dir: Path, json_out: Path | None, limit: int, workers: int, cache_dir: Path | None, write: bool
) -> None:
    from vidforecast.core.files import check_output_file, ensure_writable_folder
    from vidforecast.datasets.check import run_check

    try:
        if json_out:  # refused before the work, not after the table
            check_output_file(json_out, "--json")
            ensure_writable_folder(json_out)
        reports = run_check(
            data_dir, limit=limit, workers=workers or None, console=console, cache_dir=cache_dir, write=write
        )
    except InputError as err:
        fail(str(err))
    if json_out:
        write_json_atomic(json_out, {"datasets": [r.as_json() for r in reports]})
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
        fail(str(err))
    console.print(f"wrote {out}")


class TrainModel(StrEnum):
    """``train --config``: the keys of ``vidforecast.forecast.model.CONFIGS``, listed rather than imported so
    that the command line starts without torch (tests/training/test_training_run.py checks that they agree)."""

    PAPER = "paper"
    SMALL = "small"
    TINY = "tiny"
    SIMLPE = "simlpe"


class TrainTask(StrEnum):
    """``train --task``: the keys of ``vidforecast.training.train.TASK_PARAMS`` (checked by the same test)."""

    SMPL = "smpl"
    H36M_EXPMAP = "h36m-expmap"


DATASETS_OPT = typer.Option(
    "h36m,bandai_namco,cmu_expmap,cmu_asfamc", help="Cached data sets to train on (their train splits)."
)
EXTEND_TO_OPT = typer.Option(
    None,
    help="With --resume: go on to this many steps in all "
    "(the schedule re-spans them; a warm restart if the run had finished).",
)
TASK_OPT = typer.Option(
    TrainTask.SMPL, help="smpl (SMPL pose + translation, P = 75) or h36m-expmap (Human3.6M's raw 99 values)."
)
SHARE_OPT = typer.Option(
    [],
    help="NAME=FRACTION: draw this share of each batch from one data set (repeatable); the rest in proportion to size.",
)
NOISE_OPT = typer.Option(
    0.5,
    min=0.0,
    max=1.0,
    help="Share of the windows made to look like a monocular estimator's output through an unlevel camera "
    "(tilt, per-joint bias and jitter, depth noise; 0: off).",
)
SPEED_OPT = typer.Option(
    "1,1",
    help="LO,HI: play each SMPL window at a rate drawn log-uniformly from [LO, HI] (e.g. 0.8,1.25; 1,1: off).",
)
CONTINUOUS_OPT = typer.Option(
    False, help="The 2CH-TR reads exp-maps without their 2 pi jumps (norm <= pi, then continuous in time)."
)
VIEW_OPT = typer.Option(
    0.0,
    min=0.0,
    max=1.0,
    help="Share of the SMPL windows whose poses are re-solved through the CPU estimator's joint map "
    "(straight wrists, its chest and neck), input and target alike (0: off).",
)
STILL_OPT = typer.Option(
    0.2, min=0.0, max=1.0, help="Share of the windows frozen on one frame: people standing still (0: off)."
)


def train(
    config: TrainModel = typer.Option(TrainModel.SMALL, help="Model configuration (see `vidforecast info`)."),
    steps: int = typer.Option(20000, help="Optimizer steps (an upper bound when --minutes is given)."),
    minutes: float | None = typer.Option(None, help="Fit the number of steps to this time budget."),
    batch: int = typer.Option(256, help="Windows per step."),
    lr: float = typer.Option(1e-3, help="Peak learning rate (warm-up, then cosine decay)."),
    seed: int = typer.Option(0, help="Random seed (data sampling, occlusions, initialisation)."),
    cache_dir: Path | None = typer.Option(None, help="The retargeted cache (`vidforecast data build`)."),
    datasets: str = DATASETS_OPT,
    out: Path = typer.Option(Path("runs/2chtr_smpl_trans.safetensors"), help="Where the trained weights go."),
    checkpoint: Path = typer.Option(Path("runs/train_checkpoint.pt"), help="Periodic checkpoint for --resume."),
    resume: bool = typer.Option(False, help="Continue from --checkpoint."),
    extend_to: int | None = EXTEND_TO_OPT,
    quiet: bool = typer.Option(False, help="No progress bar."),
    task: TrainTask = TASK_OPT,
    h36m: Path | None = typer.Option(None, help="Human3.6M folder (S1 ... S9) for --task h36m-expmap."),
    share: list[str] = SHARE_OPT,
    mirror: bool = typer.Option(True, help="Mirror half of the training windows left <-> right."),
    init: Path | None = typer.Option(None, help="Fine-tune these weights instead of starting afresh."),
    estimator_noise: float = NOISE_OPT,
    still: float = STILL_OPT,
    continuous_expmap: bool = CONTINUOUS_OPT,
    speed: str = SPEED_OPT,
    estimator_view: float = VIEW_OPT,
) -> None:
    """Train the 2CH-TR on the retargeted cache or on Human3.6M exp-maps (CUDA when present, else all CPU cores)."""
    from vidforecast.training.augment import EstimatorNoise
    from vidforecast.training.run import TrainRun, parse_shares, run_training
    from vidforecast.training.train import TrainConfig

    try:
        recipe = TrainConfig(
            model=config.value,
            task=task.value,
            steps=steps,
            batch=batch,
            lr=lr,
            seed=seed,
            mirror=mirror,
            shares=parse_shares(share),
            noise=EstimatorNoise(share=estimator_noise, still_share=still),
            continuous_expmap=continuous_expmap,
            speed=_speed_range(speed),
            estimator_view=estimator_view,
        )
        where = TrainRun(
            cache_dir=cache_dir,
            datasets=tuple(d for d in datasets.split(",") if d),
            out=out,
            checkpoint=checkpoint,
            resume=resume,
            minutes=minutes,
            extend_to=extend_to,
            h36m_dir=h36m,
            quiet=quiet,
            init=init,
        )
        run_training(recipe, where, console)
    except InputError as err:
        fail(str(err))


def _speed_range(text: str) -> tuple[float, float]:
    """``--speed LO,HI`` -> (lo, hi); one sentence for text that is not two numbers."""
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(None, f"--speed '{text}' is not LO,HI (two numbers, e.g. 0.8,1.25)") from None
    return lo, hi


class EvalProtocol(StrEnum):
    """``evaluate --protocol``: "smpl" and the keys of ``vidforecast.evaluation.protocols.PROTOCOLS``, listed
    rather than imported so that the command line starts without loading the evaluation (or numpy and torch);
    tests/evaluation/test_evaluate.py checks that they agree."""

    SMPL = "smpl"
    H36M_EULER = "h36m-euler"
    H36M_3D = "h36m-3d"


def evaluate(
    weights: Path | None = typer.Option(
        None, help="Weights file (default: the shipped weights of the protocol's model)."
    ),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the tables as JSON here."),
    cache_dir: Path | None = typer.Option(
        None, help="The retargeted cache holding the held-out *_test.npz splits (smpl protocol)."
    ),
    update_card: bool = typer.Option(False, help="Write the tables into the weights' model card."),
    protocol: EvalProtocol = typer.Option(
        EvalProtocol.SMPL, help="smpl (held-out SMPL + translation splits), h36m-euler or h36m-3d."
    ),
    data: Path | None = typer.Option(None, help="Human3.6M subject folder for the h36m protocols (e.g. .../h36m/S11)."),
    peer: Path | None = typer.Option(
        None, help="Weights of a peer forecaster scored beside them (default: the shipped siMLPe of the protocol)."
    ),
    with_peer: bool = typer.Option(True, "--with-peer/--no-peer", help="Score the peer forecaster too."),
) -> None:
    """Measure the forecaster's errors on held-out motion capture, beside the baselines.

    2CH-TR and the siMLPe peer, clean and occluded; or the Human3.6M benchmark protocols on one subject."""
    from vidforecast.forecast.weights import DEFAULT_WEIGHTS, H36M_WEIGHTS, PEER_H36M_WEIGHTS, PEER_WEIGHTS

    smpl = protocol is EvalProtocol.SMPL
    if not smpl and data is None:
        fail(f"--protocol {protocol.value} needs --data SUBJECT_DIR (a folder of <action>_<1,2>.txt files)")
    path = weights or (DEFAULT_WEIGHTS if smpl else H36M_WEIGHTS)
    peer_path = (peer or (PEER_WEIGHTS if smpl else PEER_H36M_WEIGHTS)) if with_peer else None
    try:
        models, notes = _evaluated_models([(path, weights is not None), (peer_path, peer is not None)], smpl=smpl)
        if smpl:
            from vidforecast.evaluation.evaluate import evaluate as run_eval
            from vidforecast.evaluation.report import print_tables

            if not models:
                raise InputError(path, "is missing: the smpl protocol needs SMPL + translation weights")
            result = run_eval(models[0], cache_dir, peers=models[1:])
            print_tables(result, tables_console())
        else:
            assert data is not None  # checked above: the h36m protocols need --data
            result = _evaluate_h36m(protocol.value, data, models)
    except InputError as err:
        fail(str(err))
    for note in notes:
        console.print(f"[yellow]note[/yellow] {note}", soft_wrap=True)
    if json_out:
        write_json_atomic(json_out, result)
    if update_card:
        from vidforecast.forecast.weights import update_card as set_card_entry

        key = "evaluation" if protocol is EvalProtocol.SMPL else f"evaluation_{protocol.value}"
        set_card_entry(path, key, result)


def _evaluate_h36m(protocol: str, data: Path, models: list) -> dict:
    """A Human3.6M protocol's tables (printed) for the models beside zero-velocity and the line."""
    from vidforecast.evaluation import protocols as h36m
    from vidforecast.evaluation.evaluate import named_models

    forecasters = {name: h36m.model_forecaster(m) for name, m in named_models(models).items()}
    baselines = {
        "zero-velocity": h36m.zero_velocity_forecaster,
        "least-squares-line": h36m.least_squares_line_forecaster,
    }
    result = h36m.evaluate_protocol(protocol, data, {**forecasters, **baselines})
    h36m.print_table(result, tables_console())
    return result


def _evaluated_models(paths: list[tuple[Path | None, bool]], smpl: bool) -> tuple[list, list[str]]:
    """The model and its peer (each a path and whether the user named it), loaded for the protocol's
    window shape; a shipped file not there yet is left out with a note, printed after the tables (a
    file the user named must exist)."""
    from vidforecast.evaluation.protocols import H36M_SHAPE
    from vidforecast.forecast.weights import load_model

    expect = None if smpl else H36M_SHAPE
    models: list = []
    notes: list[str] = []
    for p, named in paths:
        if p is None:
            continue
        if not p.exists() and not named:
            notes.append(f"{p} is not there yet: left out of the tables")
            continue
        models.append(load_model(p, expect=expect or (models[0].config if models else None)))
    return models, notes


def bench(
    json_out: Path | None = typer.Option(None, "--json", help="Also write the figures as JSON here."),
    repeats: int = typer.Option(300, help="Timed forecasts per measurement."),
    pipeline: bool = typer.Option(True, help="Also time `run` on a generated 720p, 30 fps clip with two people."),
    weights: Path | None = typer.Option(None, help="Weights for the pipeline timing (default: the shipped weights)."),
    update_card: bool = typer.Option(False, help="Write the figures into the weights' model card."),
    estimator: bool = typer.Option(True, help="Also time `estimate` on a generated 720p, 30 fps clip of one person."),
    stream: bool = typer.Option(True, help="Also time the stream engine per frame, 1, 2 and 4 people, one thread."),
    live: bool = typer.Option(True, help="Also time `stream --live` per frame on the sample: read, estimate, push."),
    draw_map: bool = typer.Option(
        True, "--map/--no-map", help="Also time `run` on the sample with the map and without."
    ),
    batch_engines: bool = typer.Option(
        True, help="Also time `batch` on 6 copies of the sample, --engine local --jobs 2 and ray (if installed)."
    ),
    long_clip: bool = typer.Option(True, help="Also measure `run`'s peak memory and time on 1- and 2-minute clips."),
) -> None:
    """Time the model configurations, the run, the pose estimator, the stream engine and batch.

    Latency (batch 1, one thread and all threads) and batch-256 throughput of every configuration,
    the real-time factor of `run` with and without rendering, and of the CPU pose estimator; the stream
    engine's cost per frame, alone and with each frame estimated (`stream --live`); the map's cost; the
    batch engines; `run`'s memory on long clips."""
    from vidforecast.bench.suite import bench_all, bench_sections, print_bench_tables

    result = bench_all(repeats)
    print_bench_tables(result, tables_console())  # the configurations first: the pipeline timing takes a minute more
    wanted = {"pipeline": pipeline, "estimator": estimator, "stream": stream, "live": live, "map": draw_map}
    wanted |= {"batch_engines": batch_engines, "long_clip": long_clip}
    for name, (measure, table) in bench_sections(weights).items():
        if not wanted[name]:
            continue
        try:
            section = measure()
        except InputError as err:
            fail(str(err))
        if section is not None:
            result[name] = section
            tables_console().print(table(section))
    if json_out:
        write_json_atomic(json_out, result)
    if update_card:
        from vidforecast.forecast.weights import DEFAULT_WEIGHTS
        from vidforecast.forecast.weights import update_card as set_card_entry

        set_card_entry(weights or DEFAULT_WEIGHTS, "benchmark", result)


def results(
    out: list[Path] | None = typer.Option(
        None, "--out", help="Page to fill (repeatable; default: docs/results.md, docs/performance.md, README.md)."
    ),
    weights_dir: Path | None = typer.Option(None, help="Folder of the model cards (default: the shipped weights)."),
) -> None:
    """Write the docs' results tables from the model cards (inside their <!-- results:NAME --> markers)."""
    from vidforecast.evaluation.results import DEFAULT_PAGES, write_results
    from vidforecast.forecast.weights import WEIGHTS_DIR

    try:
        pages = write_results(list(out or DEFAULT_PAGES), weights_dir or WEIGHTS_DIR)
    except InputError as err:
        fail(str(err))
    for page, changed in pages:
        console.print(f"{page}: {'updated' if changed else 'unchanged'}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add these commands to ``app``."""
    app.add_typer(data_app, name="data")
    app.command()(train)
    app.command()(evaluate)
    app.command()(bench)
    app.command()(results)
