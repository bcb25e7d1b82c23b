"""How fast ``batch`` gets through a folder on each engine: clips per minute of ``--engine local
--jobs N`` and of ``--engine ray`` on a local Ray of N CPUs, on the same copies of the sample.

Each run is the command a user types, in a fresh process, timed from start to exit: the Ray
engine's whole cost (starting Ray, its workers' imports, shutting it down) is in its number. The
runs of the two engines alternate (local first in one round, Ray first in the next), so a machine
that gets busier or quieter meanwhile weighs on both; the numbers are medians.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rich.table import Table

from vidforecast.bench import SAMPLE

ENGINE_ARGS = {"local": ["--engine", "local"], "ray": ["--engine", "ray"]}
_CLI = "import sys; from vidforecast.cli.app import main; sys.argv[0] = 'vidforecast'; main()"


def _copies(folder: Path, sample: Path, n: int) -> None:
    """``n`` copies of the sample video, each with its FrankMocap folder where batch finds it (``<stem>/mocap``)."""
    mocap = sample.parent / sample.stem / "mocap"
    for i in range(n):
        name = f"clip{i + 1}"
        shutil.copy(sample, folder / f"{name}{sample.suffix}")
        shutil.copytree(mocap, folder / name / "mocap")


def _timed_batch(in_dir: Path, out: Path, engine: str, jobs: int) -> float:
    """Wall seconds of one ``vidforecast batch`` run; RuntimeError unless every clip was done."""
    cmd = [sys.executable, "-c", _CLI, "batch", str(in_dir), "--out", str(out), "--jobs", str(jobs), "--quiet"]
    start = time.perf_counter()
    run = subprocess.run(cmd + ENGINE_ARGS[engine], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if run.returncode != 0:
        raise RuntimeError(f"batch --engine {engine} failed (exit {run.returncode}): {run.stdout}{run.stderr}")
    return wall


def bench_batch_engines(clips: int = 6, cpus: int = 2, rounds: int = 3, sample: Path = SAMPLE) -> dict:
    """Clips per minute of ``batch`` on ``clips`` copies of ``sample``: ``--engine local --jobs cpus``
    beside ``--engine ray --jobs cpus`` (a local Ray of ``cpus`` CPUs), ``rounds`` runs of each,
    interleaved; medians, and Ray's as a fraction of local's."""
    try:
        import ray
    except ImportError:
        return {"skipped": "Ray is not installed (pip install vidforecast[ray])"}
    walls: dict[str, list[float]] = {"local": [], "ray": []}
    with tempfile.TemporaryDirectory(prefix="vidforecast-bench-batch-") as tmp:
        in_dir = Path(tmp) / "in"
        in_dir.mkdir()
        _copies(in_dir, Path(sample), clips)
        for r in range(rounds):
            for engine in ("local", "ray") if r % 2 == 0 else ("ray", "local"):
                out = Path(tmp) / f"out-{engine}-{r}"  # a new folder: no clip is up to date
                walls[engine].append(_timed_batch(in_dir, out, engine, cpus))
                shutil.rmtree(out)
    result: dict[str, Any] = {
        "clips": clips,
        "cpus": cpus,
        "rounds": rounds,
        "sample": str(sample),
        "ray_version": ray.__version__,
    }
    result["machine_cpus"] = os.cpu_count()
    for engine, w in walls.items():
        result[engine] = {
            "wall_s": [round(x, 2) for x in w],
            "clips_per_min": round(60 * clips / statistics.median(w), 2),
        }
    result["ray_over_local"] = round(result["ray"]["clips_per_min"] / result["local"]["clips_per_min"], 3)
    # each round's two runs are minutes apart at most: their ratio is the least touched by a machine
    # whose load changes from round to round
    result["ray_over_local_by_round"] = [round(lo / ra, 3) for lo, ra in zip(walls["local"], walls["ray"])]
    return result


def batch_engines_table(result: dict) -> Table:
    """The two engines side by side: clips per minute (median), each run's seconds, Ray's ratio."""
    if "skipped" in result:
        table = Table(title="batch engines: skipped")
        table.add_column("reason")
        table.add_row(result["skipped"])
        return table
    table = Table(
        title=f"vidforecast batch on {result['clips']} copies of the sample, {result['cpus']} at a time: medians "
        f"of {result['rounds']} interleaved runs each, start to exit (Ray {result['ray_version']}); "
        f"ray / local = {result['ray_over_local']:.2f} (by round: "
        f"{' '.join(f'{x:.2f}' for x in result['ray_over_local_by_round'])})"
    )
    for col in ("engine", "clips per minute", "runs (s)"):
        table.add_column(col, justify="right")
    for engine, label in (
        ("local", f"local --jobs {result['cpus']}"),
        ("ray", f"ray, local Ray of {result['cpus']} CPUs"),
    ):
        r = result[engine]
        table.add_row(label, f"{r['clips_per_min']:.2f}", " ".join(f"{x:.1f}" for x in r["wall_s"]))
    return table
