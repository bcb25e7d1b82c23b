"""Memory on long clips (issue 13): what ``run`` holds grows with the forecasts kept, not with their
intermediates, and the JSON is written without building it in memory."""

from __future__ import annotations

import json
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from helpers.camera import INTR
from helpers.tracking import scene, walker

from vidforecast.core.video import VideoInfo
from vidforecast.forecast.track_forecast import forecast_track
from vidforecast.forecast.weights import DEFAULT_WEIGHTS, load_model
from vidforecast.geometry.trajectory import trajectory_of
from vidforecast.outputs.export import document, keep_forecasts, write_document, write_forecasts
from vidforecast.tracking.tracker import track

MB = 2**20


@pytest.mark.slow  # about a minute and a half on this 2-core machine
def test_forecasting_a_long_track_holds_little_more_than_its_result(tmp_path):
    model = load_model(DEFAULT_WEIGHTS)
    mocap, _ = scene({"a": dict(enumerate(walker(1500, (-1.5, 1.5), (5.0, 5.0), 0.3)))})
    (tr,) = track(mocap, 25.0)
    traj = trajectory_of(tr, 25.0, INTR, True)
    info = VideoInfo(Path("long.mp4"), 25.0, INTR.width, INTR.height, 1500)
    tracemalloc.start()
    try:
        p = forecast_track(model, tr, traj, info, INTR)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    kept = sum(getattr(p, name).nbytes for name in p.PER_FORECAST)
    assert p.n_forecasts > 1400
    assert kept / p.n_forecasts < 30_000  # float32: about 28 KB a forecast
    # measured: 39 MB kept, 73 MB peak (71 without the still gate); all windows at once in float64 took
    # about 5x the result, and the still gate easing 658 forecasts at once 150 MB
    assert peak < kept + 45 * MB, (kept / MB, peak / MB)

    meta = {
        "video": {"path": "long.mp4", "fps": 25.0, "width": INTR.width, "height": INTR.height, "frames": 1500},
        "camera": {"fx": INTR.fx, "fy": INTR.fy, "cx": INTR.cx, "cy": INTR.cy, "focal_source": "--focal"},
        "model": {"name": "2CH-TR", "weights": "w", "sha256": "0" * 64},
        "forecast_fps": 25.0,
        "persons": [p],
    }
    tracemalloc.start()
    try:
        write_forecasts(tmp_path / "streamed.json", **meta)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # measured 22 MB (the schema check's validator, one entry, the file's buffer); the whole document
    # as Python lists is about 0.2 MB a forecast, 300 MB here
    assert peak < 40 * MB, peak / MB
    assert len(json.loads((tmp_path / "streamed.json").read_text())["persons"][0]["forecasts"]) == p.n_forecasts
    few = {**meta, "persons": [keep_forecasts(p, np.arange(p.n_forecasts) < 40)]}
    write_forecasts(tmp_path / "few.json", **few, every=3)
    write_document(tmp_path / "whole.json", document(**few, every=3))
    assert (tmp_path / "few.json").read_bytes() == (tmp_path / "whole.json").read_bytes()
