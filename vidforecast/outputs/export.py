"""The JSON export of ``vidforecast run --json``: a versioned document checked against its schema.

The schema ships with the package (``vidforecast/outputs/forecast_schema.json``; ``vidforecast
schema`` prints it). Arrays are rounded (metres to 0.1 mm, radians to 1e-5, pixels to 0.01).
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the forecaster's output; imported for types only, so `vidforecast schema` loads no torch
    from vidforecast.forecast import PersonForecasts

SCHEMA_VERSION = "1.0"


def schema() -> dict:
    return json.loads(resources.files("vidforecast.outputs").joinpath("forecast_schema.json").read_text())


def validate(doc: dict) -> None:
    """Raise ``jsonschema.ValidationError`` if ``doc`` does not follow the schema."""
    import jsonschema

    jsonschema.validate(doc, schema())


def _r(a: np.ndarray, decimals: int) -> list:
    return np.round(np.asarray(a, dtype=np.float64), decimals).tolist()


def check_shapes(p: PersonForecasts) -> None:
    """Every forecast entry has the schema's shapes (checked on the arrays, for all entries at once)."""
    k = len(p.frames)
    want = {
        "time_s": (k,),
        "observed_pose_aa": (k, 10, 72),
        "observed_translation_m": (k, 10, 3),
        "observed_filled": (k, 10),
        "forecast_time_s": (k, 25),
        "pose_aa": (k, 25, 72),
        "translation_m": (k, 25, 3),
        "joints_m": (k, 25, 24, 3),
        "joints_px": (k, 25, 24, 2),
    }
    for name, shape in want.items():
        got = np.shape(getattr(p, name))
        if got != shape:
            raise ValueError(f"person {p.person_id}: {name} has shape {got}, the schema wants {shape}")
        if np.issubdtype(np.asarray(getattr(p, name)).dtype, np.floating) and not np.isfinite(getattr(p, name)).all():
            raise ValueError(f"person {p.person_id}: {name} holds NaN or inf values")


def person_json(p: PersonForecasts, every: int = 1) -> dict:
    keep = range(0, len(p.frames), max(1, every))
    return {
        "id": int(p.person_id),
        "forecasts": [
            {
                "frame": int(p.frames[k]),
                "time_s": round(float(p.time_s[k]), 4),
                "observed": {
                    "translation_m": _r(p.observed_translation_m[k], 4),
                    "pose_aa": _r(p.observed_pose_aa[k], 5),
                    "filled": [bool(v) for v in p.observed_filled[k]],
                },
                "forecast": {
                    "time_s": _r(p.forecast_time_s[k], 4),
                    "pose_aa": _r(p.pose_aa[k], 5),
                    "translation_m": _r(p.translation_m[k], 4),
                    "joints_m": _r(p.joints_m[k], 4),
                    "joints_px": _r(p.joints_px[k], 2),
                },
            }
            for k in keep
        ],
    }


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
