"""What a run reads before it forecasts: the video probed, the forecaster loaded, the detections
found (FrankMocap's, or the CPU estimator's, made now if needed)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from rich.console import Console

from vidforecast.core.video import VideoInfo, probe
from vidforecast.forecast.model import ForecastBackend, ModelConfig
from vidforecast.inputs.frankmocap import MocapFrames, load_mocap
from vidforecast.run.options import RunOptions
from vidforecast.run.summary import video_notes

# The window the forecasts' JSON schema holds (P = 75: SMPL pose + translation, N = 10, T' = 25).
RUN_MODEL_SHAPE = ModelConfig()


def load_model(opts: RunOptions, model: ForecastBackend | None) -> tuple[ForecastBackend, Path]:
    """The model (``model`` if given, e.g. by ``bench``) and its weights file, checked for the
    run's window before any FrankMocap pickle is read."""
    from vidforecast.forecast.onnx_model import resolve_backend
    from vidforecast.forecast.weights import load_model, run_weights

    weights = Path(opts.weights) if opts.weights else run_weights(opts.model)
    backend = resolve_backend(opts.backend)
    if model is None and backend == "onnx":  # the same weights, exported once to a cache, in ONNX Runtime
        from vidforecast.forecast.onnx_model import cached_forecaster

        return cached_forecaster(weights, expect=RUN_MODEL_SHAPE), weights
    return model or load_model(weights, expect=RUN_MODEL_SHAPE), weights


def _find_or_estimate(video: Path, opts: RunOptions, console: Console, fps: float, notes: list[str]) -> Path:
    """FrankMocap's outputs beside the video, or the CPU estimator's (made now at ``fps`` if needed;
    one reused is said in ``notes``)."""
    from vidforecast.inputs.blazepose import EstimatorConfig
    from vidforecast.inputs.estimate import mocap_folder

    config = EstimatorConfig(max_people=opts.max_people)
    return mocap_folder(video, opts.estimator, console, opts.quiet, fps=fps, notes=notes, config=config)


def _is_estimated(folder: Path) -> bool:
    from vidforecast.inputs.estimate import is_estimated

    return is_estimated(folder)


@dataclass
class Inputs:
    """What a run reads before it forecasts: the video's facts, the forecaster and its weights file,
    the detections of the frames that decode, and notes on what was left out."""

    info: VideoInfo
    model: ForecastBackend
    weights: Path
    mocap: MocapFrames
    notes: list[str]


def load_inputs(video: Path, opts: RunOptions, console: Console, model: ForecastBackend | None = None) -> Inputs:
    """The video probed, the model loaded and the detections found, given or estimated (``run``,
    ``run --online`` and ``stream`` alike)."""
    info = probe(video, opts.fps)
    model, weights = load_model(opts, model)
    notes = video_notes(info)
    folder = opts.mocap_dir or _find_or_estimate(Path(video), opts, console, info.fps, notes)
    # detections made from the whole file load; only the frames that decode are forecast
    claimed = max(info.container_frames or 0, info.n_frames)
    mocap = load_mocap(folder, claimed, allow_empty=_is_estimated(folder))
    mocap = replace(
        mocap, frames={f: d for f, d in mocap.frames.items() if f < info.n_frames}, n_frames_hint=info.n_frames
    )
    if not mocap.frames:
        notes.append(f"nobody was found in {video}")
    notes += [f"skipped {Path(folder) / name}: {reason}" for name, reason in mocap.skipped]
    return Inputs(info, model, weights, mocap, notes)
