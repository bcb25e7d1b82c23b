"""The shipped weights on the real CC BY clip of ../shared/video, as `vidforecast score` sees them."""

from __future__ import annotations

from pathlib import Path

import pytest

from vidforecast.evaluation.score import score_file
from vidforecast.inputs.blazepose import estimator_problem
from vidforecast.run.options import RunOptions
from vidforecast.run.pipeline import run_clip

REAL_CLIP = Path(__file__).resolve().parents[3] / "shared" / "video" / "one-by-one-person-detection.mp4"


@pytest.mark.slow
def test_on_real_footage_moving_people_beat_holding_still_and_forecasts_start_where_observed(tmp_path):
    """Figures of docs/results.md#real-footage, with a margin. As ``run`` makes them (people who stood
    still held still): the medians at 0.4 and 1.0 s within 5% of zero-velocity's (2D 1.24 / 1.59
    against 1.21 / 1.57, pelvis 0.043 / 0.054 m against 0.042 / 0.053) and well below the model's own
    (1.6 / 2.1 and 0.049 / 0.061), the moving people's 2D error at 0.4 s (11.1% against 16.0%), the
    90th percentile at 0.4 s (10.8% against 14.2%). The model's own forecasts (--no-hold-still): the
    first-frame jump (0.6x the observed step, the goal 1.5x; 1.6x in stage 2, 4.2x in stage 1), the
    root-relative median at 0.4 s (1.15x zero-velocity's; 1.38x in stage 2). The camera's pitch (27.7)."""
    if not REAL_CLIP.exists():
        pytest.skip("../shared/video is absent (a user machine has no shared footage)")
    if estimator_problem() is not None:
        pytest.skip(estimator_problem())
    from vidforecast.inputs.estimate import estimate_video

    estimate_video(REAL_CLIP, tmp_path / "mocap")
    res = {}
    for hold in (True, False):
        js = tmp_path / f"real_{hold}.json"
        opts = RunOptions(json_out=js, json_every=1, mocap_dir=tmp_path / "mocap", quiet=True, hold_still=hold)
        run_clip(REAL_CLIP, opts)
        res[hold] = score_file(js)
    i04, i10 = (res[True]["horizons_s"].index(h) for h in (0.4, 1.0))
    models = res[True]["models"]
    for key in ("joints_2d_pct_bbox", "pelvis_3d_m"):
        ours, zv = models["2CH-TR"][key]["median"], models["zero-velocity"][key]["median"]
        assert ours[i04] < 1.05 * zv[i04] and ours[i10] < 1.05 * zv[i10], (key, ours, zv)
        own = res[False]["models"]["2CH-TR"][key]["median"]
        assert ours[i04] < 0.95 * own[i04] and ours[i10] < 0.95 * own[i10], (key, ours, own)
    moving = res[True]["by_motion"]["moving"]["models"]
    ours, still = moving["2CH-TR"]["joints_2d_pct_bbox"], moving["zero-velocity"]["joints_2d_pct_bbox"]
    assert ours["median"][i04] < 0.85 * still["median"][i04], (ours, still)
    p90 = {m: models[m]["joints_2d_pct_bbox"]["p90"][i04] for m in ("2CH-TR", "zero-velocity")}
    assert p90["2CH-TR"] < p90["zero-velocity"], p90
    jump = res[False]["first_frame_jump"]
    assert jump["median_mm"] < 1.5 * jump["observed_step_median_mm"], jump
    own = res[False]["models"]
    rel = {m: own[m]["root_relative_mm"]["median"][i04] for m in ("2CH-TR", "zero-velocity")}
    assert rel["2CH-TR"] < 1.25 * rel["zero-velocity"], rel
    import json

    camera = json.loads((tmp_path / "real_True.json").read_text())["camera"]
    assert camera["up_source"] == "estimated" and 15 < camera["pitch_deg"] < 45, camera
