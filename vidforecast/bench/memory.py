"""``vidforecast bench``'s long-clip figures: ``run``'s peak memory and time as a clip grows.

The clips are the bundled sample's detections looped (a new pair of people every 8.4 s, two at a
time, as in a long recording) under a plain grey video of the same size and rate, 1 and 2 minutes
long; each ``run --no-video --json`` is a fresh process that reports its own peak resident memory.
The growth per minute is what tells whether a 10-minute clip fits: it is the part of the memory
that the forecasts take (their arrays, float32, about 28 KB each; the JSON is written entry by
entry and holds none of them).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from rich.table import Table

from vidforecast.bench import SAMPLE

_RUN = (
    "import json, resource, sys\n"
    "from vidforecast.cli.app import main\n"
    "sys.argv[0] = 'vidforecast'\n"
    "try:\n    main()\n"
    "finally:\n"
    "    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024\n"
    "    print(json.dumps({'peak_rss_mb': peak}), file=sys.stderr)\n"
)


def long_clip(folder: Path, minutes: float, sample: Path = SAMPLE) -> Path:
    """A ``minutes``-long grey video in ``folder`` with the sample's detections looped beside it."""
    cap = cv2.VideoCapture(str(sample))
    fps, width, height = cap.get(cv2.CAP_PROP_FPS), int(cap.get(3)), int(cap.get(4))
    cap.release()
    n = int(round(minutes * 60 * fps))
    video = folder / f"long_{minutes:g}min.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"mp4v"), fps, (width, height))
    grey = np.full((height, width, 3), 96, np.uint8)
    for _ in range(n):
        writer.write(grey)
    writer.release()
    files = sorted((sample.parent / sample.stem / "mocap").glob("*_prediction_result.pkl"))
    period = int(files[-1].name[:5]) + 1
    mocap = folder / video.stem / "mocap"
    mocap.mkdir(parents=True)
    for loop in range(n // period + 1):
        for f in files:
            frame = loop * period + int(f.name[:5])
            if frame < n:
                shutil.copyfile(f, mocap / f"{frame:05d}_prediction_result.pkl")
    return video


def _run(video: Path, out_json: Path) -> dict:
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", _RUN, "run", str(video), "--no-video", "--json", str(out_json), "--quiet"],
        capture_output=True,
        text=True,
        check=True,
    )
    peak = json.loads(done.stderr.strip().splitlines()[-1])["peak_rss_mb"]
    forecasts = sum(len(p["forecasts"]) for p in json.loads(out_json.read_text())["persons"])
    return {"wall_s": round(time.perf_counter() - t0, 1), "peak_rss_mb": round(peak, 1), "forecasts": forecasts}


def bench_long_clip(minutes: tuple[float, ...] = (1.0, 2.0)) -> dict:
    """Peak memory, wall time and forecasts of ``run --no-video --json`` per clip length; MB per minute."""
    with tempfile.TemporaryDirectory(prefix="vidforecast-long-") as tmp:
        runs = {f"{m:g}": _run(long_clip(Path(tmp), m), Path(tmp) / f"{m:g}.json") for m in minutes}
    first, last = runs[f"{minutes[0]:g}"], runs[f"{minutes[-1]:g}"]
    per_min = (last["peak_rss_mb"] - first["peak_rss_mb"]) / (minutes[-1] - minutes[0])
    return {
        "runs": runs,
        "mb_per_minute": round(per_min, 1),
        "ten_minutes_mb": round(last["peak_rss_mb"] + per_min * (10 - minutes[-1]), 0),
    }


def long_clip_table(result: dict) -> Table:
    table = Table(title="run --no-video --json on long clips (the sample's two people, looped)")
    for col in ("minutes", "forecasts", "wall s", "peak memory MB"):
        table.add_column(col, justify="right")
    for m, r in result["runs"].items():
        table.add_row(m, str(r["forecasts"]), f"{r['wall_s']:.1f}", f"{r['peak_rss_mb']:.0f}")
    table.caption = (
        f"{result['mb_per_minute']:.0f} MB more per minute: 10 minutes about {result['ten_minutes_mb']:.0f} MB"
    )
    return table
