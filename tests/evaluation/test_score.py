"""`vidforecast score`: a run's forecasts against what the same run observed later."""

import io
import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from helpers.forecast_json import still_or_moving_doc
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.evaluation.score import HORIZONS_S, MEASURES, MODELS, score_file
from vidforecast.outputs.export import schema

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"


@pytest.fixture(scope="module")
def sample_json(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("score") / "s.json"
    r = CliRunner().invoke(app, ["run", str(SAMPLE), "--no-video", "--json", str(out), "--json-every", "1", "--quiet"])
    assert r.exit_code == 0, r.output
    return out


@pytest.fixture(scope="module")
def sample_score(sample_json) -> dict:
    return score_file(sample_json)


def _independent(doc: dict, model: str) -> dict[str, list[tuple[float, float]]]:
    """(median, p90) per horizon of one measure set, recomputed here from the JSON alone: the target at
    t + h is the last observed frame of the forecast made at t + h, where it was seen."""
    errs = {k: [[] for _ in HORIZONS_S] for k in MEASURES}
    for person in doc["persons"]:
        by_id = {f["id"]: f for f in person["forecasts"]}
        for f in person["forecasts"]:
            for i, h in enumerate(HORIZONS_S):
                later = by_id.get(f["id"] + round(h * 25))
                if later is None or later["observed"]["filled"][-1]:
                    continue
                tm, tpx = np.array(later["observed"]["joints_m"][-1]), np.array(later["observed"]["joints_px"][-1])
                src = f["observed"] if model == "zero-velocity" else f["forecast"]
                row = -1 if model == "zero-velocity" else round(h * 25) - 1
                pm, ppx = np.array(src["joints_m"][row]), np.array(src["joints_px"][row])
                if model == "least-squares-line":
                    pm, ppx = (_polyfit_line_at(f["observed"][k], 9 + round(h * 25)) for k in ("joints_m", "joints_px"))
                box_h = tpx[:, 1].max() - tpx[:, 1].min()
                errs["joints_2d_pct_bbox"][i].append(100 * np.linalg.norm(ppx - tpx, axis=1).mean() / box_h)
                d = pm[0] - tm[0]
                errs["pelvis_3d_m"][i].append(np.linalg.norm(d))
                errs["pelvis_lateral_m"][i].append(np.hypot(d[0], d[1]))
                errs["pelvis_depth_m"][i].append(abs(d[2]))
                rr = np.linalg.norm((pm - pm[0]) - (tm - tm[0]), axis=1).mean() * 1000
                errs["root_relative_mm"][i].append(rr)
    return {k: [(np.median(v), np.percentile(v, 90)) for v in per_h] for k, per_h in errs.items()}


def _polyfit_line_at(observed: list, t: int) -> np.ndarray:
    """np.polyfit's line through the 10 observed frames (each coordinate), read at frame ``t`` of the window."""
    obs = np.array(observed)  # (10, 24, d)
    return np.polyval(np.polyfit(np.arange(len(obs)), obs.reshape(len(obs), -1), 1), t).reshape(obs.shape[1:])


@pytest.mark.parametrize("model", ["zero-velocity", "2CH-TR", "least-squares-line"])
def test_sample_scores_match_an_independent_recomputation(sample_json, sample_score, model):
    doc = json.loads(sample_json.read_text())
    mine = _independent(doc, model)
    for key in MEASURES:
        got = sample_score["models"][model][key]
        want = mine[key]
        assert np.allclose(got["median"], [m for m, _ in want], rtol=1e-4, atol=1e-5), key
        assert np.allclose(got["p90"], [p for _, p in want], rtol=1e-4, atol=1e-5), key


def test_sample_score_json_layout_and_the_model_beats_the_baselines(sample_json, sample_score, tmp_path):
    out = tmp_path / "score.json"
    r = CliRunner().invoke(app, ["score", str(sample_json), "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert "2CH-TR" in r.output and "damped-const-velocity" in r.output and "first-frame jump" in r.output
    res = json.loads(out.read_text())
    assert res["horizons_s"] == [0.2, 0.4, 0.6, 0.8, 1.0] and set(res["models"]) == set(MODELS)
    for model in MODELS:
        assert set(res["models"][model]) == set(MEASURES)
        assert all(len(res["models"][model][k][s]) == 5 for k in MEASURES for s in ("median", "p90"))
    assert set(res["first_frame_jump"]) >= {"median_mm", "observed_step_median_mm"}
    assert [p["id"] for p in res["persons"]] == [0, 1] and all(p["forecasts"] > 100 for p in res["persons"])
    assert set(res["persons"][0]["models"]) == set(MODELS)
    tr, zv = res["models"]["2CH-TR"]["pelvis_3d_m"]["median"], res["models"]["zero-velocity"]["pelvis_3d_m"]["median"]
    assert tr[-1] < zv[-1]  # people walk: holding still is the worse guess a second ahead


@pytest.mark.slow
def test_sample_export_is_v2_with_unique_forecasts_and_frames_that_refer_to_them(sample_json):
    doc = json.loads(sample_json.read_text())
    assert doc["schema_version"] == "2.0"
    # the whole file takes a minute to validate: every 10th forecast of each person, all of its fields
    jsonschema.validate(
        {**doc, "persons": [{**p, "forecasts": p["forecasts"][::10]} for p in doc["persons"]]}, schema()
    )
    fps = doc["video"]["fps"]
    for person in doc["persons"]:
        ids = [f["id"] for f in person["forecasts"]]
        assert ids == list(range(ids[0], ids[0] + len(ids)))  # one per grid step, each once
        shown = [frame for f in person["forecasts"] for frame in f["frames"]]
        assert len(shown) == len(set(shown)) and set(shown) == set(range(shown[0], shown[-1] + 1))
        for f in person["forecasts"]:
            assert all(f["time_s"] - 1e-6 <= frame / fps < f["time_s"] + 0.04 for frame in f["frames"])
            assert len(f["observed"]["joints_m"]) == 10 and len(f["observed"]["time_s"]) == 10


def _score(tmp_path, doc) -> dict:
    path = tmp_path / "f.json"
    path.write_text(json.dumps(doc))
    return score_file(path)


def _zero(res, model, atol):
    for key in MEASURES:
        for stat in ("median", "p90"):
            assert np.allclose(res["models"][model][key][stat], 0, atol=atol), (model, key, stat)


def test_a_forecast_that_is_what_was_observed_later_scores_zero(tmp_path):
    res = _score(tmp_path, still_or_moving_doc(np.array([0.03, 0.0, 0.01]), exact=True))
    _zero(res, "2CH-TR", atol=1e-3)  # the JSON's rounding: 0.1 mm, 0.01 px
    assert res["models"]["zero-velocity"]["pelvis_3d_m"]["median"][-1] > 0.7  # 25 x 3.2 cm
    # the pelvis walks a straight line: the least-squares line continues it, damped constant velocity falls short
    assert max(res["models"]["least-squares-line"]["pelvis_3d_m"]["p90"]) < 1e-3
    assert res["models"]["damped-const-velocity"]["pelvis_3d_m"]["median"][-1] > 0.7
    assert res["compared"] == [46, 41, 36, 31, 26]  # forecasts at steps 9..59, targets up to 59
    jump = res["first_frame_jump"]  # the exact forecast steps on as the observation did
    assert jump["median_mm"] == pytest.approx(jump["observed_step_median_mm"], abs=0.2)


def test_a_person_standing_still_scores_zero_for_the_baselines(tmp_path):
    res = _score(tmp_path, still_or_moving_doc(np.zeros(3), exact=False))
    for model in MODELS:  # the forecast held the last frame too
        _zero(res, model, atol=1e-3)


def test_filled_targets_are_not_compared_and_a_thinned_file_still_scores(tmp_path):
    moving = np.array([0.03, 0.0, 0.01])
    res = _score(tmp_path, still_or_moving_doc(moving, exact=True, filled_steps=(30, 31)))
    assert res["compared"] == [44, 39, 34, 29, 26]  # steps 30 and 31 are no target (at 1 s none would be)
    thinned = still_or_moving_doc(moving, exact=True)
    thinned["persons"][0]["forecasts"] = thinned["persons"][0]["forecasts"][::3]  # as --json-every 3
    res = _score(tmp_path, thinned)
    assert all(n > 0 for n in res["compared"])  # targets found in later forecasts' observed windows
    _zero(res, "2CH-TR", atol=1e-3)


def _v2(tmp_path) -> dict:
    return still_or_moving_doc(np.zeros(3), exact=False, n_steps=12)


@pytest.mark.parametrize(
    ("make", "said"),
    [
        (lambda doc: "{not json", "is not JSON"),
        (lambda doc: json.dumps([1, 2]), "is not a vidforecast forecast JSON"),
        (lambda doc: json.dumps({**doc, "schema_version": "1.0"}), "re-run `vidforecast run"),
        (lambda doc: json.dumps({**doc, "schema_version": "7.1"}), "schema_version '7.1'"),
        (lambda doc: json.dumps({**doc, "persons": "nobody"}), "does not follow the forecast schema"),
        (lambda doc: json.dumps(_drop_observed(doc, 0)), "does not follow the forecast schema"),
        (lambda doc: json.dumps(_drop_observed(doc, 2)), "observed.joints_m"),  # past the sampled first entry
    ],
    ids=["not-json", "a-list", "version-1.0", "other-version", "persons-not-a-list", "first-entry", "later-entry"],
)
def test_a_file_that_is_not_a_forecast_json_is_one_sentence_and_exit_1(tmp_path, make, said):
    path = tmp_path / "bad.json"
    path.write_text(make(_v2(tmp_path)))
    r = CliRunner().invoke(app, ["score", str(path)])
    assert r.exit_code == 1, r.output
    message = r.output.strip()
    assert message.startswith("error:") and "bad.json" in message and said in message, message
    assert len(message.splitlines()) == 1 and "Traceback" not in message


def test_a_missing_file_is_one_sentence(tmp_path):
    r = CliRunner().invoke(app, ["score", str(tmp_path / "absent.json")])
    assert r.exit_code == 1 and "absent.json: does not exist." in r.output


def _drop_observed(doc: dict, k: int) -> dict:
    doc = json.loads(json.dumps(doc))
    del doc["persons"][0]["forecasts"][k]["observed"]["joints_m"]
    return doc


def test_forecasts_are_split_into_people_standing_still_and_moving(tmp_path):
    moving = _score(tmp_path, still_or_moving_doc(np.array([0.03, 0.0, 0.01]), exact=True))
    assert moving["by_motion"]["moving"]["forecasts"] == 51 and moving["by_motion"]["still"]["forecasts"] == 0
    assert moving["by_motion"]["moving"]["models"] == moving["models"]  # every forecast is in the one group
    assert moving["by_motion"]["still"]["compared"] == [0] * 5
    still = _score(tmp_path, still_or_moving_doc(np.zeros(3), exact=False))
    assert still["by_motion"]["still"]["forecasts"] == 51 and still["by_motion"]["moving"]["forecasts"] == 0


@pytest.mark.slow
def test_a_run_scored_against_itself_as_truth_scores_the_same_and_people_are_matched(
    sample_json, sample_score, tmp_path
):
    same = score_file(sample_json, truth=sample_json)
    assert same["models"] == sample_score["models"] and same["unmatched_persons"] == []
    doc = json.loads(sample_json.read_text())
    doc["persons"] = doc["persons"][::-1]  # other ids in another order: matched by where they are
    for new_id, person in enumerate(doc["persons"]):
        person["id"] = new_id
    other = tmp_path / "renumbered.json"
    other.write_text(json.dumps(doc))
    assert score_file(sample_json, truth=other)["models"] == sample_score["models"]
    doc["persons"] = doc["persons"][:1]  # the first person has nobody to match in a run without them
    other.write_text(json.dumps(doc))
    assert score_file(sample_json, truth=other)["unmatched_persons"] == [0]


@pytest.mark.slow
def test_the_runs_own_forecaster_is_named_in_the_tables(sample_json, sample_score, tmp_path):
    """A `run --model simlpe` JSON is scored as siMLPe's (the result's entries keep the "2CH-TR" key),
    and a run that held still people still says so (its still group's forecasts are not the model's)."""
    assert sample_score["forecaster"] == "2CH-TR + still gate"
    doc = json.loads(sample_json.read_text())
    doc["model"]["name"] = "siMLPe"
    peer = tmp_path / "peer.json"
    peer.write_text(json.dumps(doc))
    r = CliRunner().invoke(app, ["score", str(peer)])
    assert r.exit_code == 0, r.output
    assert "siMLPe + still gate" in r.output and "2CH-TR" not in r.output
    doc["model"]["hold_still"] = None  # run --no-hold-still
    peer.write_text(json.dumps(doc))
    assert score_file(peer)["forecaster"] == "siMLPe"


MEMORY_CLI = """
import os, resource, sys
import cv2, jsonschema, scipy.spatial.transform  # noqa: F401 -- what the commands import, before the limit
import vidforecast.cli.export, vidforecast.evaluation.score, vidforecast.outputs.bvh, vidforecast.outputs.topdown_map
from vidforecast.cli.app import main
with open("/proc/self/status") as f:
    vm = next(int(line.split()[1]) for line in f if line.startswith("VmSize")) * 1024
extra = int(float(sys.argv[1]) * os.path.getsize(sys.argv[2]))
resource.setrlimit(resource.RLIMIT_AS, (vm + extra, vm + extra))
sys.argv = ["vidforecast", *sys.argv[3:]]
main()
"""


@pytest.mark.slow
def test_score_and_export_read_a_long_clips_json_in_a_few_times_its_size(sample_json, tmp_path):
    """As Python lists and floats a forecast JSON took 9-11 times its size; read into arrays, it takes about
    its size (the text) and as much again (the arrays). Run under what is mapped after the imports plus 5x."""
    import subprocess
    import sys

    doc = json.loads(sample_json.read_text())
    doc["persons"] = [{**p, "id": i} for i, p in enumerate(doc["persons"] * 3)]  # about 50 MB
    big = tmp_path / "long.json"
    big.write_text(json.dumps(doc, separators=(",", ":")))
    del doc
    for args in (["score", big], ["export", big, "--bvh", tmp_path / "bvh", "--map", tmp_path / "m.png"]):
        r = subprocess.run(
            [sys.executable, "-c", MEMORY_CLI, "5", str(big), *map(str, args)], capture_output=True, text=True
        )
        assert r.returncode == 0, r.stderr[-2000:]


def test_a_json_file_over_the_size_cap_is_refused_unread(tmp_path):
    from vidforecast.outputs.export import MAX_JSON_BYTES

    huge = tmp_path / "huge.json"
    with open(huge, "wb") as f:  # sparse: no disk is used
        f.truncate(MAX_JSON_BYTES + 1)
    for args in (["score", huge], ["export", huge, "--bvh", tmp_path / "bvh"]):
        r = CliRunner().invoke(app, [str(a) for a in args])
        said = " ".join(r.output.split())
        assert r.exit_code == 1 and "huge.json: is 2,147,483,649 bytes, more than a" in said, r.output
        assert "can be (2,147,483,648), so it is not read" in said
    assert [p.name for p in tmp_path.iterdir()] == ["huge.json"]


def test_a_person_without_forecasts_is_left_out_and_a_numeric_schema_version_is_named(tmp_path):
    from helpers.forecast_json import write_forecast_json

    src = tmp_path / "f.json"
    write_forecast_json(src)
    doc = json.loads(src.read_text())
    doc["persons"].append({"id": 1, "forecasts": []})  # a valid file: every forecast of person 1 dropped
    src.write_text(json.dumps(doc))
    r = CliRunner().invoke(app, ["score", str(src)])
    assert r.exit_code == 0 and "is missing" not in r.output, r.output
    doc["schema_version"] = 2.0
    src.write_text(json.dumps(doc))
    for args in (["score", src], ["export", src, "--bvh", tmp_path / "bvh"]):
        r = CliRunner().invoke(app, [str(a) for a in args])
        said = " ".join(r.output.split())
        assert r.exit_code == 1 and 'f.json: has schema_version 2.0, a float; it must be the string "2.0".' in said


def test_the_tables_fit_80_columns_and_hold_every_number(sample_score):
    """An 80-column terminal shows every table whole: no line past 80, no cell cut ("…") or wrapped, every
    median / p90 there, the short forecaster names explained once."""
    from rich.console import Console

    from vidforecast.evaluation.score import print_score_tables

    console = Console(width=80, record=True, file=io.StringIO())
    print_score_tables(sample_score, console)
    text = console.export_text()
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= 80 and "…" not in text
    for key, (label, digits) in MEASURES.items():
        at = next(i for i, line in enumerate(lines) if line.strip() == label)  # each measure its own table
        for i, h in enumerate(HORIZONS_S):
            row = next(line for line in lines[at:] if line.strip().startswith(f"{h:.1f} s"))
            for model in MODELS:
                stats = sample_score["models"][model][key]
                assert f"{stats['median'][i]:.{digits}f} / {stats['p90'][i]:.{digits}f}" in row, (key, h, model)
    flat = " ".join(text.split())
    for short, long in [("zero-vel:", "zero-velocity"), ("damped CV:", "damped-const-velocity"), ("LS line:", "")]:
        assert flat.count(short) == 1 and long in flat
    assert "model: 2CH-TR + still gate" in flat and "per person" in flat and "still (the pelvis" in flat


def test_a_file_with_nothing_to_compare_is_one_sentence_and_exit_1(tmp_path):
    """Three forecasts 40 ms apart: none has an observation 0.2 s later. One sentence, not tables of dashes,
    and neither --json nor --plot written."""
    path = tmp_path / "short.json"
    path.write_text(json.dumps(_v2(tmp_path)))
    r = CliRunner().invoke(
        app, ["score", str(path), "--json", str(tmp_path / "s.json"), "--plot", str(tmp_path / "s.png")]
    )
    message = " ".join(r.output.split())
    assert r.exit_code == 1, r.output
    assert message.startswith(f"error: {path}: no forecast has a later observation to compare with"), message
    assert "0.2 s" in message and message.count(".") <= 3 and " - " not in message and "Traceback" not in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["short.json"]


def test_plot_draws_the_median_error_against_the_horizon_for_each_forecaster(sample_json, tmp_path):
    import cv2

    from vidforecast.evaluation.score_plot import COLOURS, PANELS

    out = tmp_path / "plots" / "score.png"
    r = CliRunner().invoke(app, ["score", str(sample_json), "--plot", str(out)])
    assert r.exit_code == 0, r.output
    assert [p.name for p in out.parent.iterdir()] == ["score.png"]  # renamed from its temporary file
    img = cv2.imread(str(out))
    assert img is not None and img.shape[1] > img.shape[0] and len(PANELS) == 3
    for model, bgr in COLOURS.items():  # each forecaster's line is drawn
        assert (np.abs(img.astype(int) - bgr).sum(-1) < 10).sum() > 200, model
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50  # not a blank picture


@pytest.mark.parametrize(
    ("target", "said"),
    [("s.jpg", "is no .png file name; --plot writes a PNG picture"), ("d.png", "is a folder; --plot must name a file")],
)
def test_a_plot_target_that_cannot_be_written_is_refused_before_scoring(tmp_path, target, said):
    path = tmp_path / "f.json"
    path.write_text(json.dumps(still_or_moving_doc(np.zeros(3), exact=False)))
    (tmp_path / "d.png").mkdir()
    r = CliRunner().invoke(app, ["score", str(path), "--plot", str(tmp_path / target)])
    message = " ".join(r.output.split())
    assert r.exit_code == 1 and message.startswith("error:") and said in message, message
    assert "median" not in message  # refused before any table
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.png", "f.json"]


def test_piped_tables_keep_to_COLUMNS_where_it_is_set(monkeypatch):
    from vidforecast.cli.common import tables_console

    monkeypatch.setenv("COLUMNS", "80")
    assert tables_console().width == 80
    monkeypatch.delenv("COLUMNS")
    assert tables_console().width == 160  # a file or a pipe: the wide tables of bench and evaluate kept whole
