"""Training windows from the retargeted cache: N observed + T' future frames at 25 fps."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vidforecast import skeleton as smpl
from vidforecast.datasets.convert import read_cache
from vidforecast.errors import InputError

# Mirror left <-> right: the joint permutation, and (x, y, z) -> (x, -y, -z) for axis-angle
# (reflection across the y-z plane), x -> -x for the translation.
MIRROR_JOINTS = np.array([
    smpl.JOINT_NAMES.index(n.replace("left_", "TMP_").replace("right_", "left_").replace("TMP_", "right_"))
    for n in smpl.JOINT_NAMES
])
MIRROR_PERM = np.concatenate([(3 * MIRROR_JOINTS[:, None] + np.arange(3)).ravel(), [72, 73, 74]])
MIRROR_SIGN = np.concatenate([np.tile([1.0, -1.0, -1.0], 24), [-1.0, 1.0, 1.0]]).astype(np.float32)


@dataclass
class WindowSet:
    """All clips of some splits back to back: ``motion`` (F, 75) float32; ``starts`` valid window starts."""

    motion: np.ndarray
    starts: np.ndarray
    window: int
    names: list[str]

    def gather(self, starts: np.ndarray) -> np.ndarray:
        """(B, window, 75) windows beginning at the given global frame indices."""
        return self.motion[starts[:, None] + np.arange(self.window)]

    def sample(self, batch: int, rng: np.random.Generator, mirror: bool = True) -> np.ndarray:
        x = self.gather(self.starts[rng.integers(len(self.starts), size=batch)])
        if mirror:
            flip = rng.random(batch) < 0.5
            x[flip] = x[flip][..., MIRROR_PERM] * MIRROR_SIGN
        return x


def windows_from_clips(clips: list[tuple[str, np.ndarray]], window: int, stride: int = 1) -> WindowSet:
    """Clips (name, (F, P) motion) back to back; a window never crosses a clip boundary."""
    motions, starts, names, offset = [], [], [], 0
    for name, motion in clips:
        n = len(motion)
        if n >= window:
            starts.append(offset + np.arange(0, n - window + 1, stride))
            names.append(name)
        motions.append(motion)
        offset += n
    if not motions:
        raise ValueError("no clips to make windows from")
    return WindowSet(np.concatenate(motions).astype(np.float32), np.concatenate(starts) if starts else np.zeros(0, int), window, names)


def load_windows(cache_files: list[Path], window: int, stride: int = 1) -> WindowSet:
    """Windows of (F, 75) SMPL motion from cached splits."""
    clips = []
    for path in cache_files:
        split = read_cache(path)
        clips += [(str(name), np.concatenate([pose, trans], axis=1)) for (pose, trans), name in zip(split.clips(), split.clip_name)]
    return windows_from_clips(clips, window, stride)


H36M_TRAIN_SUBJECTS = ("S1", "S6", "S7", "S8", "S9")


def h36m_windows(h36m_dir: Path, window: int, subjects: tuple[str, ...] = H36M_TRAIN_SUBJECTS) -> WindowSet:
    """Windows of Human3.6M's raw 99 exp-map values at 25 fps; both halves of the 50 fps frames
    (even and odd) are used, doubling the data without changing the motion."""
    from vidforecast.datasets.expmap import read_h36m_expmap_array

    clips = []
    for subject in subjects:
        for path in sorted((Path(h36m_dir) / subject).glob("*.txt*")):
            raw = read_h36m_expmap_array(path)
            clips += [(f"{subject}/{path.name}@{k}", raw[k::2]) for k in (0, 1)]
    if not clips:
        raise InputError(h36m_dir, f"holds none of the subject folders {', '.join(subjects)} with exp-map files")
    return windows_from_clips(clips, window)
