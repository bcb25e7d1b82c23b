"""Where a video's FrankMocap outputs are: the places ``run`` looks without ``--mocap DIR``
(``docs/frankmocap_format.md``, "Where `run` looks"), and which of them may be a video's own."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

from vidforecast.core.errors import InputError
from vidforecast.inputs.frankmocap import has_predictions

SOURCES = ("auto", "frankmocap", "mediapipe")  # where run's detections come from (--estimator)


def user_mocap_cache(video: Path) -> Path:
    """Where estimated outputs go when the video's own folder is not writable: the user's cache
    (``$VIDFORECAST_CACHE/mocap/`` or ``~/.cache/vidforecast/mocap/``), one folder per video path."""
    video = Path(video)
    env = os.environ.get("VIDFORECAST_CACHE")
    root = Path(env) if env else Path.home() / ".cache" / "vidforecast"
    try:
        where = video.resolve()
    except (OSError, RuntimeError):  # a symlink loop: the path as given, made absolute
        where = Path(os.path.abspath(video))
    key = hashlib.sha1(str(where).encode("utf-8", "surrogateescape")).hexdigest()[:12]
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


def shared_mocap_dirs(video: Path) -> list[Path]:
    """The places of :func:`mocap_dir_candidates` that are not named after the video: FrankMocap's
    files there do not say which video they came from (``image_path`` names its extracted frames)."""
    video = Path(video)
    own = mocap_dir_candidates(video)[0]  # a video named mocap_output: <dir>/mocap_output/mocap is its own
    return [d for d in (video.parent / "mocap_output" / "mocap", video.parent / "mocap") if d != own]


def _is_video(p: Path) -> bool:
    return p.suffix.lower() in VIDEO_SUFFIXES and not p.name.startswith(".") and p.is_file()


def others_beside(video: Path) -> str | None:
    """Why ``video`` is not alone in its folder (another video there; a folder that cannot be listed),
    or None. Not counted: hidden files (temporary files, macOS's ``._`` companions), other names of
    the same file, and ``run``'s own outputs (``<stem>_forecast.mp4`` beside a video ``<stem>``)."""
    video = Path(video)
    try:
        videos = [p for p in sorted(video.parent.iterdir()) if _is_video(p)]
    except OSError as err:
        return f"its folder cannot be listed ({err.strerror or type(err).__name__}), so other videos may be there"
    stems = {p.stem for p in videos} | {video.stem}
    for p in videos:
        if p.name == video.name or (
            p.stem.endswith(OUTPUT_TAIL) and p.suffix == ".mp4" and p.stem[: -len(OUTPUT_TAIL)] in stems
        ):
            continue
        try:
            if os.path.samefile(p, video):
                continue
        except OSError:
            pass
        return f"{p.name} is there too"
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
    passed_over: tuple[Path, str] | None = None
    for folder in candidates:
        if not has_predictions(folder) or (accept is not None and not accept(folder)):
            continue
        why = others_beside(video) if folder in shared else None
        if why is None:
            return folder
        passed_over = passed_over or (folder, why)
    if passed_over is not None:
        folder, why = passed_over
        raise SharedMocapError(
            video,
            f"has FrankMocap outputs only in {folder}, which every video of its folder would read "
            f"({why}), so which video they came from is unknown; move them to {candidates[0]} or pass --mocap DIR",
        )
    looked = ", ".join(str(c) for c in candidates)
    raise InputError(video, f"has no FrankMocap outputs; looked in {looked} (pass --mocap DIR)")
