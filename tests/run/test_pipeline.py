"""End to end: `vidforecast run` on a short generated clip, and its bad-input sentences."""

import json
import os
import pickle
import shutil
from dataclasses import replace
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from typer.testing import CliRunner

from vidforecast.batch.jobs import clip_outputs as batch_outputs
from vidforecast.batch.runner import run_batch
from vidforecast.cli.app import app
from vidforecast.core.errors import InputError
from vidforecast.core.video import probe, read_frames
from vidforecast.forecast.model import CONFIGS, TwoChannelTransformer
from vidforecast.forecast.weights import save_model
from vidforecast.inputs.frankmocap import load_mocap
from vidforecast.outputs import overlay
from vidforecast.outputs.export import schema
from vidforecast.outputs.render import renderer_available
from vidforecast.run import inputs as run_inputs
from vidforecast.run.options import RunOptions, default_output
from vidforecast.run.pipeline import run_clip
from vidforecast.synthetic import EstimatorNoise, generated_walk, make_clip

needs_render = pytest.mark.skipif(
    not renderer_available()[0], reason=f"offscreen rendering unavailable: {renderer_available()[1]}"
)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    root = tmp_path_factory.mktemp("clip")
    walk = generated_walk(45, fps=30.0, start_xz=(-1.0, -4.0))
    make_clip(
        root / "walk.mp4",
        root / "walk" / "mocap",
        [walk],
        fps=30.0,
        size=(320, 240),
        seed=0,
        noise=EstimatorNoise.none(),
        ground_truth=None,
        label=None,
    )
    # untrained but for one bias: zero-velocity shifted 0.3 m sideways, so green never hides under red
    model = TwoChannelTransformer(CONFIGS["tiny"])
    model.temporal_channel.decoder.bias.data[72] = 0.3
    save_model(model, root / "tiny.safetensors")
    return root


def _run(*args):
    return CliRunner().invoke(app, ["run", *map(str, args), "--quiet"])


@pytest.mark.slow
@needs_render
def test_run_draws_green_forecasts_where_they_project_and_writes_valid_json(clip, tmp_path):
    out, js = tmp_path / "annotated.mp4", tmp_path / "forecasts.json"
    result = _run(clip / "walk.mp4", "--out", out, "--json", js, "--weights", clip / "tiny.safetensors")
    assert result.exit_code == 0, result.output
    assert "1 person tracked, " in result.output and "person 0: 45 frames tracked, 28 forecasts" in result.output
    doc = json.loads(js.read_text())
    jsonschema.validate(doc, schema())
    person = doc["persons"][0]
    assert person["forecasts"], "no forecasts"
    frames_in = list(read_frames(clip / "walk.mp4"))
    frames_out = list(read_frames(out))
    assert len(frames_out) == len(frames_in) == doc["video"]["frames"]
    fc = [f for f in person["forecasts"] if f["frames"]][-1]
    img = frames_out[fc["frames"][-1]].astype(int)
    b, g, r = img[..., 0], img[..., 1], img[..., 2]
    green = (g > r + 40) & (g > b + 40)
    hits = 0
    for u, v in np.array(fc["forecast"]["joints_px"][-1]).round().astype(int):  # the last green skeleton
        if 2 <= u < img.shape[1] - 2 and 2 <= v < img.shape[0] - 2:
            hits += green[v - 2 : v + 3, u - 2 : u + 3].any()
    assert hits >= 18, hits
    for corner in (green[:20, :20], green[:20, -20:], green[-20:, :20], green[-20:, -20:]):
        assert not corner.any()
    assert not any(name.startswith(".annotated") for name in os.listdir(tmp_path))  # no temporary left


def test_no_video_mode_and_thinned_json(clip, tmp_path):
    js = tmp_path / "f.json"
    result = _run(
        clip / "walk.mp4", "--no-video", "--json", js, "--json-every", "4", "--weights", clip / "tiny.safetensors"
    )
    assert result.exit_code == 0, result.output
    # 1.5 s at 30 fps: grid steps 0 .. 36 at 25 fps, a forecast at each of steps 9 .. 36; every 4th kept
    forecasts = json.loads(js.read_text())["persons"][0]["forecasts"]
    assert [f["id"] for f in forecasts] == list(range(9, 37, 4))
    assert not list(tmp_path.glob("*.mp4"))


def test_the_json_keeps_one_forecast_every_0_2_s_by_default(clip, tmp_path):
    """Lean by default: every 5th distinct forecast (0.2 s of the grid), each entry whole."""
    js = tmp_path / "f.json"
    result = _run(clip / "walk.mp4", "--no-video", "--json", js, "--weights", clip / "tiny.safetensors")
    assert result.exit_code == 0, result.output
    doc = json.loads(js.read_text())
    jsonschema.validate(doc, schema())
    forecasts = doc["persons"][0]["forecasts"]
    assert [f["id"] for f in forecasts] == list(range(9, 37, 5))
    assert all(np.array(f["observed"]["joints_m"]).shape == (10, 24, 3) for f in forecasts)


@pytest.mark.slow
def test_json_v2_stores_each_forecast_once_and_every_frame_refers_to_one(clip, tmp_path):
    js = tmp_path / "f.json"
    result = _run(
        clip / "walk.mp4", "--no-video", "--json", js, "--json-every", "1", "--weights", clip / "tiny.safetensors"
    )
    assert result.exit_code == 0, result.output
    doc = json.loads(js.read_text())
    jsonschema.validate(doc, schema())  # every entry
    assert doc["schema_version"] == "2.0"
    fcs = doc["persons"][0]["forecasts"]
    ids = [f["id"] for f in fcs]
    assert ids == sorted(set(ids)) and len({tuple(f["forecast"]["time_s"]) for f in fcs}) == len(fcs)
    shown = [frame for f in fcs for frame in f["frames"]]
    assert len(shown) == len(set(shown)) and set(shown) == set(range(11, 45))  # frames from 0.36 s: each once
    for f in fcs:
        assert np.isclose(f["time_s"], f["id"] / 25) and np.isclose(f["observed"]["time_s"][-1], f["time_s"])
        assert all(f["time_s"] <= frame / 30 + 1e-6 < f["time_s"] + 0.04 for frame in f["frames"])
        obs = np.array(f["observed"]["joints_m"])
        assert obs.shape == (10, 24, 3) and np.allclose(obs[:, 0], f["observed"]["translation_m"], atol=2e-4)
        assert np.array(f["observed"]["joints_px"]).shape == (10, 24, 2)


def test_bad_inputs_get_one_sentence_and_a_nonzero_exit(clip, tmp_path):
    weights = ["--weights", clip / "tiny.safetensors", "--no-video", "--json", tmp_path / "f.json"]
    r = _run(tmp_path / "missing.mp4", *weights)
    assert r.exit_code == 1 and "missing.mp4" in r.output
    empty = tmp_path / "empty_mocap"
    empty.mkdir()
    r = _run(clip / "walk.mp4", "--mocap", empty, *weights)
    assert r.exit_code == 1 and "holds no FrankMocap" in r.output
    # nothing found beside a video, and only FrankMocap's outputs asked for: says where it looked
    lonely = tmp_path / "lonely.mp4"
    shutil.copy(clip / "walk.mp4", lonely)
    r = _run(lonely, *weights, "--estimator", "frankmocap")
    assert r.exit_code == 1 and "looked in" in r.output
    # frame files beyond the video's end
    far = tmp_path / "far"
    shutil.copytree(clip / "walk" / "mocap", far)
    shutil.copy(far / "00010_prediction_result.pkl", far / "00999_prediction_result.pkl")
    r = _run(clip / "walk.mp4", "--mocap", far, *weights)
    assert r.exit_code == 1 and "00999_prediction_result.pkl" in r.output
    # no writable output folder
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    r = _run(clip / "walk.mp4", "--json", blocker / "out.json", "--weights", clip / "tiny.safetensors", "--no-video")
    assert r.exit_code == 1 and "a_file" in r.output


class _Evil:
    def __reduce__(self):
        return (os.system, ("touch EVIL_MARKER",))


def test_a_malicious_frame_among_good_ones_is_skipped_and_named(clip, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    mocap = tmp_path / "mocap"
    shutil.copytree(clip / "walk" / "mocap", mocap)
    (mocap / "00020_prediction_result.pkl").write_bytes(pickle.dumps(_Evil()))
    r = _run(
        clip / "walk.mp4", "--mocap", mocap, "--no-video", "--json", "f.json", "--weights", clip / "tiny.safetensors"
    )
    assert r.exit_code == 0, r.output
    assert "00020_prediction_result.pkl" in r.output and "refusing to run code" in r.output
    assert not (tmp_path / "EVIL_MARKER").exists()


@pytest.mark.slow
def test_a_person_with_too_little_history_is_skipped_and_said(tmp_path):
    short = generated_walk(9, fps=30.0, start_xz=(0.5, -4.0))  # 0.3 s: under 10 frames at 25 fps
    make_clip(
        None,
        tmp_path / "short" / "mocap",
        [short],
        fps=30.0,
        size=(320, 240),
        n_frames=20,
        noise=EstimatorNoise.none(),
        ground_truth=None,
        label=None,
    )
    make_clip(
        tmp_path / "short.mp4",
        tmp_path / "unused" / "mocap",
        [short],
        fps=30.0,
        size=(320, 240),
        n_frames=20,
        noise=EstimatorNoise.none(),
        ground_truth=None,
        label=None,
    )
    model = TwoChannelTransformer(CONFIGS["tiny"])
    save_model(model, tmp_path / "tiny.safetensors")
    r = _run(
        tmp_path / "short.mp4",
        "--mocap",
        tmp_path / "short" / "mocap",
        "--no-video",
        "--json",
        tmp_path / "f.json",
        "--weights",
        tmp_path / "tiny.safetensors",
    )
    assert r.exit_code == 0, r.output
    said = "0 people tracked (1 person seen, too briefly to forecast (under 10 frames at 25 fps)),"
    assert said in " ".join(r.output.split())


@needs_render
def test_track_ids_are_written_above_the_head_unless_turned_off(clip, tmp_path):
    with_ids, without = tmp_path / "ids.mp4", tmp_path / "plain.mp4"
    for out, flag in ((with_ids, "--ids"), (without, "--no-ids")):
        result = _run(clip / "walk.mp4", "--out", out, "--weights", clip / "tiny.safetensors", flag)
        assert result.exit_code == 0, result.output
    a = np.stack(list(read_frames(with_ids))).astype(int)
    b = np.stack(list(read_frames(without))).astype(int)
    changed = (np.abs(a - b).max(axis=-1) > 60).any(axis=0)  # (H, W): where a label was drawn at some frame
    assert changed.sum() > 30
    rows = np.flatnonzero(changed.any(axis=1))
    assert rows[-1] - rows[0] < 0.5 * a.shape[1] and rows[0] < a.shape[1] // 2  # a label band, in the upper part
    white = (a.min(axis=-1) > 200) & (b.min(axis=-1) < 200)
    assert white.any()


@needs_render
def test_a_frame_too_small_for_the_map_is_said_once(clip, tmp_path):
    out = tmp_path / "small.mp4"
    result = _run(clip / "walk.mp4", "--out", out, "--weights", clip / "tiny.safetensors")
    assert result.exit_code == 0, result.output
    assert " ".join(result.output.split()).count("no map: the frame is under 320 px high") == 1
    quiet = _run(clip / "walk.mp4", "--out", tmp_path / "b.mp4", "--no-map", "--weights", clip / "tiny.safetensors")
    assert quiet.exit_code == 0 and "no map" not in quiet.output


SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"
SAMPLE_MOCAP = SAMPLE.parent / "walk_turn" / "mocap"


@pytest.fixture
def no_renderer(monkeypatch):
    """A machine without pyrender/OSMesa, as renderer_available reports it."""
    monkeypatch.setattr(overlay, "renderer_available", lambda: (False, "pyrender is not installed (test)"))


@pytest.fixture
def mocap_reads(monkeypatch):
    """Every FrankMocap folder read by the pipeline, recorded (the read itself still happens)."""
    reads = []

    def recording(folder, *args, **kwargs):
        reads.append(folder)
        return load_mocap(folder, *args, **kwargs)

    monkeypatch.setattr(run_inputs, "load_mocap", recording)
    return reads


def test_no_renderer_is_one_sentence_before_any_work(no_renderer, mocap_reads, tmp_path):
    out = tmp_path / "annotated.mp4"
    r = _run(SAMPLE, "--mocap", SAMPLE_MOCAP, "--out", out)
    assert r.exit_code == 1, r.output
    message = r.output.strip()
    assert message.startswith("error:") and "no working renderer" in message and "--no-video" in message
    assert "pyrender is not installed (test)" in message and "Traceback" not in message
    assert len(message.splitlines()) == 1
    assert mocap_reads == [] and not out.exists()
    with pytest.raises(InputError, match="--no-video"):
        run_clip(SAMPLE, RunOptions(out_video=out, mocap_dir=SAMPLE_MOCAP, quiet=True))


def test_no_video_needs_no_renderer(no_renderer, clip, tmp_path):
    js = tmp_path / "f.json"
    r = _run(clip / "walk.mp4", "--no-video", "--json", js, "--weights", clip / "tiny.safetensors")
    assert r.exit_code == 0, r.output
    assert json.loads(js.read_text())["persons"]


def test_batch_says_there_is_no_renderer_before_any_clip(no_renderer, tmp_path):
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "clip.mp4").write_bytes(b"not read")
    with pytest.raises(InputError, match="no working renderer"):
        run_batch(tmp_path / "in", tmp_path / "out")


def _junk(path):
    path.write_bytes(b"not weights")
    return path


def _weights_with(tmp_path, **shape):
    path = tmp_path / "other.safetensors"
    save_model(TwoChannelTransformer(replace(CONFIGS["tiny"], **shape)), path)
    return path


@pytest.mark.parametrize(
    ("make", "said"),
    [
        (lambda tmp: tmp / "absent.safetensors", "is missing"),
        (lambda tmp: _junk(tmp / "junk.safetensors"), "not a readable safetensors"),
        (lambda tmp: _weights_with(tmp, n_future=20), "T'=20"),
        (lambda tmp: _weights_with(tmp, n_observed=8), "N=8"),
        (lambda tmp: _weights_with(tmp, n_params=99), "P=99"),
    ],
    ids=["missing", "unreadable", "other-horizon", "other-history", "other-parameters"],
)
def test_bad_weights_are_one_sentence_before_the_pickles_are_read(make, said, mocap_reads, tmp_path):
    weights = make(tmp_path)
    r = _run(SAMPLE, "--mocap", SAMPLE_MOCAP, "--no-video", "--json", tmp_path / "f.json", "--weights", weights)
    assert r.exit_code == 1, r.output
    message = r.output.strip()
    assert message.startswith("error:") and str(weights.name) in message and said in message
    assert len(message.splitlines()) == 1 and "Traceback" not in message
    assert mocap_reads == []


def test_run_and_batch_name_outputs_alike(tmp_path):
    video = tmp_path / "clips" / "walk_turn.mp4"
    assert default_output(video) == tmp_path / "clips" / "walk_turn_forecast.mp4"
    assert default_output(video, tmp_path / "out") == tmp_path / "out" / "walk_turn_forecast.mp4"
    assert default_output(video, tmp_path / "out", ".json") == tmp_path / "out" / "walk_turn_forecast.json"
    assert batch_outputs(video, tmp_path / "out", json_out=True) == [
        default_output(video, tmp_path / "out"),
        default_output(video, tmp_path / "out", ".json"),
    ]


def test_without_outputs_run_estimates_them_once_into_the_user_cache_and_reuses_them(clip, tmp_path, monkeypatch):
    """As root every folder is writable: run wrote its estimates into the user's <video dir>/<stem>/mocap/."""
    from vidforecast.inputs.blazepose import estimator_problem
    from vidforecast.inputs.mocap_places import user_mocap_cache

    if estimator_problem() is not None:
        pytest.skip(estimator_problem())
    videos = tmp_path / "videos"
    videos.mkdir()
    video = videos / "own.mp4"
    shutil.copy(clip / "walk.mp4", video)
    args = ["--weights", clip / "tiny.safetensors", "--no-video", "--json", tmp_path / "f.json"]
    r = _run(video, *args)
    assert r.exit_code == 0, r.output
    cache = user_mocap_cache(video)
    assert cache.is_relative_to(os.environ["VIDFORECAST_CACHE"])
    assert f"estimating poses with BlazePose on the CPU into {cache}" in " ".join(r.output.split())
    written = sorted(cache.glob("*_prediction_result.pkl"))
    assert len(written) > 30  # the mannequin is in view in most of the 45 frames
    assert [p.name for p in videos.iterdir()] == ["own.mp4"]  # nothing written into the user's folder
    assert not list(cache.parent.rglob(".*partial*"))  # no temporary folder left behind
    doc = json.loads((tmp_path / "f.json").read_text())
    assert len(doc["persons"]) == 1
    # a rerun reads what the first one wrote instead of estimating again, and says so
    import vidforecast.inputs.estimate as estimate

    monkeypatch.setattr(estimate, "estimate_video", lambda *a, **k: pytest.fail("estimated again"))
    r = _run(video, *args)
    assert r.exit_code == 0, r.output
    said = " ".join(r.output.split())
    assert "estimating" not in said and f"note reused the CPU estimator's poses from {cache} (made 2" in said
    # the same bytes under another name are the same estimate
    shutil.copy(video, tmp_path / "copy.mp4")
    r = _run(tmp_path / "copy.mp4", *args)
    assert r.exit_code == 0 and f"reused the CPU estimator's poses from {cache}" in " ".join(r.output.split())


def _remux(source: Path, target: Path, *args: str) -> Path:
    import subprocess

    exe = pytest.importorskip("imageio_ffmpeg").get_ffmpeg_exe()
    subprocess.run([exe, "-y", "-loglevel", "error", "-i", str(source), *args, str(target)], check=True)
    return target


@needs_render
def test_a_container_claiming_twice_its_timestamps_rate_is_forecast_and_written_at_theirs(clip, tmp_path):
    """walk.mp4 (30 fps) remuxed into Matroska claiming 60 fps: run said "claims 90 frames but only 45
    decode (truncated or damaged?)" and wrote the video at 60 fps, playing at 2x."""
    video = _remux(clip / "walk.mp4", tmp_path / "walk.mkv", "-c", "copy", "-r", "60")
    shutil.copytree(clip / "walk" / "mocap", tmp_path / "walk" / "mocap")
    out, js = tmp_path / "out.mp4", tmp_path / "f.json"
    r = _run(video, "--out", out, "--json", js, "--weights", clip / "tiny.safetensors")
    assert r.exit_code == 0, r.output
    said = " ".join(r.output.split())
    assert f"note {video} claims 60 fps but its frames' timestamps are 33.3 ms apart (30 fps)" in said
    assert "decode" not in said and "1.5 s of video" in said
    doc = json.loads(js.read_text())
    assert (doc["video"]["fps"], doc["video"]["frames"]) == (30.0, 45)
    written = probe(out)
    assert (written.fps, written.container_fps, written.n_frames) == (30.0, 30.0, 45)
    # --fps: the rate given, said
    r = _run(video, "--no-video", "--json", js, "--weights", clip / "tiny.safetensors", "--fps", "25")
    assert r.exit_code == 0, r.output
    assert "forecast and written at 25 fps as --fps asks (its container claims 60 fps, its timestamps 30 fps)" in (
        " ".join(r.output.split())
    )
    assert json.loads(js.read_text())["video"]["fps"] == 25.0
    r = _run(video, "--no-video", "--fps", "0.5")
    assert r.exit_code == 2 and "--fps" in r.output
    with pytest.raises(InputError, match=r"--fps must be a frame rate from 1 to 240 \(got 500\)"):
        run_clip(video, RunOptions(fps=500.0, quiet=True))
