import json

import pytest
from helpers.datasets import h36m_file
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.datasets.check import run_check
from vidforecast.datasets.convert import read_cache


def test_folder_with_a_bad_file_converts_the_good_ones_and_lists_the_bad(tmp_path):
    data = tmp_path / "data"
    h36m_file(data / "h36m" / "S1" / "walking_1.txt")
    h36m_file(data / "h36m" / "S11" / "walking_1.txt", seed=1)
    bad = data / "h36m" / "S1" / "eating_1.txt"
    bad.write_text("1,2,3\n4,5,6\n")
    result = CliRunner().invoke(
        app,
        [
            "data",
            "build",
            str(data),
            "--cache-dir",
            str(tmp_path / "cache"),
            "--json",
            str(tmp_path / "check.json"),
            "--workers",
            "1",
        ],
    )
    assert result.exit_code == 1
    assert "eating_1.txt" in result.output and "columns" in result.output
    report = json.loads((tmp_path / "check.json").read_text())["datasets"]
    assert report[0]["name"] == "h36m" and report[0]["clips"] == 2 and len(report[0]["failed"]) == 1
    assert report[0]["bone_angle_mean_deg"] < 10
    train = read_cache(tmp_path / "cache" / "h36m_train.npz")
    test = read_cache(tmp_path / "cache" / "h36m_test.npz")  # S11 is held out
    assert len(train.clip_name) == 1 and len(test.clip_name) == 1
    assert train.pose_aa.shape == (60, 72) and train.translation_m.shape == (60, 3)  # 120 frames at 50 fps -> 25 fps


def test_folder_without_known_data_is_one_sentence(tmp_path):
    result = CliRunner().invoke(app, ["data", "check", str(tmp_path)])
    assert result.exit_code == 1
    assert "holds none of the known data sets" in result.output


@pytest.mark.slow
def test_retargeting_goal_on_real_clips_of_every_shared_dataset(shared_data):
    reports = {r.name: r for r in run_check(shared_data, limit=4, workers=1)}
    assert {"h36m", "bandai_namco", "cmu_expmap", "cmu_asfamc", "cmu_bvh"} <= set(reports)
    for r in reports.values():
        assert not r.failed, r.failed
        assert r.bone_angle_mean_deg < 5.0, r
        assert r.bone_angle_p95_deg < 12.0, r
        assert r.foot_drift_cm_median < 8.0, r  # feet stay on the floor over a clip
