"""Counts in sentences: "1 frame", "2 frames" (every count a user reads goes through :func:`count`),
and the notes more than one stage words alike."""

from __future__ import annotations

IRREGULAR = {"person": "people", "person-frame": "person-frames"}


def count(n: int, noun: str) -> str:
    """``n`` and the noun, plural unless n is 1 (``count(1, "frame") == "1 frame"``)."""
    return f"{n} {noun if n == 1 else IRREGULAR.get(noun, noun + 's')}"


def unknown_persons(asked: tuple[int, ...] | None, ids: list[int]) -> str | None:
    """The note for ``--person`` ids that match no track, or None when all do."""
    unknown = sorted(set(asked or ()) - set(ids))
    if not unknown:
        return None
    known = ", ".join(map(str, ids)) or "none"
    return f"--person {', '.join(map(str, unknown))} matches no track (the track ids are: {known})"
