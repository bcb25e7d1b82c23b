"""Where run's detections come from when no --mocap is given (no estimator needed for these)."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import vidforecast.inputs.estimate as estimate
from vidforecast.core.errors import InputError
from vidforecast.inputs.blazepose import estimator_problem
from vidforecast.inputs.mocap_places import SharedMocapError, beside_video, user_mocap_cache

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"


def test_estimates_go_to_the_user_cache_keyed_by_the_videos_content_never_beside_it(tmp_path, own_cache):
    """As root every folder is writable: estimates went into the user's <video dir>/<stem>/mocap/."""
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"frames")
    target = estimate.default_estimate_dir(video)
    assert target == user_mocap_cache(video) and target.is_relative_to(own_cache / "mocap")
    assert not target.is_relative_to(tmp_path / "clip")
    copy = tmp_path / "elsewhere" / "renamed.mp4"
    copy.parent.mkdir()
    shutil.copy(video, copy)
    assert user_mocap_cache(copy) == target  # the same bytes: the same estimate
    video.write_bytes(b"other frames")
    assert user_mocap_cache(video) != target  # replaced under the same name: not the old clip's people


def test_a_videos_content_is_hashed_once_per_path_size_and_time(tmp_path, monkeypatch):
    import hashlib

    from vidforecast.inputs import mocap_places

    video = tmp_path / "clip.mp4"
    video.write_bytes(os.urandom(3 * mocap_places.HASH_CHUNK + 5))  # read in chunks
    hashed = []
    real_hash = mocap_places._hash_file
    monkeypatch.setattr(mocap_places, "_hash_file", lambda p: hashed.append(p) or real_hash(p))
    key = mocap_places.content_key(video)
    assert key == hashlib.sha256(f"{video.stat().st_size}\n".encode() + video.read_bytes()).hexdigest()
    assert mocap_places.content_key(video) == key and len(hashed) == 1  # the second time from the kept key
    os.utime(video, ns=(1, 1))  # touched: hashed again (the bytes may have changed)
    assert mocap_places.content_key(video) == key and len(hashed) == 2
    assert mocap_places.content_key(tmp_path / "missing.mp4") is None


def test_frankmocap_only_says_where_it_looked_and_a_missing_estimator_says_how_to_install(tmp_path, monkeypatch):
    video = tmp_path / "clip.mp4"
    shutil.copy(SAMPLE, video)
    with pytest.raises(InputError, match="looked in"):
        estimate.mocap_folder(video, "frankmocap")
    monkeypatch.setattr(estimate, "estimator_problem", lambda: "ai_edge_litert is not installed: pip install it")
    with pytest.raises(InputError) as err:
        estimate.mocap_folder(video, "auto")
    assert "cannot run: ai_edge_litert is not installed" in str(err.value) and "\n" not in str(err.value)


def test_frankmocap_outputs_win_under_auto():
    assert estimate.mocap_folder(SAMPLE, "auto") == SAMPLE.parent / "walk_turn" / "mocap"
    with pytest.raises(ValueError):
        estimate.mocap_folder(SAMPLE, "openpose")


def test_estimate_out_never_replaces_a_file_or_a_folder_it_did_not_write(tmp_path):
    """Found by trying: `estimate --out FILE` replaced the file by a folder; a user's folder was replaced whole."""
    from typer.testing import CliRunner

    from vidforecast.cli.app import app

    a_file = tmp_path / "notes.txt"
    a_file.write_text("mine")
    theirs = tmp_path / "frankmocap"
    theirs.mkdir()
    (theirs / "00000_prediction_result.pkl").write_bytes(b"FrankMocap's own")
    for target, sentence in ((a_file, "is a file, not a folder"), (theirs, "already holds files not written by")):
        r = CliRunner().invoke(app, ["estimate", str(SAMPLE), "--out", str(target), "--quiet"])
        assert r.exit_code == 1 and sentence in " ".join(r.output.split()), r.output
    assert a_file.read_text() == "mine"
    assert [p.name for p in theirs.iterdir()] == ["00000_prediction_result.pkl"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frankmocap", "notes.txt"]
    ours = tmp_path / "ours"
    ours.mkdir()
    (ours / estimate.SUMMARY_FILE).write_text(json.dumps(_summary("00003_prediction_result.pkl")))
    (ours / "00003_prediction_result.pkl").write_bytes(b"ours")
    estimate._check_replaceable(ours)  # an earlier estimate may be replaced
    estimate._check_replaceable(tmp_path / "new")


def _summary(*files: str) -> dict:
    return {"estimator": estimate.ESTIMATOR_NAME, "written_by": estimate.WRITTEN_BY, "files": list(files)}


def test_a_folder_holding_a_users_files_beside_an_estimate_json_is_never_replaced(tmp_path):
    """A user's project with its own estimate.json, and an earlier estimate a user put notes into:
    estimate refuses both, with one sentence, and every file stays."""
    project = tmp_path / "project"
    (project / "src").mkdir(parents=True)
    (project / "estimate.json").write_text('{"budget_eur": 1200}')
    (project / "thesis.txt").write_text("thesis")
    notes = tmp_path / "mocap"
    notes.mkdir()
    (notes / estimate.SUMMARY_FILE).write_text(json.dumps(_summary("00000_prediction_result.pkl")))
    (notes / "00000_prediction_result.pkl").write_bytes(b"ours")
    (notes / "notes.txt").write_text("mine")
    before = {p: sorted(q.name for q in p.rglob("*")) for p in (project, notes)}
    from typer.testing import CliRunner

    from vidforecast.cli.app import app

    for target in (project, notes):
        r = CliRunner().invoke(app, ["estimate", str(SAMPLE), "--out", str(target), "--quiet"])
        assert r.exit_code == 1 and "already holds files not written by" in " ".join(r.output.split()), r.output
    assert {p: sorted(q.name for q in p.rglob("*")) for p in (project, notes)} == before
    assert (project / "thesis.txt").read_text() == "thesis" and (notes / "notes.txt").read_text() == "mine"
    assert not estimate.is_estimated(project)  # a user's estimate.json is not the estimator's summary
    assert estimate.is_estimated(notes)


def test_run_estimates_into_the_cache_where_the_mocap_folder_holds_a_users_notes(tmp_path, monkeypatch):
    """<stem>/mocap/ with a stale estimate and a user's notes.txt: run's estimate goes elsewhere."""
    video = tmp_path / "clip.mp4"
    shutil.copy(SAMPLE, video)
    first = beside_video(video)[0]
    first.mkdir(parents=True)
    (first / estimate.SUMMARY_FILE).write_text(json.dumps(_summary()))
    (first / "notes.txt").write_text("mine")
    monkeypatch.setenv("VIDFORECAST_CACHE", str(tmp_path / "cache"))
    assert estimate.default_estimate_dir(video) == user_mocap_cache(video)


def test_an_estimate_older_than_its_video_is_made_again_and_is_never_frankmocaps(tmp_path, monkeypatch):
    """A clip replaced under the same name must not be forecast from the old clip's people: an
    estimate an earlier version wrote beside the video is reused only while newer than the video."""
    video = tmp_path / "clip.mp4"
    shutil.copy(SAMPLE, video)
    old = tmp_path / "clip" / "mocap"  # where earlier versions wrote
    old.mkdir(parents=True)
    frame_file = next((SAMPLE.parent / "walk_turn" / "mocap").glob("*.pkl"))
    shutil.copy(frame_file, old)
    (old / estimate.SUMMARY_FILE).write_text(json.dumps(_summary(frame_file.name)))
    os.utime(old / estimate.SUMMARY_FILE, (1, 1))  # written long before the video
    made = []
    monkeypatch.setattr(estimate, "estimator_problem", lambda: None)
    monkeypatch.setattr(estimate, "estimate_with_progress", lambda v, out, *a, **k: made.append(out))
    cache = user_mocap_cache(video)
    assert estimate.mocap_folder(video, "auto", quiet=True) == cache and made == [cache]  # estimated again
    with pytest.raises(InputError, match="has no FrankMocap outputs"):  # the estimator's are not FrankMocap's
        estimate.mocap_folder(video, "frankmocap")
    os.utime(old / estimate.SUMMARY_FILE)  # now newer than the video: reused as it is
    for source in ("auto", "mediapipe"):
        notes: list[str] = []
        assert estimate.mocap_folder(video, source, quiet=True, notes=notes) == old and made == [cache]
        assert len(notes) == 1 and notes[0].startswith(f"reused the CPU estimator's poses from {old} (made 2")


def test_estimating_beside_frankmocaps_own_outputs_goes_to_the_user_cache(tmp_path, monkeypatch):
    """run --estimator mediapipe where FrankMocap's outputs sit in <stem>/mocap: they are kept, and
    the estimate goes to the cache (it used to say "pass --out a new or empty folder", run's --out
    being the video)."""
    video = tmp_path / "clip.mp4"
    shutil.copy(SAMPLE, video)
    shutil.copytree(SAMPLE.parent / "walk_turn" / "mocap", tmp_path / "clip" / "mocap")
    monkeypatch.setenv("VIDFORECAST_CACHE", str(tmp_path / "cache"))
    made = []
    monkeypatch.setattr(estimate, "estimator_problem", lambda: None)
    monkeypatch.setattr(estimate, "estimate_with_progress", lambda v, out, *a, **k: made.append(out))
    assert estimate.mocap_folder(video, "mediapipe", quiet=True) == user_mocap_cache(video) == made[0]
    assert estimate.mocap_folder(video, "auto") == tmp_path / "clip" / "mocap"  # theirs, still read by auto


@pytest.mark.parametrize("shared", ["mocap", "mocap_output/mocap"])
def test_outputs_in_a_folder_every_video_would_read_are_only_for_a_video_alone(tmp_path, monkeypatch, shared):
    """Two videos beside FrankMocap outputs in <dir>/mocap (or mocap_output/mocap) used to be
    forecast from the same people; the outputs do not say which video they came from."""
    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    shutil.copy(SAMPLE, a)
    shutil.copytree(SAMPLE.parent / "walk_turn" / "mocap", tmp_path / shared)
    (tmp_path / "a_forecast.mp4").write_bytes(b"")  # run's own output beside it is not another video
    assert estimate.mocap_folder(a, "frankmocap") == tmp_path / shared  # a video alone: theirs
    shutil.copy(SAMPLE, b)
    made = []
    monkeypatch.setattr(estimate, "estimator_problem", lambda: None)
    monkeypatch.setattr(estimate, "estimate_with_progress", lambda v, out, *a, **k: made.append(out))
    for source in ("frankmocap", "auto"):  # auto does not estimate past them unsaid
        with pytest.raises(SharedMocapError) as err:
            estimate.mocap_folder(a, source)
        assert str(err.value) == (
            f"{a}: has FrankMocap outputs only in {tmp_path / shared}, which every video of its folder would "
            f"read (b.mp4 is there too), so which video they came from is unknown; move them to "
            f"{tmp_path / 'a' / 'mocap'} or pass --mocap DIR."
        )
    assert made == []
    shutil.copytree(SAMPLE.parent / "walk_turn" / "mocap", tmp_path / "a_mocap")  # named after a: a's
    assert estimate.mocap_folder(a, "auto") == tmp_path / "a_mocap"
    assert estimate.mocap_folder(a, "mediapipe", quiet=True) == made[0] == user_mocap_cache(a)


def _outputs_in_shared_mocap(folder: Path) -> None:
    shutil.copytree(SAMPLE.parent / "walk_turn" / "mocap", folder / "mocap")


def test_what_counts_as_another_video_beside_shared_outputs(tmp_path, monkeypatch):
    """Review findings: hidden files, a second name of the same file and run's own output of a
    video beside it are not other videos; an output-like name with no such video is one; a folder
    that cannot be listed is not taken as holding the video alone."""
    import os

    from vidforecast.inputs.mocap_places import find_mocap_dir

    a = tmp_path / "a.mp4"
    shutil.copy(SAMPLE, a)
    _outputs_in_shared_mocap(tmp_path)
    (tmp_path / "._a.mp4").write_bytes(b"")  # macOS's companion file
    (tmp_path / ".a_forecast.mp4.tmp123").write_bytes(b"")  # a run's temporary file
    os.symlink(a, tmp_path / "alias.mp4")
    (tmp_path / "a_forecast.mp4").write_bytes(b"")  # a's own output
    assert find_mocap_dir(a) == tmp_path / "mocap"
    (tmp_path / "b_forecast.mp4").write_bytes(b"x")  # no video b: a video of its own
    with pytest.raises(SharedMocapError, match=r"\(b_forecast.mp4 is there too\)"):
        find_mocap_dir(a)
    with pytest.raises(SharedMocapError, match=r"\(a.mp4 is there too\)"):  # the other way round too
        find_mocap_dir(tmp_path / "b_forecast.mp4")
    (tmp_path / "b_forecast.mp4").unlink()
    real_iterdir = Path.iterdir

    def refuse(self):
        if self == tmp_path:
            raise PermissionError(13, "Permission denied")
        return real_iterdir(self)

    monkeypatch.setattr(Path, "iterdir", refuse)
    with pytest.raises(SharedMocapError, match=r"its folder cannot be listed \(Permission denied\)"):
        find_mocap_dir(a)


def test_a_video_named_like_a_shared_folder_reads_its_own_outputs(tmp_path, monkeypatch):
    """mocap_output.mp4's own folder is <dir>/mocap_output/mocap, where FrankMocap's README puts outputs."""
    video = tmp_path / "mocap_output.mp4"
    shutil.copy(SAMPLE, video)
    shutil.copy(SAMPLE, tmp_path / "b.mp4")
    shutil.copytree(SAMPLE.parent / "walk_turn" / "mocap", tmp_path / "mocap_output" / "mocap")
    assert estimate.mocap_folder(video, "auto") == tmp_path / "mocap_output" / "mocap"


def test_a_symlink_loop_gets_a_cache_folder_not_a_traceback(tmp_path):
    import os

    os.symlink(tmp_path / "l2.mp4", tmp_path / "l1.mp4")
    os.symlink(tmp_path / "l1.mp4", tmp_path / "l2.mp4")
    assert user_mocap_cache(tmp_path / "l1.mp4").name == "mocap"


@pytest.mark.skipif(estimator_problem() is not None, reason=f"no CPU estimator: {estimator_problem()}")
def test_an_estimate_removes_what_a_killed_estimate_left_and_makes_its_folder_with_the_umasks_mode(tmp_path):
    """A killed estimate leaves its half-built folder (kill -9 cannot be caught): the next estimate into
    the same place removes it, unless its builder is alive (it holds the folder's lock)."""
    import numpy as np

    from vidforecast.core.files import lock_path
    from vidforecast.core.video import VideoWriter

    video, out = tmp_path / "clip.mp4", tmp_path / "est"
    with VideoWriter(video, fps=10, width=64, height=48) as w:
        for i in range(4):
            w.write(np.full((48, 64, 3), 40 * i, np.uint8))
    stale, alive = tmp_path / ".est.partial-0a1b2c3d", tmp_path / ".est.partial-live0001"
    for folder in (stale, alive):
        folder.mkdir()
        (folder / "0_prediction_result.pkl").write_bytes(b"half written")
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, sys; f = open(sys.argv[1], 'w'); fcntl.flock(f, fcntl.LOCK_EX); "
         "print('locked', flush=True); sys.stdin.read()", str(lock_path(alive))],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "locked"
        old_umask = os.umask(0o022)
        try:
            estimate.estimate_video(video, out)
        finally:
            os.umask(old_umask)
    finally:
        holder.communicate("")
    assert not stale.exists() and alive.is_dir()
    assert stat.S_IMODE(out.stat().st_mode) == 0o755
    live = [alive.name, lock_path(alive).name]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*live, "clip.mp4", "est"])


def test_an_estimate_folder_that_cannot_be_listed_is_refused_not_written_over(tmp_path, monkeypatch):
    """Mode 000 (root reads anyway: the listing's refusal is simulated): it was "writing failed" when
    the folder could not be moved aside, the sentence naming neither the folder's problem nor a way out."""
    target = tmp_path / "mocap"
    target.mkdir()
    (target / estimate.SUMMARY_FILE).write_text("{}")
    real_listdir = os.listdir

    def denied(path="."):
        if os.fspath(path) == os.fspath(target):
            raise PermissionError(13, "Permission denied", os.fspath(path))
        return real_listdir(path)

    monkeypatch.setattr(os, "listdir", denied)
    with pytest.raises(InputError, match=r"mocap: is a folder that cannot be read \(Permission denied\), so it"):
        estimate._check_replaceable(target)


@pytest.mark.skipif(estimator_problem() is not None, reason=f"no CPU estimator: {estimator_problem()}")
def test_estimate_writes_into_the_cache_at_the_rate_given_and_a_run_at_another_rate_estimates_again(
    tmp_path, monkeypatch
):
    import numpy as np
    from typer.testing import CliRunner

    from vidforecast.cli.app import app
    from vidforecast.core.video import VideoWriter

    videos = tmp_path / "videos"
    videos.mkdir()
    video = videos / "clip.mp4"
    with VideoWriter(video, fps=10, width=64, height=48) as w:
        for i in range(4):
            w.write(np.full((48, 64, 3), 40 * i, np.uint8))
    r = CliRunner().invoke(app, ["estimate", str(video), "--quiet", "--fps", "12"])
    cache = user_mocap_cache(video)
    assert r.exit_code == 0 and f"wrote {cache}" in " ".join(r.output.split()), r.output
    assert [p.name for p in videos.iterdir()] == ["clip.mp4"]
    assert json.loads((cache / estimate.SUMMARY_FILE).read_text())["fps"] == 12.0
    made = []
    monkeypatch.setattr(estimate, "estimate_with_progress", lambda v, out, *a, **k: made.append((out, a[2])))
    assert estimate.mocap_folder(video, "mediapipe", quiet=True, fps=12.0) == cache and made == []
    assert estimate.mocap_folder(video, "mediapipe", quiet=True, fps=10.0) == cache and made == [(cache, 10.0)]
    for command in ("run", "stream", "batch", "estimate"):
        assert "--fps" in CliRunner().invoke(app, [command, "--help"]).output
    r = CliRunner().invoke(app, ["estimate", str(video), "--quiet", "--fps", "0"])
    assert r.exit_code == 2 and "--fps" in r.output


def test_an_estimate_an_earlier_version_put_in_the_path_named_cache_folder_is_reused(tmp_path, monkeypatch):
    """Earlier versions named the cache folder after the video's path (when its own folder was read-only)."""
    from vidforecast.inputs.mocap_places import path_mocap_cache

    video = tmp_path / "clip.mp4"
    shutil.copy(SAMPLE, video)
    old = path_mocap_cache(video)
    assert old.parent.name.startswith("clip-") and old != user_mocap_cache(video)
    old.mkdir(parents=True)
    (old / estimate.SUMMARY_FILE).write_text(json.dumps(_summary()))  # nobody was found
    monkeypatch.setattr(estimate, "estimate_with_progress", lambda *a, **k: pytest.fail("estimated again"))
    notes: list[str] = []
    assert estimate.mocap_folder(video, "auto", quiet=True, notes=notes) == old
    assert notes[0].startswith(f"reused the CPU estimator's poses from {old} (made ")


def test_an_estimate_made_with_other_settings_is_made_again(tmp_path, monkeypatch):
    """A cached estimate records the estimator's settings; a run asking for others (a larger
    --max-people, an upgraded estimator) estimates again instead of reusing it."""
    from vidforecast.inputs.blazepose import EstimatorConfig

    video = tmp_path / "clip.mp4"
    shutil.copy(SAMPLE, video)
    cached = estimate.default_estimate_dir(video)
    cached.mkdir(parents=True)
    made_with = EstimatorConfig(max_people=4)
    (cached / estimate.SUMMARY_FILE).write_text(json.dumps({**_summary(), "config": estimate.config_record(made_with)}))
    made = []
    monkeypatch.setattr(estimate, "estimator_problem", lambda: None)
    monkeypatch.setattr(estimate, "estimate_with_progress", lambda v, out, *a, **k: made.append(out))
    assert estimate.mocap_folder(video, "auto", quiet=True, config=made_with) == cached and made == []
    assert estimate.mocap_folder(video, "auto", quiet=True, config=EstimatorConfig(max_people=16)) == cached
    assert made == [cached]  # estimated again, into the same cache folder
    (cached / estimate.SUMMARY_FILE).write_text(json.dumps(_summary()))  # from before settings were recorded
    estimate.mocap_folder(video, "auto", quiet=True, config=made_with)
    assert made == [cached, cached]
