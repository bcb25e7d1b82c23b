"""The ``export`` command: a run's forecasts as files animation tools read (BVH; issue 16, part 1) and
as a picture of the whole clip's paths seen from above (``--map``; part 2).

Registered on the main app by :func:`register`. The BVH writing and the reading of the forecast
JSON live in :mod:`vidforecast.outputs.bvh`, the map's drawing in :mod:`vidforecast.outputs.topdown_map`
(imported when the command runs); this module decides which files a call writes and writes them:
every file is planned, and every input problem found, before the first one is written, and each is
written to a temporary file and renamed (:mod:`vidforecast.core.files`), so a failing call leaves the
output folder as it was.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import typer

from vidforecast.cli.common import check_png_target, console, fail, write_png
from vidforecast.core.errors import InputError
from vidforecast.core.wording import count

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
    """Write the forecaster (2CH-TR or the siMLPe peer) as ONNX, for ONNX Runtime and other runtimes.

    The batch axis is dynamic; the model card's essentials (configuration, weights sha256, training steps,
    input/output layout) are in its metadata."""
    from vidforecast.forecast.model import ARCHITECTURE_NAMES, architecture_of
    from vidforecast.forecast.onnx_model import export_weights, layout
    from vidforecast.forecast.weights import DEFAULT_WEIGHTS

    try:
        model, meta = export_weights(weights or DEFAULT_WEIGHTS, onnx)
    except InputError as err:
        fail(str(err))  # 'pip install "vidforecast[onnx]"' is no rich markup tag
    c, arch = model.config, architecture_of(model.config)
    name = f" {meta['config_name']}" if meta["config_name"] not in ("", arch) else ""  # siMLPe's config is its name
    (inp, inp_t), (out, out_t) = layout(c).items()
    console.print(
        f"wrote {onnx}: {ARCHITECTURE_NAMES[arch]}{name} (P={c.n_params}, N={c.n_observed}, "
        f"T'={c.n_future}), "
        f"{inp} ({', '.join(map(str, inp_t['shape']))}) float32 -> {out} ({', '.join(map(str, out_t['shape']))}); "
        f"weights sha256 {meta['weights_sha256'][:12]}",
        highlight=False,
        soft_wrap=True,
    )


def export(
    forecasts: Path = typer.Argument(..., help="A forecast JSON of `vidforecast run --json` (schema 2.0)."),
    bvh: Path | None = typer.Option(
        None, "--bvh", help="Folder for the BVH files (created if needed; its other files are left alone)."
    ),
    map_png: Path | None = typer.Option(
        None,
        "--map",
        help="A PNG to write: the whole clip's paths seen from above (the ground, the camera at the bottom, "
        "metres on a scale bar) with the forecasts made at the --at times.",
    ),
    at: list[float] | None = typer.Option(
        None, "--at", help="Seconds into the clip: the forecast shown then (repeatable; default every 2 s)."
    ),
    person: list[int] | None = typer.Option(None, "--person", help="Only these track ids (repeatable)."),
) -> None:
    """Export a run's forecasts as BVH animations and/or a top-down map of everyone's paths.

    --bvh: each person's observed motion and forecasts as BVH (SMPL skeleton, metres, y up, 25 fps),
    person_<id>_observed.bvh and person_<id>_forecast_<t>s.bvh (10 observed + 25 forecast frames);
    --map: a PNG of everyone's paths and forecasts seen from above."""
    from vidforecast.outputs.bvh import read_forecasts

    planned: list[Planned] = []
    notes: list[str] = []
    try:
        if bvh is None and map_png is None:
            raise InputError(None, "export needs --bvh OUT_DIR, --map PNG or both")
        if map_png is not None:
            _check_map_target(map_png, forecasts)
        run = read_forecasts(forecasts)
        ids = _persons(run, person)
        times = _times(run, at)
        _check_shown(run, ids, times, explicit=bool(at))  # before any work on the files
        if bvh is not None:
            planned, notes = plan(run, bvh, ids, times, explicit=bool(at))
        picture = (map_png, map_picture(run, ids, times)) if map_png is not None else None
        if bvh is not None:
            write_all(planned, bvh, forecasts)
        if picture is not None:
            write_png(*picture)
    except InputError as err:
        fail(str(err))
    lines = [*notes, *(p.note for p in planned)]
    if map_png is not None:
        lines.append(f"wrote {map_png}: the paths of {count(len(ids), 'person')} seen from above, {_times_note(times)}")
    for line in lines:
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


def _check_shown(run, ids: list[int], times: list[float], explicit: bool) -> None:
    """A time asked with --at at which none of the persons has a forecast is an InputError (at a default
    time such a person is only noted, by :func:`plan`)."""
    from vidforecast.outputs.bvh import window_at

    if not explicit:
        return
    for t in times:
        if all(window_at(run.persons[pid], t, run.forecast_fps) is None for pid in ids):
            spans = "; ".join(f"person {pid}: {_span(run.persons[pid])}" for pid in ids)
            raise InputError(run.path, f"has no forecast at {t:g} s for the persons asked (their forecasts: {spans})")


def plan(run, out_dir: Path, ids: list[int], times: list[float], explicit: bool) -> tuple[list[Planned], list[str]]:
    """Every file to write and the notes on what is left out (a person with no forecast at a time);
    ``explicit``: the times were asked with --at, and are checked (:func:`_check_shown`)."""
    from vidforecast.outputs.bvh import bvh_text, forecast_motion, observed_track, window_at

    _check_shown(run, ids, times, explicit)
    planned: list[Planned] = []
    notes: list[str] = []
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
            path = Path(out_dir) / f"person_{pid}_forecast_{time_name(t)}s.bvh"
            a = w.step - first - 8  # the window's first frame in the observed file (1-based)
            note = (
                f"wrote {path}: person {pid}'s forecast made at {w.time_s:.2f} s, frames 1-10 observed "
                f"(frames {a}-{a + 9} of person_{pid}_observed.bvh), 11-35 forecast"
            )
            planned.append(Planned(path, bvh_text(*forecast_motion(w), run.up_camera, fps), note))
    return planned, notes


def write_all(planned: list[Planned], out_dir: Path, source: Path) -> None:
    """Write every planned file, after checking all targets and locking them (all or none): each to a
    temporary file, and only once all are written is each renamed onto its target."""
    import contextlib

    from vidforecast.core.files import (
        atomic_path,
        check_not_overwriting,
        check_output_file,
        claim_outputs,
        ensure_writable_folder,
        release_output,
    )

    ensure_writable_folder(Path(out_dir) / "person.bvh")
    targets = [p.path for p in planned]
    for target in targets:
        if Path(target).is_symlink():  # a name the export chose, not the user: a link there was planted
            raise InputError(
                target,
                f"is a symlink (to {os.path.realpath(target)}); --bvh does not write through links in its folder, "
                "so nothing was written; remove the link or pass another folder",
            )
        check_output_file(target, "--bvh")
    check_not_overwriting([(t, "--bvh") for t in targets], [(Path(source), "the forecasts file")])
    claim_outputs(targets)
    try:
        with contextlib.ExitStack() as renames:  # a failure at any file removes every temporary file
            for p in planned:
                renames.enter_context(atomic_path(p.path)).write_text(p.text)
    finally:
        for target in targets:
            release_output(target)


# --- the top-down map (--map) --------------------------------------------------------------------


def _times_note(times: list[float]) -> str:
    shown = ", ".join(f"{t:g}" for t in times[:6]) + (", ..." if len(times) > 6 else "")
    return f"forecasts made at {shown} s" if times else "no forecast times (the clip is under 2 s)"


def _check_map_target(target: Path, source: Path) -> None:
    """The --map target names a PNG file that can be written and is not the forecasts file."""
    check_png_target(target, "--map", [(Path(source), "the forecasts file")])


def map_picture(run, ids: list[int], times: list[float]):
    """The whole clip's top-down map (H, W, 3) uint8 BGR: each person's observed path and the forecasts
    shown at ``times``, on the ground of the JSON's recorded up direction."""
    from vidforecast.outputs.bvh import observed_track, window_at, world_turn
    from vidforecast.outputs.topdown_map import ClipPath, clip_map, ground_xz_m

    r_cw = world_turn(run.up_camera)
    paths = []
    for pid in ids:
        windows = run.persons[pid]
        if not windows:
            continue
        track = observed_track(windows)
        shown = [w for w in (window_at(windows, t, run.forecast_fps) for t in times) if w is not None]
        forecasts = [
            (ground_xz_m(w.observed_translation_m[-1], r_cw), ground_xz_m(w.translation_m, r_cw)) for w in shown
        ]
        paths.append(ClipPath(pid, ground_xz_m(track.translation_m, r_cw), track.interpolated, forecasts))
    lines = [
        f"{Path(run.path).name}: the ground seen from above, the camera at the bottom",
        "dim: the paths observed (thin across gaps), an arrow where they end",
        f"bright: {_times_note(times)}, 1 s ahead, a dot every 0.2 s",
    ]
    return clip_map(paths, None, lines)
