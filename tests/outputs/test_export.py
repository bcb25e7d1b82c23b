import json

import jsonschema
import numpy as np
import pytest
from helpers.forecast_json import META, forecast_person
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.outputs.export import document, schema


def test_document_follows_the_schema_stores_each_forecast_once_and_thins():
    doc = document(**META, persons=[forecast_person(5)])
    jsonschema.validate(doc, schema())  # every entry, not just the first
    fcs = doc["persons"][0]["forecasts"]
    assert doc["schema_version"] == "2.0" and len(fcs) == 5
    assert [f["id"] for f in fcs] == list(range(9, 14)) and fcs[1]["frames"] == [2, 3]
    assert fcs[0]["time_s"] == fcs[0]["observed"]["time_s"][-1] == 0.36
    thin = document(**META, persons=[forecast_person(5)], every=2)["persons"][0]["forecasts"]
    assert [f["id"] for f in thin] == [9, 11, 13] and thin[1]["frames"] == [4, 5]
    json.dumps(doc)


@pytest.mark.parametrize(
    "bad",
    [
        {"joints_px": np.zeros((3, 25, 24, 3))},
        {"pose_aa": np.full((3, 25, 72), np.nan)},
        {"observed_joints_m": np.zeros((3, 10, 24, 2))},
        {"steps": np.array([9, 9, 10])},
        {"frame_forecast": np.array([0, 0, 1, 1, 2, 3])},
    ],
    ids=["shape", "nan", "observed-joints", "repeated-step", "frame-to-nowhere"],
)
def test_wrong_shapes_nan_repeats_and_dangling_frames_are_refused(bad):
    with pytest.raises(ValueError):
        document(**META, persons=[forecast_person(3, bad=bad)])


def test_per_frame_view_has_one_row_per_video_frame():
    p = forecast_person(3, frames_per=2, bad={"translation_m": np.arange(3.0)[:, None, None] * np.ones((3, 25, 3))})
    view = p.per_frame()
    assert len(view.steps) == len(view.frames) == 6 and list(view.frame_forecast) == list(range(6))
    assert list(view.steps) == [9, 9, 10, 10, 11, 11] and view.translation_m[3, 0, 0] == 1.0


def test_schema_command_prints_the_schema():
    out = CliRunner().invoke(app, ["schema"])
    assert out.exit_code == 0 and json.loads(out.output)["properties"]["schema_version"]["const"] == "2.0"
