import json

import jsonschema
import numpy as np
import pytest
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.forecast.predict import PersonForecasts
from vidforecast.outputs.export import document, schema


def _person(k=3, frames_per=2, bad=None):
    """``k`` distinct forecasts at grid steps 9.., each shown at ``frames_per`` video frames."""
    steps = 9 + np.arange(k)
    arrays = {
        "frames": np.arange(k * frames_per),
        "frame_forecast": np.repeat(np.arange(k), frames_per),
        "steps": steps,
        "time_s": steps / 25,
        "observed_time_s": (steps[:, None] + np.arange(-9, 1)) / 25,
        "observed_pose_aa": np.zeros((k, 10, 72)),
        "observed_translation_m": np.tile([0.0, 0.0, 3.0], (k, 10, 1)),  # 3 m in front of the camera
        "observed_filled": np.zeros((k, 10), bool),
        "observed_joints_m": np.zeros((k, 10, 24, 3)),
        "observed_joints_px": np.zeros((k, 10, 24, 2)),
        "forecast_time_s": (steps[:, None] + np.arange(1, 26)) / 25,
        "pose_aa": np.zeros((k, 25, 72)),
        "translation_m": np.tile([0.0, 0.0, 3.0], (k, 25, 1)),
        "joints_m": np.zeros((k, 25, 24, 3)),
        "joints_px": np.zeros((k, 25, 24, 2)),
    }
    if bad:
        arrays.update(bad)
    return PersonForecasts(person_id=0, **arrays)


META = {
    "video": {"path": "v.mp4", "fps": 30.0, "width": 64, "height": 48, "frames": 10},
    "camera": {"fx": 80.0, "fy": 80.0, "cx": 32.0, "cy": 24.0},
    "model": {"name": "2CH-TR", "weights": "w", "sha256": "0" * 64, "backend": "torch", "hold_still": None},
    "forecast_fps": 25.0,
}


def test_document_follows_the_schema_stores_each_forecast_once_and_thins():
    doc = document(**META, persons=[_person(5)])
    jsonschema.validate(doc, schema())  # every entry, not just the first
    fcs = doc["persons"][0]["forecasts"]
    assert doc["schema_version"] == "2.0" and len(fcs) == 5
    assert [f["id"] for f in fcs] == list(range(9, 14)) and fcs[1]["frames"] == [2, 3]
    assert fcs[0]["time_s"] == fcs[0]["observed"]["time_s"][-1] == 0.36
    thin = document(**META, persons=[_person(5)], every=2)["persons"][0]["forecasts"]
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
        document(**META, persons=[_person(3, bad=bad)])


def test_per_frame_view_has_one_row_per_video_frame():
    p = _person(3, frames_per=2, bad={"translation_m": np.arange(3.0)[:, None, None] * np.ones((3, 25, 3))})
    view = p.per_frame()
    assert len(view.steps) == len(view.frames) == 6 and list(view.frame_forecast) == list(range(6))
    assert list(view.steps) == [9, 9, 10, 10, 11, 11] and view.translation_m[3, 0, 0] == 1.0


def test_schema_command_prints_the_schema():
    out = CliRunner().invoke(app, ["schema"])
    assert out.exit_code == 0 and json.loads(out.output)["properties"]["schema_version"]["const"] == "2.0"
