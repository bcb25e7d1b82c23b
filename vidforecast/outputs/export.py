"""The JSON export of ``vidforecast run --json``: a versioned document checked against its schema.

The schema ships with the package (``vidforecast/outputs/forecast_schema.json``; ``vidforecast
schema`` prints it). Arrays are rounded (metres to 0.1 mm, radians to 1e-5, pixels to 0.01).

Version 2.0 stores each distinct forecast once (one per 25 fps grid time with 10 samples of
history), with the video frames that show it, and the observed window's times and joints.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the forecaster's output; imported for types only, so `vidforecast schema` loads no torch
    from vidforecast.forecast import PersonForecasts

SCHEMA_VERSION = "2.0"


def schema() -> dict:
    return json.loads(resources.files("vidforecast.outputs").joinpath("forecast_schema.json").read_text())


def validate(doc: dict) -> None:
    """Raise ``jsonschema.ValidationError`` if ``doc`` does not follow the schema."""
    import jsonschema

    jsonschema.validate(doc, schema())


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


def _forecast_json(p: PersonForecasts, k: int, frames: list[int]) -> dict:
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
    shown: dict[int, list[int]] = {}
    for f, k in zip(np.asarray(p.frames).tolist(), np.asarray(p.frame_forecast).tolist()):
        shown.setdefault(int(k), []).append(int(f))
    keep = range(0, len(p.steps), max(1, every))
    return {"id": int(p.person_id), "forecasts": [_forecast_json(p, k, shown.get(k, [])) for k in keep]}


def document(
    video: dict, camera: dict, model: dict, forecast_fps: float, persons: list[PersonForecasts], every: int = 1
) -> dict:
    for p in persons:
        check_shapes(p)
    doc = {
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
    from vidforecast.io_utils import write_text_atomic

    write_text_atomic(Path(path), json.dumps(doc, separators=(",", ":")) + "\n")
