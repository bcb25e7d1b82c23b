"""Reading and writing video files.

Reading goes through OpenCV. Writing prefers H.264 (libx264, yuv420p, ``+faststart``), which every browser
plays, through the ffmpeg binary of the ``imageio-ffmpeg`` wheel; without it, OpenCV's MPEG-4 Part 2 ('mp4v')
with a warning (VLC and most desktop players play it, most browsers do not). A :class:`VideoWriter` writes
to a temporary file beside its target, renamed onto it only when closed without error.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import re
import subprocess
import tempfile
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import IO

import cv2
import numpy as np

from vidforecast.core.errors import InputError, display_path
from vidforecast.core.files import atomic_path, check_regular_file
from vidforecast.core.motion import MAX_FPS, MIN_FPS

log = logging.getLogger(__name__)

ENCODER_X264 = "libx264 (imageio-ffmpeg)"
ENCODER_MP4V = "mp4v (OpenCV)"
# Frames larger than DCI 4K on either side are refused when probed: each stage holds a few frames (decoded,
# drawn, composited, encoded) and an 8000 x 8000 one is 192 MB, so a 3-frame clip took 1.5-2.2 GB.
MAX_SIDE_PX = 4096
MAX_CLAIMED_FRAMES = 100_000_000  # a container's count above this (or <= 0) is no count: see _frame_times
# FFmpeg's demuxers for streams without a container: no timestamps, so FFmpeg makes up 25 fps.
RAW_STREAM_FORMATS = frozenset(
    ("h264", "hevc", "vvc", "m4v", "mpegvideo", "h261", "h263", "mjpeg", "obu", "cavsvideo", "dirac", "vc1", "avs2")
)
# OpenCV's log ("[ERROR:0@...]") and FFmpeg's inside it ("[h264 @ 0x...] ...") would print raw lines
# before this module's one-sentence errors; set OPENCV_LOG_LEVEL / OPENCV_FFMPEG_LOGLEVEL to see them.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET, read when OpenCV first opens a video
if "OPENCV_LOG_LEVEL" not in os.environ:
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
# libx264 settings. Encoding shares the CPU with software rendering, and on a 2-core machine it decides
# whether `run` keeps up with 30 fps at 720p. Measured side by side (`run` on the bench clip, real-time
# factor / file size): superfast CRF 20 0.94-0.98 / 4.6 MB; the same with yuv420p piping 1.01-1.04 / 4.8 MB;
# ultrafast CRF 23 with yuv420p piping 1.07-1.20 / 5.7 MB. CRF 23 keeps ultrafast's files near superfast's.
X264_PRESET = "ultrafast"
X264_CRF = 23


@dataclass
class VideoInfo:
    path: Path
    fps: float  # the rate forecast and written at: the container's, its timestamps' where they disagree, or --fps
    width: int
    height: int
    n_frames: int  # frames that decode: what read_frames yields
    container_frames: int | None = None  # what the container claims (0: no usable count); None: not probed
    frame_gaps_ms: tuple[float, float] | None = None  # (shortest, longest) time between frames when they vary
    container_fps: float | None = None  # the rate the container claims (None: not probed)
    timestamp_fps: float | None = None  # the rate the frames' timestamps give (None: too few to tell)
    fps_from: str = "container"  # where ``fps`` came from: "container", "timestamps" or "--fps"

    def count_note(self) -> str | None:
        """A note for the run when fewer frames decode than the container claims, else None."""
        n, claimed = self.n_frames, self.container_frames or 0
        if claimed <= n:
            return None
        return f"{display_path(self.path)} claims {claimed} frames but only {n} decode (truncated or damaged?)"

    def timing_note(self) -> str | None:
        """A note for the run when the frames are not evenly spaced (a variable frame rate), else None."""
        if self.frame_gaps_ms is None:
            return None
        (lo, hi), fps = self.frame_gaps_ms, self.fps
        return (
            f"{display_path(self.path)} has a variable frame rate (frames {lo:.0f} to {hi:.0f} ms apart), forecast as "
            f"if {1000 / fps:.0f} ms apart ({fps:g} fps); re-encode it at a fixed rate (`ffmpeg -i IN -r 30 OUT.mp4`)"
        )

    def rate_note(self) -> str | None:
        """A note for the run when ``fps`` is not the container's claim (its timestamps' rate, or --fps), else None."""
        name, fps = display_path(self.path), self.fps
        claim = f"{self.container_fps:g} fps" if self.container_fps is not None else "no rate"
        if self.fps_from == "timestamps":
            return (
                f"{name} claims {claim} but its frames' timestamps are {1000 / fps:.1f} ms apart ({fps:g} fps); "
                f"forecast and written at {fps:g} fps (--fps FPS to choose another)"
            )
        if self.fps_from == "--fps":
            stamps = f", its timestamps {self.timestamp_fps:g} fps" if self.timestamp_fps is not None else ""
            return f"{name} forecast and written at {fps:g} fps as --fps asks (its container claims {claim}{stamps})"
        return None


def _utf8(text: str) -> bool:
    return not any("\ud800" <= c <= "\udfff" for c in text)  # a byte not UTF-8 comes from the OS as a surrogate


@contextlib.contextmanager
def _opencv_name(path: Path) -> Iterator[str]:
    """``str(path)`` when OpenCV can take it, else a symlink to it with an ASCII name in a temporary
    folder: OpenCV converts names to UTF-8 and crashes (SIGSEGV) on one that is not."""
    if _utf8(str(path)):
        yield str(path)
        return
    with tempfile.TemporaryDirectory(prefix="vidforecast-") as tmp:
        link = os.path.join(tmp, "video" + (path.suffix if _utf8(path.suffix) else ""))
        if not _utf8(link):
            raise InputError(path, f"has a name that is not UTF-8 and the temporary folder {tmp!r} is not either")
        os.symlink(path.absolute(), link)
        yield link


@contextlib.contextmanager
def _capture(path: Path) -> Iterator[cv2.VideoCapture]:
    """An open capture of ``path``, released after the block; :class:`InputError` if there is none."""
    if not path.exists():
        raise InputError(path, "does not exist")
    check_regular_file(path, "a video file")  # a FIFO would block OpenCV's open forever
    if not os.access(path, os.R_OK):
        raise InputError(path, "is not readable (permission denied)")
    with _opencv_name(path) as name:
        cap = cv2.VideoCapture(name)
        try:
            if not cap.isOpened():
                raise InputError(path, "cannot be opened as a video (OpenCV found no readable video stream)")
            yield cap
        finally:
            cap.release()


def probe(path: str | Path, fps: float | None = None) -> VideoInfo:
    """Frame rate, size and frame count of a video; :class:`InputError` if it cannot be used.

    The rate is the container's unless its frames' timestamps disagree (a remux that kept the wrong
    rate: the frames play at another speed), then theirs; ``fps`` (``--fps``) overrides both."""
    path = Path(path)
    with _capture(path) as cap:
        claimed_fps = float(cap.get(cv2.CAP_PROP_FPS))
        width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        claimed = float(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        if max(width, height) > MAX_SIDE_PX:  # before a frame is decoded
            raise InputError(
                path,
                f"has {width} x {height} pixel frames; frames of at most {MAX_SIDE_PX} pixels on a side are read "
                f"(scale it down, e.g. `ffmpeg -i IN -vf scale={MAX_SIDE_PX}:{MAX_SIDE_PX}:"
                "force_original_aspect_ratio=decrease:force_divisible_by=2 OUT.mp4`)",
            )
        ok, frame = cap.read()
    if not ok or frame is None or width <= 0 or height <= 0:
        raise InputError(path, "has no decodable video frames")
    # no duration in the container gives a huge negative count, an estimate from it a fraction
    container = int(claimed) if math.isfinite(claimed) and 0 < claimed <= MAX_CLAIMED_FRAMES else 0
    times = _frame_times(path, container)
    gaps = _variable_gaps(times)
    stamped = _timestamp_rate(times)
    rate, source = claimed_fps, "container"
    if stamped is not None and _disagree(claimed_fps, stamped, gaps is not None):
        rate, source = stamped, "timestamps"
        # a count the container made from its duration at the wrong rate is no claim of missing frames
        scaled = container * stamped / claimed_fps if claimed_fps > 0 else 0.0
        if container and abs(scaled - len(times)) <= max(2.0, 0.02 * len(times)):
            container = len(times)
    if fps is not None:
        rate, source = float(fps), "--fps"
    if not math.isfinite(rate) or not (MIN_FPS <= rate <= MAX_FPS):
        raise InputError(
            path,
            f"reports an fps of {claimed_fps:g}; it needs a constant frame rate between {MIN_FPS:g} and {MAX_FPS:g} "
            "(pass --fps FPS, or re-encode it, e.g. `ffmpeg -i IN -r 30 OUT.mp4`)",
        )
    container_fps = claimed_fps if math.isfinite(claimed_fps) else None
    return VideoInfo(path, rate, width, height, len(times), container, gaps, container_fps, stamped, source)


# Common rates: a rate from millisecond timestamps within their rounding of one of these is that one.
COMMON_FPS = (24000 / 1001, 24.0, 25.0, 30000 / 1001, 30.0, 48.0, 50.0, 60000 / 1001, 60.0, 90.0, 100.0, 120.0)
# How far the container's rate may be from its timestamps' before theirs is taken: evenly spaced frames
# (1%: far above a millisecond time base's rounding, below any real mix-up such as 25 for 30 fps), and
# frames of a variable rate (10%: a container's mean over its duration counts the last frame's too).
RATE_TOLERANCE, VARIABLE_RATE_TOLERANCE = 0.01, 0.10


def _timestamp_rate(times: list[float]) -> float | None:
    """Frames per second from the frames' timestamps (ms): their count over their span; None where
    there are too few frames, or no times (all the same), to tell."""
    stamps = np.sort(np.asarray(times, dtype=np.float64))
    if stamps.size < 3 or not np.all(np.isfinite(stamps)):
        return None
    span_ms = float(stamps[-1] - stamps[0])
    if span_ms <= 0:
        return None
    rate = 1000.0 * (stamps.size - 1) / span_ms
    slack = rate * max(1.5 / span_ms, 1e-4)  # a millisecond time base rounds each end by up to 0.5 ms
    common = min(COMMON_FPS, key=lambda c: abs(c - rate))
    rate = common if abs(common - rate) <= slack else round(rate, 3)
    return rate if MIN_FPS <= rate <= MAX_FPS else None


def _disagree(claimed: float, stamped: float, variable: bool) -> bool:
    """Whether the container's rate is not its timestamps' (or no usable rate at all)."""
    if not math.isfinite(claimed) or not (MIN_FPS <= claimed <= MAX_FPS):
        return True
    return abs(stamped / claimed - 1.0) > (VARIABLE_RATE_TOLERANCE if variable else RATE_TOLERANCE)


def _frame_times(path: Path, container: int) -> list[float]:
    """Every frame's time (ms): from the packets when as many as the container claims (read, not decoded: 10 ms
    for the 251-frame sample), else decoded; :class:`InputError` for a raw stream (FFmpeg makes up its rate)."""
    if container and len(times := _count(path, packets=True) or []) == container:
        return times
    if fmt := _raw_stream_format(path):
        raise InputError(
            path,
            f"is a raw {fmt} stream with no container, so it has no frame rate or frame count to go by "
            "(FFmpeg assumes 25 fps); wrap it with its real rate, e.g. `ffmpeg -framerate 30 -i IN -c copy OUT.mp4`",
        )
    return _count(path) or []


def _count(path: Path, packets: bool = False) -> list[float] | None:
    """The time (ms) of each packet (``packets``: decoding order) or decoded frame (None: no packets alone)."""
    times = []
    with _capture(path) as cap:
        if packets and not cap.set(cv2.CAP_PROP_FORMAT, -1):  # then grab() reads packets, decoding nothing
            return None
        while cap.grab():  # decodes (unless ``packets``) without converting to BGR
            times.append(cap.get(cv2.CAP_PROP_POS_MSEC))
    return times


def _variable_gaps(times: list[float]) -> tuple[float, float] | None:
    """(shortest, longest) ms between frames when over 2% of the gaps stray from their median, else None."""
    gaps = np.diff(np.sort(times))
    gaps = gaps[gaps > 0]
    if gaps.size < 2:
        return None
    median = float(np.median(gaps))
    off = np.abs(gaps - median) > max(0.25 * median, 1.5)  # 1.5 ms: a 1 ms time base gives 33 and 34 for 33.3
    return (float(gaps.min()), float(gaps.max())) if off.mean() > 0.02 else None


def _raw_stream_format(path: Path) -> str | None:
    """FFmpeg's name for a container-less stream (``h264``, ...) when ``path`` is one, else None."""
    exe = _ffmpeg_exe()
    if exe is None:  # then it is counted by decoding, at FFmpeg's 25 fps
        return None
    try:
        err = subprocess.run([exe, "-hide_banner", "-i", str(path)], capture_output=True, timeout=60).stderr
    except (OSError, subprocess.SubprocessError):
        return None
    found = re.search(rb"^Input #0, (\S+), from ", err, re.MULTILINE)
    names = found.group(1).decode(errors="replace").split(",") if found else []
    return next((n for n in names if n in RAW_STREAM_FORMATS), None)


def read_frames(path: str | Path) -> Iterator[np.ndarray]:
    """Yield the frames of a video in order, each BGR uint8 (H, W, 3)."""
    with _capture(Path(path)) as cap:
        while True:
            ok, frame = cap.read()
            if not ok:
                return
            if frame.ndim == 2:
                frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
            yield frame


def sample_frames(path: str | Path, n: int, n_frames: int) -> list[np.ndarray]:
    """Up to ``n`` frames spread evenly over the first ``n_frames`` of a video (first and last
    included), each BGR uint8; a frame that cannot be sought to is left out."""
    out: list[np.ndarray] = []
    with _capture(Path(path)) as cap:
        for f in np.unique(np.linspace(0, max(0, n_frames - 1), max(1, n)).round().astype(int)).tolist():
            cap.set(cv2.CAP_PROP_POS_FRAMES, f)
            ok, frame = cap.read()
            if ok:
                out.append(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else frame)
    return out


@functools.lru_cache(maxsize=1)
def _ffmpeg_exe() -> str | None:
    """Path of imageio-ffmpeg's ffmpeg binary, else None (the reason goes to the log)."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception as err:  # ImportError, or RuntimeError when the binary is missing
        log.info("imageio-ffmpeg unavailable: %s", err)
        return None


@functools.lru_cache(maxsize=1)
def _ffmpeg_with_x264() -> str | None:
    """Path of imageio-ffmpeg's ffmpeg if it has libx264, else None (the reason goes to the log)."""
    exe = _ffmpeg_exe()
    if exe is None:
        return None
    try:
        out = subprocess.run([exe, "-hide_banner", "-encoders"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError) as err:
        log.info("%s -encoders failed: %s", exe, err)
        return None
    if not any(line.split()[1:2] == ["libx264"] for line in out.splitlines()):
        log.info("%s has no libx264 encoder", exe)
        return None
    return exe


def encoder_available() -> str:
    """The encoder a :class:`VideoWriter` would use now: ``ENCODER_X264`` or ``ENCODER_MP4V``."""
    return ENCODER_X264 if _ffmpeg_with_x264() else ENCODER_MP4V


class VideoWriter:
    """Write BGR uint8 frames to a video file, atomically: as a context manager (or :meth:`close`, or
    :meth:`abort` to discard), ``with VideoWriter("out.mp4", 30, 1280, 720) as w: w.write(frame)``.

    The target appears only when the block ends without an exception. H.264 in yuv420p needs even
    dimensions: an odd width or height is padded by one replicated column or row (``out_width``, ``out_height``).
    """

    def __init__(self, path: str | Path, fps: float, width: int, height: int):
        self.path = Path(path)
        fps = float(fps)
        if not math.isfinite(fps) or fps <= 0:
            raise ValueError(f"fps must be a positive number, got {fps}")
        if int(width) <= 0 or int(height) <= 0:
            raise ValueError(f"width and height must be positive, got {width}x{height}")
        self.fps = fps
        self.width, self.height = int(width), int(height)
        self.out_width, self.out_height = self.width + self.width % 2, self.height + self.height % 2
        self.n_written = 0
        self._closed = True  # until the encoder has started
        self._proc: subprocess.Popen | None = None
        self._cv: cv2.VideoWriter | None = None
        self._stderr: IO[bytes] | None = None
        self._names = contextlib.ExitStack()  # the symlink _opencv_name may make
        exe = _ffmpeg_with_x264()
        self.encoder = ENCODER_X264 if exe else ENCODER_MP4V
        if not exe:
            warnings.warn(
                f"{self.path}: ffmpeg with libx264 (imageio-ffmpeg) is unavailable, writing MPEG-4 'mp4v' "
                "through OpenCV instead; browsers may not play it",
                RuntimeWarning,
                stacklevel=2,
            )
        # The temporary file sits beside the target with the same suffix (the container follows it).
        self._atomic = atomic_path(self.path, suffix=self.path.suffix or ".mp4")
        try:
            self._tmp = self._atomic.__enter__()  # InputError for a folder that cannot be created or written
        except OSError as err:  # e.g. the "folder" is a file, or (as root) a read-only file system
            raise InputError(self.path.parent, f"cannot hold a new file ({err.strerror or err})") from err
        try:
            if exe:
                self._start_ffmpeg(exe)
            else:
                self._start_opencv()
        except BaseException as err:
            self._release()
            self._atomic.__exit__(type(err), err, err.__traceback__)  # removes the temporary file
            raise
        self._closed = False

    def _start_ffmpeg(self, exe: str) -> None:
        size, rate = f"{self.out_width}x{self.out_height}", str(Fraction(self.fps).limit_denominator(100_000))
        # frames arrive already in yuv420p (see write()): half the bytes of bgr24 through the pipe, and
        # OpenCV's SIMD conversion (BT.601, limited range, as ffmpeg's own bgr24 -> yuv420p gives) instead
        # of ffmpeg's swscale. The rate is exact: 29.97 -> 2997/100, exact NTSC stays 30000/1001.
        cmd = [exe, "-y", "-hide_banner", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "yuv420p", "-s", size]
        cmd += ["-r", rate, "-i", "-", "-an", "-c:v", "libx264", "-preset", X264_PRESET, "-crf", str(X264_CRF)]
        cmd += ["-pix_fmt", "yuv420p", "-movflags", "+faststart"]
        if not self.path.suffix:
            cmd += ["-f", "mp4"]
        cmd.append(str(self._tmp))
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 -- lives as long as the encoder; closed in close()
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._stderr)

    def _start_opencv(self) -> None:
        fourcc = cv2.VideoWriter.fourcc(*"mp4v")
        name = self._names.enter_context(_opencv_name(self._tmp))  # a name that is not UTF-8 crashes OpenCV
        self._cv = cv2.VideoWriter(name, fourcc, self.fps, (self.out_width, self.out_height))
        if not self._cv.isOpened():
            raise InputError(self.path, "cannot be written: OpenCV could not open an 'mp4v' video writer")

    def _ffmpeg_error(self) -> str:
        if self._stderr is None:
            return ""
        self._stderr.seek(0)
        return self._stderr.read().decode(errors="replace").strip()[-2000:]

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def write(self, frame_bgr: np.ndarray) -> None:
        """Append one BGR uint8 frame of shape (height, width, 3)."""
        if self._closed:
            raise RuntimeError(f"{self.path}: write() after close()")
        frame = np.asarray(frame_bgr)
        if frame.shape != (self.height, self.width, 3) or frame.dtype != np.uint8:
            raise ValueError(
                f"frame must be uint8 of shape {(self.height, self.width, 3)}, got {frame.dtype} {frame.shape}"
            )
        if (self.out_width, self.out_height) != (self.width, self.height):
            frame = cv2.copyMakeBorder(
                frame, 0, self.out_height - self.height, 0, self.out_width - self.width, cv2.BORDER_REPLICATE
            )
        if self._proc is not None:
            assert self._proc.stdin is not None  # opened with stdin=PIPE
            try:
                self._proc.stdin.write(cv2.cvtColor(frame, cv2.COLOR_BGR2YUV_I420).data)
            except (BrokenPipeError, OSError) as err:
                self._proc.wait()
                raise OSError(f"{self.path}: ffmpeg stopped while encoding ({self._ffmpeg_error() or err})") from err
        else:
            assert self._cv is not None  # one of the two writers is open between start and close
            self._cv.write(frame)
        self.n_written += 1

    def close(self) -> None:
        """Finish the file and move it onto the target. Closing twice is harmless."""
        if self._closed:
            return
        try:
            if self.n_written == 0:
                raise ValueError(f"{self.path}: no frames were written")
            if self._proc is not None:
                assert self._proc.stdin is not None
                self._proc.stdin.close()
                rc = self._proc.wait()
                if rc != 0:
                    raise OSError(f"{self.path}: ffmpeg failed (exit {rc}): {self._ffmpeg_error()}")
            elif self._cv is not None:
                self._cv.release()
            if self._tmp.stat().st_size == 0:
                raise OSError(f"{self.path}: the encoder wrote an empty file")
        except BaseException:
            self.abort()
            raise
        self._closed = True
        self._release()
        self._atomic.__exit__(None, None, None)  # renames the temporary file onto the target

    def abort(self) -> None:
        """Stop encoding and delete the temporary file; the target is left as it was."""
        if self._closed:
            return
        self._closed = True
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        if self._cv is not None:
            self._cv.release()
        self._release()
        with contextlib.suppress(_Aborted):  # atomic_path removes its temporary file when its block raises
            self._atomic.__exit__(_Aborted, _Aborted(), None)

    def _release(self) -> None:
        if self._proc is not None and self._proc.stdin and not self._proc.stdin.closed:
            with contextlib.suppress(OSError):
                self._proc.stdin.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
        self._names.close()

    def __del__(self):
        with contextlib.suppress(Exception):  # a writer dropped without close() leaves no temporary file behind
            if not self._closed:
                self.abort()


class _Aborted(Exception):
    pass
