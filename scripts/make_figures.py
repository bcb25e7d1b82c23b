"""The README's and docs' pictures, made from what `vidforecast run` wrote (`make docs` runs this).

    python scripts/make_figures.py out/walk_turn_forecast.mp4 out/walk_turn_forecast.json
    python scripts/make_figures.py CLIP_forecast.mp4 CLIP_forecast.json --real   # the CC BY clip

Each picture is frames of the annotated video as `run` drew them (a 2 x 2 grid at half size, the
frames chosen where the most people have a forecast drawn), and the clip's paths from above as
`vidforecast export --map` draws them. Nothing here draws anything `run` does not.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

DOCS = Path(__file__).resolve().parents[1] / "docs"
PANELS = 4


def busiest_frames(forecasts_json: Path, n_frames: int, k: int = PANELS) -> list[int]:
    """``k`` video frames spread over the clip, each the one in its stretch where the most people have
    a forecast (the JSON's ``frames`` say which frames show each forecast)."""
    doc = json.loads(forecasts_json.read_text())
    shown = np.zeros(n_frames, dtype=int)
    for person in doc["persons"]:
        frames = {f for entry in person["forecasts"] for f in entry["frames"] if 0 <= f < n_frames}
        shown[sorted(frames)] += 1
    edges = np.linspace(0, n_frames, k + 1).astype(int)
    return [int(lo + np.argmax(shown[lo:hi])) for lo, hi in zip(edges[:-1], edges[1:])]


def read_frames(video: Path, wanted: list[int]) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(video))
    images = []
    for f in wanted:
        cap.set(cv2.CAP_PROP_POS_FRAMES, f)
        ok, image = cap.read()
        if not ok:
            sys.exit(f"error: {video}: frame {f} does not decode")
        images.append(image)
    cap.release()
    return images


def grid(images: list[np.ndarray], labels: list[str]) -> np.ndarray:
    """The frames at half size, two to a row, each with its frame number in a corner."""
    small = [cv2.resize(im, (im.shape[1] // 2, im.shape[0] // 2), interpolation=cv2.INTER_AREA) for im in images]
    for im, label in zip(small, labels):
        cv2.putText(im, label, (8, im.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(im, label, (8, im.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    rows = [np.hstack(small[i : i + 2]) for i in range(0, len(small), 2)]
    return np.vstack(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("video", type=Path, help="the annotated video `run --out` wrote")
    parser.add_argument("forecasts", type=Path, help="the JSON `run --json` wrote beside it")
    parser.add_argument("--real", action="store_true", help="the CC BY clip's pictures (real_*), not the demo's")
    args = parser.parse_args()
    n_frames = int(cv2.VideoCapture(str(args.video)).get(cv2.CAP_PROP_FRAME_COUNT))
    frames = busiest_frames(args.forecasts, n_frames)
    picture = grid(read_frames(args.video, frames), [f"frame {f}" for f in frames])
    name, top_down = (
        ("real_forecast.jpg", "topdown_map_real.png") if args.real else ("demo_forecast.png", "topdown_map.png")
    )
    cv2.imwrite(str(DOCS / name), picture, [cv2.IMWRITE_JPEG_QUALITY, 85])
    print(f"wrote {DOCS / name} (frames {', '.join(map(str, frames))})")
    subprocess.run(
        [sys.executable, "-m", "vidforecast", "export", str(args.forecasts), "--map", str(DOCS / top_down)], check=True
    )


if __name__ == "__main__":
    main()
