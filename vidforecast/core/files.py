"""Writing files so that nothing half-written is ever left behind, and no two runs write one file at once."""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import os
import re
import secrets
import shutil
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from vidforecast.core.errors import InputError

try:
    import fcntl
except ImportError:  # not POSIX: outputs are still atomic, only the advisory lock is skipped
    fcntl = None  # type: ignore[assignment]

# The advisory locks held: lock file -> (its descriptor, the process that took it; a forked child inherits the
# table but not the right to remove the lock file). See claim_outputs.
_HELD: dict[Path, tuple[int, int]] = {}
_KINDS = (
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISSOCK, "a socket"),
)


def check_regular_file(path: Path, what: str, max_bytes: int | None = None) -> None:
    """InputError unless ``path`` (links followed) is a regular file, of at most ``max_bytes``: ``what`` it should be.
    Checked before opening an input: a FIFO blocks the open or the read forever, a device never ends."""
    try:
        st = os.stat(path)
    except OSError as err:
        raise InputError(path, f"cannot be read ({err.strerror or err})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(path, f"is a folder, not {what}")
    kind = next((kind for test, kind in _KINDS if test(st.st_mode)), None if stat.S_ISREG(st.st_mode) else "no file")
    if kind is not None:
        raise InputError(path, f"is {kind}, not {what}, so it is not opened")
    if max_bytes is not None and st.st_size > max_bytes:
        raise InputError(path, f"is {st.st_size:,} bytes, more than {what} can be ({max_bytes:,}), so it is not read")


def _looks_like_video(head: bytes) -> bool:
    """Whether a file's first bytes are a video container's: MP4/MOV (an ``ftyp``, ``moov`` or ``mdat`` box),
    Matroska/WebM (EBML), AVI (RIFF), FLV or MPEG."""
    return (
        head[4:8] in (b"ftyp", b"moov", b"mdat", b"free", b"wide")
        or head.startswith((b"\x1a\x45\xdf\xa3", b"FLV", b"\x00\x00\x01\xba", b"\x00\x00\x01\xb3"))
        or (head[:4] == b"RIFF" and head[8:12] == b"AVI ")
    )


def not_text_error(path: Path, expected: str, reader: str) -> InputError:
    """The sentence for an input that is not UTF-8 text where ``expected`` (e.g. "a forecast JSON") was:
    a video said as one, then what the command reads (``reader``; ``{video}`` in it becomes the path
    when the file is a video, else VIDEO), instead of a decoder's complaint about a byte."""
    from vidforecast.core.errors import display_path

    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError:
        head = b""
    if _looks_like_video(head):
        return InputError(path, f"is a video, not {expected}; {reader.format(video=display_path(path))}")
    return InputError(
        path, f"is not text (it holds bytes that are no UTF-8), so not {expected}; {reader.format(video='VIDEO')}"
    )


def ensure_writable_folder(target: Path) -> Path:
    """The folder ``target`` will be written into, created if needed; InputError if it cannot be."""
    folder = Path(target).parent if str(Path(target).parent) else Path(".")
    for parent in (folder, *folder.parents):
        if parent.exists():
            if not parent.is_dir():
                raise InputError(parent, "is a file, not a folder, so nothing can be written under it")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(folder, f"cannot be created ({err.strerror})") from err
    if not os.access(folder, os.W_OK):
        raise InputError(folder, "is not a writable folder")
    return folder


def check_output_file(target: Path, option: str = "an output") -> None:
    """InputError unless ``target`` is absent, a regular file, or a symlink to one (or to nothing): a
    folder, a device such as /dev/null, a FIFO or a socket is never replaced by an output file."""
    target = Path(target)
    if str(target) == "-":  # read as standard output by many tools, but here it would be a file named "-"
        raise InputError(None, f"{option} - names standard output, which is not supported; name a file")
    try:
        st = os.stat(target)  # follows a symlink
    except OSError:
        return  # absent, or a dangling symlink: the rename makes a new file there
    link = f"is a symlink to {os.path.realpath(target)}, which is" if target.is_symlink() else "is"
    if stat.S_ISDIR(st.st_mode):
        raise InputError(target, f"{link} a folder; {option} must name a file (for example one inside that folder)")
    for test, kind in _KINDS:
        if test(st.st_mode):
            raise InputError(target, f"{link} {kind}, not a regular file, so {option} cannot be written there")
    # the rename would replace it anyway; os.access grants root everything, so the mode bits are read too
    if not st.st_mode & 0o222 or not os.access(target, os.W_OK):
        raise InputError(target, f"{link} read-only or immutable, so {option} does not replace it; name another file")


def same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file: the same resolved path, or (both existing) the same inode."""
    if Path(a).resolve() == Path(b).resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_not_overwriting(outs: list[tuple[Path, str]], inputs: list[tuple[Path | None, str]]) -> None:
    """No output (path, option) is one of the ``inputs`` (path or None, what it is), nor another output."""
    for i, (out, option) in enumerate(outs):
        for path, what in inputs:
            if path is not None and same_file(out, path):
                raise InputError(out, f"is {what}; writing {option} there would overwrite it, so name another file")
        for other, other_option in outs[i + 1 :]:
            if same_file(out, other):
                raise InputError(out, f"is given as both {option} and {other_option}; name two different files")


def _hidden_prefix(name: str, room: int) -> str:
    """``.<name>.``, the start of a hidden file's name beside ``name``; cut, and told apart by a digest of the
    whole, when ``room`` more bytes would take it past the 255 a file name may have (``name`` may have 255)."""
    prefix = f".{name}."
    if len(os.fsencode(prefix)) + room <= 255:
        return prefix
    return f".{name[:40]}-{hashlib.sha1(os.fsencode(name)).hexdigest()[:12]}."


def lock_path(target: Path) -> Path:
    """The advisory lock file of an output: ``.<name>.lock`` beside the file it names (links followed)."""
    real = Path(os.path.realpath(target))
    return real.parent / f"{_hidden_prefix(real.name, 4)}lock"


def _lock(lock: Path, target: Path) -> int | None:
    """Take ``lock`` (exclusive, non-blocking): its descriptor, or None where the file system has no locks."""
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError:  # the temporary file cannot be made either: atomic_path says so
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise InputError(
                target, f"is being written by another run (it holds {lock.name}); try again when that run has finished"
            ) from None
        except OSError:  # e.g. a file system without flock: go on unlocked
            os.close(fd)
            lock.unlink(missing_ok=True)
            return None
        try:
            if os.path.samestat(os.fstat(fd), os.stat(lock)):
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)  # the holder removed the file between our open and lock: lock the new one


def claim_outputs(targets: list[Path]) -> None:
    """Hold the advisory lock of every target (all or none), so a second run writing the same files is
    refused, one sentence, before any work. Each is released after its rename (:func:`atomic_path`),
    or when this process ends; a lock this process already holds is kept, not taken twice."""
    taken: list[Path] = []
    try:
        for target in targets:
            lock = lock_path(target)
            held = _HELD.get(lock)
            if fcntl is None or (held is not None and held[1] == os.getpid()):
                continue
            _unlock(lock)  # a descriptor inherited across fork, if any, is only closed
            fd = _lock(lock, Path(target))
            if fd is not None:
                _HELD[lock] = (fd, os.getpid())
                taken.append(Path(target))
                sweep_stale_temporaries(Path(target))
    except BaseException:
        for target in taken:
            release_output(target)
        raise


def _temporary_name(target: Path) -> re.Pattern:
    """What :func:`atomic_path` names the temporary files of ``target``: its hidden prefix (either form),
    mkstemp's 8 random characters, a suffix or none."""
    name = Path(target).name
    long = f".{name[:40]}-{hashlib.sha1(os.fsencode(name)).hexdigest()[:12]}."
    prefixes = "|".join(re.escape(p) for p in (f".{name}.", long))
    return re.compile(rf"(?:{prefixes})[a-z0-9_]{{8}}(?:\.[^./]*)?")


def sweep_stale_temporaries(target: Path) -> None:
    """Remove the temporary files beside ``target`` that a killed run left (kill -9, a crash): called with
    ``target``'s lock just taken, so no live writer is making any of them."""
    real = Path(os.path.realpath(target))
    pattern = _temporary_name(real)
    try:
        entries = list(os.scandir(real.parent))
    except OSError:
        return
    for entry in entries:
        if pattern.fullmatch(entry.name) and entry.is_file(follow_symlinks=False):
            with contextlib.suppress(OSError):
                os.unlink(entry.path)


@contextmanager
def building_folder(target: Path, kind: str = "partial") -> Iterator[Path]:
    """A new empty folder ``.<name>.<kind>-<random>`` beside ``target`` to build into, locked while it
    exists (its lock is taken before the folder is made), and removed at the end of the block unless it
    was moved away. Folders of the same kind whose builder is gone (killed) are removed first. It is made
    with the umask's mode, as ``target`` would be (mkdtemp makes 0700)."""
    target = Path(target)
    parent = target.parent
    prefix = f".{target.name}.{kind}-"
    with contextlib.suppress(OSError):
        for entry in list(os.scandir(parent)):
            if entry.name.startswith(prefix) and entry.is_dir(follow_symlinks=False):
                stale = Path(entry.path)
                try:
                    claim_outputs([stale])
                except InputError:  # its builder is alive
                    continue
                if lock_path(stale) not in _HELD:  # no locks here: a live builder's cannot be told apart
                    continue
                try:
                    shutil.rmtree(stale, ignore_errors=True)
                finally:
                    release_output(stale)
    while True:
        building = parent / f"{prefix}{secrets.token_hex(4)}"
        claim_outputs([building])
        try:
            building.mkdir(mode=0o777)
            break
        except FileExistsError:
            release_output(building)
        except BaseException:
            release_output(building)
            raise
    try:
        yield building
    finally:
        try:
            if building.exists():
                shutil.rmtree(building, ignore_errors=True)
        finally:
            release_output(building)


def release_output(target: Path) -> None:
    """Give up the lock of ``target`` if this process holds it."""
    _unlock(lock_path(target))


def _unlock(lock: Path) -> None:
    """Remove the lock file while still holding it (a run that opened it meanwhile sees another inode
    and locks afresh), then unlock and close."""
    entry = _HELD.pop(lock, None)
    if entry is None:
        return
    fd, pid = entry
    try:
        if pid == os.getpid():
            lock.unlink(missing_ok=True)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


@atexit.register
def _release_all() -> None:
    """A run that failed between its checks and its writes still leaves no lock file behind."""
    for lock in list(_HELD):
        _unlock(lock)


@contextmanager
def atomic_path(target: Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` only if the block succeeds.
    The target's advisory lock is held from before the temporary file exists until after the rename. A symlink
    is written through: the file it names is replaced, the link kept."""
    check_output_file(target)
    target = Path(os.path.realpath(target)) if Path(target).is_symlink() else Path(target)
    folder = ensure_writable_folder(target)
    claim_outputs([target])
    try:
        with _renamed_onto(target, folder, suffix) as tmp_path:
            yield tmp_path
    finally:
        release_output(target)


@contextmanager
def _renamed_onto(target: Path, folder: Path, suffix: str | None) -> Iterator[Path]:
    try:
        suffix = suffix or target.suffix  # mkstemp puts 8 random characters before it
        prefix = _hidden_prefix(target.name, 8 + len(os.fsencode(suffix)))
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=prefix, suffix=suffix)
    except OSError as err:
        raise InputError(folder, f"is not a writable folder ({err.strerror})") from err
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs are ordinary files
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_text_atomic(target: Path, text: str) -> None:
    with atomic_path(target) as tmp:
        tmp.write_text(text)
