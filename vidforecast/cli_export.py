"""The ``export`` command: a run's forecasts as files animation tools read (BVH; issue 16, part 1).

Registered on the main app by :func:`register`. The BVH writing and the reading of the forecast
JSON live in :mod:`vidforecast.outputs.bvh` (imported when the command runs); this module decides
which files a call writes and writes them: every file is planned, and every input problem found,
before the first one is written, and each is written to a temporary file and renamed
(:mod:`vidforecast.io_utils`), so a failing call leaves the output folder as it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import typer

from vidforecast.cli_common import console, fail
from vidforecast.errors import InputError

DEFAULT_EVERY_S = 2.0  # without --at: a forecast file every 2 s of the clip


@dataclass(frozen=True)
class Planned:
    """One file to write: where, its whole text, and the line that tells the user what it holds."""

    path: Path
    text: str
    note: str


def register(app: typer.Typer) -> None:
    """Add ``export`` and ``export-model`` to the main app."""
    app.command("export")(export)
    app.command("export-model")(export_model)


def export_model(
    onnx: Path = typer.Option(..., "--onnx", help="The ONNX file to write (replaced if it exists)."),
    weights: Path | None = typer.Option(None, help="Weights file (default: the shipped weights)."),
) -> None:
    """Write the 2CH-TR as ONNX for ONNX Runtime and other runtimes: batch axis dynamic, the model card's
    essentials (configuration, weights sha256, training steps, input/output layout) in its metadata."""
    from vidforecast.onnx_model import INPUT, OUTPUT, export_weights
    from vidforecast.weights import DEFAULT_WEIGHTS

    try:
        model, meta = export_weights(weights or DEFAULT_WEIGHTS, onnx)
    except InputError as err:
        fail(str(err))  # 'pip install "vidforecast[onnx]"' is no rich markup tag
    c, name = model.config, f" {meta['config_name']}" if meta["config_name"] else ""
    shape = f"(batch, {c.n_frames}, {c.n_params})"
    console.print(
        f"wrote {onnx}: 2CH-TR{name} (P={c.n_params}, N={c.n_observed}, T'={c.n_future}), "
        f"{INPUT} {shape} float32 -> {OUTPUT} {shape}; weights sha256 {meta['weights_sha256'][:12]}",
        highlight=False,
        soft_wrap=True,
    )


def export(
    forecasts: Path = typer.Argument(..., help="A forecast JSON of `vidforecast run --json` (schema 2.0)."),
    bvh: Path = typer.Option(
        ..., "--bvh", help="Folder for the BVH files (created if needed; its other files are left alone)."
    ),
    at: list[float] | None = typer.Option(
        None, "--at", help="Seconds into the clip: the forecast shown then (repeatable; default every 2 s)."
    ),
    person: list[int] | None = typer.Option(None, "--person", help="Only these track ids (repeatable)."),
) -> None:
    """Export each person's observed motion and forecasts as BVH (SMPL skeleton, metres, y up, 25 fps):
    person_<id>_observed.bvh and person_<id>_forecast_<t>s.bvh (10 observed + 25 forecast frames)."""
    from vidforecast.outputs.bvh import read_forecasts

    try:
        run = read_forecasts(forecasts)
        ids = _persons(run, person)
        times = _times(run, at)
        planned, notes = plan(run, bvh, ids, times, explicit=bool(at))
        write_all(planned, bvh, forecasts)
    except InputError as err:
        fail(str(err))
    for line in [*notes, *(p.note for p in planned)]:
        console.print(line, highlight=False, soft_wrap=True)


def _persons(run, requested: list[int] | None) -> list[int]:
    """The track ids to export, in the order asked (default: all); an unknown id is an InputError."""
    known = sorted(run.persons)
    if not known:
        raise InputError(run.path, "holds no person, so there is nothing to export")
    if not requested:
        return known
    for pid in requested:
        if pid not in run.persons:
            raise InputError(run.path, f"has no person {pid} (its persons: {', '.join(map(str, known))})")
    return list(dict.fromkeys(requested))


def _times(run, at: list[float] | None) -> list[float]:
    """The times asked (read to 0.01 s, repeats dropped), each inside the clip; default every 2 s."""
    end = run.duration_s
    if not at:
        return [DEFAULT_EVERY_S * k for k in range(1, int(end / DEFAULT_EVERY_S + 1e-9) + 1)]
    for t in at:
        if not (math.isfinite(t) and 0.0 <= t <= end):
            raise InputError(run.path, f"has no time {t:g} s: its clip lasts {end:.2f} s, so --at takes 0 to {end:.2f}")
    return list(dict.fromkeys(round(t, 2) for t in at))


def time_name(t: float) -> str:
    """A time as it appears in a file name: 2 -> '2', 2.5 -> '2.5', 0.36 -> '0.36'."""
    return f"{t:.2f}".rstrip("0").rstrip(".")


def _span(windows: list) -> str:
    return f"{windows[0].time_s:.2f}-{windows[-1].time_s:.2f} s" if windows else "none"


def plan(run, out_dir: Path, ids: list[int], times: list[float], explicit: bool) -> tuple[list[Planned], list[str]]:
    """Every file to write and the notes on what is left out. A time asked with --at at which none of
    the persons has a forecast is an InputError; at a default time such a person is only noted."""
    from vidforecast.outputs.bvh import bvh_text, forecast_motion, observed_track, window_at

    planned: list[Planned] = []
    notes: list[str] = []
    shown_at: dict[float, int] = dict.fromkeys(times, 0)
    fps = run.forecast_fps
    for pid in ids:
        windows = run.persons[pid]
        if not windows:
            notes.append(f"person {pid} has no forecasts; nothing written for them")
            continue
        track = observed_track(windows)
        n, first = len(track.pose_aa), track.first_step
        path = Path(out_dir) / f"person_{pid}_observed.bvh"
        gaps = int(track.interpolated.sum())
        gap_note = f", {gaps} of them interpolated across gaps in the track" if gaps else ""
        note = (
            f"wrote {path}: person {pid}'s observed motion, {n} frames, {first / fps:.2f}-{(first + n - 1) / fps:.2f} s"
        )
        planned.append(Planned(path, bvh_text(track.pose_aa, track.translation_m, run.up_camera, fps), note + gap_note))
        for t in times:
            w = window_at(windows, t, fps)
            if w is None:
                notes.append(f"person {pid} has no forecast at {t:g} s (their forecasts: {_span(windows)}); skipped")
                continue
            shown_at[t] += 1
            path = Path(out_dir) / f"person_{pid}_forecast_{time_name(t)}s.bvh"
            a = w.step - first - 8  # the window's first frame in the observed file (1-based)
            note = (
                f"wrote {path}: person {pid}'s forecast made at {w.time_s:.2f} s, frames 1-10 observed "
                f"(frames {a}-{a + 9} of person_{pid}_observed.bvh), 11-35 forecast"
            )
            planned.append(Planned(path, bvh_text(*forecast_motion(w), run.up_camera, fps), note))
    for t, count in shown_at.items():
        if explicit and count == 0:
            spans = "; ".join(f"person {pid}: {_span(run.persons[pid])}" for pid in ids)
            raise InputError(run.path, f"has no forecast at {t:g} s for the persons asked (their forecasts: {spans})")
    return planned, notes


def write_all(planned: list[Planned], out_dir: Path, source: Path) -> None:
    """Write every planned file atomically, after checking all targets and locking them (all or none)."""
    from vidforecast.io_utils import (
        check_not_overwriting,
        check_output_file,
        claim_outputs,
        ensure_writable_folder,
        release_output,
        write_text_atomic,
    )

    ensure_writable_folder(Path(out_dir) / "person.bvh")
    targets = [p.path for p in planned]
    for target in targets:
        check_output_file(target, "--bvh")
    check_not_overwriting([(t, "--bvh") for t in targets], [(Path(source), "the forecasts file")])
    claim_outputs(targets)
    try:
        for p in planned:
            write_text_atomic(p.path, p.text)
    finally:
        for target in targets:
            release_output(target)
