"""Reading a forecast JSON of ``vidforecast run --json`` (schema 2.0) back into arrays, for ``score``.

Any file that is not one (not JSON, another ``schema_version``, not following the schema) is an
:class:`~vidforecast.core.errors.InputError`: one sentence naming the file. The schema check covers
the document with each person's first forecast (checking every entry with jsonschema takes about
a minute for 8 s of video); every entry's arrays are then checked for their shapes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vidforecast.core.errors import InputError
from vidforecast.outputs.export import SCHEMA_VERSION, read_json, validate_sampled

N_OBSERVED, N_FUTURE = 10, 25  # the schema's window


@dataclass
class PersonRun:
    """One person's distinct forecasts, in grid-step order (camera frame, metres, pixels).

    steps: (K,) grid step of each forecast's last observed frame; filled: (K, 10) bool
    observed_m: (K, 10, 24, 3); observed_px: (K, 10, 24, 2)
    forecast_m: (K, 25, 24, 3); forecast_px: (K, 25, 24, 2)
    """

    id: int
    steps: np.ndarray
    filled: np.ndarray
    observed_m: np.ndarray
    observed_px: np.ndarray
    forecast_m: np.ndarray
    forecast_px: np.ndarray


@dataclass
class RunForecasts:
    """The forecasts of one run: its file, the grid rate and every person's forecasts."""

    path: str
    forecast_fps: float
    persons: list[PersonRun]
    # the JSON's model name (siMLPe for `run --model simlpe`), "+ still gate" where still people were held
    forecaster: str = "2CH-TR"
    video_fps: float | None = None  # the video's frame rate (frames are video frames, grid steps 25 fps)


def _check_version_and_schema(path: Path, doc: dict) -> None:
    version = doc["schema_version"]
    if version == "1.0":
        raise InputError(
            path, "is a schema 1.0 forecast JSON, which score cannot read; re-run `vidforecast run VIDEO --json FILE`"
        )
    if not isinstance(version, str):  # 2.0 written as a number reads back as the same text
        kind = type(version).__name__
        raise InputError(path, f'has schema_version {version!r}, a {kind}; it must be the string "{SCHEMA_VERSION}"')
    if version != SCHEMA_VERSION:
        raise InputError(path, f"has schema_version {version!r}, not the {SCHEMA_VERSION} that score reads")
    validate_sampled(path, doc)


def _stack(path: Path, person: int, entries: list[dict], keys: tuple[str, str], shape: tuple[int, ...]) -> np.ndarray:
    """One array over every forecast entry, e.g. ("observed", "joints_m") -> (K, 10, 24, 3)."""
    problem = f"does not follow the forecast schema (person {person}: a forecast's {'.'.join(keys)} is missing"
    problem += f", not numbers or not of shape {shape})"
    try:
        a = np.asarray([e[keys[0]][keys[1]] for e in entries], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise InputError(path, problem) from None
    if a.shape != (len(entries), *shape) or not np.isfinite(a).all():
        raise InputError(path, problem)
    return a


def _person(path: Path, p: dict) -> PersonRun:
    entries = p["forecasts"]
    try:
        steps = np.asarray([int(e["id"]) for e in entries], dtype=np.int64)
    except (KeyError, TypeError, ValueError):
        raise InputError(
            path, f"does not follow the forecast schema (person {p['id']}: a forecast lacks its id)"
        ) from None
    if len(np.unique(steps)) != len(steps):
        raise InputError(path, f"holds two forecasts of person {p['id']} with the same id")
    order = np.argsort(steps)
    filled = _stack(path, p["id"], entries, ("observed", "filled"), (N_OBSERVED,)).astype(bool)
    arrays = [
        _stack(path, p["id"], entries, ("observed", "joints_m"), (N_OBSERVED, 24, 3)),
        _stack(path, p["id"], entries, ("observed", "joints_px"), (N_OBSERVED, 24, 2)),
        _stack(path, p["id"], entries, ("forecast", "joints_m"), (N_FUTURE, 24, 3)),
        _stack(path, p["id"], entries, ("forecast", "joints_px"), (N_FUTURE, 24, 2)),
    ]
    return PersonRun(int(p["id"]), steps[order], filled[order], *(a[order] for a in arrays))


def load_run(path: Path) -> RunForecasts:
    """The forecasts of ``path``; :class:`InputError` if it is not a schema 2.0 forecast JSON."""
    doc = read_json(path, "forecast JSON", "score")
    _check_version_and_schema(path, doc)
    # a person without forecasts (all dropped, or thinned away) has nothing to score
    persons = [_person(path, p) for p in doc["persons"] if p["forecasts"]]
    name = str(doc["model"].get("name", "2CH-TR"))
    if doc["model"].get("hold_still"):  # the forecasts of people who stood still are held, not the model's
        name += " + still gate"
    video_fps = float(doc["video"]["fps"]) if isinstance(doc.get("video"), dict) and "fps" in doc["video"] else None
    return RunForecasts(str(path), float(doc["forecast_fps"]), persons, name, video_fps)


MATCH_MIN_STEPS = 10  # grid steps two runs must share to call two of their people one
MATCH_MAX_PCT_BOX = 10.0  # and the median distance of their pelvis pixels there, in % of box height


def matching_person(p: PersonRun, other: RunForecasts) -> PersonRun | None:
    """The person of ``other`` who is ``p`` (two runs of one clip number people their own way): the
    one whose observed pelvis pixels are nearest ``p``'s at the grid steps both saw, if near enough."""
    mine = {int(s): k for k, s in enumerate(p.steps)}
    best, best_pct = None, MATCH_MAX_PCT_BOX
    for q in other.persons:
        shared = [(mine[int(s)], k) for k, s in enumerate(q.steps) if int(s) in mine]
        if len(shared) < MATCH_MIN_STEPS:
            continue
        a, b = (np.array(i) for i in zip(*shared))
        height = np.ptp(q.observed_px[b, -1, :, 1], axis=-1)
        dist = np.linalg.norm(p.observed_px[a, -1, 0] - q.observed_px[b, -1, 0], axis=-1)
        pct = float(np.median(100.0 * dist / np.maximum(height, 1e-9)))
        if pct < best_pct:
            best, best_pct = q, pct
    return best
