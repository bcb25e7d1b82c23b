"""The JSON export of ``vidforecast run --json``: a versioned document checked against its schema.

The schema ships with the package (``vidforecast/outputs/forecast_schema.json``; ``vidforecast
schema`` prints it). Arrays are rounded (metres to 0.1 mm, radians to 1e-5, pixels to 0.01).

Version 2.0 stores each distinct forecast once (one per 25 fps grid time with 10 samples of
history), with the video frames that show it, and the observed window's times and joints.

Values no camera could show are refused before anything is drawn or written (:func:`refusals`):
NaN or infinite values, a pelvis at or behind the camera (depth at most ``MIN_DEPTH_M``) and joints
projected more than ``MAX_FRAMES_OFF`` image sizes away. ``run`` drops such a forecast with a note
(``pipeline.forecast_track``) rather than failing the whole run: one bad detection or window should
not cost a long video its other forecasts, and the note says which frames lost theirs.
:func:`document` still refuses any NaN or infinite value (``ValueError``) as the last guard.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the forecaster's output; imported for types only, so `vidforecast schema` loads no torch
    from vidforecast.forecast.predict import PersonForecasts

SCHEMA_VERSION = "2.0"
# What score and export read: a forecast JSON of at most MAX_JSON_BYTES (run writes about 0.2 MB per person
# and second of video by default, 1 MB with --json-every 1: 2 GiB is over half an hour of one person at that),
# holding values within these bounds (check_values), so that nothing derived from them grows without bound.
MAX_JSON_BYTES = 2 * 1024**3
FPS_RANGE = (1.0, 240.0)  # video.fps (the rates run reads) and forecast_fps
MAX_VIDEO_S = 24 * 3600.0  # video.frames / video.fps
MAX_IMAGE_PX = 100_000  # video.width and video.height
MAX_PERSON_ID = 10**9
TIME_SLACK_S = 60.0  # times may lie this far outside the clip
MAX_METRES = 1e4  # translations and joints (no camera shows a person 10 km away)
MAX_PIXELS = 1e7  # projected joints, the focal lengths and the principal point
MAX_RADIANS = 1e4  # axis-angle components
MIN_DEPTH_M = 0.05  # a pelvis this near the camera, or behind it, is no person the video shows
MAX_FRAMES_OFF = 10.0  # joints beyond 10x the image's width or height (in pixels) are no projection of one


def schema() -> dict:
    return json.loads(resources.files("vidforecast.outputs").joinpath("forecast_schema.json").read_text())


def validate(doc: dict) -> None:
    """Raise ``jsonschema.ValidationError`` if ``doc`` does not follow the schema."""
    import jsonschema

    jsonschema.validate(doc, schema())


def read_json(path: Path, what: str, command: str = "this command") -> dict:
    """A forecast JSON's text parsed, one sentence when it cannot be read, is not JSON or has no
    ``schema_version`` (``what``: how the reading command names the file; ``command``: its name, for
    the sentence's hint at the file it reads)."""
    from vidforecast.core.errors import InputError
    from vidforecast.core.files import check_regular_file, not_text_error

    reads = f"{command} reads the JSON that `vidforecast run {{video}} --json FILE` writes"
    if Path(path).exists():  # a FIFO would block the read forever, a link to /dev/zero fill memory
        check_regular_file(path, f"a {what} file", MAX_JSON_BYTES)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise InputError(path, "does not exist") from err
    except UnicodeDecodeError:  # a video given for the JSON of its run, most often
        raise not_text_error(path, f"a {what}", reads) from None
    except OSError as err:
        raise InputError(path, f"cannot be read ({err.strerror or err})") from err
    try:
        doc = json.loads(text, object_hook=_arrays_hook)
    except json.JSONDecodeError as err:
        where = f"{err.msg} at line {err.lineno}, column {err.colno}"
        raise InputError(path, f"is not JSON ({where}); {reads.format(video='VIDEO')}") from err
    except RecursionError:
        raise InputError(path, "is not a forecast JSON: its arrays or objects are nested too deep to read") from None
    del text
    if not isinstance(doc, dict) or "schema_version" not in doc:
        raise InputError(path, f"is not a vidforecast {what} (it has no schema_version); {reads.format(video='VIDEO')}")
    return doc


# an observed or forecast block's arrays: read as numpy arrays (_arrays_hook)
_ARRAY_KEYS = frozenset(("time_s", "translation_m", "pose_aa", "filled", "joints_m", "joints_px"))


def _arrays_hook(obj: dict) -> dict:
    """json's object_hook: an observed or forecast block's lists become numpy arrays as soon as the block is
    parsed, so a long clip's file takes about its own size in memory, not ten times that as Python floats.
    A list that makes no numeric array (ragged, holding text) stays a list, for the readers to refuse."""
    if "joints_m" in obj or "pose_aa" in obj:
        for key, value in obj.items():
            if key in _ARRAY_KEYS and isinstance(value, list):
                try:
                    a = np.asarray(value)
                except (ValueError, OverflowError, TypeError):
                    continue
                if a.dtype.kind in "biuf":
                    obj[key] = a
    return obj


def _plain(value):
    """``value`` with its numpy arrays as lists again (for jsonschema)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value.tolist() if isinstance(value, np.ndarray) else value


def validate_sampled(path: Path, doc: dict) -> None:
    """The schema check on the document with each person's first forecast only (all entries take about
    a minute for 8 s of video; readers check the arrays they use one by one), then the bounds of every
    entry's values (:func:`check_values`); one sentence if either fails."""
    import jsonschema

    from vidforecast.core.errors import InputError

    sample = doc
    persons = doc.get("persons")
    if isinstance(persons, list) and all(isinstance(p, dict) and isinstance(p.get("forecasts"), list) for p in persons):
        sample = {**doc, "persons": [{**p, "forecasts": _plain(p["forecasts"][:1])} for p in persons]}
    try:
        jsonschema.validate(sample, schema())
    except jsonschema.ValidationError as err:
        where = "/".join(str(k) for k in err.absolute_path) or "the top level"
        message = err.message if len(err.message) <= 120 else err.message[:117] + "..."
        raise InputError(
            path, f"does not follow the forecast schema {SCHEMA_VERSION} (at {where}: {message})"
        ) from None
    check_values(path, doc)


def _refuse(path: Path, where: str, value, lo: float, hi: float, unit: str = "") -> None:
    from vidforecast.core.errors import InputError

    shown = f"{value:g}" if isinstance(value, float) else str(value)
    raise InputError(
        path, f"holds a value no run writes ({where} is {shown}; it must be between {lo:g} and {hi:g}{unit})"
    )


def _within(path: Path, where: str, value, lo: float, hi: float, unit: str = "") -> None:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and lo <= value <= hi):
        _refuse(path, where, value, lo, hi, unit)


def _array_within(path: Path, where: str, a, bound: float, unit: str) -> None:
    """A numeric array's values are finite and within +-``bound`` (anything else is the readers' to refuse)."""
    if isinstance(a, np.ndarray) and a.size and a.dtype.kind in "iuf":
        worst = float(np.max(np.abs(a)))
        if not worst <= bound:  # also NaN
            bad = a.flat[int(np.argmax(~np.isfinite(a) | (np.abs(a) > bound)))]
            _refuse(path, where, float(bad), -bound, bound, unit)


def check_values(path: Path, doc: dict) -> None:
    """Every entry's numbers within bounds no run's output leaves (cheap: a few numpy calls per entry), so
    what score and export derive from them (a clip's default times, a track's grid, a map's extent) stays
    bounded. Called on a document that follows the schema at its top and in each person's first entry."""
    video, camera, grid_fps = doc["video"], doc["camera"], doc["forecast_fps"]
    _within(path, "video.fps", video["fps"], *FPS_RANGE, " frames per second")
    _within(path, "forecast_fps", grid_fps, *FPS_RANGE, " frames per second")
    for key in ("width", "height"):
        _within(path, f"video.{key}", video[key], 1, MAX_IMAGE_PX, " pixels")
    max_frames = int(MAX_VIDEO_S * video["fps"])
    _within(path, "video.frames", video["frames"], 0, max_frames, f" ({MAX_VIDEO_S / 3600:g} hours at its fps)")
    for key in ("fx", "fy", "cx", "cy"):
        _within(path, f"camera.{key}", camera[key], -MAX_PIXELS, MAX_PIXELS, " pixels")
    for k, v in enumerate(camera.get("up_camera", [])):
        _within(path, f"camera.up_camera[{k}]", v, -1e3, 1e3)
    duration = video["frames"] / video["fps"]
    t_lo, t_hi = -TIME_SLACK_S, duration + TIME_SLACK_S
    max_step = int(math.ceil((duration + 1.0) * grid_fps))
    bounds = {"translation_m": (MAX_METRES, " m"), "joints_m": (MAX_METRES, " m"), "joints_px": (MAX_PIXELS, " px")}
    bounds |= {"pose_aa": (MAX_RADIANS, " rad"), "time_s": (max(abs(t_lo), t_hi), " s")}
    for p in doc["persons"]:
        _within(path, "a person's id", p["id"], 0, MAX_PERSON_ID)
        for n, e in enumerate(p["forecasts"]):
            if not isinstance(e, dict):
                from vidforecast.core.errors import InputError

                raise InputError(
                    path,
                    f"does not follow the forecast schema (person {p['id']}: entry {n} of its forecasts is no object)",
                )
            where = f"person {p['id']}, forecast {e.get('id', n)}"
            _within(path, f"{where}: id", e.get("id"), 0, max_step, " (the clip's grid steps)")
            if "time_s" in e:
                _within(path, f"{where}: time_s", e["time_s"], t_lo, t_hi, " s (the clip's times)")
            frames = e.get("frames")
            if isinstance(frames, list) and frames:
                if not all(isinstance(f, int) and not isinstance(f, bool) for f in frames):
                    _refuse(path, f"{where}: frames", frames[:3], 0, video["frames"] - 1, " (its video frames)")
                lo, hi = min(frames), max(frames)
                if lo < 0 or hi >= max(video["frames"], 1):
                    _refuse(path, f"{where}: frames", lo if lo < 0 else hi, 0, video["frames"] - 1, " (its frames)")
            for block in ("observed", "forecast"):
                arrays = e.get(block)
                if isinstance(arrays, dict):
                    for key, (bound, unit) in bounds.items():
                        _array_within(path, f"{where}: {block}.{key}", arrays.get(key), bound, unit)


def _r(a: np.ndarray, decimals: int) -> list:
    return np.round(np.asarray(a, dtype=np.float64), decimals).tolist()


def _shapes(k: int, f: int, n_obs: int = 10, n_fut: int = 25) -> dict[str, tuple[int, ...]]:
    """The schema's shape of every array of a person with ``k`` forecasts shown at ``f`` video frames."""
    return {
        "frames": (f,),
        "frame_forecast": (f,),
        "steps": (k,),
        "time_s": (k,),
        "observed_time_s": (k, n_obs),
        "observed_pose_aa": (k, n_obs, 72),
        "observed_translation_m": (k, n_obs, 3),
        "observed_filled": (k, n_obs),
        "observed_joints_m": (k, n_obs, 24, 3),
        "observed_joints_px": (k, n_obs, 24, 2),
        "forecast_time_s": (k, n_fut),
        "pose_aa": (k, n_fut, 72),
        "translation_m": (k, n_fut, 3),
        "joints_m": (k, n_fut, 24, 3),
        "joints_px": (k, n_fut, 24, 2),
    }


def check_shapes(p: PersonForecasts) -> None:
    """Every forecast entry has the schema's shapes (checked on the arrays, for all entries at once),
    the forecasts are distinct and every frame refers to one of them."""
    for name, shape in _shapes(len(p.steps), len(p.frames)).items():
        a = np.asarray(getattr(p, name))
        if a.shape != shape:
            raise ValueError(f"person {p.person_id}: {name} has shape {a.shape}, the schema wants {shape}")
        if np.issubdtype(a.dtype, np.floating) and not np.isfinite(a).all():
            raise ValueError(f"person {p.person_id}: {name} holds NaN or inf values")
    if len(np.unique(p.steps)) != len(p.steps):
        raise ValueError(f"person {p.person_id}: two forecasts share a grid step")
    rows = np.asarray(p.frame_forecast)
    if len(rows) and (rows.min() < 0 or rows.max() >= len(p.steps)):
        raise ValueError(f"person {p.person_id}: a frame refers to a forecast that is not there")


def refusals(p: PersonForecasts, width: int, height: int) -> dict[str, np.ndarray]:
    """Why forecasts cannot be exported: reason -> (K,) bool, True for each forecast refused for it.

    A forecast is refused when any of its arrays holds NaN or inf, when its pelvis (observed or
    forecast) is at most ``MIN_DEPTH_M`` in front of the camera, or when a joint's pixel (observed
    or forecast) is beyond ``MAX_FRAMES_OFF`` times the image's width or height from the origin.
    """
    k = len(p.steps)
    finite = np.ones(k, dtype=bool)
    for name in p.PER_FORECAST:
        a = np.asarray(getattr(p, name))
        if np.issubdtype(a.dtype, np.floating):
            finite &= np.isfinite(a.reshape(k, -1)).all(axis=1)
    with np.errstate(invalid="ignore"):
        depth = np.concatenate([p.observed_translation_m[..., 2], p.translation_m[..., 2]], axis=1)
        behind = finite & ~(depth > MIN_DEPTH_M).all(axis=1)
        px = np.concatenate([p.observed_joints_px, p.joints_px], axis=1).reshape(k, -1, 2)
        off = finite & ~(np.abs(px) <= MAX_FRAMES_OFF * np.array([width, height])).all(axis=(1, 2))
    return {
        "NaN or infinite values": ~finite,
        f"a pelvis at or behind the camera (depth <= {MIN_DEPTH_M} m)": behind,
        f"joints beyond {MAX_FRAMES_OFF:g}x the image size": off,
    }


def keep_forecasts(p: PersonForecasts, keep: np.ndarray) -> PersonForecasts:
    """The forecasts ``keep`` (K,) bool marks, and the video frames that show one of them."""
    keep = np.asarray(keep, dtype=bool)
    rows = np.asarray(p.frame_forecast, dtype=np.int64)
    shown = keep[rows]
    arrays = {name: np.asarray(getattr(p, name))[keep] for name in p.PER_FORECAST}
    new_row = np.cumsum(keep) - 1
    return replace(p, frames=np.asarray(p.frames)[shown], frame_forecast=new_row[rows[shown]], **arrays)


def drop_forecasts(p: PersonForecasts, reasons: dict[str, np.ndarray]) -> tuple[PersonForecasts, list[str]]:
    """``p`` without the forecasts any of ``reasons`` (reason -> (K,) bool) marks, and a note per
    reason that dropped some (each forecast counted under its first reason), naming their frames."""
    dropped = np.zeros(len(p.steps), dtype=bool)
    notes = []
    for reason, mask in reasons.items():
        new = np.asarray(mask, dtype=bool) & ~dropped
        if new.any():
            frames = np.asarray(p.frames)[new[np.asarray(p.frame_forecast, dtype=np.int64)]]
            shown = f" (frames {frame_ranges(frames)})" if len(frames) else ""
            plural = "s" if new.sum() > 1 else ""
            notes.append(f"person {p.person_id}: {int(new.sum())} forecast{plural} dropped{shown}: {reason}")
        dropped |= new
    return (keep_forecasts(p, ~dropped) if dropped.any() else p), notes


def frame_ranges(frames: np.ndarray) -> str:
    """Sorted frame numbers as ranges: [3, 4, 5, 9] -> '3-5, 9'."""
    f = np.asarray(frames, dtype=np.int64)
    starts = np.r_[0, np.flatnonzero(np.diff(f) > 1) + 1]
    ends = np.r_[starts[1:] - 1, len(f) - 1]
    return ", ".join(str(f[a]) if a == b else f"{f[a]}-{f[b]}" for a, b in zip(starts, ends))


def forecast_json(p: PersonForecasts, k: int, frames: list[int]) -> dict:
    """Forecast ``k`` of ``p`` as one JSON entry (``vidforecast schema``), shown at ``frames``."""
    return {
        "id": int(p.steps[k]),
        "time_s": round(float(p.time_s[k]), 4),
        "frames": frames,
        "observed": {
            "time_s": _r(p.observed_time_s[k], 4),
            "translation_m": _r(p.observed_translation_m[k], 4),
            "pose_aa": _r(p.observed_pose_aa[k], 5),
            "filled": [bool(v) for v in p.observed_filled[k]],
            "joints_m": _r(p.observed_joints_m[k], 4),
            "joints_px": _r(p.observed_joints_px[k], 2),
        },
        "forecast": {
            "time_s": _r(p.forecast_time_s[k], 4),
            "pose_aa": _r(p.pose_aa[k], 5),
            "translation_m": _r(p.translation_m[k], 4),
            "joints_m": _r(p.joints_m[k], 4),
            "joints_px": _r(p.joints_px[k], 2),
        },
    }


def person_json(p: PersonForecasts, every: int = 1) -> dict:
    """One person: every ``every``-th distinct forecast, each with the video frames that show it."""
    shown = _frames_shown(p)
    keep = range(0, len(p.steps), max(1, every))
    return {"id": int(p.person_id), "forecasts": [forecast_json(p, k, shown.get(k, [])) for k in keep]}


def _check_persons(persons: list[PersonForecasts], width: int, height: int) -> None:
    for p in persons:
        check_shapes(p)
        refused = {why: int(mask.sum()) for why, mask in refusals(p, width, height).items()}
        if any(refused.values()):  # run drops these first (drop_forecasts); a caller that did not is stopped here
            raise ValueError(f"person {p.person_id}: forecasts no camera could show: {refused}")


def _frames_shown(p: PersonForecasts) -> dict[int, list[int]]:
    shown: dict[int, list[int]] = {}
    for f, k in zip(np.asarray(p.frames).tolist(), np.asarray(p.frame_forecast).tolist()):
        shown.setdefault(int(k), []).append(int(f))
    return shown


def document(
    video: dict, camera: dict, model: dict, forecast_fps: float, persons: list[PersonForecasts], every: int = 1
) -> dict:
    """The whole document as one dict (checked against the schema with each person's first entry)."""
    _check_persons(persons, video["width"], video["height"])
    doc: dict = {
        "schema_version": SCHEMA_VERSION,
        "video": video,
        "camera": camera,
        "model": model,
        "forecast_fps": forecast_fps,
        "persons": [person_json(p, every) for p in persons],
    }
    # Validating every entry of a long video takes longer than the whole run (30 s for 8 s of
    # video); the entries are built alike from arrays whose shapes were just checked, so the
    # schema check covers the document with each person's first entry (tests check it all).
    validate({**doc, "persons": [{**q, "forecasts": q["forecasts"][:1]} for q in doc["persons"]]})
    return doc


def write_document(path: Path, doc: dict) -> None:
    from vidforecast.core.files import write_text_atomic

    write_text_atomic(Path(path), json.dumps(doc, separators=(",", ":")) + "\n")


def write_forecasts(
    path: Path,
    video: dict,
    camera: dict,
    model: dict,
    forecast_fps: float,
    persons: list[PersonForecasts],
    every: int = 1,
    atomic: bool = True,
) -> None:
    """The same bytes as ``write_document(path, document(...))``, written entry by entry: a long clip's
    document as Python lists would take several times the memory of its arrays (about 0.2 MB per
    forecast), so no more than one entry is ever held. Checked like :func:`document` first.
    ``atomic=False``: ``path`` is already a temporary file of the caller's (``run``'s), written as it is."""
    from vidforecast.core.files import atomic_path

    _check_persons(persons, video["width"], video["height"])
    head: dict = {"schema_version": SCHEMA_VERSION, "video": video, "camera": camera, "model": model}
    head["forecast_fps"] = forecast_fps
    first = [
        {
            "id": int(p.person_id),
            "forecasts": [forecast_json(p, 0, _frames_shown(p).get(0, []))] if len(p.steps) else [],
        }
        for p in persons
    ]
    validate({**head, "persons": first})
    dumps = functools.partial(json.dumps, separators=(",", ":"))
    target = atomic_path(Path(path)) if atomic else contextlib.nullcontext(Path(path))
    with target as tmp, open(tmp, "w") as out:
        out.write(dumps(head)[:-1] + ',"persons":[')
        for i, p in enumerate(persons):
            shown = _frames_shown(p)
            out.write(("," if i else "") + f'{{"id":{int(p.person_id)},"forecasts":[')
            for n, k in enumerate(range(0, len(p.steps), max(1, every))):
                out.write(("," if n else "") + dumps(forecast_json(p, k, shown.get(k, []))))
            out.write("]}")
        out.write("]}\n")
