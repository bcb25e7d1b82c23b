"""``vidforecast bench``'s stream figures: the causal engine's cost per frame, one thread, estimation excluded.

:func:`bench_live` times ``stream --live`` on the sample, each frame read, estimated and pushed.

One frame's cost is a :meth:`~vidforecast.stream.engine.ForecastStream.push`: its detections in, every
person's forecast out (tracking, causal depth, the 25 fps grid, one model call for all, back to the
camera, the checks), JSON entries made. The people are the bundled sample's longest track, copied
side by side across the frame (each copy its own person to the tracker), so 1, 2 and 4 people move
alike; the torch and ONNX Runtime backends run on the same frames, interleaved, medians reported.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from rich.table import Table

from vidforecast.bench import SAMPLE
from vidforecast.core.video import probe, read_frames
from vidforecast.forecast.model import ForecastBackend
from vidforecast.inputs.frankmocap import Detection, load_mocap
from vidforecast.stream.engine import ForecastStream
from vidforecast.tracking.tracker import track


def _shifted(det: Detection, dx_px: float) -> Detection:
    """The detection moved sideways by ``dx_px`` in the image (box, crop and joints alike)."""
    shift = np.array([dx_px, 0.0])
    joints = None if det.joints_img is None else det.joints_img + np.r_[shift, 0.0]
    return replace(
        det,
        bbox_xywh=det.bbox_xywh + np.r_[shift, 0.0, 0.0],
        bbox_top_left=det.bbox_top_left + shift,
        joints_img=joints,
    )


def people_frames(n_people: int, sample: Path = SAMPLE) -> tuple[list[list[Detection]], float, int, int]:
    """Per frame, ``n_people`` copies of the sample's longest track, spread across the frame; fps, size."""
    info = probe(sample)
    mocap = load_mocap(sample.parent / sample.stem / "mocap", info.n_frames)
    longest = max(track(mocap, info.fps), key=len)
    spread = info.width / (n_people + 1)
    centre = float(np.median([d.bbox_xywh[0] + d.bbox_xywh[2] / 2 for d in longest.detections]))
    frames: list[list[Detection]] = [[] for _ in range(int(longest.frames[-1]) + 1)]
    for f, det in zip(longest.frames.tolist(), longest.detections):
        frames[f] = [_shifted(det, spread * (k + 1) - centre) for k in range(n_people)]
    return frames, info.fps, info.width, info.height


def _push_ms(model: ForecastBackend, frames: list[list[Detection]], fps: float, width: int, height: int) -> np.ndarray:
    """ms per pushed frame that gave at least one forecast (the frames before 400 ms of history cost
    less): the forecasts out as arrays; their JSON lines (``stream``) are the caller's and not counted."""
    stream = ForecastStream(model, fps, width, height)
    out = []
    for f, dets in enumerate(frames):
        t0 = time.perf_counter()
        shown = stream.push(dets, f / fps, f)
        if shown:
            out.append((time.perf_counter() - t0) * 1000)
    return np.array(out)


def bench_stream(people: tuple[int, ...] = (1, 2, 4), rounds: int = 3, weights: Path | None = None) -> dict:
    """Median and p90 ms per frame by backend and number of people, one thread."""
    from vidforecast.forecast.onnx_model import cached_forecaster
    from vidforecast.forecast.weights import DEFAULT_WEIGHTS, load_model

    weights = weights or DEFAULT_WEIGHTS
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        models = {"torch": load_model(weights), "onnx": cached_forecaster(weights, threads=1)}
        result: dict = {"threads": 1, "rounds": rounds, "ms_per_frame": {}}
        for n in people:
            frames, fps, width, height = people_frames(n)
            times: dict[str, list[np.ndarray]] = {name: [] for name in models}
            for _ in range(rounds):  # interleaved, so both backends meet the same machine load
                for name, model in models.items():
                    times[name].append(_push_ms(model, frames, fps, width, height))
            result["ms_per_frame"][str(n)] = {
                name: {
                    "median": round(float(np.median(np.concatenate(t))), 3),
                    "p90": round(float(np.percentile(np.concatenate(t), 90)), 3),
                }
                for name, t in times.items()
            }
    finally:
        torch.set_num_threads(threads)
    return result


def stream_table(result: dict) -> Table:
    table = Table(title="stream engine: ms per frame (push to forecasts out), one thread, no estimation")
    table.add_column("people", justify="right")
    for name in ("torch", "onnx"):
        table.add_column(f"{name} median / p90", justify="right")
    for n, by_backend in result["ms_per_frame"].items():
        table.add_row(n, *(f"{by_backend[b]['median']:.2f} / {by_backend[b]['p90']:.2f}" for b in ("torch", "onnx")))
    return table


LIVE_PARTS = ("read", "estimate", "push", "frame")


def bench_live(weights: Path | None = None, sample: Path = SAMPLE, rounds: int = 2) -> dict:
    """``stream --live`` frame by frame on the sample: ms to read, estimate (BlazePose, on all cores)
    and push each frame (ONNX Runtime where installed, else torch), and the whole frame; medians and
    p90 over ``rounds`` passes."""
    from vidforecast.forecast.onnx_model import available, cached_forecaster
    from vidforecast.forecast.weights import DEFAULT_WEIGHTS, load_model
    from vidforecast.inputs.live import LiveEstimator

    weights = weights or DEFAULT_WEIGHTS
    model = cached_forecaster(weights) if available() else load_model(weights)
    info = probe(sample)
    ms: dict[str, list[float]] = {part: [] for part in LIVE_PARTS}
    for _ in range(rounds):
        estimator = LiveEstimator(info.width, info.height, str(sample))
        stream = ForecastStream(model, info.fps, info.width, info.height)
        frames = read_frames(sample)
        for frame in range(info.n_frames):
            t0 = time.perf_counter()
            image = next(frames, None)
            t1 = time.perf_counter()
            if image is None:
                break
            detections = estimator(image, info.fps, frame)
            t2 = time.perf_counter()
            stream.push(detections, frame / info.fps, frame)
            t3 = time.perf_counter()
            for part, seconds in zip(LIVE_PARTS, (t1 - t0, t2 - t1, t3 - t2, t3 - t0)):
                ms[part].append(seconds * 1000)
    return {
        "video": sample.name,
        "fps": info.fps,
        "size_px": [info.width, info.height],
        "backend": "onnx" if available() else "torch",
        "rounds": rounds,
        "frames": len(ms["frame"]) // rounds,  # a pass's
        "ms": {
            part: {"median": round(float(np.median(v)), 2), "p90": round(float(np.percentile(v, 90)), 2)}
            for part, v in ms.items()
        },
    }


def live_table(result: dict) -> Table:
    w, h = result["size_px"]
    table = Table(
        title=f"stream --live on {result['video']} ({w}x{h}, {result['fps']:g} fps: {1000 / result['fps']:.1f} ms a "
        f"frame), {result['frames']} frames x {result['rounds']}, the engine on {result['backend']}: ms per frame"
    )
    for col in ("part", "median", "p90"):
        table.add_column(col, justify="right")
    for part in LIVE_PARTS:
        table.add_row(part, f"{result['ms'][part]['median']:.1f}", f"{result['ms'][part]['p90']:.1f}")
    return table
