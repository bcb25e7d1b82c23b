"""``vidforecast data check`` / ``data build``: convert every data set found, print the table."""

from __future__ import annotations

from functools import partial
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from vidforecast.core.errors import InputError
from vidforecast.datasets.catalog import DATASETS
from vidforecast.datasets.convert import DatasetReport, convert_dataset, default_cache_dir, write_cache


def _subset(files: list[Path], limit: int) -> list[Path]:
    """``limit`` files spread evenly over the sorted list (all when limit is 0)."""
    if not limit or len(files) <= limit:
        return files
    step = len(files) / limit
    return [files[int(i * step)] for i in range(limit)]


def run_check(
    data_dir: Path,
    limit: int = 0,
    workers: int | None = None,
    console: Console | None = None,
    cache_dir: Path | None = None,
    write: bool = False,
) -> list[DatasetReport]:
    """Convert each known data set under ``data_dir``; with ``cache_dir`` also write the cache."""
    console = console or Console(stderr=True)
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise InputError(data_dir, "is not a folder")
    found = [(spec, _subset(spec.files(data_dir), limit)) for spec in DATASETS]
    found = [(spec, files) for spec, files in found if files]
    if not found:
        known = ", ".join(sorted({s.folder for s in DATASETS}))
        raise InputError(data_dir, f"holds none of the known data sets (looked for {known})")
    reports = []
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=True,
    ) as progress:
        for spec, files in found:
            task = progress.add_task(f"{spec.name:>13}", total=len(files))
            results, report = convert_dataset(spec, files, workers, partial(progress.advance, task))
            if (cache_dir is not None or write) and spec.in_cache and results:
                for path in write_cache(spec.name, results, cache_dir or default_cache_dir()):
                    console.print(f"cached {path}", soft_wrap=True)
            reports.append(report)
    console.print(report_table(reports))
    for report in reports:
        for bad in report.failed:
            console.print(f"[yellow]skipped[/yellow] {bad['error']}", highlight=False, soft_wrap=True)
    return reports


def report_table(reports: list[DatasetReport]) -> Table:
    table = Table(title="Retargeting to SMPL (frames and minutes at 25 fps)")
    for col in (
        "data set",
        "clips",
        "frames",
        "minutes",
        "bone angle mean (deg)",
        "bone angle p95 (deg)",
        "foot drift median (cm)",
        "failed",
    ):
        table.add_column(col, justify="left" if col == "data set" else "right")
    fmt = lambda v: "-" if v is None else f"{v:.2f}" if isinstance(v, float) else str(v)  # noqa: E731
    for r in reports:
        table.add_row(
            r.name,
            str(r.clips),
            str(r.frames),
            fmt(r.minutes),
            fmt(r.bone_angle_mean_deg),
            fmt(r.bone_angle_p95_deg),
            fmt(r.foot_drift_cm_median),
            str(len(r.failed)),
        )
    return table
