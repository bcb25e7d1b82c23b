import json

import numpy as np
import pytest
from typer.testing import CliRunner

from vidforecast.cli import app
from vidforecast.forecast import PersonForecasts
from vidforecast.outputs.export import document


def _person(k=3, bad=None):
    arrays = {
        "frames": np.arange(k),
        "time_s": np.arange(k) / 30,
        "observed_pose_aa": np.zeros((k, 10, 72)),
        "observed_translation_m": np.zeros((k, 10, 3)),
        "observed_filled": np.zeros((k, 10), bool),
        "forecast_time_s": np.zeros((k, 25)),
        "pose_aa": np.zeros((k, 25, 72)),
        "translation_m": np.zeros((k, 25, 3)),
        "joints_m": np.zeros((k, 25, 24, 3)),
        "joints_px": np.zeros((k, 25, 24, 2)),
    }
    if bad:
        arrays.update(bad)
    return PersonForecasts(person_id=0, **arrays)


META = {
    "video": {"path": "v.mp4", "fps": 30.0, "width": 64, "height": 48, "frames": 3},
    "camera": {"fx": 80.0, "fy": 80.0, "cx": 32.0, "cy": 24.0},
    "model": {"name": "2CH-TR", "weights": "w", "sha256": "0" * 64},
    "forecast_fps": 25.0,
}


def test_document_follows_the_schema_and_thins():
    doc = document(**META, persons=[_person(5)], every=2)
    assert doc["schema_version"] == "1.0" and len(doc["persons"][0]["forecasts"]) == 3
    json.dumps(doc)


@pytest.mark.parametrize("bad", [{"joints_px": np.zeros((3, 25, 24, 3))}, {"pose_aa": np.full((3, 25, 72), np.nan)}])
def test_wrong_shapes_and_nan_are_refused(bad):
    with pytest.raises(ValueError):
        document(**META, persons=[_person(3, bad)])


def test_schema_command_prints_the_schema():
    out = CliRunner().invoke(app, ["schema"])
    assert out.exit_code == 0 and json.loads(out.output)["properties"]["schema_version"]["const"] == "1.0"
