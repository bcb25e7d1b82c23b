"""Shared by the batch tests: clips, the batch run as a user runs it, its table, its signals."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest

from vidforecast.outputs import render

REPO = Path(__file__).resolve().parents[2]


SAMPLE = REPO / "samples" / "walk_turn.mp4"


SAMPLE_MOCAP = REPO / "samples" / "walk_turn" / "mocap"


CLI = "import sys; from vidforecast.cli.app import main; sys.argv[0] = 'vidforecast'; main()"


GL_OK, GL_REASON = render.renderer_available()


needs_render = pytest.mark.skipif(not GL_OK, reason=f"offscreen OpenGL (OSMesa) is not available: {GL_REASON}")


def clip_copies(folder: Path, names: list[str], frames: int | None = None, broken: tuple[str, ...] = ()) -> Path:
    """The sample under other names, each with its FrankMocap folder (``<name>/mocap``, where batch
    finds it); its first ``frames`` frames only when given; ``broken`` names get a video that is no video."""
    folder.mkdir(parents=True, exist_ok=True)
    cap = cv2.VideoCapture(str(SAMPLE))
    fps, head = cap.get(cv2.CAP_PROP_FPS), []
    while frames is not None and len(head) < frames and (grabbed := cap.read())[0]:
        head.append(grabbed[1])
    cap.release()
    for name in names:
        video, mocap = folder / f"{name}.mp4", folder / name / "mocap"
        if frames is None:
            shutil.copy(SAMPLE, video)
            shutil.copytree(SAMPLE_MOCAP, mocap)
            continue
        writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), fps, head[0].shape[1::-1])
        for image in head:
            writer.write(image)
        writer.release()
        mocap.mkdir(parents=True)
        for pickle in sorted(SAMPLE_MOCAP.iterdir())[:frames]:
            shutil.copy(pickle, mocap / pickle.name)
    for name in broken:
        (folder / f"{name}.mp4").write_bytes(b"not a video " * 100)
    return folder


def _as_a_terminals_job() -> None:
    """Ctrl-C acts in the child as in a terminal's job: a suite started in the background by a shell
    (``make test &``, ``nohup``) hands its children SIGINT ignored, and Python then never raises
    KeyboardInterrupt (the batch would go on and exit 0)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_batch(in_dir: Path, out: Path, *args: str) -> subprocess.Popen:
    """``vidforecast batch`` in its own process group, as a terminal's foreground job is."""
    return subprocess.Popen(
        [sys.executable, "-c", CLI, "batch", str(in_dir), "--out", str(out), "--json", "--quiet", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=_as_a_terminals_job,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )


def hidden(folder: Path) -> list[str]:
    """Temporary files (``.<name>.<random><suffix>``) and lock files (``.<name>.lock``) left in ``folder``."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".")) if folder.is_dir() else []


def wait_until(proc: subprocess.Popen, ready, what: str, limit_s: float = 240) -> None:
    deadline = time.monotonic() + limit_s
    while not ready():
        assert proc.poll() is None, f"batch ended before {what}: {proc.stderr.read().decode()}"
        assert time.monotonic() < deadline, f"{what} never happened"
        time.sleep(0.01)


def interrupt(proc: subprocess.Popen, out: Path, sig: int, group: bool, queued: str) -> tuple[float, list[str]]:
    """Send ``sig``; until the batch has ended, watch ``out`` for any file of the clip ``queued``
    (it must not start after the signal). Seconds from the signal to the exit, and what was seen."""
    before = {n for n in hidden(out) if queued in n}
    sent = time.monotonic()
    (os.killpg if group else os.kill)(proc.pid, sig)
    seen = set()
    while proc.poll() is None:
        seen |= {n for n in hidden(out) if queued in n} - before
        assert time.monotonic() - sent < 60, "the batch did not end within 60 s of the signal"
        time.sleep(0.002)
    return time.monotonic() - sent, sorted(seen)


def rerun_finishes(in_dir: Path, out: Path, names: list[str], *args: str) -> None:
    proc = start_batch(in_dir, out, *args)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr.decode() + stdout.decode()
    for name in names:
        assert (out / f"{name}_forecast.mp4").stat().st_size > 0
        assert (out / f"{name}_forecast.json").read_bytes().startswith(b'{"schema_version"')
    assert hidden(out) == []


def table_rows(stdout: bytes) -> dict[str, tuple[str, ...]]:
    """The batch table's rows by clip: (people, frames forecast, status, reason), a wrapped reason joined."""
    rows: dict[str, list[str]] = {}
    last = None
    for line in stdout.decode().splitlines():
        cells = [c.strip() for c in line.split("│")[1:-1]]
        if len(cells) != 6:
            continue
        if cells[0]:
            last = cells[0]
            rows[last] = [cells[1], cells[2], cells[4], cells[5]]
        elif last is not None:  # a reason wrapped onto the next line
            rows[last][3] += " " + cells[5]
    return {clip: tuple(r) for clip, r in rows.items()}


def batch_cli(in_dir: Path, out: Path, *args: str) -> tuple[int, dict, str]:
    proc = start_batch(in_dir, out, *args)
    stdout, stderr = proc.communicate(timeout=900)
    return proc.returncode, table_rows(stdout), stderr.decode()


def holder(lock: Path) -> int | None:
    """The process holding ``lock`` open, as /proc shows it."""
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if any(os.readlink(f"/proc/{pid}/fd/{fd}") == str(lock) for fd in os.listdir(f"/proc/{pid}/fd")):
                return int(pid)
        except OSError:
            continue
    return None
