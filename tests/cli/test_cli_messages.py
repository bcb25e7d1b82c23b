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
    from helpers.forecast_json import still_or_moving_doc

    v = _video(tmp_path / "clip.mp4")
    t = tmp_path / "f.json" if "--truth" in args else tmp_path / "gt.txt"
    if "--truth" in args:
        import json

        t.write_text(json.dumps(still_or_moving_doc(np.array([0.03, 0.0, 0.01]), exact=True)))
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


def _commands(group, prefix: str = "") -> list[tuple[str, object]]:
    out = []
    for name, command in group.commands.items():
        out.append((prefix + name, command))
        if hasattr(command, "commands"):
            out += _commands(command, f"{prefix}{name} ")
    return out


def test_help_says_what_the_tool_does_and_lists_run_first_then_the_model_commands():
    from vidforecast.cli.app import ORDER

    r = CliRunner().invoke(app, ["--help"], env={"COLUMNS": "80"})
    assert r.exit_code == 0, r.output
    text = " ".join(r.output.replace("│", " ").split())
    assert "Forecast where each person in a video moves over the next second" in text
    assert "thin layer" not in text and "stages" not in text
    rows = [line.split()[1] for line in r.output.splitlines() if line.startswith("│ ") and line[2] != " "]
    names = [n for n in rows if not n.startswith("-")]
    assert names[:7] == ["run", "estimate", "batch", "stream", "score", "score-tracks", "export"], names
    assert sorted(names) == sorted(ORDER) and names.index("info") < names.index("train")
    assert [p for p in ("Forecast", "Score and export", "Models and data") if f"╭─ {p} " in r.output] == [
        "Forecast",
        "Score and export",
        "Models and data",
    ]


def test_every_commands_help_is_whole_sentences_that_the_terminal_wraps():
    """In rich markup mode typer keeps a docstring's line breaks, which cut sentences mid-line in --help: each
    paragraph must reach it as one line, and the summary in the command list must be one sentence."""
    import typer

    for name, command in _commands(typer.main.get_command(app)):
        paragraphs = command.help.split("\n\n")
        assert all("\n" not in p for p in paragraphs), name
        summary = paragraphs[0]
        assert summary.endswith(".") and len(summary) <= 120, (name, summary)
        r = CliRunner().invoke(app, [*name.split(), "--help"], env={"COLUMNS": "80"})
        shown = " ".join(r.output.split())
        assert r.exit_code == 0 and all(" ".join(p.split()) in shown for p in paragraphs), name


def test_run_with_no_video_and_no_other_output_is_refused_before_any_work(tmp_path, monkeypatch):
    import vidforecast.run.pipeline as pipeline

    def no_work(*args, **kwargs):
        raise AssertionError("run_clip was called")

    monkeypatch.setattr(pipeline, "run_clip", no_work)
    video = _video(tmp_path / "clip.mp4")
    for target in (video, tmp_path / "absent.mp4"):  # said before the video is even opened
        r = CliRunner().invoke(app, ["run", str(target), "--no-video"])
        assert r.exit_code == 1, r.output
        assert _said(r) == (
            "error: --no-video writes no video, so give --json FILE or --mot FILE, or there is nothing to write."
        )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]
