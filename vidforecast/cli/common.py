"""What every command shares: the error console, the one-sentence failure, tables, JSON files."""

from __future__ import annotations

import json
import sys
from enum import Enum
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape

console = Console(stderr=True)


def tables_console() -> Console:
    """Console for result tables: full width even when the output is a file or a pipe."""
    return Console() if sys.stdout.isatty() else Console(width=160)


def fail(message: str) -> None:
    """Print ``error: message`` (one sentence naming the file and the problem) and exit 1."""
    console.print(f"[red]error:[/red] {escape(message)}", highlight=False, soft_wrap=True)  # a path or a
    # pip extra in square brackets is text, not rich markup
    raise typer.Exit(1)


def write_json_atomic(path: Path, doc: dict) -> None:
    """Write ``doc`` to ``path`` atomically; a path that cannot take it (a folder, a device) is one sentence."""
    from vidforecast.core.errors import InputError
    from vidforecast.core.files import write_text_atomic

    try:
        write_text_atomic(path, json.dumps(doc, indent=2) + "\n")
    except InputError as err:
        fail(str(err))


# how run and stream are told the camera's up direction instead of estimating it from the people
CAMERA_UP_OPTS = {
    "pitch": typer.Option(
        None, help="The camera's pitch in degrees (positive: looking down), instead of estimating it from the people."
    ),
    "roll": typer.Option(None, help="The camera's roll in degrees (with or without --pitch)."),
    "up": typer.Option(None, help="World up as X,Y,Z in camera axes (x right, y down, z forward)."),
    "level": typer.Option(False, "--level", help="Assume a level camera (no pitch, no roll)."),
}


def parse_up(text: str | None) -> tuple[float, float, float] | None:
    """``--up X,Y,Z`` -> three floats (range checks are the pipeline's); one sentence if not three numbers."""
    if text is None:
        return None
    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        fail(f"--up '{text}' is not three numbers X,Y,Z (e.g. 0,-0.8,-0.6 for a camera looking down)")
    return x, y, z


class Backend(str, Enum):
    """What runs the forecaster in ``run`` and ``stream``: PyTorch, or ONNX Runtime on the same weights
    exported to ONNX; auto: ONNX Runtime where it is installed (the faster, as measured:
    docs/performance.md), else PyTorch."""

    AUTO = "auto"
    TORCH = "torch"
    ONNX = "onnx"


# what run and stream share, with the same help
FORECAST_OPTS = {
    "focal": typer.Option(None, help="Focal length in pixels, finite and above 0 (default sqrt(W^2 + H^2))."),
    "person": typer.Option(None, "--person", help="Only these track ids (repeatable)."),
    "backend": typer.Option(
        Backend.TORCH,
        help="torch: PyTorch; onnx: ONNX Runtime on the same weights, exported to ONNX on first use "
        "(cached in ~/.cache/vidforecast/onnx; needs the package's onnx extra, which `make install` installs); "
        "auto: onnx where it is installed (the faster), else torch.",
    ),
    "hold_still": typer.Option(
        True,
        "--hold-still/--no-hold-still",
        help="Forecast people who stood still in their 400 ms of observation as standing still: the last frame "
        "seen held where neither the pelvis nor the joints around it moved over 2% of the box height, the model's "
        "forecast over 4%, eased between (docs/results.md); --no-hold-still: the model's forecasts as made.",
    ),
}
