"""``vidforecast batch``: every video of a folder, one summary row each."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console
from rich.table import Table

from vidforecast.batch_record import made_from, up_to_date, write_record
from vidforecast.errors import InputError
from vidforecast.io_utils import ensure_writable_folder, same_file
from vidforecast.outputs.overlay import require_renderer
from vidforecast.pipeline import RunOptions, default_output, run_clip

VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v")


@dataclass
class BatchRow:
    """One clip's line of the batch table."""

    clip: str
    status: str  # done | skipped | failed
    persons: int = 0
    frames: int = 0
    seconds: float = 0.0
    reason: str = ""


def _outputs(video: Path, out_dir: Path, json_out: bool) -> list[Path]:
    """The clip's annotated video, then its JSON when asked: named as ``run`` names them."""
    outs = [default_output(video, out_dir)]
    return outs + [default_output(video, out_dir, ".json")] if json_out else outs


def _one(args: tuple[str, str, bool, str | None, bool, str]) -> BatchRow:
    """Run one clip (in a worker process when ``--jobs`` > 1): plain arguments, so they pickle."""
    video, out_dir, json_out, weights, quiet, estimator = args
    outs = _outputs(Path(video), Path(out_dir), json_out)
    opts = RunOptions(
        out_video=outs[0],
        json_out=outs[1] if json_out else None,
        weights=Path(weights) if weights else None,
        quiet=quiet,
        estimator=estimator,
    )
    try:
        s = run_clip(Path(video), opts, Console(stderr=True, quiet=quiet))
        fingerprint = made_from(Path(video), opts.weights, _options(json_out, estimator))
        if fingerprint is not None:
            write_record(outs, fingerprint)
    except InputError as err:
        return BatchRow(Path(video).name, "failed", reason=str(err))
    except Exception as err:  # one broken clip must not stop the batch; say what happened
        return BatchRow(Path(video).name, "failed", reason=f"{type(err).__name__}: {err}")
    return BatchRow(Path(video).name, "done", s.persons, s.frames_forecast, round(s.wall_s, 1), "; ".join(s.notes))


def _options(json_out: bool, estimator: str) -> dict:
    """The options that change a clip's outputs, as its record keeps them."""
    return {"json": bool(json_out), "estimator": estimator}


def _videos(in_dir: Path, out_dir: Path) -> list[Path]:
    """The videos of ``in_dir`` in name order. When ``out_dir`` is ``in_dir``, files named like
    outputs (``*_forecast.mp4``) are an earlier batch's outputs, not inputs, and are left out."""
    if not in_dir.is_dir():
        raise InputError(in_dir, "is not a folder")
    outputs_here = same_file(in_dir, out_dir)
    tail = default_output(Path("x")).name.removeprefix("x")  # "_forecast.mp4"
    videos = sorted(
        p
        for p in in_dir.iterdir()
        if p.suffix.lower() in VIDEO_SUFFIXES and p.is_file() and not (outputs_here and p.name.endswith(tail))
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


def run_batch(
    in_dir: Path,
    out_dir: Path,
    jobs: int = 1,
    json_out: bool = False,
    force: bool = False,
    weights: Path | None = None,
    quiet: bool = False,
    console: Console | None = None,
    estimator: str = "auto",
) -> list[BatchRow]:
    """One row per video of ``in_dir``, in name order; clips whose outputs were made from the same
    inputs, weights and options (:mod:`vidforecast.batch_record`) are skipped unless ``force``, and a
    failing clip is a row, not the end of the batch."""
    in_dir, out_dir = Path(in_dir), Path(out_dir)
    if jobs < 1:
        raise InputError(None, f"--jobs must be at least 1 (got {jobs})")
    videos = _videos(in_dir, out_dir)
    require_renderer("batch draws every clip's video; `vidforecast run --no-video` forecasts without drawing")
    _check_out_dir(out_dir, default_output(videos[0], out_dir))
    rows: dict[str, BatchRow] = {}
    todo = []
    for v in videos:
        outs = _outputs(v, out_dir, json_out)
        if not force and up_to_date(outs, made_from(v, weights, _options(json_out, estimator))):
            rows[v.name] = BatchRow(
                v.name, "skipped", reason="made from the same inputs, weights and options (--force redoes it)"
            )
        else:
            todo.append(
                (str(v), str(out_dir), json_out, str(weights) if weights else None, quiet or jobs > 1, estimator)
            )
    if jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(jobs) as pool:
            for row in pool.map(_one, todo):
                rows[row.clip] = row
    else:
        for job in todo:
            row = _one(job)
            rows[row.clip] = row
    return [rows[v.name] for v in videos]


def print_batch_table(rows: list[BatchRow], console: Console) -> None:
    """The rows as one table, the status coloured so failures stand out."""
    table = Table(title="batch")
    for col in ("clip", "persons", "frames", "seconds", "status", "reason"):
        table.add_column(col, justify="right" if col in ("persons", "frames", "seconds") else "left")
    for r in rows:
        colour = {"done": "green", "skipped": "cyan", "failed": "red"}[r.status]
        table.add_row(
            r.clip, str(r.persons), str(r.frames), f"{r.seconds:.1f}", f"[{colour}]{r.status}[/{colour}]", r.reason
        )
    console.print(table)
