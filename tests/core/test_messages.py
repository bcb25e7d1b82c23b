from vidforecast.core.wording import count
from vidforecast.run.summary import ClipSummary, PersonSummary


def test_counts_are_singular_for_one_only():
    assert [count(n, "frame") for n in (0, 1, 2)] == ["0 frames", "1 frame", "2 frames"]
    assert count(1, "person") == "1 person" and count(3, "person") == "3 people"


def test_the_run_summary_says_who_was_tracked_who_was_forecast_and_why_nobody_was():
    lines = ClipSummary("v.mp4", persons=0, people=[PersonSummary(0, 1, 0)]).lines([])
    assert lines[0] == "person 0: 1 frame tracked, 0 forecasts"
    assert lines[-1].startswith("1 person tracked, 0 with forecasts, 0 video frames showing a forecast; ")
    lines = ClipSummary("v.mp4", notes=["nobody was found in v.mp4"]).lines([])
    assert lines[-1].startswith("0 people tracked (nobody was found in v.mp4), 0 video frames showing a forecast")
    lines = ClipSummary("v.mp4", persons=1, frames_forecast=1, notes=["n"], wall_s=2.0, video_s=1.0).lines([])
    assert lines[-1].startswith("1 person tracked, 1 video frame showing a forecast; 2.0 s for 1.0 s of video")
    assert "(2.0x slower than real time)" in lines[-1]


def test_a_skipped_frame_file_is_named_with_its_folder(tmp_path):
    import shutil
    from pathlib import Path

    from typer.testing import CliRunner

    from vidforecast.cli.app import app

    sample = Path(__file__).resolve().parents[2] / "samples"
    mocap = tmp_path / "mocap"
    shutil.copytree(sample / "walk_turn" / "mocap", mocap)
    bad = sorted(mocap.glob("*_prediction_result.pkl"))[5]
    bad.write_bytes(b"not a pickle")
    args = [
        "run",
        str(sample / "walk_turn.mp4"),
        "--mocap",
        str(mocap),
        "--no-video",
        "--json",
        str(tmp_path / "f.json"),
    ]
    r = CliRunner().invoke(app, [*args, "--quiet"])
    assert r.exit_code == 0, r.output
    assert f"skipped {bad}: is truncated or not a pickle" in " ".join(r.output.split())


def test_one_person_seen_in_one_frame_is_said_so_not_that_nobody_was_found(tmp_path):
    import shutil
    from pathlib import Path

    from typer.testing import CliRunner

    from vidforecast.cli.app import app

    sample = Path(__file__).resolve().parents[2] / "samples"
    mocap = tmp_path / "mocap"
    mocap.mkdir()
    shutil.copy(sample / "walk_turn" / "mocap" / "00000_prediction_result.pkl", mocap)  # one person
    args = [
        "run",
        str(sample / "walk_turn.mp4"),
        "--mocap",
        str(mocap),
        "--no-video",
        "--json",
        str(tmp_path / "f.json"),
    ]
    r = CliRunner().invoke(app, [*args, "--quiet"])
    said = " ".join(r.output.split())
    assert (
        r.exit_code == 0
        and "0 people tracked (1 person seen, too briefly to forecast (under 10 frames at 25 fps))" in said
    )
    assert "nobody was found" not in said
