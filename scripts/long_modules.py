"""Warn (never fail) about modules over 400 lines: a hint to look for a second concept in them.

Concept, not a line count, decides where code lives; this only points at files worth a look."""

import sys
from pathlib import Path

LIMIT = 400

root = Path(__file__).resolve().parents[1] / "vidforecast"
for path in sorted(root.rglob("*.py")):
    n = len(path.read_text().splitlines())
    if n > LIMIT:
        print(
            f"warning: {path.relative_to(root.parent)} has {n} lines (over {LIMIT}): one concept or two?",
            file=sys.stderr,
        )
