"""Issue 13: Ctrl-C (SIGINT to the process group, as a terminal sends it) or SIGTERM at any moment of
``batch`` ends it with 128 + the signal within seconds, starts no queued clip, leaves no temporary
or lock file, and the same command run again finishes what is missing."""

import signal
import time
from pathlib import Path

import pytest
from helpers.batch import clip_copies, hidden, interrupt, needs_render, rerun_finishes, start_batch, wait_until


def moment(name: str, out: Path):
    """When to send the signal: ``early`` (while Python starts), ``first clip`` (a clip has taken its
    output locks), ``mid render`` (a clip's video is being written)."""
    if name == "early":
        return lambda: True
    if name == "first clip":
        return lambda: any(n.endswith(".lock") for n in hidden(out))
    return lambda: any(n.endswith(".mp4") and ".mp4." in n for n in hidden(out))


CASES = [  # (moment, signal, to the whole process group, --jobs)
    ("early", signal.SIGINT, True, "2"),
    ("first clip", signal.SIGINT, True, "2"),
    ("mid render", signal.SIGINT, True, "2"),
    ("mid render", signal.SIGINT, True, "1"),
    ("mid render", signal.SIGTERM, True, "2"),
    ("first clip", signal.SIGTERM, False, "2"),
]


@needs_render
@pytest.mark.slow
@pytest.mark.parametrize(("when", "sig", "group", "jobs"), CASES, ids=[f"{c[0]}-{c[1].name}-jobs{c[3]}" for c in CASES])
def test_a_signal_at_any_moment_ends_the_batch_cleanly_and_the_rerun_finishes(tmp_path, when, sig, group, jobs):
    names = ["a", "b", "c"]
    in_dir, out = clip_copies(tmp_path / "in", names, frames=40), tmp_path / "out"
    proc = start_batch(in_dir, out, "--jobs", jobs)
    wait_until(proc, moment(when, out), f"the moment {when!r}")
    if when == "early":
        time.sleep(0.3)
    took, started_after = interrupt(proc, out, sig, group, queued="c_forecast")
    err = proc.stderr.read().decode()
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err, err
    assert took < 20, f"the batch took {took:.1f} s to end after {sig.name}"
    assert started_after == [], f"the queued clip c started after {sig.name}: {started_after}"
    assert hidden(out) == []
    assert not list(in_dir.rglob(".*")), "an estimate folder was left half-built"
    rerun_finishes(in_dir, out, names, "--jobs", jobs)


@pytest.mark.slow
@needs_render
def test_ctrl_c_as_the_first_clips_start_exits_130_and_leaves_nothing(tmp_path):
    """The quick one of the cases above (no rerun): Ctrl-C once two workers hold a clip each."""
    in_dir, out = clip_copies(tmp_path / "in", ["a", "b", "c"], frames=40), tmp_path / "out"
    proc = start_batch(in_dir, out, "--jobs", "2")
    clips_started = lambda: len({n.split("_forecast")[0] for n in hidden(out) if n.endswith(".lock")})  # noqa: E731
    wait_until(proc, lambda: clips_started() >= 2, "two clips started")
    took, started_after = interrupt(proc, out, signal.SIGINT, True, queued="c_forecast")
    err = proc.stderr.read().decode()
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert took < 20 and started_after == [] and hidden(out) == []
    assert not list(out.glob("*_forecast.*"))
