"""Where a video's FrankMocap outputs are: the places ``run`` looks without ``--mocap DIR``
(``docs/frankmocap_format.md``, "Where `run` looks"), and which of them may be a video's own."""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import os
import re
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from vidforecast.core.errors import InputError
from vidforecast.inputs.frankmocap import has_predictions

SOURCES = ("auto", "frankmocap", "mediapipe")  # where run's detections come from (--estimator)


HASH_CHUNK = 1 << 20  # bytes hashed at a time: a video of any size is read once, in bounded memory
KEY_HEX = 32  # hex digits of the SHA-256 that name a video's folder in the cache


def cache_root() -> Path:
    """The user's cache: ``$VIDFORECAST_CACHE`` or ``~/.cache/vidforecast``."""
    env = os.environ.get("VIDFORECAST_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "vidforecast"


def _absolute(video: Path) -> Path:
    try:
        return video.resolve()
    except (OSError, RuntimeError):  # a symlink loop: the path as given, made absolute
        return Path(os.path.abspath(video))


def _path_key(video: Path) -> str:
    return hashlib.sha1(str(_absolute(video)).encode("utf-8", "surrogateescape")).hexdigest()[:12]


def _hash_file(video: Path) -> str:
    """SHA-256 of the file's size and every byte, read once in chunks."""
    digest = hashlib.sha256()
    with open(video, "rb") as f:
        digest.update(f"{os.fstat(f.fileno()).st_size}\n".encode())
        while chunk := f.read(HASH_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def _key_record(video: Path) -> Path:
    """Where the content key of the file at ``video``'s path is kept, with the size and time it was hashed at."""
    return cache_root() / "mocap" / "keys" / f"{_path_key(video)}.json"


def content_key(video: Path) -> str | None:
    """The hex SHA-256 of ``video``'s bytes (None where it cannot be read). Hashed once per path, size and
    modification time: the result is kept in the cache, so a rerun on a large video does not read it again."""
    video = Path(video)
    try:
        st = os.stat(video)
    except OSError:
        return None
    stamp = {"path": str(_absolute(video)), "bytes": st.st_size, "mtime_ns": st.st_mtime_ns}
    record = _key_record(video)
    try:
        kept = json.loads(record.read_text())
        if isinstance(kept, dict) and {k: kept.get(k) for k in stamp} == stamp:
            key = kept.get("sha256")
            if isinstance(key, str) and re.fullmatch(r"[0-9a-f]{64}", key):
                return key
    except (OSError, ValueError):
        pass
    try:
        key = _hash_file(video)
    except OSError:  # unreadable, a directory, a symlink loop
        return None
    with contextlib.suppress(OSError):  # a read-only cache only costs the next run a hash
        record.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=record.parent, prefix=f".{record.name}.")
        try:
            with os.fdopen(fd, "w") as f:
                json.dump({**stamp, "sha256": key}, f)
            os.replace(tmp, record)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
    return key


def user_mocap_cache(video: Path) -> Path:
    """Where the CPU estimator's outputs for ``video`` go: the user's cache (``$VIDFORECAST_CACHE/mocap/`` or
    ``~/.cache/vidforecast/mocap/``), one folder per video content (a SHA-256 of its bytes), so a copy or a
    rename reuses them and a video replaced under the same name does not. A video that cannot be read
    (nothing can be estimated from it) is named by its path instead."""
    video = Path(video)
    key = content_key(video)
    name = key[:KEY_HEX] if key is not None else f"unread-{_path_key(video)}"
    return cache_root() / "mocap" / name / "mocap"


def path_mocap_cache(video: Path) -> Path:
    """Where earlier versions put a video's estimate in the user cache (its folder being read-only):
    one folder per video path, ``<stem>-<key>``. Still read; never written."""
    video = Path(video)
    return cache_root() / "mocap" / f"{video.stem}-{_path_key(video)}" / "mocap"


def beside_video(video: Path) -> list[Path]:
    """The places beside the video where FrankMocap's outputs may be, in the order they are looked in."""
    video = Path(video)
    return [
        video.parent / video.stem / "mocap",
        video.parent / "mocap_output" / "mocap",
        video.parent / f"{video.stem}_mocap",
        video.parent / "mocap",
    ]


def mocap_dir_candidates(video: Path) -> list[Path]:
    """Where :func:`find_mocap_dir` looks, in order: beside the video, then the user cache."""
    return [*beside_video(video), user_mocap_cache(video)]


VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v")
OUTPUT_TAIL = "_forecast"  # ``run``'s outputs beside a video (``<stem>_forecast.mp4``) are not other videos


class SharedMocapError(InputError):
    """FrankMocap outputs found only in a folder every video beside this one would read as theirs."""


def shared_mocap_dirs(video: Path) -> list[Path]:
    """The places of :func:`mocap_dir_candidates` that are not named after the video: FrankMocap's
    files there do not say which video they came from (``image_path`` names its extracted frames)."""
    video = Path(video)
    own = beside_video(video)[0]  # a video named mocap_output: <dir>/mocap_output/mocap is its own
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
    5. :func:`user_mocap_cache` (where ``vidforecast estimate`` and ``run`` put the CPU estimator's outputs;
       its content key is only computed once the places beside the video had none).

    Places 2 and 4 are not named after the video: they count only while no other video is beside
    it, since every video of the folder would read the same people there. ``accept``: a folder
    with outputs that it refuses is passed over (the estimator's stale ones). Raises
    :class:`SharedMocapError` when the outputs found are only in such a shared place with other
    videos about, :class:`InputError` naming the video and all the places if none has outputs.
    """
    video = Path(video)
    shared = shared_mocap_dirs(video)
    passed_over: tuple[Path, str] | None = None
    for folder in itertools.chain(beside_video(video), _later(user_mocap_cache, video)):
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
            f"({why}), so which video they came from is unknown; move them to {beside_video(video)[0]} or pass "
            "--mocap DIR",
        )
    looked = ", ".join(str(c) for c in mocap_dir_candidates(video))
    raise InputError(video, f"has no FrankMocap outputs; looked in {looked} (pass --mocap DIR)")


def _later(place: Callable[[Path], Path], video: Path) -> Iterator[Path]:
    yield place(video)  # computed only when reached
