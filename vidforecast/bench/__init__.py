"""``vidforecast bench``: the speed and memory benchmarks."""

from pathlib import Path

# the bundled synthetic clip every benchmark times (the source tree's samples/ folder)
SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"
