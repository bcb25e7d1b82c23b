"""What ``run`` makes and how: the options ``run``, ``stream`` and ``batch`` share, checked in one place."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vidforecast.core.errors import InputError
from vidforecast.forecast.model import ModelConfig
from vidforecast.forecast.still_gate import DEFAULT_GATE, StillGate
from vidforecast.geometry.camera_up import LEVEL_UP, CameraUp, up_from_pitch_roll
from vidforecast.inputs.mocap_places import OUTPUT_TAIL

# The window the forecasts' JSON schema holds (P = 75: SMPL pose + translation, N = 10, T' = 25).
RUN_MODEL_SHAPE = ModelConfig()


@dataclass
class RunOptions:
    """What ``run`` makes. ``every``: draw every k-th observed/forecast frame; ``json_every``: keep
    every k-th distinct forecast in the JSON."""

    out_video: Path | None = None
    json_out: Path | None = None
    mocap_dir: Path | None = None
    focal_px: float | None = None
    weights: Path | None = None
    persons: tuple[int, ...] | None = None
    every: int = 5
    json_every: int = 1
    show_ids: bool = True
    draw_map: bool = True  # the top-down map inset in the video, where the frame has room
    quiet: bool = False
    estimator: str = "auto"  # where detections come from without --mocap: auto | frankmocap | mediapipe
    # the camera's up direction (``camera_up``): given as a vector in camera axes, or as pitch/roll
    # in degrees, or assumed level; else estimated from the people
    up: tuple[float, float, float] | None = None
    pitch_deg: float | None = None
    roll_deg: float | None = None
    level: bool = False
    # what runs the forecaster: torch | onnx | auto (onnx where installed; onnx_model.resolve_backend).
    # Not auto by default yet: a batch interrupted while ONNX Runtime's threads ran once aborted (SIGABRT)
    backend: str = "torch"
    online: bool = False  # the causal stream engine (vidforecast.stream.engine) instead of whole tracks at once
    model: str = "2chtr"  # the shipped forecaster used without --weights: a key of RUN_WEIGHTS
    hold_still: bool = True  # people who stood still are forecast still (vidforecast.forecast.still_gate)
    max_people: int = 16  # the CPU estimator's limit on people tracked at once (EstimatorConfig.max_people)

    @property
    def still_gate(self) -> StillGate | None:
        return DEFAULT_GATE if self.hold_still else None


def default_output(video: Path, out_dir: Path | None = None, suffix: str = ".mp4") -> Path:
    """``<stem>_forecast.mp4`` (or ``suffix``) in ``out_dir``, else beside the video: the one place
    output names are made, so ``run`` and ``batch`` name a clip's outputs alike."""
    video = Path(video)
    return (Path(out_dir) if out_dir is not None else video.parent) / f"{video.stem}{OUTPUT_TAIL}{suffix}"


def check_options(opts: RunOptions) -> None:
    """The numbers of ``opts`` are in range (the CLI's own checks, for callers of :func:`run_clip`)."""
    for flag, k in (("--every", opts.every), ("--json-every", opts.json_every)):
        if k < 1:
            raise InputError(None, f"{flag} must be at least 1 (got {k})")
    if opts.focal_px is not None and not (math.isfinite(opts.focal_px) and opts.focal_px > 0):
        raise InputError(None, f"--focal must be a finite number of pixels above 0 (got {opts.focal_px})")
    for flag, deg in (("--pitch", opts.pitch_deg), ("--roll", opts.roll_deg)):
        if deg is not None and not (math.isfinite(deg) and abs(deg) < 90):
            raise InputError(None, f"{flag} must be a number of degrees between -90 and 90 (got {deg})")
    if opts.up is not None and not (np.all(np.isfinite(opts.up)) and np.linalg.norm(opts.up) > 1e-6):
        raise InputError(None, f"--up must be a finite direction, not zero (got {','.join(map(str, opts.up))})")
    tilt = opts.pitch_deg is not None or opts.roll_deg is not None
    chosen = [
        name for name, on in (("--up", opts.up is not None), ("--pitch/--roll", tilt), ("--level", opts.level)) if on
    ]
    if len(chosen) > 1:
        raise InputError(None, f"give only one of --up, --pitch/--roll and --level (got {' and '.join(chosen)})")


def given_up(opts: RunOptions) -> CameraUp | None:
    """The up direction the user gave (``--up``, ``--pitch``/``--roll``, ``--level``), or None."""
    if opts.up is not None:
        return CameraUp(np.asarray(opts.up, dtype=np.float64) / np.linalg.norm(opts.up), "--up")
    if opts.pitch_deg is not None or opts.roll_deg is not None:
        return CameraUp(up_from_pitch_roll(opts.pitch_deg or 0.0, opts.roll_deg or 0.0), "--pitch/--roll")
    if opts.level:
        return CameraUp(LEVEL_UP, "level", note="--level")
    return None
