"""Make the project's demo clip: samples/walk_turn.mp4 and its FrankMocap-format outputs.

    .venv/bin/python scripts/make_sample.py [--data ../shared/data] [--out samples] [--layout]

SYNTHETIC: two mannequins (no real person, no SMPL mesh) driven by real CMU motion capture
retargeted to SMPL (``vidforecast.datasets``), filmed by a level pinhole camera 1.0 m above the
floor with the project's default focal length, f = sqrt(W^2 + H^2). Everything but the choice of
motions is :func:`vidforecast.synthetic.make_clip`; read the docstrings of ``vidforecast.synthetic``'s
modules for the camera (``scene``), the predictions, the noise and the gaps (``detections``).

Writes (under --out, default ``samples/``):
    walk_turn.mp4                         960x540, 30 fps, H.264
    walk_turn/mocap/%05d_prediction_result.pkl   FrankMocap body-demo pickles (found by
                                          ``vidforecast run samples/walk_turn.mp4`` unaided)
    walk_turn/ground_truth.npz            camera-frame truth, for checking what the pipeline recovers

Needs the shared motion data (``../shared/data/cmu``, not shipped with the project: CMU Graphics
Lab mocap, whose terms allow inclusion in products); the outputs are committed so users never
need it. The clip is reproducible: the same data and seed give the same files.

The motions (CMU has no walking clip with a turn in the shared set, checked from the root
trajectories: the walking clips are straight, and 01_01 is forward jumps with a turn around):
    person 1: walks right (expmap train/walking/walking_2), stops and turns round on the spot
        (asfamc 01_01, 7.5-10.3 s: the real stepping turn between two of its jumps), walks back
        (expmap train/walking/walking_3); spliced where the poses match best, 0.4 s cross-fades.
    person 2: a passer-by walking right to left behind person 1 (expmap train/walking/walking_4,
        walking_5, walking_1 and test/walking/walking_1, spliced the same way).
Gaps: frames 100-104 have no file at all; frame 130 holds person 1 as a None entry; a person is
also missed when off-screen, hidden behind the other (person 2 as they cross behind) or at
random (2% a frame).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from vidforecast import synthetic as syn
from vidforecast.core.motion import SmplMotion
from vidforecast.datasets.catalog import spec_for_file
from vidforecast.datasets.convert import resample_motion
from vidforecast.datasets.retarget import retarget

FPS = 30.0
SIZE = (960, 540)
SEED = 20240611
BLEND = 12  # frames (0.4 s at 30 fps)
NO_DETECTION_FRAMES = range(100, 105)
NONE_ENTRY_FRAMES = {130: 0}  # frame -> person whose entry is None
DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def load(data: Path, rel: str, t0: float | None = None, t1: float | None = None) -> syn.LocalMotion:
    """A CMU file retargeted to SMPL at its own rate (120 fps), cut to [t0, t1) s, resampled to 30 fps."""
    path = data / "cmu" / rel
    if not path.exists():
        sys.exit(f"{path} is missing: this script needs the shared motion data (--data, default {DEFAULT_DATA})")
    spec = spec_for_file(path)
    source = spec.read(path)
    result = retarget(source, spec.joint_map(source))
    pose, trans = result.pose_aa_source_fps, result.translation_m_source_fps
    a = 0 if t0 is None else int(round(t0 * source.fps))
    b = len(pose) if t1 is None else int(round(t1 * source.fps))
    motion = SmplMotion(pose[a:b].astype(np.float32), trans[a:b].astype(np.float32), source.fps, f"cmu/{rel}")
    return syn.LocalMotion.of(resample_motion(motion, FPS))


def person_1(data: Path) -> tuple[SmplMotion, str]:
    walk_a = load(data, "expmap/train/walking/walking_2.txt.xz")
    turn = load(data, "asfamc/01_01.amc.xz", 7.5, 10.3)  # stands, turns ~180 deg from 8.4 to 10.0 s
    walk_b = load(data, "expmap/train/walking/walking_3.txt.xz")
    # walk 3.0-3.7 s before stopping; enter the turn clip while it still stands (before 8.2 s)
    a_turn, i1, j1 = syn.splice(walk_a, turn, BLEND, (90, 112), (0, 20))
    off = i1 - j1  # turn frame k is a_turn frame k + off
    # leave the turn clip once turned (9.8 s on) and before it crouches for its next jump (10.3 s)
    whole, i2, j2 = syn.splice(a_turn, walk_b, BLEND, (off + 69, off + len(turn) - BLEND + 1), (0, 40))
    steps = (
        f"walking_2[0:{i1 + BLEND}] -> 01_01[{7.5 + j1 / FPS:.2f}:{7.5 + (i2 - off + BLEND) / FPS:.2f} s] "
        f"-> walking_3[{j2}:{len(walk_b)}] (30 fps frames)"
    )
    # the first walk heads right and a little away from the camera
    motion = syn.place_motion(
        whole.to_motion(name="person 1: " + steps), (-1.5, -5.0), np.pi / 2 + 0.22, over_frames=i1
    )
    return motion, steps


def person_2(data: Path) -> tuple[SmplMotion, str]:
    parts = [
        load(data, f"expmap/{split}/walking/walking_{k}.txt.xz")
        for split, k in (("train", 4), ("train", 5), ("train", 1), ("test", 1))
    ]
    whole = parts[0]
    cuts = []
    for nxt in parts[1:]:
        whole, i, j = syn.splice(whole, nxt, BLEND, (len(whole) - 40, len(whole) - BLEND + 1), (0, 40))
        cuts.append((i, j))
    steps = "train walking_4 -> walking_5 -> walking_1 -> test walking_1, spliced at (i, j) = " + ", ".join(
        f"({i}, {j})" for i, j in cuts
    )
    motion = syn.place_motion(whole.to_motion(name="person 2: " + steps), (3.6, -7.3), -np.pi / 2 - 0.04)
    return motion, steps


def layout(motions: list[SmplMotion]) -> None:
    """Print where the people are (world and image) every half second."""
    cam = syn.SceneCamera(*SIZE)
    n = max(m.n_frames for m in motions)
    truths = [syn.person_truth(m, cam, n) for m in motions]
    for i in range(0, n, 15):
        row = [f"t={i / FPS:4.1f}"]
        for p, tr in enumerate(truths):
            if not tr.present[i]:
                row.append(f"p{p}: -")
                continue
            box = syn.joints_box(tr.joints_cam[i], cam)
            w = motions[p].translation_m[i]
            row.append(
                f"p{p}: world ({w[0]:5.2f}, {w[2]:5.2f}) z={tr.pelvis_cam[i, 2]:4.1f} "
                f"box x {box[0]:5.0f}..{box[2]:5.0f} y {box[1]:4.0f}..{box[3]:4.0f}"
            )
        print("  ".join(row))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the shared data folder (holds cmu/)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "samples")
    ap.add_argument("--layout", action="store_true", help="only print where the people are; write nothing")
    args = ap.parse_args()
    t0 = time.monotonic()
    p1, steps1 = person_1(args.data)
    p2, steps2 = person_2(args.data)
    n_frames = p1.n_frames
    print(f"person 1: {steps1}\nperson 2: {steps2}\nclip: {n_frames} frames at {FPS:g} fps ({n_frames / FPS:.1f} s)")
    if args.layout:
        layout([p1, p2])
        return
    args.out.mkdir(parents=True, exist_ok=True)
    mocap = args.out / "walk_turn" / "mocap"
    if mocap.is_dir():  # a previous run's files: a frame that now has no detection must not keep one
        for old in mocap.glob("*_prediction_result.pkl"):
            old.unlink()

    def progress(i, n):
        if i % 30 == 0 or i == n - 1:
            print(f"  frame {i + 1}/{n}  {time.monotonic() - t0:.0f} s", flush=True)

    res = syn.make_clip(
        args.out / "walk_turn.mp4",
        mocap,
        [p1, p2],
        FPS,
        SIZE,
        SEED,
        n_frames=n_frames,
        no_detection_frames=NO_DETECTION_FRAMES,
        none_entry_frames=NONE_ENTRY_FRAMES,
        progress=progress,
    )

    def size_mb(path: Path) -> float:
        return path.stat().st_size / 1e6

    mocap_mb = sum(size_mb(p) for p in mocap.iterdir())
    print(
        f"wrote {res.video} ({size_mb(res.video):.2f} MB), {res.n_files} prediction files in {mocap} "
        f"({mocap_mb:.2f} MB, {res.n_detections} entries), {res.ground_truth} ({size_mb(res.ground_truth):.2f} MB)"
    )
    print(f"people not detected (person-frames, by reason): {res.reasons}")
    print(f"done in {time.monotonic() - t0:.0f} s")


if __name__ == "__main__":
    main()
