"""``vidforecast export --bvh``: round trip through the project's BVH reader, and the refusals.

The forecast JSON is made from a synthetic walk built in the BVH's y-up world (upright, turning
more than a full circle so the Euler angles wrap), turned into the camera frame the JSON holds.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers.forecast_json import N, walking_person_doc, world_walk, write_forecast_json
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.core import skeleton as smpl
from vidforecast.datasets.bvh import read_bvh
from vidforecast.datasets.source import source_forward_kinematics
from vidforecast.geometry.camera_up import rotation_from_up, up_from_pitch_roll
from vidforecast.geometry.trajectory import R_CW, world_to_camera
from vidforecast.outputs.export import keep_forecasts

HEAD, ANKLES = 15, (7, 8)

# what export says it reads, after a file it cannot read
READS = "; export reads the JSON that `vidforecast run VIDEO --json FILE` writes."


def _export(*args: str):
    return CliRunner().invoke(app, ["export", *map(str, args)])


def _bvh_joints(path: Path) -> tuple[np.ndarray, object]:
    """(F, 24, 3) SMPL joint positions of a BVH as the project's reader and FK see them."""
    motion = read_bvh(path)
    pos, _ = source_forward_kinematics(motion)
    names = list(motion.skeleton.joint_names)
    return pos[:, [names.index(n) for n in smpl.JOINT_NAMES]], motion


def _expected(pose_c: np.ndarray, trans_c: np.ndarray, r_cw: np.ndarray) -> np.ndarray:
    """SMPL forward kinematics of the exported (camera-frame) frames, turned into the BVH world."""
    return smpl.forward_kinematics_np(pose_c, trans_c) @ r_cw.T


@pytest.mark.parametrize("up", [None, up_from_pitch_roll(25.0, -8.0)], ids=["level", "tilted-up_camera"])
def test_observed_bvh_round_trips_through_read_bvh(tmp_path, up):
    pose_c, trans_c = write_forecast_json(tmp_path / "f.json", up)
    r = _export(tmp_path / "f.json", "--bvh", tmp_path / "out")
    assert r.exit_code == 0, r.output
    got, motion = _bvh_joints(tmp_path / "out" / "person_0_observed.bvh")
    want = _expected(pose_c, trans_c, R_CW if up is None else rotation_from_up(up))
    assert got.shape == (N, 24, 3) and motion.fps == 25.0
    err = np.linalg.norm(got - want, axis=-1)
    assert err.mean() < 1e-3 and err.max() < 1e-3
    offsets = motion.skeleton.offsets_m[[list(motion.skeleton.joint_names).index(n) for n in smpl.JOINT_NAMES]]
    assert np.abs(offsets[1:] - smpl.REST_OFFSETS_M[1:]).max() < 1e-6  # metres, guessed as metres
    pose_w, trans_w = world_walk()  # the world the motion was made in comes back: upright, walking along +x
    assert np.linalg.norm(got - smpl.forward_kinematics_np(pose_w, trans_w), axis=-1).mean() < 1e-3
    assert (got[:, HEAD, 1] - got[:, ANKLES, 1].mean(axis=1)).min() > 1.0  # head up, not down


def test_forecast_bvh_holds_the_window_and_the_forecast_made_at_or_before_t(tmp_path):
    pose_c, trans_c = write_forecast_json(tmp_path / "f.json")
    r = _export(tmp_path / "f.json", "--bvh", tmp_path / "out", "--at", "1.02")
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "person_0_forecast_1.02s.bvh",
        "person_0_observed.bvh",
    ]
    got, motion = _bvh_joints(tmp_path / "out" / "person_0_forecast_1.02s.bvh")
    doc = json.loads((tmp_path / "f.json").read_text())
    entry = next(e for e in doc["persons"][0]["forecasts"] if e["id"] == 25)  # 1.02 s -> grid step 25 (1.00 s)
    pose = np.concatenate([entry["observed"]["pose_aa"], entry["forecast"]["pose_aa"]])
    trans = np.concatenate([entry["observed"]["translation_m"], entry["forecast"]["translation_m"]])
    assert got.shape == (35, 24, 3) and motion.fps == 25.0
    assert np.linalg.norm(got - _expected(pose, trans, R_CW), axis=-1).mean() < 1e-3
    assert "made at 1.00 s" in r.output and "frames 17-26 of person_0_observed.bvh" in r.output


def test_default_times_every_2_s_and_the_text_of_the_file(tmp_path):
    write_forecast_json(tmp_path / "f.json")
    r = _export(tmp_path / "f.json", "--bvh", tmp_path / "out")
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["person_0_forecast_2s.bvh", "person_0_observed.bvh"]
    text = (tmp_path / "out" / "person_0_observed.bvh").read_text()
    assert "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" in text
    assert text.count("CHANNELS 3 Zrotation Xrotation Yrotation") == 23 and text.count("End Site") == 5
    assert f"Frames: {N}\nFrame Time: 0.040000\n" in text


def test_a_gap_in_the_track_is_interpolated_and_said(tmp_path):
    pose_w, trans_w = world_walk()
    pose_c, trans_c = world_to_camera(pose_w, trans_w)
    p = walking_person_doc(pose_c, trans_c)
    p = keep_forecasts(p, ~np.isin(p.steps, np.arange(21, 40)))  # steps 21-30 in no observed window
    write_forecast_json(tmp_path / "f.json", persons=[p])
    r = _export(tmp_path / "f.json", "--bvh", tmp_path / "out", "--at", "0.5")
    assert r.exit_code == 0, r.output
    assert "10 of them interpolated" in r.output
    got, _ = _bvh_joints(tmp_path / "out" / "person_0_observed.bvh")
    want = _expected(np.round(pose_c, 5), np.round(trans_c, 4), R_CW)
    seen = ~np.isin(np.arange(N), np.arange(21, 31))
    assert got.shape == (N, 24, 3) and np.linalg.norm(got - want, axis=-1)[seen].mean() < 1e-3
    # the pelvis crosses the gap in a straight line
    np.testing.assert_allclose(got[21:31, 0], np.linspace(got[20, 0], got[31, 0], 12)[1:-1], atol=1e-5)


def test_independent_parser_reads_the_file(tmp_path):
    bvh = pytest.importorskip("bvh")  # PyPI's `bvh` 0.3, where installed
    write_forecast_json(tmp_path / "f.json")
    assert _export(tmp_path / "f.json", "--bvh", tmp_path / "out").exit_code == 0
    mocap = bvh.Bvh((tmp_path / "out" / "person_0_observed.bvh").read_text())
    assert sorted(mocap.get_joints_names()) == sorted(smpl.JOINT_NAMES)
    assert mocap.nframes == len(mocap.frames) == N and mocap.frame_time == pytest.approx(0.04)
    assert all(len(f) == 6 + 23 * 3 for f in mocap.frames)
    want, _ = _bvh_joints(tmp_path / "out" / "person_0_observed.bvh")
    for name in ("left_ankle", "head", "right_wrist"):  # its own FK along the chain, from its parsed values
        chain = [name]
        while mocap.joint_parent(chain[-1]) is not None:
            chain.append(mocap.joint_parent(chain[-1]).name)
        for f in (0, N // 2, N - 1):
            pos = np.array(mocap.frame_joint_channels(f, "pelvis", ["Xposition", "Yposition", "Zposition"]))
            rot = np.eye(3)
            for joint in reversed(chain):
                pos = pos + rot @ np.array(mocap.joint_offset(joint)) if joint != "pelvis" else pos
                order = [c for c in mocap.joint_channels(joint) if c.endswith("rotation")]
                angles = mocap.frame_joint_channels(f, joint, order)
                rot = rot @ Rotation.from_euler("".join(c[0] for c in order), angles, degrees=True).as_matrix()
            assert np.linalg.norm(pos - want[f, smpl.JOINT_NAMES.index(name)]) < 1e-5


def _sentence(r) -> str:
    return " ".join(r.output.split())


@pytest.mark.parametrize(
    ("content", "sentence"),
    [
        (
            "not json {",
            "f.json: is not JSON (Expecting value at line 1, column 1)" + READS,
        ),
        (
            '{"persons": []}',
            "f.json: is not a vidforecast forecast export (it has no schema_version)" + READS,
        ),
        ('{"schema_version": "1.0"}', "f.json: has schema_version '1.0', not the 2.0 that export reads"),
        ('{"schema_version": "2.0"}', "f.json: does not follow the forecast schema 2.0"),
    ],
    ids=["not-json", "no-schema-version", "schema-1.0", "not-the-schema"],
)
def test_a_file_that_is_no_forecast_export_is_refused_in_one_sentence(tmp_path, content, sentence):
    (tmp_path / "f.json").write_text(content)
    r = _export(tmp_path / "f.json", "--bvh", tmp_path / "out")
    assert r.exit_code == 1 and sentence in _sentence(r) and "Traceback" not in r.output, r.output
    assert _sentence(r).count("error:") == 1 and not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "sentence"),
    [
        (["--person", "3"], "f.json: has no person 3 (its persons: 0)."),
        (["--at", "2.5"], "f.json: has no time 2.5 s: its clip lasts 2.40 s, so --at takes 0 to 2.40."),
        (["--at", "-1"], "f.json: has no time -1 s: its clip lasts 2.40 s"),
        (["--at", "0.2"], "f.json: has no forecast at 0.2 s for the persons asked (their forecasts: person 0:"),
    ],
    ids=["unknown-person", "after-the-clip", "before-the-clip", "before-the-first-forecast"],
)
def test_bad_options_are_refused_and_the_output_folder_is_left_as_it_was(tmp_path, args, sentence):
    write_forecast_json(tmp_path / "f.json")
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "person_0_observed.bvh").write_text("an earlier export")
    r = _export(tmp_path / "f.json", "--bvh", out, *args)
    assert r.exit_code == 1 and sentence in _sentence(r) and "Traceback" not in r.output, r.output
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "person_0_observed.bvh"]
    assert (out / "person_0_observed.bvh").read_text() == "an earlier export"


def test_other_files_in_the_output_folder_are_untouched(tmp_path):
    write_forecast_json(tmp_path / "f.json")
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "person_0.bvh").write_text("theirs")
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    r = _export(tmp_path / "f.json", "--bvh", out, "--at", "1", "--at", "2")
    assert r.exit_code == 0, r.output
    names = sorted(p.name for p in out.iterdir())  # no temporary or lock file left behind
    assert names == sorted([*before, "person_0_observed.bvh", "person_0_forecast_1s.bvh", "person_0_forecast_2s.bvh"])
    assert {n: (out / n).stat().st_mtime_ns for n in before} == before
    assert (out / "notes.txt").read_text() == "mine" and (out / "person_0.bvh").read_text() == "theirs"


def test_an_output_folder_that_is_a_file_is_refused(tmp_path):
    write_forecast_json(tmp_path / "f.json")
    (tmp_path / "out").write_text("a file")
    r = _export(tmp_path / "f.json", "--bvh", tmp_path / "out")
    assert r.exit_code == 1 and "out: is a file, not a folder" in _sentence(r), r.output
    assert (tmp_path / "out").read_text() == "a file"


def test_a_write_that_fails_part_way_leaves_every_file_as_it_was(tmp_path, monkeypatch):
    """docs/bvh_export.md: a call that fails leaves the folder as it was (a full disk at the third
    file used to leave the first two new and the rest old)."""
    write_forecast_json(tmp_path / "f.json")
    out = tmp_path / "out"
    out.mkdir()
    (out / "person_0_observed.bvh").write_text("old")
    real_write_text, written = Path.write_text, []

    def full_disk_at_the_third(self, text, *args, **kwargs):
        written.append(self)
        if len(written) == 3:
            raise OSError(28, "No space left on device")
        return real_write_text(self, text, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full_disk_at_the_third)
    r = _export(tmp_path / "f.json", "--bvh", out, "--at", "1", "--at", "2")
    monkeypatch.undo()
    assert r.exit_code != 0
    assert len(written) == 3
    assert [p.name for p in out.iterdir()] == ["person_0_observed.bvh"]
    assert (out / "person_0_observed.bvh").read_text() == "old"


def test_a_symlink_planted_in_the_output_folder_is_not_written_through(tmp_path):
    write_forecast_json(tmp_path / "f.json")
    out, outside = tmp_path / "out", tmp_path / "outside"
    out.mkdir()
    outside.mkdir()
    (outside / "victim.txt").write_text("not yours")
    (out / "person_0_observed.bvh").symlink_to("../outside/victim.txt")
    r = _export(tmp_path / "f.json", "--bvh", out, "--at", "1")
    assert r.exit_code == 1 and "person_0_observed.bvh: is a symlink" in _sentence(r), r.output
    assert "does not write through links" in _sentence(r) and "Traceback" not in r.output
    assert (outside / "victim.txt").read_text() == "not yours" and [p.name for p in outside.iterdir()] == ["victim.txt"]
    assert [p.name for p in out.iterdir()] == ["person_0_observed.bvh"] and (out / "person_0_observed.bvh").is_symlink()


def test_a_track_spanning_more_than_an_hour_of_grid_steps_is_refused(tmp_path):
    """The observed track is built on every grid step from the first forecast to the last: two forecasts
    a day apart once made arrays of millions of steps."""
    write_forecast_json(tmp_path / "f.json")
    doc = json.loads((tmp_path / "f.json").read_text())
    doc["video"]["frames"] = 25 * 5000
    last = doc["persons"][0]["forecasts"][-1]
    last["id"], last["time_s"] = 100_000, 4000.0
    (tmp_path / "f.json").write_text(json.dumps(doc))
    r = _export(tmp_path / "f.json", "--bvh", tmp_path / "out")
    assert r.exit_code == 1 and "f.json: holds forecasts of person 0 from grid step 9 to 100000" in _sentence(r)
    assert "more than the 90,000 steps (1 hour at 25 fps)" in _sentence(r) and not (tmp_path / "out").exists()
