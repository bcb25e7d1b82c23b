"""What ``run`` did with one clip: the people it tracked, its notes, how long each stage took, and
the lines it prints (:class:`ClipSummary`, made by :mod:`vidforecast.run.pipeline`, tabled by ``batch``)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from vidforecast.core.errors import display_path
from vidforecast.core.wording import count

if TYPE_CHECKING:
    from vidforecast.core.video import VideoInfo


@dataclass
class PersonSummary:
    """One tracked person of a run: its track id, the video frames its track holds, its distinct forecasts."""

    id: int
    frames_tracked: int
    forecasts: int


@dataclass
class ClipSummary:
    """What one clip's run did and how long each stage took (``stage_s``: seconds by stage name)."""

    video: str
    persons: int = 0
    frames_forecast: int = 0
    video_s: float = 0.0
    wall_s: float = 0.0
    notes: list[str] = field(default_factory=list)
    stage_s: dict[str, float] = field(default_factory=dict)
    people: list[PersonSummary] = field(default_factory=list)
    camera: str | None = None  # CameraUp.summary(): the up direction the forecasts were made in, and whence

    @property
    def realtime_factor(self) -> float:
        return self.video_s / self.wall_s if self.wall_s > 0 else float("inf")

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the block as stage ``name`` (ms per frame of each stage is what ``bench`` reports)."""
        t0 = time.perf_counter()
        yield
        self.stage_s[name] = round(time.perf_counter() - t0, 3)

    def lines(self, wrote: list[Path]) -> list[str]:
        """What ``run`` prints (rich markup): the notes, one line per person, the camera's up, the totals."""
        out = [f"[yellow]note[/yellow] {note}" for note in self.notes]
        out += [
            f"person {p.id}: {count(p.frames_tracked, 'frame')} tracked, {count(p.forecasts, 'forecast')}"
            for p in self.people
        ]
        if self.camera is not None:
            out.append(self.camera)
        written = ", ".join(display_path(p) for p in wrote)
        tracked = max(len(self.people), self.persons)
        why = "" if tracked else f" ({self.notes[-1] if self.notes else 'nobody was found'})"
        forecast = f", {self.persons} with forecasts" if tracked and self.persons != tracked else ""
        speed = self.realtime_factor
        pace = f"{speed:.1f}x faster than real time" if speed >= 1 else f"{1 / speed:.1f}x slower than real time"
        out.append(
            f"{count(tracked, 'person')} tracked{why}{forecast}, {count(self.frames_forecast, 'video frame')} "
            f"showing a forecast; {self.wall_s:.1f} s for {self.video_s:.1f} s of video ({pace})"
            + (f"; wrote {written}" if written else "")
        )
        return out


def video_notes(info: VideoInfo) -> list[str]:
    """What a run says of the video itself: a rate not the container's, frames that do not decode,
    timestamps off the frame rate."""
    notes = [note] if (note := info.rate_note()) is not None else []
    if (note := info.count_note()) is not None:
        notes.append(f"{note}; forecasting its first {info.n_frames} frames only")
    if (note := info.timing_note()) is not None:
        notes.append(note)
    return notes
