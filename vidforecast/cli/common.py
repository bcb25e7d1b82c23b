"""What every command shares: the error console, the one-sentence failure, tables, JSON files."""

from __future__ import annotations

import json
import sys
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
