"""One clip of a batch, as every engine runs it: the job and its row, the one function that runs it
(:func:`run_job`, in whatever process the engine gives it), the model each worker loads once, the
clean-up after a clip whose process was killed (:func:`sweep`) and the bar over the clips."""

from __future__ import annotations

import glob
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from vidforecast.batch.record import made_from, record_path, write_record
from vidforecast.core.errors import InputError
from vidforecast.core.files import claim_outputs, lock_path, release_output
from vidforecast.core.wording import count
from vidforecast.forecast.still_gate import DEFAULT_GATE
from vidforecast.run.inputs import RUN_MODEL_SHAPE
from vidforecast.run.options import RunOptions, default_output
from vidforecast.run.pipeline import run_clip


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
    settings: tuple[tuple[str, object], ...] = ()  # the other run options (run.options.clip_settings)


def clip_outputs(video: Path, out_dir: Path, json_out: bool) -> list[Path]:
    """The clip's annotated video, then its JSON when asked: named as ``run`` names them."""
    outs = [default_output(video, out_dir)]
    return outs + [default_output(video, out_dir, ".json")] if json_out else outs


# weights file -> (its size and modification time, the model): a worker runs many clips, one load
_MODELS: dict[str, tuple[tuple[int, int], object]] = {}


def cached_model(weights: str | None):
    """The forecaster of ``weights``, loaded once per process and again only when the file changes;
    None when the file cannot be read, so that ``run_clip`` says what is wrong with it."""
    from vidforecast.forecast.weights import DEFAULT_WEIGHTS, load_model

    path = Path(weights) if weights else DEFAULT_WEIGHTS
    try:
        st = path.stat()
    except OSError:
        return None
    key, stamp = str(path.resolve()), (st.st_size, st.st_mtime_ns)
    if key not in _MODELS or _MODELS[key][0] != stamp:
        _MODELS[key] = (stamp, load_model(path, expect=RUN_MODEL_SHAPE))
    return _MODELS[key][1]


def run_job(job: ClipJob) -> BatchRow:
    """Run one clip and record what it was made from: what every engine runs, in this process, a
    pool worker or a Ray worker. A clip that raises is a failed row; an interrupt is not caught."""
    video = Path(job.video)
    outs = clip_outputs(video, Path(job.out_dir), job.json_out)
    settings: dict[str, Any] = dict(job.settings)  # the RunOptions fields batch gives every clip
    opts = RunOptions(
        **settings,
        out_video=outs[0],
        json_out=outs[1] if job.json_out else None,
        weights=Path(job.weights) if job.weights else None,
        quiet=True,  # the batch's bar over clips stands in for each clip's bars
        estimator=job.estimator,
    )
    try:
        options = record_options(job)
        before = made_from(video, opts.weights, options)  # None: the run estimates them
        s = run_clip(video, opts, Console(stderr=True, quiet=True), model=cached_model(job.weights))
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
    beside each output (``.<name>.*``, as :mod:`vidforecast.core.files` names them), their lock files
    and (``estimates``) a half-built estimate folder. Each output's lock is taken first, waiting up to
    ``wait_s`` for a process still dying, so a file a live run is writing is never touched."""
    outs = clip_outputs(Path(job.video), Path(job.out_dir), job.json_out)
    for target in [*outs, record_path(outs[0])]:
        if not list(target.parent.glob(f".{glob.escape(target.name)}.*")) or not _claim_within(target, wait_s):
            continue
        try:
            for tmp in target.parent.glob(f".{glob.escape(target.name)}.*"):
                if tmp.name != lock_path(target).name:
                    tmp.unlink(missing_ok=True)
        finally:
            release_output(target)  # and its lock file
    if estimates and job.estimator != "frankmocap":  # a clip's estimate is built in the user cache
        from vidforecast.inputs.mocap_places import user_mocap_cache

        target = user_mocap_cache(Path(job.video))
        for partial in target.parent.glob(f".{glob.escape(target.name)}.partial-*"):
            try:
                claim_outputs([partial])  # a live estimate of the same content elsewhere holds its lock
            except InputError:
                continue
            try:
                shutil.rmtree(partial, ignore_errors=True)
            finally:
                release_output(partial)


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


def record_options(job: ClipJob) -> dict:
    """The options that change a clip's outputs, as its record keeps them (with the package's
    version, which changes when what ``run`` makes of the same inputs does): every run option the
    batch gave, the still gate as its thresholds."""
    settings = {k: list(v) if isinstance(v, tuple) else v for k, v in job.settings}
    gate = DEFAULT_GATE.as_dict() if settings.pop("hold_still", True) else None
    return {"json": bool(job.json_out), "estimator": job.estimator, "hold_still": gate, **settings}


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
