"""Read, retarget and measure whole data sets; write the training cache.

The cache is one ``.npz`` per data set and split (``<name>_<split>.npz``) holding every clip
at 25 fps back to back: ``pose_aa`` (F, 72) float32, ``translation_m`` (F, 3) float32,
``clip_start`` (C+1,) int64 offsets, ``clip_name`` (C,) str. It lives outside the repo
(``$VIDFORECAST_CACHE`` or ``~/.cache/vidforecast/retargeted``).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from vidforecast.core.errors import InputError
from vidforecast.core.motion import FPS, SmplMotion
from vidforecast.core.rotations import aa_to_matrix, matrix_to_aa, resample_linear, resample_rotations
from vidforecast.datasets.catalog import DatasetSpec, dataset_by_name
from vidforecast.datasets.retarget import retarget


@dataclass
class ClipResult:
    """One converted clip; ``bone_angle_deg`` is flat (frames x segments), empty for SMPL sources."""

    path: str
    split: str
    motion: SmplMotion
    bone_angle_deg: np.ndarray
    foot_drift_m: float


@dataclass
class DatasetReport:
    """The ``data check`` row of one data set (minutes and frames at 25 fps)."""

    name: str
    clips: int
    frames: int
    minutes: float
    bone_angle_mean_deg: float | None
    bone_angle_p95_deg: float | None
    foot_drift_cm_median: float | None
    foot_drift_cm_max: float | None
    failed: list[dict] = field(default_factory=list)

    def as_json(self) -> dict:
        return asdict(self)


def default_cache_dir() -> Path:
    env = os.environ.get("VIDFORECAST_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "vidforecast" / "retargeted"


def resample_motion(motion: SmplMotion, fps: float) -> SmplMotion:
    """The motion at ``fps`` (float32): rotations by slerp per joint, translation linearly.

    On :mod:`vidforecast.core.rotations`' time grid, which never runs past the last frame. Resamples
    even at the motion's own rate (the slerp round trip also canonicalises the axis-angles).
    """
    rot = aa_to_matrix(np.asarray(motion.pose_aa, dtype=np.float64).reshape(-1, 24, 3))
    rot = resample_rotations(rot, motion.fps, fps)
    trans = resample_linear(np.asarray(motion.translation_m, dtype=np.float64), motion.fps, fps)
    return SmplMotion(
        matrix_to_aa(rot).reshape(-1, 72).astype(np.float32), trans.astype(np.float32), float(fps), motion.name
    )


def convert_file(spec: DatasetSpec, path: Path) -> ClipResult:
    """Read and retarget one file (raises :class:`InputError` on bad input)."""
    source = spec.read(path)
    if isinstance(source, SmplMotion):
        motion = resample_motion(source, FPS)
        motion.name = str(path)
        return ClipResult(str(path), spec.split_of(path), motion, np.zeros(0), 0.0)
    if source.n_frames < 2:
        raise InputError(path, "holds fewer than 2 frames of motion")
    assert spec.joint_map is not None, spec.name  # DatasetSpec: None only where the reader gives SMPL
    result = retarget(source, spec.joint_map(source))
    result.motion_25fps.name = str(path)
    return ClipResult(
        str(path), spec.split_of(path), result.motion_25fps, result.bone_angle_deg.ravel(), result.foot_drift_m
    )


def _convert_job(args: tuple[str, str]) -> ClipResult | tuple[str, str]:
    import torch

    torch.set_num_threads(1)
    name, path = args
    spec = dataset_by_name(name)
    try:
        return convert_file(spec, Path(path))
    except InputError as err:
        return (path, str(err))
    except Exception as err:  # a reader bug must not stop a whole data set: report the file
        return (path, f"{path}: could not be converted ({type(err).__name__}: {err}).")


def convert_dataset(
    spec: DatasetSpec,
    files: Iterable[Path],
    workers: int | None = None,
    on_progress: Callable[[int], None] | None = None,
) -> tuple[list[ClipResult], DatasetReport]:
    """Convert every file; bad files are listed in the report, good ones still converted."""
    jobs = [(spec.name, str(p)) for p in files]
    workers = workers or os.cpu_count() or 1
    results: list[ClipResult] = []
    failed: list[dict] = []
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(workers) as pool:
            outputs = pool.map(_convert_job, jobs, chunksize=4)
            for out in outputs:
                _collect(out, results, failed)
                if on_progress:
                    on_progress(1)
    else:
        for job in jobs:
            _collect(_convert_job(job), results, failed)
            if on_progress:
                on_progress(1)
    return results, summarize(spec.name, results, failed)


def _collect(out, results: list, failed: list) -> None:
    if isinstance(out, ClipResult):
        results.append(out)
    else:
        failed.append({"path": out[0], "error": out[1]})


def summarize(name: str, results: list[ClipResult], failed: list[dict]) -> DatasetReport:
    frames = int(sum(r.motion.n_frames for r in results))
    angles = np.concatenate([r.bone_angle_deg for r in results]) if results else np.zeros(0)
    drift = np.array([r.foot_drift_m for r in results if r.bone_angle_deg.size]) * 100
    return DatasetReport(
        name=name,
        clips=len(results),
        frames=frames,
        minutes=round(frames / FPS / 60, 2),
        bone_angle_mean_deg=round(float(angles.mean()), 2) if angles.size else None,
        bone_angle_p95_deg=round(float(np.percentile(angles, 95)), 2) if angles.size else None,
        foot_drift_cm_median=round(float(np.median(drift)), 2) if drift.size else None,
        foot_drift_cm_max=round(float(drift.max()), 2) if drift.size else None,
        failed=failed,
    )


def write_cache(name: str, results: list[ClipResult], cache_dir: Path) -> list[Path]:
    """Write ``<name>_<split>.npz`` per split, atomically (temporary file, then rename)."""
    cache_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for split in sorted({r.split for r in results}):
        clips = sorted((r for r in results if r.split == split), key=lambda r: r.path)
        starts = np.cumsum([0] + [c.motion.n_frames for c in clips])
        target = cache_dir / f"{name}_{split}.npz"
        with tempfile.NamedTemporaryFile(dir=cache_dir, suffix=".npz", delete=False) as tmp:
            np.savez(
                tmp,
                pose_aa=np.concatenate([c.motion.pose_aa for c in clips]).astype(np.float32),
                translation_m=np.concatenate([c.motion.translation_m for c in clips]).astype(np.float32),
                clip_start=starts.astype(np.int64),
                clip_name=np.array([c.path for c in clips]),
                fps=np.float32(FPS),
            )
        os.chmod(tmp.name, 0o644)
        os.replace(tmp.name, target)
        written.append(target)
    return written


@dataclass
class CachedSplit:
    """One cached split: clips back to back at 25 fps (see module docstring)."""

    pose_aa: np.ndarray
    translation_m: np.ndarray
    clip_start: np.ndarray
    clip_name: np.ndarray

    def clips(self) -> list[tuple[np.ndarray, np.ndarray]]:
        return [(self.pose_aa[a:b], self.translation_m[a:b]) for a, b in zip(self.clip_start[:-1], self.clip_start[1:])]


def read_cache(path: Path) -> CachedSplit:
    if not path.exists():
        raise InputError(path, "does not exist; build the training cache first with `vidforecast data build DATA_DIR`")
    with np.load(path, allow_pickle=False) as z:
        return CachedSplit(z["pose_aa"], z["translation_m"], z["clip_start"], z["clip_name"])
