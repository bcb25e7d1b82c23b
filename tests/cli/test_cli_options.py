"""Run options are declared once (``RunOptions``' fields): run, stream and batch offer the flags that
apply to them, and what batch is given reaches every clip and its record."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

from typer.main import get_command

from vidforecast.batch import jobs
from vidforecast.batch import runner as batch_runner
from vidforecast.batch.record import record_path
from vidforecast.cli.app import app
from vidforecast.run.options import BATCH, RUN, STREAM, RunOptions
from vidforecast.run.summary import ClipSummary


def _flags(command: str) -> set[str]:
    cmd = get_command(app).commands[command]  # type: ignore[attr-defined]
    return {opt for p in cmd.params if p.param_type_name == "option" for opt in (*p.opts, *p.secondary_opts)}


def _declared(command: str) -> set[str]:
    return {
        flag
        for f in fields(RunOptions)
        if command in f.metadata.get("cli", {}).get("commands", ())
        for flag in f.metadata["cli"]["flags"].split("/")
    }


def test_each_command_offers_the_run_options_declared_for_it():
    for command in (RUN, STREAM, BATCH):
        assert _declared(command) <= _flags(command), command
    # what applies to a folder: everything run takes but its outputs, its input folder and its ids
    per_clip = {"--out", "--json", "--mot", "--no-video", "--mocap", "--person", "--help"}
    assert _flags(RUN) - per_clip <= _flags(BATCH)
    assert "--quiet" not in _flags(STREAM)  # stream's stdout is its output: always quiet


def test_batch_gives_every_clip_its_options_and_records_them(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    seen: list[RunOptions] = []

    def fake_run(video, opts, console=None, model=None):
        seen.append(opts)
        for out in (opts.out_video, opts.json_out):
            if out is not None:
                Path(out).write_bytes(b"made")
        return ClipSummary(video=str(video), persons=1)

    monkeypatch.setattr(batch_runner, "require_renderer", lambda hint: None)
    monkeypatch.setattr(jobs, "run_clip", fake_run)
    monkeypatch.setattr(jobs, "cached_model", lambda weights: None)
    src, out = tmp_path / "in", tmp_path / "out"
    (src / "a" / "mocap").mkdir(parents=True)
    (src / "a.mp4").write_bytes(b"video a")
    (src / "a" / "mocap" / "00000000_prediction_result.pkl").write_bytes(b"frame 0")
    args = ["batch", str(src), "--out", str(out), "--no-hold-still", "--focal", "900", "--pitch", "20", "--online"]
    args += ["--every", "2", "--no-map", "--backend", "torch", "--model", "simlpe", "--quiet"]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    opts = seen[0]
    assert (opts.hold_still, opts.focal_px, opts.pitch_deg, opts.online) == (False, 900.0, 20.0, True)
    assert (opts.every, opts.draw_map, opts.backend, opts.model, opts.quiet) == (2, False, "torch", "simlpe", True)
    record = json.loads(record_path(out / "a_forecast.mp4").read_text())
    options = json.dumps(record)
    assert '"hold_still": null' in options and '"focal_px": 900.0' in options and '"model": "simlpe"' in options
    r = CliRunner().invoke(app, args)  # the same options: up to date
    assert r.exit_code == 0 and len(seen) == 1, r.output
    r = CliRunner().invoke(app, [a for a in args if a != "--no-hold-still"])  # another option: made again
    assert r.exit_code == 0 and len(seen) == 2 and seen[1].hold_still, r.output


def test_a_malformed_up_is_one_sentence():
    from typer.testing import CliRunner

    r = CliRunner().invoke(app, ["run", "x.mp4", "--up", "1,2"])
    assert r.exit_code == 1 and "is not three numbers X,Y,Z" in " ".join(r.output.split())
