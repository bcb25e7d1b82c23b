"""Counts in sentences: "1 frame", "2 frames" (every count a user reads goes through :func:`count`)."""

from __future__ import annotations

IRREGULAR = {"person": "persons", "person-frame": "person-frames"}


def count(n: int, noun: str) -> str:
    """``n`` and the noun, plural unless n is 1 (``count(1, "frame") == "1 frame"``)."""
    return f"{n} {noun if n == 1 else IRREGULAR.get(noun, noun + 's')}"
