"""The command line as a new user meets it: a video given where a text file is read, the top-level help,
an output-less run refused up front."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from vidforecast.cli.app import app


def _video(path: Path) -> Path:
    """A short generated video (MP4, 8 frames of noise)."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (64, 48))
    for frame in np.random.default_rng(0).integers(0, 255, (8, 48, 64, 3), dtype=np.uint8):
        writer.write(frame)
    writer.release()
    assert path.stat().st_size > 0
    return path


def _said(r) -> str:
    return " ".join(r.output.split())


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (
            ["score", "{v}"],
            "{v}: is a video, not a forecast JSON; score reads the JSON that `vidforecast run {v} --json FILE`",
        ),
        (["score", "{t}", "--truth", "{v}"], "{v}: is a video, not a forecast JSON; score reads the JSON"),
        (["export", "{v}", "--bvh", "{o}"], "{v}: is a video, not a forecast export; export reads the JSON that"),
        (["score-tracks", "{v}", "--gt", "{t}"], "{v}: is a video, not a MOTChallenge tracks file; score-tracks reads"),
        (
            ["score-tracks", "{t}", "--gt", "{v}"],
            "{v}: is a video, not MOTChallenge ground truth; --gt reads a text file",
        ),
    ],
    ids=["score", "score-truth", "export", "score-tracks", "score-tracks-gt"],
)
def test_a_video_where_a_text_file_is_read_is_one_sentence_saying_what_is_read(tmp_path, args, said):
    from test_score import _still_or_moving

    v = _video(tmp_path / "clip.mp4")
    t = tmp_path / "f.json" if "--truth" in args else tmp_path / "gt.txt"
    if "--truth" in args:
        import json

        t.write_text(json.dumps(_still_or_moving(np.array([0.03, 0.0, 0.01]), exact=True)))
    else:
        t.write_text("1,1,10,10,20,40,1,1,1\n")
    fill = {"v": str(v), "t": str(t), "o": str(tmp_path / "out")}
    r = CliRunner().invoke(app, [a.format(**fill) for a in args])
    message = _said(r)
    assert r.exit_code == 1, r.output
    assert message.startswith("error: ") and said.format(**fill) in message, message
    assert "codec" not in message and "byte" not in message and message.count("error:") == 1


def test_a_binary_file_that_is_no_video_is_said_to_be_no_text(tmp_path):
    blob = tmp_path / "blob.json"
    blob.write_bytes(bytes(range(128, 256)) * 4)
    r = CliRunner().invoke(app, ["score", str(blob)])
    message = _said(r)
    assert r.exit_code == 1 and f"{blob}: is not text" in message and "forecast JSON" in message, message
    assert "`vidforecast run VIDEO --json FILE`" in message
