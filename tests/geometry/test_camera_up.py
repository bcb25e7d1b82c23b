"""The camera's up direction: the turn it makes, pitch/roll both ways, and the estimate from people."""

import numpy as np
import pytest
from helpers.camera import upright_pose

from vidforecast.core.rotations import aa_to_matrix, axis_rotation, matrix_to_aa
from vidforecast.geometry.camera_up import (
    LEVEL_UP,
    MIN_SAMPLES,
    CameraUp,
    body_up_directions,
    estimate_up,
    rotation_from_up,
    up_from_pitch_roll,
)
from vidforecast.geometry.trajectory import R_CW


def _seen_by(pose_world_upright: np.ndarray, pitch_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """The camera-frame pose of a person upright before a level camera, seen by a camera pitched down
    by ``pitch_deg`` and rolled by ``roll_deg``: the level camera's frame turned by the camera's tilt."""
    tilt = axis_rotation("x", np.radians(pitch_deg)) @ axis_rotation("z", np.radians(roll_deg))
    out = pose_world_upright.copy()
    out[:3] = matrix_to_aa(tilt @ aa_to_matrix(out[:3]))
    return out


def test_a_level_up_gives_the_level_turn_exactly():
    np.testing.assert_allclose(rotation_from_up(LEVEL_UP), R_CW, atol=1e-12)
    up = CameraUp(LEVEL_UP)
    assert up.pitch_deg == pytest.approx(0.0) and up.roll_deg == pytest.approx(0.0)


@pytest.mark.parametrize("pitch, roll", [(36.0, 0.0), (-10.0, 0.0), (20.0, 8.0), (0.0, -15.0)])
def test_pitch_and_roll_round_trip_and_the_turn_puts_up_on_world_y(pitch, roll):
    up = up_from_pitch_roll(pitch, roll)
    assert np.linalg.norm(up) == pytest.approx(1.0)
    cu = CameraUp(up, "--pitch/--roll")
    assert cu.pitch_deg == pytest.approx(pitch, abs=1e-9) and cu.roll_deg == pytest.approx(roll, abs=1e-9)
    r = cu.camera_to_world()
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(r @ up, [0.0, 1.0, 0.0], atol=1e-12)
    # the camera's x axis stays horizontal in the world (no yaw is made up)
    assert abs((r @ [1.0, 0.0, 0.0])[1]) < 1e-12 or roll != 0.0


def test_the_estimate_reads_a_cameras_pitch_and_roll_from_upright_people():
    rng = np.random.default_rng(0)
    people = [np.array([upright_pose(yaw, rng, noise=0.05) for _ in range(40)]) for yaw in (0.0, 1.0, -2.0)]
    level = estimate_up(people)
    assert level.source == "estimated" and level.samples == 120
    assert abs(level.pitch_deg) < 4 and abs(level.roll_deg) < 4
    tilted = estimate_up([np.array([_seen_by(p, 30.0, 5.0) for p in person]) for person in people])
    assert tilted.pitch_deg == pytest.approx(30.0 + level.pitch_deg, abs=2.0)
    assert tilted.roll_deg == pytest.approx(5.0 + level.roll_deg, abs=2.0)
    # in the world the estimate makes, those people stand upright again
    r = tilted.camera_to_world()
    dirs = body_up_directions(np.array([_seen_by(p, 30.0, 5.0) for p in people[0]]))
    assert np.degrees(np.arccos(np.median((dirs @ r.T)[:, 1]))) < 6


def test_too_few_detections_or_a_wild_estimate_fall_back_to_level_with_a_note():
    rng = np.random.default_rng(1)
    few = estimate_up([np.array([upright_pose(0.0, rng) for _ in range(MIN_SAMPLES - 1)])])
    assert few.source == "level" and "needed to estimate" in few.note
    np.testing.assert_array_equal(few.up_camera, LEVEL_UP)
    lying = estimate_up([np.array([_seen_by(upright_pose(0.0, rng), 85.0) for _ in range(40)])])
    assert lying.source == "level" and "from level" in lying.note
    assert "up_note" in lying.as_dict() and lying.as_dict()["up_source"] == "level"


@pytest.mark.slow
def test_run_records_the_up_direction_it_was_given_and_refuses_two_at_once(tmp_path):
    import json
    from pathlib import Path

    from typer.testing import CliRunner

    from vidforecast.cli.app import app

    sample = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"
    base = ["run", str(sample), "--no-video", "--quiet"]
    cases = [
        (["--pitch", "20"], "--pitch/--roll", 20.0),
        (["--up", "0,-1,0"], "--up", 0.0),
        (["--level"], "level", 0.0),
    ]
    for k, (extra, source, pitch) in enumerate(cases):
        js = tmp_path / f"{k}.json"
        r = CliRunner().invoke(app, [*base, "--json", str(js), *extra])
        assert r.exit_code == 0, r.output
        camera = json.loads(js.read_text())["camera"]  # the document was checked against its schema
        assert camera["up_source"] == source and camera["pitch_deg"] == pytest.approx(pitch, abs=1e-6)
    r = CliRunner().invoke(app, [*base, "--json", str(tmp_path / "x.json"), "--level", "--pitch", "5"])
    assert r.exit_code == 1 and "give only one of --up, --pitch/--roll and --level" in " ".join(r.output.split())
    r = CliRunner().invoke(app, [*base, "--json", str(tmp_path / "x.json"), "--up", "0,0"])
    assert r.exit_code == 1 and "is not three numbers" in " ".join(r.output.split())
    assert not (tmp_path / "x.json").exists()


def test_the_run_summary_line_says_the_angles_and_whence_or_why_level_was_assumed():
    rng = np.random.default_rng(2)
    people = [np.array([_seen_by(upright_pose(yaw, rng, noise=0.02), 25.0, -4.0) for _ in range(40)]) for yaw in (0, 1)]
    up = estimate_up(people)
    assert up.summary() == (
        f"camera: pitch {up.pitch_deg:.1f} deg (looking down), roll {up.roll_deg:.1f} deg, estimated from 80 detections"
    )
    few = estimate_up([people[0][: MIN_SAMPLES - 1]])
    assert few.summary() == f"camera assumed level: {MIN_SAMPLES - 1} detections, {MIN_SAMPLES} needed to estimate"
    lying = estimate_up([np.array([_seen_by(upright_pose(0.0, rng), 85.0) for _ in range(40)])])
    assert lying.summary().startswith("camera assumed level: the bodies' up direction is ")
    assert CameraUp(up_from_pitch_roll(-10.0, 2.0), "--pitch/--roll").summary() == (
        "camera: pitch -10.0 deg (looking up), roll 2.0 deg, as given by --pitch/--roll"
    )
    assert CameraUp(LEVEL_UP, "level", note="--level").summary() == "camera: level, as given by --level"


def test_run_prints_the_camera_it_forecast_in(tmp_path):
    """The up direction was only in the JSON: run's summary says it, as the JSON records it."""
    import json
    from pathlib import Path

    from typer.testing import CliRunner

    from vidforecast.cli.app import app

    sample = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"
    js = tmp_path / "f.json"
    r = CliRunner().invoke(app, ["run", str(sample), "--no-video", "--json", str(js), "--quiet"])
    assert r.exit_code == 0, r.output
    camera = json.loads(js.read_text())["camera"]
    line = next(line for line in r.output.splitlines() if line.startswith("camera"))
    assert (
        line.startswith(f"camera: pitch {camera['pitch_deg']:.1f} deg") and f"roll {camera['roll_deg']:.1f} deg" in line
    )
    assert line.endswith(f"estimated from {camera['up_samples']} detections")
