"""What ``run`` makes and how: the options ``run``, ``stream`` and ``batch`` share, checked in one place."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vidforecast.core.errors import InputError
from vidforecast.core.motion import MAX_FPS, MIN_FPS
from vidforecast.forecast import RUN_MODELS
from vidforecast.inputs.mocap_places import OUTPUT_TAIL, SOURCES

# Only light imports here: the command line builds its flags from this module before any command
# runs (torch and the stages are imported by the command that needs them).
if TYPE_CHECKING:
    from vidforecast.forecast.still_gate import StillGate
    from vidforecast.geometry.camera_up import CameraUp


RUN, STREAM, BATCH, ESTIMATE = "run", "stream", "batch", "estimate"
EVERY_COMMAND = (RUN, STREAM, BATCH)
BACKENDS = ("torch", "onnx", "auto")  # what runs the forecaster (forecast.onnx_model.resolve_backend)


def option(
    default: object,
    flags: str,
    help: str,
    commands: tuple[str, ...] = EVERY_COMMAND,
    choices: tuple[str, ...] | None = None,
    **checks: float,
):
    """A run option and its command-line flag, declared once: the CLI builds each command's flags
    from these (``flags``: ``--name`` or ``--on/--off``; ``commands``: where it applies; ``choices``:
    the strings it takes; ``checks``: typer's ``min``/``max``)."""
    cli = {"flags": flags, "help": help, "commands": commands, "choices": choices, "checks": checks}
    return field(default=default, metadata={"cli": cli})


@dataclass
class RunOptions:
    """What ``run`` makes and how; ``run``, ``stream`` and ``batch`` take the options that apply to them
    (``vidforecast.cli.options`` turns each field's declaration into its flag)."""

    out_video: Path | None = None  # run's --out / --no-video; batch names them after the clip
    json_out: Path | None = None  # run's --json; batch's --json names them after the clip
    mot_out: Path | None = None  # run's --mot: the tracks as a MOTChallenge file (vidforecast.outputs.mot)
    mocap_dir: Path | None = option(
        None, "--mocap", "FrankMocap output folder (default: searched beside the video).", (RUN, STREAM)
    )
    fps: float | None = option(
        None,
        "--fps",
        "The video's frame rate, from 1 to 240 (default: the container's, or its frames' timestamps' where "
        "they disagree).",
        (RUN, STREAM, BATCH, ESTIMATE),
        min=MIN_FPS,
        max=MAX_FPS,
    )
    focal_px: float | None = option(
        None, "--focal", "Focal length in pixels, finite and above 0 (default sqrt(W^2 + H^2))."
    )
    weights: Path | None = option(None, "--weights", "Weights file (default: the shipped weights of --model).")
    model: str = option(
        "2chtr",
        "--model",
        "2chtr: the 2CH-TR (default); simlpe: the siMLPe peer's SMPL weights, "
        "weights/simlpe_smpl_trans.safetensors (trained with the 2CH-TR's first stage's recipe and time; "
        "docs/results.md). --weights overrides either.",
        choices=RUN_MODELS,
    )
    persons: tuple[int, ...] | None = option(None, "--person", "Only these track ids (repeatable).", (RUN, STREAM))
    every: int = option(5, "--every", "Draw every k-th observed and forecast frame.", (RUN, BATCH), min=1)
    # 5 by default: one forecast every 0.2 s, a fifth of the file (every forecast of a 139 s clip is 130 MB);
    # score's horizons are 0.2 s apart, so every comparison it makes still has its target (docs/json_format.md)
    json_every: int = option(
        5,
        "--json-every",
        "Keep every k-th distinct forecast (25 fps grid time) in the JSON: by default one every 0.2 s; "
        "--json-every 1 keeps every forecast.",
        (RUN, BATCH),
        min=1,
    )
    show_ids: bool = option(True, "--ids/--no-ids", "Write each person's track id above their head.", (RUN, BATCH))
    draw_map: bool = option(
        True,
        "--map/--no-map",
        "Draw a top-down map of where people go and will go (where the frame has room).",
        (RUN, BATCH),
    )
    quiet: bool = option(False, "--quiet", "No progress bars.", (RUN, BATCH))
    estimator: str = option(
        "auto",
        "--estimator",
        "auto: FrankMocap outputs when found beside the video, else estimate on the CPU (BlazePose); "
        "frankmocap: only FrankMocap outputs; mediapipe: always the CPU estimator.",
        choices=SOURCES,
    )
    max_people: int = option(
        16,
        "--max-people",
        "The CPU estimator tracks at most this many people at once (each costs about 20 ms a frame on 2 cores); "
        "more people in view are left out until one of them leaves. An estimate is reused only when made "
        "with the same settings.",
        (RUN, STREAM, BATCH, ESTIMATE),
        min=1,
    )
    # the camera's up direction (``camera_up``): given as a vector in camera axes, or as pitch/roll
    # in degrees, or assumed level; else estimated from the people
    up: tuple[float, float, float] | None = option(
        None, "--up", "World up as X,Y,Z in camera axes (x right, y down, z forward)."
    )
    pitch_deg: float | None = option(
        None, "--pitch", "The camera's pitch in degrees (positive: looking down), instead of estimating it."
    )
    roll_deg: float | None = option(None, "--roll", "The camera's roll in degrees (with or without --pitch).")
    level: bool = option(False, "--level", "Assume a level camera (no pitch, no roll).")
    # Not auto by default yet: a batch interrupted while ONNX Runtime's threads ran once aborted (SIGABRT)
    backend: str = option(
        "torch",
        "--backend",
        "torch: PyTorch; onnx: ONNX Runtime on the same weights, exported to ONNX on first use (cached in "
        "~/.cache/vidforecast/onnx; needs the package's onnx extra, which `make install` installs); "
        "auto: onnx where it is installed (the faster), else torch.",
        choices=BACKENDS,
    )
    online: bool = option(
        False,
        "--online",
        "Forecast causally, frame by frame, as a robot would (the stream engine: each forecast uses only "
        "the detections up to its frame); the default sees each whole track.",
        (RUN, BATCH),
    )
    hold_still: bool = option(
        True,
        "--hold-still/--no-hold-still",
        "Forecast people who stood still in their 400 ms of observation as standing still: the last frame "
        "seen held where neither the pelvis nor the joints around it moved over 2% of the box height, the "
        "model's forecast over 4%, eased between (docs/results.md); --no-hold-still: the model's forecasts as made.",
    )

    @property
    def still_gate(self) -> StillGate | None:
        from vidforecast.forecast.still_gate import DEFAULT_GATE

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
    if opts.fps is not None and not (math.isfinite(opts.fps) and MIN_FPS <= opts.fps <= MAX_FPS):
        raise InputError(None, f"--fps must be a frame rate from {MIN_FPS:g} to {MAX_FPS:g} (got {opts.fps:g})")
    if opts.focal_px is not None and not (math.isfinite(opts.focal_px) and opts.focal_px > 0):
        raise InputError(None, f"--focal must be a finite number of pixels above 0 (got {opts.focal_px})")
    for flag, deg in (("--pitch", opts.pitch_deg), ("--roll", opts.roll_deg)):
        if deg is not None and not (math.isfinite(deg) and abs(deg) < 90):
            raise InputError(None, f"{flag} must be a number of degrees between -90 and 90 (got {deg})")
    if opts.up is not None and not (np.all(np.isfinite(opts.up)) and np.linalg.norm(opts.up) > 1e-6):
        raise InputError(None, f"--up must be a finite direction, not zero (got {','.join(map(str, opts.up))})")
    if opts.mot_out is not None and opts.online:
        raise InputError(None, "--mot writes the offline tracker's tracks; it is not available with --online")
    tilt = opts.pitch_deg is not None or opts.roll_deg is not None
    chosen = [
        name for name, on in (("--up", opts.up is not None), ("--pitch/--roll", tilt), ("--level", opts.level)) if on
    ]
    if len(chosen) > 1:
        raise InputError(None, f"give only one of --up, --pitch/--roll and --level (got {' and '.join(chosen)})")


def given_up(opts: RunOptions) -> CameraUp | None:
    """The up direction the user gave (``--up``, ``--pitch``/``--roll``, ``--level``), or None."""
    from vidforecast.geometry.camera_up import LEVEL_UP, CameraUp, up_from_pitch_roll

    if opts.up is not None:
        return CameraUp(np.asarray(opts.up, dtype=np.float64) / np.linalg.norm(opts.up), "--up")
    if opts.pitch_deg is not None or opts.roll_deg is not None:
        return CameraUp(up_from_pitch_roll(opts.pitch_deg or 0.0, opts.roll_deg or 0.0), "--pitch/--roll")
    if opts.level:
        return CameraUp(LEVEL_UP, "level", note="--level")
    return None


def clip_settings(opts: RunOptions) -> dict:
    """The options ``batch`` gives every clip, as plain values (they cross to workers by pickle and
    into each clip's record of what its outputs were made from)."""
    batch = {f.name for f in fields(RunOptions) if BATCH in f.metadata.get("cli", {}).get("commands", ())}
    return {name: getattr(opts, name) for name in sorted(batch)}
