"""batch redoes a clip when anything its outputs were made from changed, and only then."""

import os
import shutil
from pathlib import Path

from vidforecast.batch import jobs
from vidforecast.batch import runner as batch
from vidforecast.batch.record import record_path
from vidforecast.batch.runner import run_batch
from vidforecast.forecast.weights import DEFAULT_WEIGHTS
from vidforecast.run.options import RunOptions
from vidforecast.run.summary import ClipSummary


def _fake_run(ran: list[str]):
    def run_clip(video, opts, console=None, model=None):
        ran.append(Path(video).name)
        for out in (opts.out_video, opts.json_out):
            if out is not None:
                Path(out).write_bytes(b"output of " + Path(video).name.encode())
        return ClipSummary(video=str(video), persons=1)

    return run_clip


def test_the_record_catches_a_pickle_rewritten_in_place_other_weights_options_and_outputs(tmp_path, monkeypatch):
    ran: list[str] = []
    monkeypatch.setattr(batch, "require_renderer", lambda hint: None)
    monkeypatch.setattr(jobs, "run_clip", _fake_run(ran))
    monkeypatch.setattr(jobs, "cached_model", lambda weights: None)  # the fake run reads no weights (some are junk)
    src, out = tmp_path / "in", tmp_path / "out"
    (src / "a" / "mocap").mkdir(parents=True)
    (src / "a.mp4").write_bytes(b"video a")
    pickle = src / "a" / "mocap" / "00000000_prediction_result.pkl"
    pickle.write_bytes(b"frame 0")

    def statuses(weights=None, hold_still=True, **kw):
        return [r.status for r in run_batch(src, out, RunOptions(weights=weights, hold_still=hold_still), **kw)]

    assert statuses() == ["done"] and record_path(out / "a_forecast.mp4").is_file()
    assert statuses() == ["skipped"]
    folder_mtime = (src / "a" / "mocap").stat().st_mtime_ns
    pickle.write_bytes(b"frame 1")  # rewritten in place: same size, the folder's time unchanged
    os.utime(pickle.parent, ns=(folder_mtime, folder_mtime))
    assert statuses() == ["done"]
    assert statuses() == ["skipped"]
    other = tmp_path / "other.safetensors"
    shutil.copy(DEFAULT_WEIGHTS, other)
    other.write_bytes(other.read_bytes() + b" ")
    assert statuses(weights=other) == ["done"]
    assert statuses(weights=other) == ["skipped"]
    assert statuses(weights=other, json_out=True) == ["done"]  # another option, another output
    assert statuses(weights=other, json_out=True) == ["skipped"]
    (out / "a_forecast.mp4").write_bytes(b"cut")  # an output damaged since
    assert statuses(weights=other, json_out=True) == ["done"]
    assert statuses(weights=other, json_out=True, force=True) == ["done"]
    assert statuses(weights=other, json_out=True, hold_still=False) == ["done"]  # a run option, in the record
    assert statuses(weights=other, json_out=True, hold_still=False) == ["skipped"]
    assert ran == ["a.mp4"] * 7


def test_a_clip_without_outputs_yet_is_never_up_to_date(tmp_path, monkeypatch):
    ran: list[str] = []
    monkeypatch.setattr(batch, "require_renderer", lambda hint: None)
    monkeypatch.setattr(jobs, "run_clip", _fake_run(ran))
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "b.mp4").write_bytes(b"video b")  # no FrankMocap outputs: the run would estimate them
    for _ in range(2):
        assert [r.status for r in run_batch(tmp_path / "in", tmp_path / "out")] == ["done"]
    assert not record_path(tmp_path / "out" / "b_forecast.mp4").exists() and ran == ["b.mp4", "b.mp4"]


def test_a_pickle_rewritten_during_the_run_leaves_no_record(tmp_path, monkeypatch):
    """The outputs were made from the old frame: recording the new one would skip them next time."""
    ran: list[str] = []
    fake = _fake_run(ran)
    src, out = tmp_path / "in", tmp_path / "out"
    (src / "a" / "mocap").mkdir(parents=True)
    (src / "a.mp4").write_bytes(b"video a")
    pickle = src / "a" / "mocap" / "00000000_prediction_result.pkl"
    pickle.write_bytes(b"frame 0")

    def rewritten_meanwhile(video, opts, console=None, model=None):
        summary = fake(video, opts, console, model)
        pickle.write_bytes(b"frame 1, longer")  # another tool rewrites the frame as the run ends
        return summary

    monkeypatch.setattr(batch, "require_renderer", lambda hint: None)
    monkeypatch.setattr(jobs, "run_clip", rewritten_meanwhile)
    monkeypatch.setattr(jobs, "cached_model", lambda weights: None)
    assert [r.status for r in run_batch(src, out)] == ["done"]
    assert not record_path(out / "a_forecast.mp4").exists()
    monkeypatch.setattr(jobs, "run_clip", fake)
    assert [r.status for r in run_batch(src, out)] == ["done"]  # made again, from the frame as it is now
    assert [r.status for r in run_batch(src, out)] == ["skipped"]


def _estimate_into(folder: Path, frames: dict[str, bytes]) -> None:
    """What the CPU estimator leaves: its frame files and the summary listing them."""
    import json

    from vidforecast.inputs import estimate

    folder.mkdir(parents=True, exist_ok=True)
    for name, data in frames.items():
        (folder / name).write_bytes(data)
    doc = {"estimator": estimate.ESTIMATOR_NAME, "written_by": estimate.WRITTEN_BY, "files": sorted(frames)}
    (folder / estimate.SUMMARY_FILE).write_text(json.dumps(doc))


def test_poses_estimated_into_the_cache_are_recorded_and_a_stale_estimate_beside_the_video_is_not(
    tmp_path, monkeypatch
):
    """The estimates moved to the user cache: the record fingerprints the folder the run reads there,
    one where nobody was found (no frame files) too, and not an old estimate beside the video that the
    run passes over as older than the video."""
    from vidforecast.inputs.mocap_places import user_mocap_cache

    ran: list[str] = []
    fake = _fake_run(ran)
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    video = src / "a.mp4"
    video.write_bytes(b"video a")
    stale = src / "a" / "mocap"  # an earlier version's estimate, from the clip a was before
    _estimate_into(stale, {"00000000_prediction_result.pkl": b"the old clip's frame"})
    os.utime(stale / "estimate.json", (1, 1))
    cache = user_mocap_cache(video)

    def estimating(video, opts, console=None, model=None):
        if not cache.is_dir():
            _estimate_into(cache, {})  # nobody in view: a summary and no frame file
        return fake(video, opts, console, model)

    monkeypatch.setattr(batch, "require_renderer", lambda hint: None)
    monkeypatch.setattr(jobs, "run_clip", estimating)
    monkeypatch.setattr(jobs, "cached_model", lambda weights: None)
    assert [r.status for r in run_batch(src, out)] == ["done"]
    import json

    record = json.loads(record_path(out / "a_forecast.mp4").read_text())
    assert record["mocap"]["path"] == str(cache.resolve()) and record["mocap"]["files"] == 1
    assert [r.status for r in run_batch(src, out)] == ["skipped"]
    _estimate_into(cache, {"00000003_prediction_result.pkl": b"someone after all"})  # estimated again since
    assert [r.status for r in run_batch(src, out)] == ["done"]
    assert [r.status for r in run_batch(src, out)] == ["skipped"]
    assert ran == ["a.mp4", "a.mp4"]
