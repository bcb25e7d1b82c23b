"""The batch engines' benchmark: its copies are what batch finds, and its table says what it measured."""

from rich.console import Console

from vidforecast.batch.runner import _videos
from vidforecast.bench.batch import SAMPLE, _copies, batch_engines_table
from vidforecast.inputs.mocap_places import find_mocap_dir


def test_the_copies_are_videos_batch_finds_each_with_its_frankmocap_folder(tmp_path):
    _copies(tmp_path, SAMPLE, 3)
    videos = _videos(tmp_path, tmp_path / "out")
    assert [v.name for v in videos] == ["clip1.mp4", "clip2.mp4", "clip3.mp4"]
    assert all(find_mocap_dir(v) == tmp_path / v.stem / "mocap" for v in videos)


def test_the_table_shows_both_engines_their_runs_and_the_ratio():
    result = {
        "clips": 6,
        "cpus": 2,
        "rounds": 3,
        "ray_version": "2.61.0",
        "local": {"wall_s": [47.1, 93.8, 89.8], "clips_per_min": 4.01},
        "ray": {"wall_s": [53.1, 91.2, 104.1], "clips_per_min": 3.95},
        "ray_over_local": 0.985,
        "ray_over_local_by_round": [0.887, 1.029, 0.863],
    }
    console = Console(width=200, record=True)
    console.print(batch_engines_table(result))
    text = " ".join(console.export_text().split())  # the title wraps to the table's width
    assert "ray / local = 0.98 (by round: 0.89 1.03 0.86)" in text
    assert "local --jobs 2" in text and "4.01" in text and "47.1 93.8 89.8" in text
    assert "ray, local Ray of 2 CPUs" in text and "3.95" in text and "53.1 91.2 104.1" in text
    skipped = Console(width=200, record=True)
    skipped.print(batch_engines_table({"skipped": "Ray is not installed"}))
    assert "Ray is not installed" in skipped.export_text()


def test_hidden_files_and_runs_outputs_beside_their_videos_are_no_clips(tmp_path):
    for name in ["a.mp4", "._a.mp4", ".b.mp4.k2j3x9q1.mp4", "a_forecast.mp4", "c_forecast.mp4"]:
        (tmp_path / name).write_bytes(b"")
    # c_forecast.mp4 has no c video beside it: it is someone's clip
    assert [p.name for p in _videos(tmp_path, tmp_path / "out")] == ["a.mp4", "c_forecast.mp4"]
