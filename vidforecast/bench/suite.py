"""``vidforecast bench``: forecast latency and throughput of each configuration on this CPU.

A benchmark, not a test: medians and 90th percentiles of repeated timings, all configurations
measured in one run so they can be compared side by side.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from rich.console import Console
from rich.table import Table
from torch import Tensor

from vidforecast.forecast.model import (
    CONFIGS,
    DEFAULT_CONFIG,
    ModelConfig,
    TwoChannelTransformer,
    build_model,
    count_parameters,
)


def _times_ms(fn, repeats: int, warmup: int = 20) -> np.ndarray:
    for _ in range(warmup):
        fn()
    out = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        out[i] = (time.perf_counter() - t0) * 1000
    return out


def bench_model(config_name: str, repeats: int = 300) -> dict:
    """Batch-1 latency on one thread and on all threads; forecasts per second at batch 256."""
    model = build_model(CONFIGS[config_name]).eval()
    c = model.config
    x1 = torch.randn(1, c.n_frames, c.n_params) * 0.3
    x256 = torch.randn(256, c.n_frames, c.n_params) * 0.3
    result: dict = {"params": count_parameters(model), "latency_ms": {}}
    threads_before = torch.get_num_threads()
    try:
        with torch.inference_mode():
            for label, threads in (("batch1_threads1", 1), ("batch1_all_threads", os.cpu_count() or 1)):
                torch.set_num_threads(threads)
                t = _times_ms(lambda: model(x1), repeats)
                result["latency_ms"][label] = {
                    "median": round(float(np.median(t)), 3),
                    "p90": round(float(np.percentile(t, 90)), 3),
                }
            torch.set_num_threads(os.cpu_count() or 1)
            t = _times_ms(lambda: model(x256), max(10, repeats // 20), warmup=3)
            result["batch256_forecasts_per_s"] = round(256 / (float(np.median(t)) / 1000), 1)
    finally:
        torch.set_num_threads(threads_before)
    return result


def _stats(ms: list[float]) -> dict:
    return {"median": round(float(np.median(ms)), 3), "p90": round(float(np.percentile(ms, 90)), 3)}


def _timed_transformer(config_name: str) -> TwoChannelTransformer:
    """The 2CH-TR of ``config_name``, in eval mode, its decoders random (they start at zero: X_hat == X)."""
    config = CONFIGS[config_name]
    if not isinstance(config, ModelConfig):
        raise ValueError(f"the backends' benchmark times a 2CH-TR; {config_name!r} is another architecture")
    torch.manual_seed(0)
    model = TwoChannelTransformer(config).eval()
    for channel in (model.temporal_channel, model.spatial_channel):
        torch.nn.init.normal_(channel.decoder.weight, std=0.05)
    return model


def bench_backends(config_name: str = DEFAULT_CONFIG, repeats: int = 300, rounds: int = 5) -> dict:
    """The same forecaster in torch and in ONNX Runtime, side by side in one run: the whole step on
    world-frame motion (:func:`~vidforecast.forecast.predict.world_step`: canonical frame, model, back; what
    an SMPL model's ONNX file holds), batch-1 latency on one thread and batch-256 throughput on all
    threads, in ``rounds`` interleaved rounds (a shared machine drifts within minutes), medians over
    all calls; torch's model alone beside them; and the largest difference of their outputs."""
    import tempfile
    from pathlib import Path

    from vidforecast.forecast.onnx_model import OnnxForecaster, export_onnx, require
    from vidforecast.forecast.predict import world_step

    ort = require("onnxruntime")
    model = _timed_transformer(config_name)
    c, n_all = model.config, os.cpu_count() or 1
    x1, x256 = torch.randn(1, c.n_observed, c.n_params) * 0.3, torch.randn(256, c.n_observed, c.n_params) * 0.3
    padded = torch.randn(1, c.n_frames, c.n_params) * 0.3
    threads_before = torch.get_num_threads()
    with tempfile.TemporaryDirectory() as tmp:
        path = export_onnx(model, Path(tmp) / "model.onnx", {})
        engines: dict[str, Callable[[Tensor], Tensor]] = {
            "torch": lambda x: world_step(model, x),
            "onnxruntime": OnnxForecaster(path, threads=1).world_forecast,
        }
        wide: dict[str, Callable[[Tensor], Tensor]] = {
            "torch": engines["torch"],
            "onnxruntime": OnnxForecaster(path, threads=n_all).world_forecast,
        }
    lat: dict[str, list] = {k: [] for k in [*engines, "torch_model_alone"]}
    big: dict[str, list] = {k: [] for k in engines}
    per_round = max(1, repeats // max(1, rounds))
    try:
        with torch.inference_mode():
            for r in range(max(1, rounds)):
                for name in sorted(engines, reverse=bool(r % 2)):  # alternate which goes first
                    torch.set_num_threads(1)
                    lat[name] += list(_times_ms(lambda f=engines[name]: f(x1), per_round, warmup=5))
                    torch.set_num_threads(n_all)
                    big[name] += list(_times_ms(lambda f=wide[name]: f(x256), 2, warmup=1))
                torch.set_num_threads(1)
                lat["torch_model_alone"] += list(_times_ms(lambda: model(padded), per_round, warmup=5))
            diff = float((engines["onnxruntime"](x256) - engines["torch"](x256)).abs().max())
    finally:
        torch.set_num_threads(threads_before)
    return {
        "config": config_name,
        "onnxruntime": ort.__version__,
        "rounds": max(1, rounds),
        "calls": per_round * max(1, rounds),
        "batch1_threads1_ms": {name: _stats(t) for name, t in lat.items()},
        "batch256_all_threads_forecasts_per_s": {
            name: round(256 / (float(np.median(t)) / 1000), 1) for name, t in big.items()
        },
        "max_abs_diff": float(f"{diff:.3g}"),
    }


def bench_all(repeats: int = 300) -> dict:
    """``{"default": NAME, "configs": {NAME: {...}}, "backends": {...}}`` for every configuration, and
    torch beside ONNX Runtime on the default one (``{"skipped": why}`` without onnxruntime)."""
    from vidforecast.core.errors import InputError

    result: dict[str, Any] = {
        "default": DEFAULT_CONFIG,
        "threads_all": os.cpu_count(),
        "torch": torch.__version__,
        "configs": {name: bench_model(name, repeats) for name in CONFIGS},
    }
    try:
        result["backends"] = bench_backends(DEFAULT_CONFIG, repeats)
    except InputError as err:
        result["backends"] = {"skipped": str(err)}
    return result


def bench_pipeline(seconds: float = 4.0, weights=None, repeats: int = 3) -> dict:
    """Real-time factor of ``run`` on a generated 1280x720, 30 fps clip with two people, with and
    without rendering, and each stage's milliseconds per video frame: medians of ``repeats``
    runs of each mode, interleaved (shared machines drift by tens of percent within minutes)."""
    import tempfile
    from pathlib import Path

    from vidforecast.forecast.weights import DEFAULT_WEIGHTS, load_model
    from vidforecast.run.options import RunOptions
    from vidforecast.run.pipeline import run_clip
    from vidforecast.synthetic import generated_walk, make_clip

    n = int(seconds * 30)
    model = load_model(weights or DEFAULT_WEIGHTS)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        people = [
            generated_walk(n, 30.0, start_xz=(-2.0, -5.0)),
            generated_walk(n, 30.0, speed_m_s=1.0, start_xz=(2.0, -6.5), heading_rad=-np.pi / 2),
        ]
        make_clip(
            root / "bench.mp4",
            root / "bench" / "mocap",
            people,
            fps=30.0,
            size=(1280, 720),
            seed=1,
            ground_truth=None,
            label=None,
        )
        modes = {
            "with_video": RunOptions(out_video=root / "out.mp4", weights=weights, quiet=True),
            "no_video": RunOptions(weights=weights, quiet=True),
        }
        run_clip(root / "bench.mp4", modes["with_video"], model=model)  # warm-up: shader compilation, caches
        runs: dict[str, list] = {label: [] for label in modes}
        for _ in range(max(1, repeats)):
            for label, opts in modes.items():
                runs[label].append(run_clip(root / "bench.mp4", opts, model=model))
    out: dict = {
        "clip": {"width": 1280, "height": 720, "fps": 30.0, "frames": n, "persons": 2},
        "repeats": max(1, repeats),
    }

    def med(xs) -> float:
        return float(np.median(xs))

    for label, summaries in runs.items():
        out[label] = {
            "realtime_factor": round(med([s.realtime_factor for s in summaries]), 2),
            "realtime_factor_runs": [round(s.realtime_factor, 2) for s in summaries],
            "wall_s": round(med([s.wall_s for s in summaries]), 2),
            "ms_per_frame": {
                k: round(med([s.stage_s[k] for s in summaries]) * 1000 / n, 2) for k in summaries[0].stage_s
            },
        }
    return out


def bench_estimator(seconds: float = 10.0, repeats: int = 3, redetect_every_s: float | None = None) -> dict:
    """Milliseconds per frame of ``vidforecast estimate`` (BlazePose on the CPU) on a generated
    1280x720, 30 fps clip of one person: the median of ``repeats`` runs and each run's figure."""
    import tempfile
    from pathlib import Path

    from vidforecast.inputs.blazepose import EstimatorConfig
    from vidforecast.inputs.estimate import estimate_video
    from vidforecast.synthetic import generated_walk, make_clip

    n = int(seconds * 30)
    config = EstimatorConfig() if redetect_every_s is None else EstimatorConfig(redetect_every_s=redetect_every_s)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        # slow enough to stay in view for the whole clip: a tracked person in every frame
        person = [generated_walk(n, 30.0, speed_m_s=0.3, start_xz=(-1.5, -5.0))]
        make_clip(root / "one.mp4", root / "unused", person, fps=30.0, size=(1280, 720), seed=2, ground_truth=None)
        runs = [estimate_video(root / "one.mp4", root / f"mocap{k}", config) for k in range(max(1, repeats))]
    ms = [s.ms_per_frame for s in runs]
    return {
        "clip": {"width": 1280, "height": 720, "fps": 30.0, "frames": n, "persons": 1},
        "redetect_every_s": config.redetect_every_s,
        "ms_per_frame": round(float(np.median(ms)), 2),
        "ms_per_frame_runs": [round(x, 2) for x in ms],
        "realtime_factor": round(1000.0 / 30.0 / float(np.median(ms)), 2),
        "frames_with_person": [s.frames_with_people for s in runs],
    }


def _configs_table(result: dict) -> Table:
    """One row per configuration: size, batch-1 latency on one and on all threads, batch-256 throughput."""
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
    return table


def _backends_table(b: dict, torch_version: str) -> Table:
    """torch and ONNX Runtime on one configuration, measured in the same run."""
    table = Table(
        title=f"2CH-TR {b['config']}'s whole step (canonical frame, model, back) in torch and in ONNX Runtime, "
        f"measured in one run ({b['rounds']} interleaved rounds, {b['calls']} batch-1 calls each; largest output "
        f"difference {b['max_abs_diff']:.1e})"
    )
    for col in ("backend", "batch 1, 1 thread: median ms", "p90 ms", "batch 256, all threads: forecasts/s"):
        table.add_column(col, justify="right")
    rows = [("torch", f"torch {torch_version}"), ("onnxruntime", f"ONNX Runtime {b['onnxruntime']}")]
    if "torch_model_alone" in b["batch1_threads1_ms"]:
        rows.append(("torch_model_alone", f"torch {torch_version}, the model alone"))
    for name, label in rows:
        lat = b["batch1_threads1_ms"][name]
        fps = b["batch256_all_threads_forecasts_per_s"].get(name)
        table.add_row(label, f"{lat['median']:.3f}", f"{lat['p90']:.3f}", "" if fps is None else f"{fps:,.0f}")
    return table


def _pipeline_table(p: dict) -> Table:
    """One row per mode (with and without video): real-time factor and each stage's ms per frame."""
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
    return table


def print_bench_tables(result: dict, console: Console) -> None:
    """The tables of what ``result`` holds: the configurations and the backends (from :func:`bench_all`), the
    pipeline (its ``"pipeline"`` entry, from :func:`bench_pipeline`). Any may be absent, so the
    configurations' table can be shown before the slower pipeline timing starts."""
    if "configs" in result:
        console.print(_configs_table(result))
    if "skipped" in result.get("backends", {}):
        console.print(f"torch beside ONNX Runtime: skipped ({result['backends']['skipped']})", highlight=False)
    elif "backends" in result:
        console.print(_backends_table(result["backends"], result.get("torch", torch.__version__)))
    if "pipeline" in result:
        console.print(_pipeline_table(result["pipeline"]))
    if "estimator" in result:
        console.print(_estimator_table(result["estimator"]))


def _estimator_table(e: dict) -> Table:
    c = e["clip"]
    table = Table(
        title=f"vidforecast estimate on a generated {c['width']}x{c['height']}, {c['fps']:g} fps clip, 1 person"
    )
    for col in ("ms per frame (median)", "runs", "real-time factor", "redetect every s"):
        table.add_column(col, justify="right")
    runs = " ".join(f"{x:.1f}" for x in e["ms_per_frame_runs"])
    table.add_row(f"{e['ms_per_frame']:.1f}", runs, f"{e['realtime_factor']:.2f}", f"{e['redetect_every_s']:g}")
    return table


def bench_sections(weights=None) -> dict:
    """The slower parts of ``bench`` after the configurations: name -> (measure, its table). A measure
    returns None where it cannot run here (no estimator models, no Ray)."""
    from vidforecast.bench.batch import batch_engines_table, bench_batch_engines
    from vidforecast.bench.map import bench_map, map_table
    from vidforecast.bench.memory import bench_long_clip, long_clip_table
    from vidforecast.bench.stream import bench_live, bench_stream, live_table, stream_table
    from vidforecast.inputs.blazepose import estimator_problem

    def batch_engines():
        import importlib.util

        return bench_batch_engines() if importlib.util.find_spec("ray") else None

    return {
        "pipeline": (lambda: bench_pipeline(weights=weights), _pipeline_table),
        "estimator": (lambda: bench_estimator() if estimator_problem() is None else None, _estimator_table),
        "stream": (lambda: bench_stream(weights=weights), stream_table),
        "live": (lambda: bench_live(weights) if estimator_problem() is None else None, live_table),
        "map": (lambda: bench_map(weights=weights), map_table),
        "batch_engines": (batch_engines, batch_engines_table),
        "long_clip": (bench_long_clip, long_clip_table),
    }
