"""Issue 13 audit: the cases the earlier hardening tests did not cover, and cases like the issue's that it
does not list. Every input is generated here; a case that could hang (a FIFO) is unblocked by a writer
thread so a regression fails instead of waiting forever, and the cases that could fill memory run in a
subprocess under an address-space limit.

Tests marked ``xfail(strict=True)`` need a fix outside the modules this audit owns (named in each reason).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import threading
import warnings
from io import StringIO
from pathlib import Path

import numpy as np
import pytest
from helpers.forecast_json import META, forecast_person
from helpers.frankmocap import body_frame_dict, dump, good_person_dict
from rich.console import Console
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.core import video
from vidforecast.core.errors import InputError
from vidforecast.core.files import write_text_atomic
from vidforecast.forecast.weights import H36M_WEIGHTS, load_model, read_card, sha256_of
from vidforecast.inputs.frankmocap import load_mocap, read_frame_file
from vidforecast.inputs.safe_pickle import load_pickle
from vidforecast.outputs.export import document, read_json
from vidforecast.run.options import RunOptions
from vidforecast.run.pipeline import run_clip

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "samples"
N_SHORT = 30  # frames of the short clip: 1 s, enough for forecasts (400 ms of history)
ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def _ffmpeg(*args: object) -> None:
    exe = pytest.importorskip("imageio_ffmpeg").get_ffmpeg_exe()
    subprocess.run([exe, "-y", "-hide_banner", "-loglevel", "error", *map(str, args)], check=True, timeout=120)


@pytest.fixture(scope="module")
def short(tmp_path_factory) -> Path:
    """The sample's first second and its FrankMocap files, as `run` finds them (``v.mp4``, ``v/mocap``)."""
    folder = tmp_path_factory.mktemp("short")
    _ffmpeg("-i", SAMPLES / "walk_turn.mp4", "-frames:v", N_SHORT, "-c:v", "libx264", "-preset", "ultrafast",
            folder / "v.mp4")  # fmt: skip
    (folder / "v" / "mocap").mkdir(parents=True)
    for f in range(N_SHORT):
        name = f"{f:05d}_prediction_result.pkl"
        shutil.copy(SAMPLES / "walk_turn" / "mocap" / name, folder / "v" / "mocap" / name)
    return folder


def _copy(short: Path, to: Path) -> Path:
    shutil.copytree(short, to)
    return to / "v.mp4"


def _rewrite_mocap(folder: Path, change) -> None:
    """Every frame file of ``folder`` read (safely), changed by ``change(data, frame)`` and written again."""
    import pickle

    for path in sorted(folder.glob("*_prediction_result.pkl")):
        data = load_pickle(path)
        change(data, int(path.name[:5]))
        path.write_bytes(pickle.dumps(data, protocol=4))


def _set_camera_scale(s: float):
    def change(data, frame):
        for person in data["pred_output_list"]:
            if person is not None:
                person["pred_camera"] = np.array([s, *np.ravel(person["pred_camera"])[1:]], np.float64)

    return change


def _run(*args: object):
    return CliRunner().invoke(app, ["run", *map(str, args), "--quiet"])


def _one_sentence(result, *words: str) -> str:
    out = " ".join(result.output.split())
    assert result.exit_code == 1, result.output
    assert out.startswith("error:") and out.endswith(".") and "Traceback" not in out, result.output
    for word in words:
        assert word in out, out
    return out


class _Unblock:
    """Opens ``fifo`` for writing after ``after_s`` and closes it at once: a reader that opened the FIFO
    (the regression) then gets an empty read instead of waiting forever, and the test fails on its message."""

    def __init__(self, fifo: Path, after_s: float = 5.0):
        self.fifo, self.stop = fifo, threading.Event()
        self.thread = threading.Thread(target=self._run, args=(after_s,), daemon=True)

    def _run(self, after_s: float) -> None:
        deadline = after_s
        while not self.stop.wait(0.1):
            deadline -= 0.1
            if deadline <= 0:
                with contextlib.suppress(OSError):  # no reader yet (ENXIO): try again
                    os.close(os.open(self.fifo, os.O_WRONLY | os.O_NONBLOCK))

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join()


# ----------------------------------------------------------------------------- frame values beyond any real frame
def _frame(path: Path, person_change=None, data_change=None) -> Path:
    person = good_person_dict()
    if person_change:
        person_change(person)
    data = body_frame_dict([person])
    if data_change:
        data_change(data)
    return dump(path, data)


def _camera(values):
    return lambda p: p.__setitem__("pred_camera", np.array(values, np.float64))


def _key(key, value):
    return lambda p: p.__setitem__(key, value)


BEYOND = {  # the "camera scale <= 0 or 1e-300 ... bbox_scale_ratio 1e300", and others like them
    "scale-0": (_camera([0.0, 0, 0]), "non-positive weak-perspective scale s in pred_output_list[0]['pred_camera']"),
    "scale-negative": (_camera([-0.9, 0, 0]), "non-positive weak-perspective scale s"),
    "scale-1e-300": (_camera([1e-300, 0, 0]), "scale s in pred_output_list[0]['pred_camera'] of 1e-300, outside"),
    "scale-1e300": (_camera([1e300, 0, 0]), "['pred_camera'] values as large as 1e+300, beyond the 1000"),
    "camera-shift-1e5": (_camera([1.0, 1e5, 0]), "['pred_camera'] values as large as 1e+05, beyond the 1000"),
    "ratio-1e300": (_key("bbox_scale_ratio", 1e300), "['bbox_scale_ratio'] of 1e+300, outside the 0.0001 to 1000"),
    "ratio-1e-300": (_key("bbox_scale_ratio", 1e-300), "['bbox_scale_ratio'] of 1e-300, outside"),
    "top-left-1e12": (_key("bbox_top_left", np.array([1e12, 0.0])), "['bbox_top_left'] values as large as 1e+12"),
    "joints-1e200": (_key("pred_joints_img", np.full((49, 3), 1e200)), "['pred_joints_img'] values as large"),
    "pose-1e30": (_key("pred_body_pose", np.full((1, 72), 1e30, np.float32)), "['pred_body_pose'] values as large"),
    "betas-1e6": (_key("pred_betas", np.full((1, 10), 1e6, np.float32)), "['pred_betas'] values as large as 1e+06"),
    "pose-strings": (_key("pred_body_pose", [str(v) for v in range(72)]), "as a list that is not (1, 72) or (72,)"),
    "pose-objects": (_key("pred_body_pose", np.array([None] * 72, object)), "has an object array in"),
}
BOXES = {
    "box-negative-size": (np.array([10.0, 10, -30, 40]), "has a box of negative size in body_bbox_list[0] (-30 x 40"),
    "box-1e12": (np.array([1e12, 0, 30, 40]), "body_bbox_list[0] values as large as 1e+12"),
}


@pytest.mark.parametrize("case", list(BEYOND) + list(BOXES))
def test_a_frame_with_values_no_camera_could_give_is_skipped_with_its_sentence(tmp_path, case):
    if case in BOXES:
        path = _frame(tmp_path / "00001_prediction_result.pkl", data_change=_key("body_bbox_list", [BOXES[case][0]]))
    else:
        path = _frame(tmp_path / "00001_prediction_result.pkl", BEYOND[case][0])
    says = (BOXES.get(case) or BEYOND[case])[1]
    with pytest.raises(InputError) as err:
        read_frame_file(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: ") and msg.endswith(".") and "\n" not in msg and says in msg, msg
    _frame(tmp_path / "00000_prediction_result.pkl")  # beside a good frame, the run goes on without it
    mocap = load_mocap(tmp_path)
    assert list(mocap.frames) == [0] and [name for name, _ in mocap.skipped] == [path.name]


def test_values_at_the_edge_of_the_bounds_still_load(tmp_path):
    change = _camera([1.1e-3, 999.0, -999.0])
    path = _frame(tmp_path / "00000_prediction_result.pkl", lambda p: (change(p), _key("bbox_scale_ratio", 999.0)(p)))
    (det,) = read_frame_file(path)[1]
    assert det.camera_wp.tolist() == [1.1e-3, 999.0, -999.0] and det.bbox_scale_ratio == 999.0


@pytest.mark.parametrize("s", [0.0, -1.0, 1e-300])
def test_a_camera_scale_out_of_range_in_every_frame_is_one_sentence_not_an_svd_error(short, tmp_path, s):
    clip = _copy(short, tmp_path / "c")
    _rewrite_mocap(clip.parent / "v" / "mocap", _set_camera_scale(s))
    out = _one_sentence(_run(clip, "--no-video", "--json", tmp_path / "f.json"), "has no readable FrankMocap")
    assert f"all {N_SHORT} failed" in out and "weak-perspective scale s" in out and "LinAlgError" not in out
    assert not (tmp_path / "f.json").exists()


def test_numbers_in_range_that_give_absurd_forecasts_warn_nothing_and_drop_them(short, tmp_path):
    """The smallest crop scale the bounds let in puts everyone far off the image: forecasts dropped with
    a note, no numpy RuntimeWarning (an overflow used to print one before the summary)."""
    clip = _copy(short, tmp_path / "c")

    def change(data, frame):
        for person in data["pred_output_list"]:
            if person is not None:
                person["bbox_scale_ratio"] = 1.1e-4

    _rewrite_mocap(clip.parent / "v" / "mocap", change)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        summary = run_clip(clip, RunOptions(json_out=tmp_path / "f.json", quiet=True))
    assert summary.persons == 0 and any("forecasts dropped" in n for n in summary.notes), summary.notes
    assert json.loads((tmp_path / "f.json").read_text())["persons"] == []


# ----------------------------------------------------------------------------- mocap folders
def test_a_folder_mixing_numbered_and_other_file_names_is_refused_not_renumbered(tmp_path):
    for name in ("00000", "00001", "img10"):
        _frame(tmp_path / f"{name}_prediction_result.pkl")
    with pytest.raises(InputError) as err:
        load_mocap(tmp_path)
    assert str(err.value) == (
        f"{tmp_path}: mixes frame-numbered file names (00000_prediction_result.pkl) with others "
        "(img10_prediction_result.pkl), so which frame each file is for is unknown; keep one run per folder."
    )


def test_a_one_frame_video_says_1_frame(tmp_path):
    _frame(tmp_path / "00000_prediction_result.pkl")
    path = _frame(tmp_path / "00001_prediction_result.pkl")
    with pytest.raises(InputError) as err:
        load_mocap(tmp_path, n_video_frames=1)
    assert str(err.value) == f"{path}: is for frame 1, but the video has only 1 frame (0 to 0)."


# ----------------------------------------------------------------------------- inputs that block or never end
def test_a_fifo_or_a_device_as_the_video_is_one_sentence_not_a_hang(tmp_path):
    fifo = tmp_path / "clip.mp4"
    os.mkfifo(fifo)
    with _Unblock(fifo), pytest.raises(InputError) as err:
        video.probe(fifo)
    assert str(err.value) == f"{fifo}: is a named pipe (FIFO), not a video file, so it is not opened."
    (tmp_path / "zero.mp4").symlink_to("/dev/zero")
    with pytest.raises(InputError, match="zero.mp4: is a character device, not a video file"):
        video.probe(tmp_path / "zero.mp4")


def test_a_fifo_device_or_folder_as_the_weights_is_one_sentence_not_a_hang(tmp_path):
    fifo = tmp_path / "w.safetensors"
    os.mkfifo(fifo)
    with _Unblock(fifo):
        for call in (load_model, sha256_of):
            with pytest.raises(InputError) as err:
                call(fifo)
            assert str(err.value) == f"{fifo}: is a named pipe (FIFO), not a weights file, so it is not opened."
    (tmp_path / "zero.safetensors").symlink_to("/dev/zero")
    with pytest.raises(InputError, match="is a character device, not a weights file"):
        load_model(tmp_path / "zero.safetensors")
    with pytest.raises(InputError, match=f"{tmp_path}: is a folder, not a weights file"):
        load_model(tmp_path)


def test_weights_that_would_fill_memory_are_refused_from_the_header(tmp_path, monkeypatch):
    """A 1.5 GB model whose tensors match its configuration, in a sparse file of a few KB."""
    import struct
    from dataclasses import asdict

    import torch

    from vidforecast.forecast import weights
    from vidforecast.forecast.model import ModelConfig, TwoChannelTransformer

    config = ModelConfig(d_model=4096, n_heads=8, n_layers=2, d_ff=4096)
    with torch.device("meta"):
        state = TwoChannelTransformer(config).state_dict()
    header, end = {}, 0
    for name, t in state.items():
        header[name] = {"dtype": "F32", "shape": list(t.shape), "data_offsets": [end, end + 4 * t.numel()]}
        end += 4 * t.numel()
    header["__metadata__"] = {"format": weights.FORMAT, "config": json.dumps(asdict(config))}
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    path = tmp_path / "huge.safetensors"
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text)
        f.truncate(8 + len(text) + end)
    monkeypatch.setattr(weights, "load_file", lambda *a, **k: pytest.fail("tensors read before the size check"))
    with pytest.raises(InputError) as err:
        load_model(path)
    assert (
        str(err.value) == f"{path}: holds 403,726,446 weights, more than the 100,000,000 it may, so it is not loaded."
    )


def test_a_fifo_as_a_model_card_or_a_forecast_json_is_one_sentence_not_a_hang(tmp_path):
    card = tmp_path / "w.json"
    os.mkfifo(card)
    with _Unblock(card), pytest.raises(InputError, match="w.json: is a named pipe .FIFO., not a JSON model card"):
        read_card(tmp_path / "w.safetensors")
    with _Unblock(card), pytest.raises(InputError, match="not a forecast JSON file, so it is not opened"):
        read_json(card, "forecast JSON")


ENDLESS = r"""
import resource, sys
baseline = int(open("/proc/self/statm").read().split()[0]) * resource.getpagesize()
from vidforecast.core.errors import InputError
from vidforecast.outputs.export import read_json
from vidforecast.forecast.weights import read_card
soft = baseline + 2**30  # what the imports need, and a GiB: reading /dev/zero to its end would need it all
resource.setrlimit(resource.RLIMIT_AS, (soft, resource.getrlimit(resource.RLIMIT_AS)[1]))
for call in (lambda: read_card(sys.argv[1] + "/w.safetensors"), lambda: read_json(sys.argv[1] + "/w.json", "x")):
    try:
        call()
    except InputError as err:
        print(err)
"""


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs /proc (Linux)")
def test_a_card_or_json_linked_to_dev_zero_is_refused_before_reading_under_a_memory_limit(tmp_path):
    (tmp_path / "w.json").symlink_to("/dev/zero")
    done = subprocess.run(
        [sys.executable, "-c", ENDLESS, str(tmp_path)], capture_output=True, text=True, timeout=120, cwd=REPO
    )
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    assert len(lines) == 2 and all("is a character device, not a" in line for line in lines), done.stdout


# ----------------------------------------------------------------------------- outputs
def test_dash_is_not_taken_for_a_file_named_dash(short, tmp_path, monkeypatch):
    clip = _copy(short, tmp_path / "c")
    monkeypatch.chdir(tmp_path)
    _one_sentence(_run(clip, "--no-video", "--json", "-"), "--json - names standard output, which is not supported")
    _one_sentence(_run(clip, "--out", "-"), "--out - names standard output")
    assert not (tmp_path / "-").exists()


def test_a_failed_run_leaves_an_existing_out_as_it_was(short, tmp_path):
    clip = _copy(short, tmp_path / "c")
    out = tmp_path / "old.mp4"
    out.write_bytes(b"the previous run's video")
    (tmp_path / "folder").mkdir()
    _one_sentence(_run(clip, "--out", out, "--json", tmp_path / "folder"), "is a folder; --json must name a file")
    _one_sentence(_run(clip, "--out", out, "--weights", H36M_WEIGHTS), "Human3.6M exp-map weights")
    assert out.read_bytes() == b"the previous run's video"
    left = sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock"))
    assert left == ["c", "folder", "old.mp4"]  # no temporary file


def test_a_run_that_fails_after_its_checks_leaves_no_lock_file(short, tmp_path):
    clip = _copy(short, tmp_path / "c")
    _one_sentence(_run(clip, "--no-video", "--json", tmp_path / "f.json", "--weights", H36M_WEIGHTS), "Human3.6M")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c"]


def _make_immutable(path: Path) -> bool:
    """Read-only for everyone: chmod for a user, ``chattr +i`` for root (whom chmod does not stop)."""
    path.chmod(0o444)
    if not ROOT:
        return True
    return shutil.which("chattr") is not None and subprocess.run(["chattr", "+i", str(path)]).returncode == 0


def test_a_read_only_or_immutable_output_is_refused_before_the_work(short, tmp_path):
    clip = _copy(short, tmp_path / "c")
    js = tmp_path / "f.json"
    js.write_text("the previous run's JSON")
    if not _make_immutable(js):
        pytest.skip("root, and chattr +i does not work here")
    try:
        _one_sentence(_run(clip, "--no-video", "--json", js), "f.json: is read-only or immutable")
        with pytest.raises(InputError, match="read-only or immutable"):
            write_text_atomic(js, "new")
        assert js.read_text() == "the previous run's JSON"
    finally:
        if ROOT:
            subprocess.run(["chattr", "-i", str(js)])
        js.chmod(0o644)


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc/self/fd (Linux)")
def test_a_symlink_is_written_through_and_kept(tmp_path):
    real = tmp_path / "real.json"
    real.write_text("old")
    (tmp_path / "link.json").symlink_to(real)
    write_text_atomic(tmp_path / "link.json", "new")
    assert (tmp_path / "link.json").is_symlink() and real.read_text() == "new"
    with open(tmp_path / "captured.txt", "w") as stdout:  # as /dev/stdout is when the shell redirects to a file
        (tmp_path / "stdout").symlink_to(f"/proc/self/fd/{stdout.fileno()}")
        write_text_atomic(tmp_path / "stdout", "through")
    assert (tmp_path / "stdout").is_symlink() and (tmp_path / "captured.txt").read_text() == "through"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["captured.txt", "link.json", "real.json", "stdout"]


def test_an_output_with_a_long_legal_name_is_written(tmp_path):
    """A 250-byte name is legal, but its temporary and lock files' names (".<name>.XXXXXXXX.json") were not."""
    target = tmp_path / ("x" * 245 + ".json")
    write_text_atomic(target, "written")
    assert target.read_text() == "written" and [p.name for p in tmp_path.iterdir()] == [target.name]


def test_unicode_and_spaces_in_every_path(short, tmp_path):
    folder = tmp_path / "mes vidéos" / "clip à 1 €"
    folder.mkdir(parents=True)
    shutil.copy(short / "v.mp4", folder / "vid é.mp4")
    shutil.copytree(short / "v" / "mocap", folder / "vid é" / "mocap")
    js = folder / "prévu ü.json"
    summary = run_clip(folder / "vid é.mp4", RunOptions(json_out=js, quiet=True))
    assert summary.persons == 2 and json.loads(js.read_text())["video"]["path"] == str(folder / "vid é.mp4")


def test_data_check_refuses_its_json_folder_before_checking(tmp_path):
    from helpers.datasets import h36m_file

    h36m_file(tmp_path / "data" / "h36m" / "S1" / "walking_1.txt")
    (tmp_path / "out").mkdir()
    r = CliRunner().invoke(app, ["data", "check", str(tmp_path / "data"), "--json", str(tmp_path / "out")])
    _one_sentence(r, "out: is a folder")


def test_the_document_refuses_a_person_at_the_camera_as_its_last_guard():
    """The issue's zero-filled forecasts had their pelvis at the camera centre and still validated."""
    p = forecast_person(3, bad={"observed_translation_m": np.zeros((3, 10, 3))})
    with pytest.raises(ValueError, match="forecasts no camera could show.*'a pelvis at or behind the camera.*': 3"):
        document(**META, persons=[p])
    p = forecast_person(3, bad={"joints_px": np.full((3, 25, 24, 2), 1e6)})
    with pytest.raises(ValueError, match="joints beyond 10x the image size': 3"):
        document(**META, persons=[p])


# ----------------------------------------------------------------------------- timing and names
@pytest.fixture(scope="module")
def vfr(short, tmp_path_factory) -> Path:
    """The short clip with every third frame dropped and the others keeping their times: 33 and 67 ms apart."""
    folder = tmp_path_factory.mktemp("vfr")
    _ffmpeg("-i", short / "v.mp4", "-vf", r"select=not(eq(mod(n\,3)\,1))", "-fps_mode", "vfr", "-c:v", "libx264",
            "-preset", "ultrafast", folder / "v.mp4")  # fmt: skip
    (folder / "v" / "mocap").mkdir(parents=True)
    for f in range(video.probe(folder / "v.mp4").n_frames):
        name = f"{f:05d}_prediction_result.pkl"
        shutil.copy(short / "v" / "mocap" / name, folder / "v" / "mocap" / name)
    return folder / "v.mp4"


def test_a_variable_frame_rate_is_noticed(vfr):
    info = video.probe(vfr)
    lo, hi = info.frame_gaps_ms
    assert info.n_frames == 20 and round(lo) == 33 and round(hi) == 67
    assert info.timing_note().startswith(f"{vfr} has a variable frame rate (frames 33 to 67 ms apart), forecast as if")
    assert video.probe(SAMPLES / "walk_turn.mp4").timing_note() is None


def test_run_says_when_the_frame_rate_varies(vfr, tmp_path):
    summary = run_clip(vfr, RunOptions(json_out=tmp_path / "f.json", quiet=True))
    assert any("has a variable frame rate" in n for n in summary.notes), summary.notes


@pytest.fixture(scope="module")
def not_utf8(short, tmp_path_factory):
    """`run` on the short clip under a name that is not UTF-8; its summary lines and JSON."""
    folder = tmp_path_factory.mktemp("names")
    name = os.fsdecode(os.fsencode(folder) + b"/caf\xe9")
    shutil.copy(short / "v.mp4", name + ".mp4")
    shutil.copytree(short / "v" / "mocap", name + "/mocap")
    js = Path(name + ".json")
    summary = run_clip(name + ".mp4", RunOptions(json_out=js, quiet=True))
    return summary.lines([js]), js.read_text(encoding="utf-8")


def test_the_summary_names_a_file_that_is_not_utf8_printably(not_utf8):
    lines, _ = not_utf8
    lines[-1].encode("utf-8")  # a lone surrogate cannot be printed; display_path writes it as \xe9
    assert "caf\\xe9.json" in lines[-1]


def test_the_json_names_a_video_that_is_not_utf8_printably(not_utf8):
    _, text = not_utf8
    path = json.loads(text)["video"]["path"]
    path.encode("utf-8")
    assert path.endswith("caf\\xe9.mp4")


def test_the_batch_table_names_a_clip_that_is_not_utf8_printably():
    from vidforecast.batch.jobs import BatchRow
    from vidforecast.batch.runner import print_batch_table

    out = StringIO()
    print_batch_table([BatchRow(os.fsdecode(b"caf\xe9.mp4"), "done")], Console(file=out, width=120))
    assert "caf\\xe9.mp4" in out.getvalue()


# ----------------------------------------------------------------------------- what the CLI prints
HOSTILE = r"""
import sys
from vidforecast.cli.app import main
for case in sys.argv[1:]:
    name, *args = case.split("|")
    print(f"=== {name}", file=sys.stderr, flush=True)
    sys.argv = ["vidforecast", "run", *args, "--quiet"]
    try:
        main()
    except SystemExit as stop:
        print(f"=== rc {stop.code}", file=sys.stderr, flush=True)
"""


@pytest.mark.slow
def test_hostile_inputs_print_their_sentence_or_notes_and_nothing_else(short, tmp_path):
    """In a fresh interpreter, as a user sees it: no FFmpeg or OpenCV log line, no numpy warning, no traceback."""
    data = (SAMPLES / "walk_turn.mp4").read_bytes()
    (tmp_path / "cut.mp4").write_bytes(data[: len(data) // 3])  # FFmpeg logs "Invalid NAL unit" on it
    (tmp_path / "junk.mp4").write_bytes(b"\0\0\0\x20ftypisom" + b"junk" * 100)  # "moov atom not found"
    _ffmpeg("-i", short / "v.mp4", "-c:v", "copy", "-f", "h264", tmp_path / "raw.h264")
    bad = _copy(short, tmp_path / "bad")
    mocap = bad.parent / "v" / "mocap"
    (mocap / "00003_prediction_result.pkl").unlink()
    (mocap / "00003_prediction_result.pkl").symlink_to("/dev/zero")
    (mocap / "00004_prediction_result.pkl").unlink()
    os.mkfifo(mocap / "00004_prediction_result.pkl")
    (mocap / "00005_prediction_result.pkl").write_bytes(b"\x80\x02cbuiltins\nbytearray\nJ\x00\x94\x35\x77\x85R.")
    js = str(tmp_path / "f.json")
    mocap_all = SAMPLES / "walk_turn" / "mocap"
    cases = {
        "truncated": (f"{tmp_path}/cut.mp4|--mocap|{mocap_all}|--no-video|--json|{js}", 0),
        "junk": (f"{tmp_path}/junk.mp4|--mocap|{mocap_all}|--no-video|--json|{js}", 1),
        "raw-h264": (f"{tmp_path}/raw.h264|--mocap|{mocap}|--no-video|--json|{js}", 1),
        "hostile-frames": (f"{bad}|--no-video|--json|{js}|--person|99", 0),
    }
    done = subprocess.run(
        [sys.executable, "-c", HOSTILE, *(f"{name}|{args}" for name, (args, _) in cases.items())],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env={k: v for k, v in os.environ.items() if not k.startswith(("OPENCV_LOG", "OPENCV_FFMPEG"))},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    outputs: dict[str, list[str]] = {}
    name = ""
    for line in done.stderr.splitlines():
        if line.startswith("=== rc "):
            outputs[name].append(line)
        elif line.startswith("=== "):
            name = line[4:]
            outputs[name] = []
        elif line.strip():
            outputs[name].append(line)
    assert list(outputs) == list(cases), done.stderr[-3000:]
    for name, (_, rc) in cases.items():
        *lines, end = outputs[name]
        words = " ".join(" ".join(lines).split())
        assert end == f"=== rc {rc}", (name, outputs[name])
        if rc:
            assert words.startswith("error:") and words.endswith(".") and words.count("error:") == 1, (name, lines)
        else:
            said = ("note ", "person ", "camera", "0 people", "1 person ", "2 people")
            assert lines and all(line.startswith(said) for line in lines), (name, lines)
        for noise in ("Traceback", "Warning", "[h264", "[mov", "[ERROR", "moov atom", "Invalid NAL"):
            assert noise not in words, (name, words)
    outputs = {name: " ".join(" ".join(lines).split()) for name, lines in outputs.items()}
    assert "claims 251 frames but only" in outputs["truncated"]
    assert "raw h264 stream with no container" in outputs["raw-h264"]
    hostile = outputs["hostile-frames"]
    for what in ("00003_prediction_result.pkl: is a device", "00004_prediction_result.pkl: is a FIFO",
                 "00005_prediction_result.pkl: declares 2,000,000,000 bytes in a bytearray",
                 "--person 99 matches no track"):  # fmt: skip
        assert what in hostile, hostile


# ----------------------------------------------------------------------------- batch
@pytest.mark.slow
def test_batch_with_a_name_that_is_not_utf8_and_two_jobs_finishes_with_its_summary(short, tmp_path):
    """The issue: a segfault in OpenCV, then BrokenProcessPool and no summary. Renders two short clips."""
    folder = tmp_path / "in"
    folder.mkdir()
    for stem in (os.fsdecode(b"caf\xe9"), "b"):
        shutil.copy(short / "v.mp4", folder / f"{stem}.mp4")
        shutil.copytree(short / "v" / "mocap", folder / stem / "mocap")
    code = "import sys; from vidforecast.cli.app import main; sys.argv[0] = 'vidforecast'; main()"
    done = subprocess.run(
        [sys.executable, "-c", code, "batch", str(folder), "--out", str(tmp_path / "out"), "--jobs", "2", "--json"],
        capture_output=True,
        timeout=600,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert done.returncode == 0, done.stderr.decode(errors="replace")[-3000:]
    assert b"BrokenProcessPool" not in done.stderr and b"Traceback" not in done.stderr
    assert done.stdout.count(b" done ") == 2, done.stdout.decode(errors="replace")
    made = sorted(os.listdir(os.fsencode(tmp_path / "out")))
    assert b"caf\xe9_forecast.json" in made and b"caf\xe9_forecast.mp4" in made and b"b_forecast.mp4" in made


def test_a_read_only_output_is_refused_by_its_mode_even_for_root(tmp_path):
    """os.access grants root everything: the mode bits say the file is read-only."""
    js = tmp_path / "f.json"
    js.write_text("the previous run's JSON")
    js.chmod(0o444)
    try:
        with pytest.raises(InputError, match="f.json: is read-only or immutable"):
            write_text_atomic(js, "new")
        assert js.read_text() == "the previous run's JSON" and [p.name for p in tmp_path.iterdir()] == ["f.json"]
    finally:
        js.chmod(0o644)
