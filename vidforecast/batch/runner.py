"""``vidforecast batch``: every video of a folder, one summary row each.

This module finds the videos, decides which are up to date and prints the table; what runs one
clip is in :mod:`vidforecast.batch.jobs`. The engines hand clips out: ``local``
(:mod:`vidforecast.batch.local_engine`: this process or a pool on this machine) and ``ray``
(:mod:`vidforecast.batch.ray_engine`: tasks on a Ray cluster).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

from rich.console import Console
from rich.table import Table

from vidforecast.batch import ENGINES
from vidforecast.batch.jobs import BatchProgress, BatchRow, ClipJob, clip_outputs, record_options, sweep
from vidforecast.batch.record import made_from, up_to_date
from vidforecast.core.errors import InputError, display_path
from vidforecast.core.files import ensure_writable_folder, same_file
from vidforecast.inputs.mocap_places import VIDEO_SUFFIXES
from vidforecast.outputs.overlay import require_renderer
from vidforecast.run.options import RunOptions, check_options, clip_settings, default_output


def _videos(in_dir: Path, out_dir: Path) -> list[Path]:
    """The videos of ``in_dir`` in name order, hidden files left out. When ``out_dir`` is ``in_dir``, files
    named like outputs (``*_forecast.mp4``) are an earlier batch's outputs, not inputs, and are left out;
    so is ``<stem>_forecast.mp4`` beside ``<stem>``'s video, which ``run`` wrote there."""
    if not in_dir.is_dir():
        raise InputError(in_dir, "is not a folder")
    outputs_here = same_file(in_dir, out_dir)
    tail = default_output(Path("x")).name.removeprefix("x")  # "_forecast.mp4"
    # hidden files are no clips: macOS's "._a.mp4" resource forks, a killed run's temporary files
    found = [p for p in in_dir.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES and not p.name.startswith(".")]
    stems = {p.stem for p in found}
    videos = sorted(
        p
        for p in found
        if p.is_file()
        # run's output beside its video (a_forecast.mp4 beside a.mp4) is no clip either
        and not (p.name.endswith(tail) and (outputs_here or p.name.removesuffix(tail) in stems))
    )
    if not videos:
        raise InputError(in_dir, f"holds no videos ({', '.join(VIDEO_SUFFIXES)})")
    by_output: dict[str, Path] = {}
    for v in videos:
        name = default_output(v, out_dir).name
        if name in by_output:
            raise InputError(
                in_dir, f"holds {by_output[name].name} and {v.name}, which would both write {name}; rename one"
            )
        by_output[name] = v
    return videos


def _check_out_dir(out_dir: Path, first_output: Path) -> None:
    """``--out`` is a folder (made if absent) that can be written."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(out_dir, "is a file, not a folder; batch --out names the folder the outputs go into")
    ensure_writable_folder(first_output)


def _check_settings(jobs: int | None, engine: str, timeout_s: float | None) -> None:
    if jobs is not None and jobs < 1:
        raise InputError(None, f"--jobs must be at least 1 (got {jobs})")
    if engine not in ENGINES:
        raise InputError(None, f"--engine must be one of {', '.join(ENGINES)} (got {engine!r})")
    if timeout_s is not None and not (math.isfinite(timeout_s) and timeout_s > 0):
        raise InputError(None, f"--timeout-s must be a finite number of seconds above 0 (got {timeout_s})")


def _plan(videos: list[Path], out_dir: Path, json_out: bool, force: bool, opts: RunOptions):
    """The rows of the clips already up to date, and the jobs of the others."""
    skipped: dict[str, BatchRow] = {}
    todo: list[ClipJob] = []
    # absolute: a worker (a Ray worker on another machine) has its own working folder
    weights_at = os.path.abspath(opts.weights) if opts.weights else None
    settings = tuple((k, v) for k, v in clip_settings(opts).items() if k not in ("weights", "estimator", "quiet"))
    for v in videos:
        job = ClipJob(os.path.abspath(v), os.path.abspath(out_dir), json_out, weights_at, opts.estimator, settings)
        if not force and up_to_date(
            clip_outputs(v, out_dir, json_out), made_from(v, opts.weights, record_options(job))
        ):
            reason = "made from the same inputs, weights and options (--force redoes it)"
            skipped[v.name] = BatchRow(v.name, "skipped", reason=reason)
        else:
            todo.append(job)
            # an earlier run's worker killed mid-clip may have left temporaries (a half-built estimate folder
            # is removed by the next estimate of that video, which can tell a live builder's apart)
            sweep(job, wait_s=0.0, estimates=False)
    return skipped, todo


def run_batch(
    in_dir: Path,
    out_dir: Path,
    opts: RunOptions | None = None,
    jobs: int | None = None,
    json_out: bool = False,
    force: bool = False,
    console: Console | None = None,
    engine: str = "local",
    address: str | None = None,
    timeout_s: float | None = None,
) -> list[BatchRow]:
    """One row per video of ``in_dir``, in name order, each clip run with ``opts`` (its outputs named
    after it); clips whose outputs were made from the same inputs, weights and options
    (:mod:`vidforecast.batch.record`) are skipped unless ``force``, and a failing clip (one that raises,
    whose process is killed, or that runs over ``timeout_s``) is a row, not the end of the batch.
    ``jobs``: clips at once (local: default 1; ray: default one per CPU of the cluster, and the CPUs of
    a local Ray started for the run)."""
    in_dir, out_dir, opts = Path(in_dir), Path(out_dir), opts or RunOptions()
    _check_settings(jobs, engine, timeout_s)
    check_options(opts)
    videos = _videos(in_dir, out_dir)
    require_renderer("batch draws every clip's video; `vidforecast run --no-video` forecasts without drawing")
    _check_out_dir(out_dir, default_output(videos[0], out_dir))
    rows, todo = _plan(videos, out_dir, json_out, force, opts)
    if todo:
        run_engine: Callable[..., None]
        if engine == "ray":
            from vidforecast.batch.ray_engine import run_ray as run_engine
        else:
            from vidforecast.batch.local_engine import run_local as run_engine
        progress = BatchProgress(console or Console(stderr=True), opts.quiet, len(todo), len(rows))
        try:
            run_engine(todo, progress, jobs=jobs, address=address, timeout_s=timeout_s)
        finally:
            progress.close()
        rows.update({r.clip: r for r in progress.rows})
    return [rows[v.name] for v in videos]


def print_batch_table(rows: list[BatchRow], console: Console) -> None:
    """The rows as one table, the status coloured so failures stand out."""
    table = Table(title="batch")
    for col in ("clip", "people", "frames forecast", "seconds", "status", "reason"):
        table.add_column(col, justify="right" if col in ("people", "frames forecast", "seconds") else "left")
    for r in rows:
        colour = {"done": "green", "skipped": "cyan", "failed": "red"}[r.status]
        ran = r.status == "done"  # a skipped or failed clip has no counts of this batch's to show
        table.add_row(
            display_path(r.clip),
            str(r.persons) if ran else "-",
            str(r.frames) if ran else "-",
            f"{r.seconds:.1f}" if ran else "-",
            f"[{colour}]{r.status}[/{colour}]",
            r.reason,
        )
    console.print(table)
