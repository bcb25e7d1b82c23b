"""The ``score-tracks`` command: a MOTChallenge tracks file (``run --mot``) against MOTChallenge ground truth.

Registered on the main app by :func:`register`; the scoring lives in :mod:`vidforecast.evaluation.tracks`.
"""

from __future__ import annotations

from pathlib import Path

import typer

from vidforecast.cli.common import fail, tables_console, write_json_atomic
from vidforecast.core.errors import InputError


def score_tracks(
    tracks: Path = typer.Argument(..., help="Tracks in MOTChallenge format (e.g. `vidforecast run --mot`)."),
    gt: Path = typer.Option(
        ..., "--gt", help="MOTChallenge ground truth (gt.txt: frame,id,left,top,width,height,...)."
    ),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the scores as JSON here."),
) -> None:
    """Score tracks (`run --mot`) against MOTChallenge ground truth.

    py-motmetrics, IoU >= 0.3: recall, precision, ID switches, MOTA, IDF1, mostly tracked / lost, and
    recall by box height."""
    from vidforecast.evaluation.tracks import print_track_tables
    from vidforecast.evaluation.tracks import score_tracks as score

    try:
        result = score(gt, tracks)
        print_track_tables(result, tables_console())
        if json_out:
            write_json_atomic(json_out, result)
    except InputError as err:
        fail(str(err))


def register(app: typer.Typer) -> None:
    """Add ``score-tracks`` to the main app."""
    app.command("score-tracks")(score_tracks)
