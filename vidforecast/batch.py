"""``vidforecast batch``: every video of a folder, one summary row each.

This module is the part every engine shares: finding the videos, deciding which are up to date,
the one function that runs a clip (:func:`_one`, in whatever process the engine gives it), the
clean-up after a clip whose process was killed (:func:`sweep`), the progress bar and the table.
The engines hand clips out: ``local`` (:mod:`vidforecast.batch_local`: this process or a pool on
this machine) and ``ray`` (:mod:`vidforecast.batch_ray`: tasks on a Ray cluster).
"""

from __future__ import annotations

import glob
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from vidforecast.batch_record import made_from, record_path, up_to_date, write_record
from vidforecast.errors import InputError, display_path
from vidforecast.inputs.mocap_places import VIDEO_SUFFIXES
from vidforecast.io_utils import claim_outputs, ensure_writable_folder, lock_path, release_output, same_file
from vidforecast.outputs.overlay import require_renderer
from vidforecast.pipeline import RUN_MODEL_SHAPE, RunOptions, default_output, run_clip
from vidforecast.still_gate import DEFAULT_GATE
from vidforecast.wording import count

ENGINES = ("local", "ray")


@dataclass
class BatchRow:
    """One clip's line of the batch table."""

    clip: str
    status: str  # done | skipped | failed
    persons: int = 0
    frames: int = 0
    seconds: float = 0.0
    reason: str = ""


class ClipJob(NamedTuple):
    """One clip to run, as plain values: it crosses to worker processes and Ray workers by pickle."""

    video: str
    out_dir: str
    json_out: bool
    weights: str | None
    estimator: str


def _outputs(video: Path, out_dir: Path, json_out: bool) -> list[Path]:
    """The clip's annotated video, then its JSON when asked: named as ``run`` names them."""
    outs = [default_output(video, out_dir)]
    return outs + [default_output(video, out_dir, ".json")] if json_out else outs


# weights file -> (its size and modification time, the model): a worker runs many clips, one load
_MODELS: dict[str, tuple[tuple[int, int], object]] = {}


def _model(weights: str | None):
    """The forecaster of ``weights``, loaded once per process and again only when the file changes;
    None when the file cannot be read, so that ``run_clip`` says what is wrong with it."""
    from vidforecast.weights import DEFAULT_WEIGHTS, load_model

    path = Path(weights) if weights else DEFAULT_WEIGHTS
    try:
        st = path.stat()
    except OSError:
        return None
    key, stamp = str(path.resolve()), (st.st_size, st.st_mtime_ns)
    if key not in _MODELS or _MODELS[key][0] != stamp:
        _MODELS[key] = (stamp, load_model(path, expect=RUN_MODEL_SHAPE))
    return _MODELS[key][1]


def _one(job: ClipJob) -> BatchRow:
    """Run one clip and record what it was made from: what every engine runs, in this process, a
    pool worker or a Ray worker. A clip that raises is a failed row; an interrupt is not caught."""
    video = Path(job.video)
    outs = _outputs(video, Path(job.out_dir), job.json_out)
    opts = RunOptions(
        out_video=outs[0],
        json_out=outs[1] if job.json_out else None,
        weights=Path(job.weights) if job.weights else None,
        quiet=True,  # the batch's bar over clips stands in for each clip's bars
        estimator=job.estimator,
    )
    try:
        options = _options(job.json_out, job.estimator)
        before = made_from(video, opts.weights, options)  # None: the run estimates them
        s = run_clip(video, opts, Console(stderr=True, quiet=True), model=_model(job.weights))
        fingerprint = made_from(video, opts.weights, options)
        # inputs changed during the run: no record, so that the next batch makes the clip again
        if fingerprint is not None and before in (None, fingerprint):
            write_record(outs, fingerprint)
    except InputError as err:
        return BatchRow(video.name, "failed", reason=str(err))
    except Exception as err:  # one broken clip must not stop the batch; say what happened
        return BatchRow(video.name, "failed", reason=f"{type(err).__name__}: {err}")
    finally:  # a worker lives on to the next clip: a failed clip's locks (and lock files) go now, not at its exit
        for out in outs:
            release_output(out)
    return BatchRow(video.name, "done", s.persons, s.frames_forecast, round(s.wall_s, 1), "; ".join(s.notes))


def sweep(job: ClipJob, wait_s: float = 10.0, estimates: bool = True) -> None:
    """What a clip leaves when its process is killed (it cannot unwind), removed: the temporary files
    beside each output (``.<name>.*``, as :mod:`vidforecast.io_utils` names them), their lock files
    and (``estimates``) a half-built estimate folder. Each output's lock is taken first, waiting up to
    ``wait_s`` for a process still dying, so a file a live run is writing is never touched."""
    outs = _outputs(Path(job.video), Path(job.out_dir), job.json_out)
    for target in [*outs, record_path(outs[0])]:
        if not list(target.parent.glob(f".{glob.escape(target.name)}.*")) or not _claim_within(target, wait_s):
            continue
        try:
            for tmp in target.parent.glob(f".{glob.escape(target.name)}.*"):
                if tmp.name != lock_path(target).name:
                    tmp.unlink(missing_ok=True)
        finally:
            release_output(target)  # and its lock file
    if estimates and job.estimator != "frankmocap":  # built beside <video dir>/<stem>/mocap, or in the cache
        from vidforecast.inputs.mocap_places import mocap_dir_candidates, user_mocap_cache

        for target in (mocap_dir_candidates(Path(job.video))[0], user_mocap_cache(Path(job.video))):
            for partial in target.parent.glob(f".{glob.escape(target.name)}.partial-*"):
                shutil.rmtree(partial, ignore_errors=True)


def _claim_within(target: Path, wait_s: float) -> bool:
    """Take ``target``'s lock, retrying while a killed process's lock is being released."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            claim_outputs([target])
            return True
        except InputError:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.1)


def _options(json_out: bool, estimator: str) -> dict:
    """The options that change a clip's outputs, as its record keeps them (with the package's
    version, which changes when what ``run`` makes of the same inputs does)."""
    return {"json": bool(json_out), "estimator": estimator, "hold_still": DEFAULT_GATE.as_dict()}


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


class BatchProgress:
    """The bar over a batch's clips. The engine starts it with where the clips run (the cluster's
    size: its first line) and reports each clip's row as it comes back."""

    def __init__(self, console: Console, quiet: bool, todo: int, skipped: int):
        self.console, self.quiet, self.todo, self.skipped = console, quiet, todo, skipped
        self.rows: list[BatchRow] = []
        self._bar: Progress | None = None

    def start(self, where: str) -> None:
        if self.quiet:
            return
        up = f" ({self.skipped} up to date)" if self.skipped else ""
        self.console.print(f"batch: {count(self.todo, 'clip')} to run{up} on {where}", highlight=False, soft_wrap=True)
        columns = (TextColumn("clips"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
        self._bar = Progress(*columns, TextColumn("{task.description}"), console=self.console)
        self._bar.add_task("", total=self.todo)
        self._bar.start()

    def done(self, row: BatchRow) -> None:
        self.rows.append(row)
        if self._bar is not None:
            self._bar.update(self._bar.task_ids[0], advance=1, description=f"{row.clip} {row.status}")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


def _plan(videos: list[Path], out_dir: Path, json_out: bool, force: bool, weights: Path | None, estimator: str):
    """The rows of the clips already up to date, and the jobs of the others."""
    skipped: dict[str, BatchRow] = {}
    todo: list[ClipJob] = []
    for v in videos:
        if not force and up_to_date(
            _outputs(v, out_dir, json_out), made_from(v, weights, _options(json_out, estimator))
        ):
            reason = "made from the same inputs, weights and options (--force redoes it)"
            skipped[v.name] = BatchRow(v.name, "skipped", reason=reason)
        else:
            # absolute: a worker (a Ray worker on another machine) has its own working folder
            weights_at = os.path.abspath(weights) if weights else None
            todo.append(ClipJob(os.path.abspath(v), os.path.abspath(out_dir), json_out, weights_at, estimator))
            # an earlier run's worker killed mid-clip may have left temporaries (a half-built estimate folder
            # is removed by the next estimate of that video, which can tell a live builder's apart)
            sweep(todo[-1], wait_s=0.0, estimates=False)
    return skipped, todo


def run_batch(
    in_dir: Path,
    out_dir: Path,
    jobs: int | None = None,
    json_out: bool = False,
    force: bool = False,
    weights: Path | None = None,
    quiet: bool = False,
    console: Console | None = None,
    estimator: str = "auto",
    engine: str = "local",
    address: str | None = None,
    timeout_s: float | None = None,
) -> list[BatchRow]:
    """One row per video of ``in_dir``, in name order; clips whose outputs were made from the same
    inputs, weights and options (:mod:`vidforecast.batch_record`) are skipped unless ``force``, and a
    failing clip (one that raises, whose process is killed, or that runs over ``timeout_s``) is a row,
    not the end of the batch. ``jobs``: clips at once (local: default 1; ray: default one per CPU of
    the cluster, and the CPUs of a local Ray started for the run)."""
    in_dir, out_dir = Path(in_dir), Path(out_dir)
    _check_settings(jobs, engine, timeout_s)
    videos = _videos(in_dir, out_dir)
    require_renderer("batch draws every clip's video; `vidforecast run --no-video` forecasts without drawing")
    _check_out_dir(out_dir, default_output(videos[0], out_dir))
    rows, todo = _plan(videos, out_dir, json_out, force, weights, estimator)
    if todo:
        if engine == "ray":
            from vidforecast.batch_ray import run_ray as run_engine
        else:
            from vidforecast.batch_local import run_local as run_engine
        progress = BatchProgress(console or Console(stderr=True), quiet, len(todo), len(rows))
        try:
            run_engine(todo, progress, jobs=jobs, address=address, timeout_s=timeout_s)
        finally:
            progress.close()
        rows.update({r.clip: r for r in progress.rows})
    return [rows[v.name] for v in videos]


def print_batch_table(rows: list[BatchRow], console: Console) -> None:
    """The rows as one table, the status coloured so failures stand out."""
    table = Table(title="batch")
    for col in ("clip", "persons", "frames", "seconds", "status", "reason"):
        table.add_column(col, justify="right" if col in ("persons", "frames", "seconds") else "left")
    for r in rows:
        colour = {"done": "green", "skipped": "cyan", "failed": "red"}[r.status]
        table.add_row(
            display_path(r.clip),
            str(r.persons),
            str(r.frames),
            f"{r.seconds:.1f}",
            f"[{colour}]{r.status}[/{colour}]",
            r.reason,
        )
    console.print(table)
