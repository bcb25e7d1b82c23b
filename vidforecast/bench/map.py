"""What the top-down map costs ``run``: its real-time factor on the bundled sample with the map and without.

A benchmark, not a test. ``run`` is timed end to end (load, track, forecast, render, encode) on
``samples/walk_turn.mp4`` (960x540, 30 fps, 8.4 s, two people) with ``draw_map`` on and off, in
interleaved pairs (a shared machine drifts by tens of percent within minutes, so the two are
measured side by side), medians over the repeats; and, inside the runs with the map, the time spent
in the map itself (building the inset, drawing it on each frame), per frame. The map's budget: at
most 10% of the real-time factor.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any

import numpy as np
from rich.table import Table

from vidforecast.bench import SAMPLE
from vidforecast.core.errors import InputError

BUDGET = 0.10  # the map may cost at most 10% of the real-time factor


def _sample(video: Path | None) -> Path:
    video = Path(video) if video is not None else SAMPLE
    if not video.is_file():
        raise InputError(video, "does not exist; the map's benchmark runs on the repository's bundled sample")
    return video


@contextmanager
def _timed_map(spent_s: list[float]) -> Iterator[None]:
    """Time the map's part of the runs inside the block (building the inset once per run, drawing it
    on every frame): each run's seconds are appended to ``spent_s``, read off the whole render."""
    from vidforecast.outputs import overlay
    from vidforecast.outputs.topdown_map import MapInset

    build, draw = overlay.map_inset, MapInset.draw
    total = [0.0]

    def timed(fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                total[0] += time.perf_counter() - t0

        return wrapper

    # patched for the block on purpose (the method too, which mypy refuses on principle), restored after it
    overlay.map_inset, MapInset.draw = timed(build), timed(draw)  # type: ignore[method-assign]
    try:
        yield
    finally:
        overlay.map_inset, MapInset.draw = build, draw  # type: ignore[method-assign]
        spent_s.append(total[0])


def bench_map(repeats: int = 3, video: Path | None = None, weights: Path | None = None) -> dict:
    """``run``'s real-time factor on the sample with the map (``draw_map``) and without: ``repeats``
    interleaved pairs after one warm-up run, medians, each run's figure, the ratio of the medians and
    the median of each pair's ratio, the render stage's milliseconds per frame; and the time spent in
    the map's own calls (:func:`_timed_map`) per frame and as a share of the run's wall time."""
    from vidforecast.core.video import probe
    from vidforecast.forecast.weights import DEFAULT_WEIGHTS, load_model
    from vidforecast.run.options import RunOptions
    from vidforecast.run.pipeline import run_clip

    video = _sample(video)
    model = load_model(weights or DEFAULT_WEIGHTS)
    runs: dict[str, list] = {"map": [], "no_map": []}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        modes = {
            "map": RunOptions(out_video=root / "map.mp4", weights=weights, quiet=True),
            "no_map": RunOptions(out_video=root / "no_map.mp4", weights=weights, draw_map=False, quiet=True),
        }
        run_clip(video, modes["map"], model=model)  # warm-up: shaders, caches
        map_s: list[float] = []
        for k in range(max(1, repeats)):
            order = ("map", "no_map") if k % 2 == 0 else ("no_map", "map")  # neither always goes first
            for label in order:
                with _timed_map(map_s) if label == "map" else nullcontext():
                    runs[label].append(run_clip(video, modes[label], model=model))
    n = runs["map"][0].video_s
    frames = probe(video).n_frames
    out: dict = {"video": str(video), "video_s": round(n, 2), "repeats": max(1, repeats)}
    for label, summaries in runs.items():
        out[label] = {
            "realtime_factor": round(float(np.median([s.realtime_factor for s in summaries])), 3),
            "realtime_factor_runs": [round(s.realtime_factor, 3) for s in summaries],
            "render_ms_per_frame": round(float(np.median([s.stage_s["render"] for s in summaries])) * 1000 / frames, 2),
        }
    out["ratio"] = round(out["map"]["realtime_factor"] / out["no_map"]["realtime_factor"], 3)
    # each pair ran back to back, so its own ratio sees one state of a drifting machine
    pairs = [m.realtime_factor / n.realtime_factor for m, n in zip(runs["map"], runs["no_map"])]
    out["pair_ratios"] = [round(r, 3) for r in pairs]
    out["pair_ratio_median"] = round(float(np.median(pairs)), 3)
    out["map_ms_per_frame"] = round(float(np.median(map_s)) * 1000 / frames, 3)
    # the time inside the map's own calls, of the whole run: what leaving it out could save at most
    out["map_share_of_wall"] = round(float(np.median([t / s.wall_s for t, s in zip(map_s, runs["map"])])), 4)
    out["within_budget"] = out["pair_ratio_median"] >= 1.0 - BUDGET
    return out


def map_table(result: dict) -> Table:
    """The benchmark side by side: real-time factor with and without the map, each run, render ms per frame."""
    table = Table(
        title=f"vidforecast run on {Path(result['video']).name} ({result['video_s']} s), with the top-down map "
        f"and without: medians of {result['repeats']} interleaved pairs; ratio {result['ratio']:.3f}, median "
        f"of the pairs' ratios {result['pair_ratio_median']:.3f} (budget: at least {1 - BUDGET:.2f}); in the map "
        f"itself {result['map_ms_per_frame']:.3f} ms/frame, {100 * result['map_share_of_wall']:.1f}% of the run"
    )
    for col in ("mode", "real-time factor", "runs", "render ms/frame"):
        table.add_column(col, justify="right")
    for label, name in (("map", "with the map"), ("no_map", "without (--no-map)")):
        r = result[label]
        runs = " ".join(f"{x:.3f}" for x in r["realtime_factor_runs"])
        table.add_row(name, f"{r['realtime_factor']:.3f}", runs, f"{r['render_ms_per_frame']:.2f}")
    return table
