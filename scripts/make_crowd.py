"""Render a synthetic crowd seen from a high camera, with MOTChallenge ground truth.

    .venv/bin/python scripts/make_crowd.py OUT_DIR [--seed N] [--seconds S] [--pitch LO HI] [--height LO HI]

SYNTHETIC: mannequins (no real person) on generated walks, filmed from a camera a few metres up
and pitched down (``vidforecast.synthetic.crowd``, whose docstring says what the files hold).
Writes OUT_DIR/crowd.mp4, OUT_DIR/gt/gt.txt (``frame,id,left,top,width,height,conf,-1,-1,-1``),
OUT_DIR/gt/visibility.txt and OUT_DIR/scene.json. The same seed and options give the same files.
Score the estimator against them with ``scripts/score_crowd.py``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

from vidforecast.synthetic.crowd import CrowdSpec, crowd_scene, render_crowd


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=CrowdSpec.seconds)
    ap.add_argument("--pitch", type=float, nargs=2, default=CrowdSpec.pitch_deg, metavar=("LO", "HI"))
    ap.add_argument("--height", type=float, nargs=2, default=CrowdSpec.camera_height_m, metavar=("LO", "HI"))
    ap.add_argument("--walkers", type=int, default=CrowdSpec.walkers)
    args = ap.parse_args()
    spec = replace(
        CrowdSpec(),
        seconds=args.seconds,
        pitch_deg=tuple(args.pitch),
        camera_height_m=tuple(args.height),
        walkers=args.walkers,
    )
    t0 = time.monotonic()
    scene = crowd_scene(args.seed, spec)

    def progress(i: int, n: int) -> None:
        if i % 50 == 0 or i == n - 1:
            print(f"  frame {i + 1}/{n}  {time.monotonic() - t0:.0f} s", flush=True)

    res = render_crowd(scene, args.out, progress)
    cam = scene.camera
    print(
        f"camera {cam.position_m[1]:.1f} m up, pitched {cam.pitch_deg:.1f} deg; {len(scene.people)} people; "
        f"{res.n_frames} frames; {res.rows} GT boxes, {res.expected} to find (conf 1), up to {res.max_at_once} "
        f"at once, {res.heights[0]:.0f}-{res.heights[1]:.0f} px tall; wrote {res.video}, {res.gt} "
        f"in {time.monotonic() - t0:.0f} s"
    )


if __name__ == "__main__":
    main()
