"""MOTChallenge tracks: `run --mot` writes them, `score-tracks` scores them against ground truth."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.evaluation.tracks import iou_distances, read_mot, score_tracks
from vidforecast.inputs.frankmocap import Detection
from vidforecast.outputs.mot import mot_rows, mot_text
from vidforecast.tracking.tracker import Track

needs_motmetrics = pytest.mark.skipif(
    importlib.util.find_spec("motmetrics") is None, reason='py-motmetrics is not installed (pip install ".[tracks]")'
)

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"
TRUTH = SAMPLE.parent / "walk_turn" / "ground_truth.npz"


def _rows(rows: list[tuple]) -> str:
    return "".join(",".join(f"{v:g}" for v in r) + ",1,-1,-1,-1\n" for r in rows)


# ground truth: three people over frames 1-10, boxes 30, 50 and 100 px high (three height bins)
A, B, C = (0, 0, 20, 30), (100, 0, 30, 50), (300, 0, 50, 100)


def _scene(tmp_path: Path) -> tuple[Path, Path]:
    """Tracks with known faults: A's track changes id at frame 6 (1 switch); B is missed in frames 4 and 7 and
    its frame-3 box is 20 px off (IoU 0.2: a miss and a false positive); C is found in frame 1 only; a spurious
    box in frame 5."""
    gt = [(f, pid, *b) for f in range(1, 11) for pid, b in ((1, A), (2, B), (3, C))]
    hyp = [(f, 11 if f <= 5 else 12, *A) for f in range(1, 11)]
    hyp += [(f, 21, B[0] + (20 if f == 3 else 0), *B[1:]) for f in range(1, 11) if f not in (4, 7)]
    hyp += [(1, 31, *C), (5, 99, 600, 300, 40, 80)]
    gt_path, hyp_path = tmp_path / "gt.txt", tmp_path / "tracks.txt"
    gt_path.write_text(_rows(gt))
    hyp_path.write_text(_rows(hyp))
    return gt_path, hyp_path


@needs_motmetrics
def test_known_switches_misses_and_false_positives_are_counted_exactly(tmp_path):
    r = score_tracks(*_scene(tmp_path))
    assert r["num_objects"] == 30 and r["num_predictions"] == 20
    assert r["num_matches"] + r["num_switches"] == 18  # A 10, B 7, C 1
    assert r["num_switches"] == 1 and r["num_misses"] == 12 and r["num_false_positives"] == 2
    assert r["recall"] == pytest.approx(18 / 30) and r["precision"] == pytest.approx(18 / 20)
    assert r["mota"] == pytest.approx(1 - (12 + 2 + 1) / 30)
    assert r["idf1"] == pytest.approx(2 * (5 + 7 + 1) / (30 + 20))  # A pairs with one of its two ids only
    assert (r["mostly_tracked"], r["partially_tracked"], r["mostly_lost"]) == (1, 1, 1)  # A; B 70%; C 10%
    by = {b["bin"]: (b["gt_boxes"], b["recall"]) for b in r["recall_by_height"]}
    assert by == {"<40": (10, 1.0), "40-60": (10, 0.7), "60-80": (0, None), "80-120": (10, 0.1), ">120": (0, None)}


@needs_motmetrics
def test_the_iou_gate_is_0_3():
    gt = np.array([B], dtype=float)
    shifted = np.array([[B[0] + dx, *B[1:]] for dx in (0, 15, 20)], dtype=float)  # IoU 1, 1/3, 0.2
    d = iou_distances(gt, shifted)
    assert d.shape == (1, 3)
    np.testing.assert_allclose(d[0, :2], [0.0, 2 / 3])
    assert np.isnan(d[0, 2])
    assert iou_distances(np.zeros((0, 4)), shifted).shape == (0, 3)


def test_ground_truth_rows_not_scored_are_left_out(tmp_path):
    gt = tmp_path / "gt.txt"
    gt.write_text("1,1,0,0,10,10,1,1,1\n1,2,50,0,10,10,0,1,1\n1,3,90,0,10,10,1,7,1\n2,1,0,0,10,10,1,-1,1\n")
    boxes = read_mot(gt, ground_truth=True)
    assert boxes.ids.tolist() == [1, 1] and boxes.frames.tolist() == [1, 2] and boxes.left_out == 2
    assert len(read_mot(gt).ids) == 4  # a tracks file's extra columns are not read


@pytest.mark.parametrize(
    ("text", "said"),
    [
        ("1,1,0,0,10\n", "5 values, at least 6"),
        ("1,a,0,0,10,10\n", "are numbers"),
        ("0,1,0,0,10,10\n", "frame (from 1)"),
        ("1,1,0,0,0,10\n", "width and height"),
        ("1,1,0,0,10,10\n1,1,5,5,10,10\n", "id 1 has a box in frame 1 already"),
    ],
    ids=["short", "not-a-number", "frame-0", "empty-box", "twice"],
)
def test_a_bad_file_is_one_sentence_and_exit_1(tmp_path, text, said):
    bad, good = tmp_path / "bad.txt", tmp_path / "good.txt"
    bad.write_text(text)
    good.write_text("1,1,0,0,10,10\n")
    for args in (["score-tracks", str(bad), "--gt", str(good)], ["score-tracks", str(good), "--gt", str(bad)]):
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 1, r.output
        message = r.output.strip()
        assert message.startswith("error:") and "bad.txt" in message and said in message, message
        assert len(message.splitlines()) == 1


def test_without_motmetrics_the_command_says_how_to_install_it(tmp_path, monkeypatch):
    gt, hyp = _scene(tmp_path)
    monkeypatch.setitem(sys.modules, "motmetrics", None)  # import motmetrics now raises ImportError
    r = CliRunner().invoke(app, ["score-tracks", str(hyp), "--gt", str(gt)])
    assert r.exit_code == 1
    assert "needs py-motmetrics" in r.output and 'pip install "vidforecast[tracks]"' in r.output


@needs_motmetrics
def test_the_command_prints_the_tables_and_writes_json(tmp_path):
    gt, hyp = _scene(tmp_path)
    out = tmp_path / "scores.json"
    r = CliRunner().invoke(app, ["score-tracks", str(hyp), "--gt", str(gt), "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert "ID switches" in r.output and "recall by ground-truth box height" in r.output and "80-120" in r.output
    doc = json.loads(out.read_text())
    assert doc["num_switches"] == 1 and doc["mota"] == pytest.approx(0.5) and doc["min_iou"] == 0.3


def _det(x: float, y: float, w: float, h: float) -> Detection:
    z = np.zeros(3)
    return Detection(np.array([x, y, w, h]), np.zeros(72, np.float32), np.zeros(10, np.float32), z, z[:2], 1.0, None)


def test_rows_are_1_based_frames_sorted_by_frame_then_id_with_the_trackers_box():
    tracks = [
        Track(1, np.array([3, 4]), [_det(10, 20, 30, 40), _det(11.5, 20, 0.2, 40)]),
        Track(0, np.array([4, 5]), [_det(1, 2, 3, 4), _det(5, 6, 7, 8)]),
    ]
    rows = mot_rows(tracks)
    assert rows[:, :2].tolist() == [[4, 1], [5, 0], [5, 1], [6, 0]]
    assert rows[2, 2:6].tolist() == [11.5, 20, 1.0, 40]  # a degenerate side is 1 px, as the tracker uses it
    assert mot_text(tracks).splitlines()[0] == "4,1,10.00,20.00,30.00,40.00,1,-1,-1,-1"
    assert mot_text([]) == ""


def _ground_truth_mot(path: Path, frames_flag: str) -> int:
    """MOTChallenge ground truth of the sample from ground_truth.npz: each person's box (the true joints
    and head top projected, with the synthetic detector's margins) in every frame ``frames_flag`` is set."""
    from vidforecast import synthetic as syn
    from vidforecast.synthetic.mannequin import HEAD, HEAD_CENTRE_ABOVE_M, HEAD_RADIUS_M, head_up

    z = np.load(TRUTH)
    cam = syn.SceneCamera(int(z["width"]), int(z["height"]), focal_px=float(z["focal_px"]))
    rows = []
    for f, p in zip(*np.nonzero(z[frames_flag])):
        j = z["joints_cam"][f, p].astype(np.float64)
        top = j[HEAD] + (HEAD_CENTRE_ABOVE_M + HEAD_RADIUS_M) * head_up(j)
        x0, y0, x1, y1 = syn.joints_box(np.concatenate([j, top[None]]), cam)
        rows.append(f"{f + 1},{p + 1},{x0:.2f},{y0:.2f},{x1 - x0:.2f},{y1 - y0:.2f},1,1,1\n")
    path.write_text("".join(rows))
    return len(rows)


@pytest.mark.slow
@needs_motmetrics
def test_run_writes_valid_mot_tracks_of_the_sample_that_score_against_its_ground_truth(tmp_path):
    tracks, js = tmp_path / "tracks.txt", tmp_path / "s.json"
    r = CliRunner().invoke(app, ["run", str(SAMPLE), "--no-video", "--quiet", "--json", str(js), "--mot", str(tracks)])
    assert r.exit_code == 0, r.output
    lines = tracks.read_text().splitlines()
    values = np.array([[float(v) for v in line.split(",")] for line in lines])
    assert values.shape[1] == 10 and np.all(values[:, 7:] == -1) and np.all(values[:, 6] == 1)
    assert values[:, 0].min() >= 1 and values[:, 0].max() <= 251 and np.all(values[:, 4:6] > 0)
    assert np.all(np.diff(values[:, 0] * 1000 + values[:, 1]) > 0)  # sorted, one box per id per frame
    doc = json.loads(js.read_text())
    for person in doc["persons"]:  # the JSON's people are the file's ids, each over the frames forecast
        frames = values[values[:, 1] == person["id"], 0] - 1
        shown = [f for fc in person["forecasts"] for f in fc["frames"]]
        assert frames.min() <= min(shown) and max(shown) <= frames.max()
    assert sorted(set(values[:, 1].astype(int))) == [p["id"] for p in doc["persons"]] == [0, 1]
    # against the people in view (hidden behind the other one included) and against the frames the synthetic
    # detector wrote a person in
    gt_view, gt_seen = tmp_path / "gt_view.txt", tmp_path / "gt_seen.txt"
    assert _ground_truth_mot(gt_view, "in_view") == 396 and _ground_truth_mot(gt_seen, "detected") == 372
    view, seen = score_tracks(gt_view, tracks), score_tracks(gt_seen, tracks)
    assert seen["recall"] == 1.0 and seen["precision"] == 1.0 and seen["num_switches"] == 0
    assert view["num_matches"] == 372 and view["num_misses"] == 24 and view["num_false_positives"] == 0
    assert view["recall"] == pytest.approx(372 / 396, abs=1e-5) and view["idf1"] > 0.95
    assert view["mostly_tracked"] == 2 and [b["gt_boxes"] for b in view["recall_by_height"]][-1] == 396


def test_mot_with_online_or_onto_another_output_is_refused(tmp_path):
    out = tmp_path / "x.json"
    r = CliRunner().invoke(app, ["run", str(SAMPLE), "--no-video", "--online", "--mot", str(tmp_path / "t.txt")])
    assert r.exit_code == 1 and "not available with --online" in r.output
    r = CliRunner().invoke(app, ["run", str(SAMPLE), "--no-video", "--json", str(out), "--mot", str(out)])
    assert r.exit_code == 1 and "both --json and --mot" in r.output
    assert not out.exists()
    before = SAMPLE.stat().st_size
    r = CliRunner().invoke(app, ["run", str(SAMPLE), "--no-video", "--mot", str(SAMPLE)])
    assert r.exit_code == 1 and "is the input video" in r.output and SAMPLE.stat().st_size == before


def test_a_run_that_fails_after_the_tracks_leaves_no_tracks_file(tmp_path, monkeypatch):
    import vidforecast.run.pipeline as pipeline
    from vidforecast.core.errors import InputError

    def failing(*args, **kwargs):
        raise InputError(None, "the JSON step failed")

    monkeypatch.setattr(pipeline, "_write_json", failing)
    tracks = tmp_path / "tracks.txt"
    r = CliRunner().invoke(
        app, ["run", str(SAMPLE), "--no-video", "--quiet", "--json", str(tmp_path / "s.json"), "--mot", str(tracks)]
    )
    assert r.exit_code == 1 and "the JSON step failed" in r.output
    assert list(tmp_path.iterdir()) == []  # neither output, no temporary file, no lock left
