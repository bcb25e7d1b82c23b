"""What every command shares: the error console, the one-sentence failure, tables, JSON files."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import NoReturn

import typer
from rich.console import Console
from rich.markup import escape

console = Console(stderr=True)


def tables_console() -> Console:
    """Console for result tables: the terminal's width, or COLUMNS where it is set (``COLUMNS=80 vidforecast
    score F | less``); a file or a pipe otherwise gets 160, as some tables (bench, evaluate) are wider than 80
    and a file has no width to keep to. ``score``'s tables fit 80 columns whatever this is."""
    if sys.stdout.isatty() or os.environ.get("COLUMNS", "").isdigit():
        return Console()  # rich reads COLUMNS itself
    return Console(width=160)


def fail(message: str) -> NoReturn:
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


def check_png_target(target: Path, option: str, inputs: list[tuple[Path | None, str]]) -> None:
    """Before any work: ``target`` names a PNG file that can be written and is none of ``inputs`` (path, what)."""
    from vidforecast.core.errors import InputError
    from vidforecast.core.files import check_not_overwriting, check_output_file, ensure_writable_folder

    if Path(target).suffix.lower() != ".png":
        raise InputError(target, f"is no .png file name; {option} writes a PNG picture, so name one ending in .png")
    check_output_file(target, option)
    check_not_overwriting([(Path(target), option)], inputs)
    ensure_writable_folder(target)


def write_png(target: Path, picture) -> None:
    """``picture`` (BGR uint8) as a PNG at ``target``, written to a temporary file beside it and renamed."""
    import cv2

    from vidforecast.core.errors import InputError
    from vidforecast.core.files import atomic_path

    ok, data = cv2.imencode(".png", picture)
    if not ok:
        raise InputError(target, "could not be encoded as PNG")
    with atomic_path(Path(target)) as tmp:
        tmp.write_bytes(data.tobytes())
