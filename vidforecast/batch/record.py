"""What a batch clip's outputs were made from, kept beside them, so a later batch redoes the clip
when any of it changed: the video, every file of its FrankMocap (or estimated) outputs, the
weights, the options that shape the outputs, and the outputs themselves.

Modification times alone are not enough: a pickle rewritten in place leaves its folder's time
unchanged, and other weights or options leave every time unchanged. The record is
``<stem>_forecast.made_from.json``: sizes and nanosecond modification times of the inputs (a
digest over the outputs folder's files), the weights' SHA-256, the options, the outputs' sizes.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from vidforecast import __version__
from vidforecast.core.errors import InputError
from vidforecast.core.files import write_text_atomic

RECORD_SUFFIX = ".made_from.json"


def record_path(first_output: Path) -> Path:
    """``<stem>_forecast.mp4`` -> ``<stem>_forecast.made_from.json`` beside it."""
    return Path(first_output).with_suffix(RECORD_SUFFIX)


def _stat(path: Path) -> dict:
    st = path.stat()
    return {"path": str(path.resolve()), "bytes": st.st_size, "mtime_ns": st.st_mtime_ns}


def _folder_digest(folder: Path) -> dict:
    """Every file's name, size and modification time, hashed: one changed pickle changes it."""
    digest = hashlib.sha256()
    n = 0
    for p in sorted(folder.iterdir()):
        if p.is_file():
            st = p.stat()
            digest.update(f"{p.name}\0{st.st_size}\0{st.st_mtime_ns}\n".encode("utf-8", "surrogateescape"))
            n += 1
    return {"path": str(folder.resolve()), "files": n, "sha256": digest.hexdigest()}


def made_from(video: Path, weights: Path | None, options: dict) -> dict | None:
    """The fingerprint of what a clip's outputs would be made from now; None when its FrankMocap
    outputs do not exist yet (the run will estimate them: nothing can be up to date). The outputs are
    the folder the run would read (``options``' estimator and fps): FrankMocap's beside the video, or
    the CPU estimator's in the user cache (or beside the video, from earlier versions)."""
    from vidforecast.forecast.weights import DEFAULT_WEIGHTS, sha256_of
    from vidforecast.inputs.estimate import existing_mocap_folder

    try:
        mocap = existing_mocap_folder(Path(video), options.get("estimator", "auto"), options.get("fps"))
    except InputError:
        return None
    if mocap is None:
        return None
    weights = Path(weights) if weights else DEFAULT_WEIGHTS
    return {
        "vidforecast": __version__,
        "video": _stat(Path(video)),
        "mocap": _folder_digest(mocap),
        "weights": {"path": str(weights.resolve()), "sha256": sha256_of(weights)},
        "options": options,
    }


def write_record(outputs: list[Path], fingerprint: dict) -> None:
    """After a clip's outputs are complete: the fingerprint and the outputs' sizes."""
    record = {**fingerprint, "outputs": {o.name: o.stat().st_size for o in outputs}}
    write_text_atomic(record_path(outputs[0]), json.dumps(record, indent=1) + "\n")


def up_to_date(outputs: list[Path], fingerprint: dict | None) -> bool:
    """True when every output exists with the size recorded and the record's fingerprint is ``fingerprint``."""
    if fingerprint is None or not all(o.is_file() for o in outputs):
        return False
    try:
        record = json.loads(record_path(outputs[0]).read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(record, dict) or record.get("outputs") != {o.name: o.stat().st_size for o in outputs}:
        return False
    return {k: v for k, v in record.items() if k != "outputs"} == fingerprint
