"""Where a video's FrankMocap outputs are: the places ``run`` looks without ``--mocap DIR``
(``docs/frankmocap_format.md``, "Where `run` looks"), and which of them may be a video's own."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

from vidforecast.errors import InputError
from vidforecast.inputs.frankmocap import has_predictions


def user_mocap_cache(video: Path) -> Path:
    """Where estimated outputs go when the video's own folder is not writable: the user's cache
    (``$VIDFORECAST_CACHE/mocap/`` or ``~/.cache/vidforecast/mocap/``), one folder per video path."""
    video = Path(video)
    env = os.environ.get("VIDFORECAST_CACHE")
    root = Path(env) if env else Path.home() / ".cache" / "vidforecast"
    key = hashlib.sha1(str(video.resolve()).encode("utf-8", "surrogateescape")).hexdigest()[:12]
    return root / "mocap" / f"{video.stem}-{key}" / "mocap"


def mocap_dir_candidates(video: Path) -> list[Path]:
    """Where :func:`find_mocap_dir` looks, in order."""
    video = Path(video)
    return [
        video.parent / video.stem / "mocap",
        video.parent / "mocap_output" / "mocap",
        video.parent / f"{video.stem}_mocap",
        video.parent / "mocap",
        user_mocap_cache(video),
    ]


VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v")
OUTPUT_TAIL = "_forecast"  # ``run``'s outputs beside a video (``<stem>_forecast.mp4``) are not other videos


class SharedMocapError(InputError):
    """FrankMocap outputs found only in a folder every video beside this one would read as theirs."""


def shared_mocap_dirs(video: Path) -> tuple[Path, Path]:
    """The places of :func:`mocap_dir_candidates` that are not named after the video: FrankMocap's
    files there do not say which video they came from (``image_path`` names its extracted frames)."""
    video = Path(video)
    return video.parent / "mocap_output" / "mocap", video.parent / "mocap"


def another_video(video: Path) -> Path | None:
    """A video beside ``video`` other than it (``run``'s outputs not counted), or None."""
    video = Path(video)
    try:
        for p in sorted(video.parent.iterdir()):
            if (
                p.suffix.lower() in VIDEO_SUFFIXES
                and p.name != video.name
                and not p.stem.endswith(OUTPUT_TAIL)
                and p.is_file()
            ):
                return p
    except OSError:
        pass
    return None


def find_mocap_dir(video: Path, accept: Callable[[Path], bool] | None = None) -> Path:
    """The folder of FrankMocap outputs that belongs to ``video``.

    Looks, in this order, for a folder holding ``*_prediction_result.pkl`` files:

    1. ``<video dir>/<video stem>/mocap/`` (FrankMocap run with ``--out_dir <video dir>/<stem>``);
    2. ``<video dir>/mocap_output/mocap/`` (``--out_dir ./mocap_output``, as in FrankMocap's README);
    3. ``<video dir>/<video stem>_mocap/`` (the ``mocap`` folder renamed after the video);
    4. ``<video dir>/mocap/`` (``--out_dir <video dir>``);
    5. :func:`user_mocap_cache` (where ``vidforecast estimate`` writes when the video's folder is read-only).

    Places 2 and 4 are not named after the video: they count only while no other video is beside
    it, since every video of the folder would read the same people there. ``accept``: a folder
    with outputs that it refuses is passed over (the estimator's stale ones). Raises
    :class:`SharedMocapError` when the outputs found are only in such a shared place with other
    videos about, :class:`InputError` naming the video and all the places if none has outputs.
    """
    video = Path(video)
    candidates = mocap_dir_candidates(video)
    shared = shared_mocap_dirs(video)
    passed_over: tuple[Path, Path] | None = None
    for folder in candidates:
        if not has_predictions(folder) or (accept is not None and not accept(folder)):
            continue
        other = another_video(video) if folder in shared else None
        if other is None:
            return folder
        passed_over = passed_over or (folder, other)
    if passed_over is not None:
        folder, other = passed_over
        raise SharedMocapError(
            video,
            f"has FrankMocap outputs only in {folder}, which every video of its folder would read "
            f"({other.name} is there too), so which video they came from is unknown; move them to "
            f"{candidates[0]} or pass --mocap DIR",
        )
    looked = ", ".join(str(c) for c in candidates)
    raise InputError(video, f"has no FrankMocap outputs; looked in {looked} (pass --mocap DIR)")
