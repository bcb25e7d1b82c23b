"""Training windows from the retargeted cache: N observed + T' future frames at 25 fps."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from vidforecast.core import skeleton as smpl
from vidforecast.core.errors import InputError
from vidforecast.core.rotations import slerp_aa
from vidforecast.datasets.convert import read_cache
from vidforecast.datasets.expmap import H36M_SKELETON, read_h36m_expmap_array


@dataclass(frozen=True)
class Mirror:
    """Left <-> right reflection of a frame's values: ``x[..., perm] * sign``."""

    perm: np.ndarray
    sign: np.ndarray

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return x[..., self.perm] * self.sign


def swap_sides(names: tuple[str, ...] | list[str], pairs: tuple[tuple[str, str], ...]) -> np.ndarray:
    """For each joint, the index of its other-side twin (itself for the middle joints)."""

    def other(name: str) -> str:
        for a, b in pairs:
            if name.startswith(a):
                return b + name[len(a) :]
            if name.startswith(b):
                return a + name[len(b) :]
        return name

    return np.array([list(names).index(other(n)) for n in names])


# SMPL (x, y, z) -> (x, -y, -z) for axis-angle (reflection across the y-z plane), x -> -x
# for the translation.
SMPL_TWINS = swap_sides(smpl.JOINT_NAMES, (("left_", "right_"),))
SMPL_MIRROR = Mirror(
    np.concatenate([(3 * SMPL_TWINS[:, None] + np.arange(3)).ravel(), [72, 73, 74]]),
    np.concatenate([np.tile([1.0, -1.0, -1.0], len(SMPL_TWINS)), [-1.0, 1.0, 1.0]]).astype(np.float32),
)


# Human3.6M's 99 values: the skeleton's lateral axis is x in every joint's rest frame (the hips
# sit at x = -133 and +133 mm), so each exp-map, the root's rotation increment included, becomes
# (x, -y, -z) at its twin joint, and the root displacement increment (in the previous root's
# axes) (-x, y, z).
H36M_TWINS = swap_sides(H36M_SKELETON.joint_names, (("Left", "Right"), ("L_", "R_")))
H36M_MIRROR = Mirror(
    np.concatenate([[0, 1, 2], (3 + 3 * H36M_TWINS[:, None] + np.arange(3)).ravel()]),
    np.concatenate([[-1.0, 1.0, 1.0], np.tile([1.0, -1.0, -1.0], len(H36M_TWINS))]).astype(np.float32),
)


@dataclass
class WindowSet:
    """All clips of some splits back to back: ``motion`` (F, 75) float32; ``starts`` valid window starts.

    ``source`` (one int per start) says which of ``source_names`` a window comes from;
    ``cumulative`` (set by ``with_shares``) is the sampling distribution over starts, uniform if None.
    ``reflection`` is the left <-> right mirror of the values (SMPL's unless set); ``clip_last`` (one
    int per start) the last frame of the start's clip, how far a window played faster may reach.
    """

    motion: np.ndarray
    starts: np.ndarray
    window: int
    names: list[str]
    source: np.ndarray | None = None
    source_names: tuple[str, ...] = ()
    cumulative: np.ndarray | None = None
    reflection: Mirror = SMPL_MIRROR  # what ``sample(mirror=True)`` applies to half the windows
    clip_last: np.ndarray | None = None
    # the same frames another way (``with_view``): (F, 75), and the share of windows drawn from it
    view: np.ndarray | None = None
    view_share: float = 0.0

    def gather(self, starts: np.ndarray) -> np.ndarray:
        """(B, window, 75) windows beginning at the given global frame indices."""
        return self.motion[starts[:, None] + np.arange(self.window)]

    def with_view(self, view: np.ndarray, share: float) -> WindowSet:
        """Draw ``share`` of each batch's windows from ``view``, the same frames (F, 75) seen another way
        (e.g. :func:`~vidforecast.training.estimator_view.estimator_view`'s poses)."""
        if view.shape != self.motion.shape:
            raise ValueError(f"a view must have the motion's shape {self.motion.shape}, not {view.shape}")
        return replace(self, view=np.asarray(view, dtype=np.float32), view_share=float(share))

    def with_shares(self, shares: dict[str, float]) -> WindowSet:
        """Sample ``shares[name]`` of each batch from that source (uniformly within it); the
        sources not named share the rest in proportion to their window counts. Small data sets
        of motion the others lack (CMU's sports) would otherwise be a percent of every batch."""
        if self.source is None:  # a set made without sources (windows_from_clips always gives them)
            raise ValueError("data set shares need each window's source, which these windows lack")
        unknown = set(shares) - set(self.source_names)
        if unknown:
            raise ValueError(f"no data set named {', '.join(sorted(unknown))} among {', '.join(self.source_names)}")
        if sum(shares.values()) > 1 or min(shares.values(), default=0) < 0:
            raise ValueError("data set shares must be >= 0 and sum to at most 1")
        counts = np.bincount(self.source, minlength=len(self.source_names)).astype(float)
        named = np.array([n in shares for n in self.source_names])
        rest = 1.0 - sum(shares.values())
        share = np.where(
            named, [shares.get(n, 0.0) for n in self.source_names], rest * counts / max(counts[~named].sum(), 1.0)
        )
        per_window = share[self.source] / np.maximum(counts[self.source], 1.0)
        cumulative = np.cumsum(per_window)
        return replace(self, cumulative=cumulative / cumulative[-1])

    def source_shares(self) -> dict[str, float]:
        """The expected share of each source in a batch."""
        p = (
            np.diff(self.cumulative, prepend=0.0)
            if self.cumulative is not None
            else np.full(len(self.starts), 1 / len(self.starts))
        )
        return {n: float(p[self.source == i].sum()) for i, n in enumerate(self.source_names)}

    def sample(
        self, batch: int, rng: np.random.Generator, mirror: bool = True, speed: tuple[float, float] = (1.0, 1.0)
    ) -> np.ndarray:
        """``batch`` windows drawn by the shares, half mirrored with ``mirror``; with ``speed`` (lo, hi)
        each played at a rate drawn log-uniformly from it (:meth:`gather_at_speed`)."""
        if self.cumulative is None:
            pick = rng.integers(len(self.starts), size=batch)
        else:
            pick = np.minimum(np.searchsorted(self.cumulative, rng.random(batch), side="right"), len(self.starts) - 1)
        if self.view is not None and tuple(speed) != (1.0, 1.0):
            raise ValueError("windows at another speed are not drawn from a view")
        if tuple(speed) == (1.0, 1.0):
            x = self.gather(self.starts[pick])
        else:
            rate = np.exp(rng.uniform(np.log(speed[0]), np.log(speed[1]), batch))
            x = self.gather_at_speed(pick, rate)
        if self.view is not None and self.view_share > 0:
            seen = rng.random(batch) < self.view_share
            x[seen] = self.view[self.starts[pick[seen]][:, None] + np.arange(self.window)]
        if mirror:
            flip = rng.random(batch) < 0.5
            x[flip] = self.reflection(x[flip])
        return x

    def gather_at_speed(self, pick: np.ndarray, rate: np.ndarray) -> np.ndarray:
        """(B, window, 75) SMPL windows at ``starts[pick]`` played ``rate`` times as fast (a rate a
        clip's end leaves no room for is lowered to what fits): frame k is the clip at start + k rate,
        rotations slerped per joint and the translation linear between the two frames around it."""
        if self.clip_last is None or self.motion.shape[1] != 75:
            raise ValueError("playing windows at another speed needs SMPL windows (72 axis-angle + 3) with clip ends")
        starts = self.starts[pick]
        room = (self.clip_last[pick] - starts) / (self.window - 1)
        rate = np.minimum(rate, room)
        at = starts[:, None] + rate[:, None] * np.arange(self.window)
        i0 = np.minimum(np.floor(at).astype(np.int64), self.clip_last[pick][:, None])
        i1 = np.minimum(i0 + 1, self.clip_last[pick][:, None])
        w = (at - i0)[..., None]
        a, b = self.motion[i0].astype(np.float64), self.motion[i1].astype(np.float64)
        pose = slerp_aa(a[..., :72].reshape(*a.shape[:2], 24, 3), b[..., :72].reshape(*b.shape[:2], 24, 3), w)
        trans = a[..., 72:] + (b[..., 72:] - a[..., 72:]) * w
        return np.concatenate([pose.reshape(*a.shape[:2], 72), trans], axis=-1).astype(np.float32)


def windows_from_clips(
    clips: list[tuple[str, np.ndarray]],
    window: int,
    stride: int = 1,
    clip_source: list[int] | None = None,
    source_names: tuple[str, ...] = (),
) -> WindowSet:
    """Clips (name, (F, P) motion) back to back; a window never crosses a clip boundary.
    ``clip_source`` gives each clip's index into ``source_names`` (all 0 if None)."""
    motions, starts, names, source, last, offset = [], [], [], [], [], 0
    for k, (name, motion) in enumerate(clips):
        n = len(motion)
        if n >= window:
            starts.append(offset + np.arange(0, n - window + 1, stride))
            source.append(np.full(len(starts[-1]), clip_source[k] if clip_source else 0))
            last.append(np.full(len(starts[-1]), offset + n - 1))
            names.append(name)
        motions.append(motion)
        offset += n
    if not motions:
        raise ValueError("no clips to make windows from")
    cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0, int)  # noqa: E731
    return WindowSet(
        np.concatenate(motions).astype(np.float32),
        cat(starts),
        window,
        names,
        cat(source),
        source_names or ("all",),
        clip_last=cat(last),
    )


def load_windows(cache_files: list[Path], window: int, stride: int = 1) -> WindowSet:
    """Windows of (F, 75) SMPL motion from cached splits; each file is one source, named by
    its data set (``<set>_<split>.npz``)."""
    clips, clip_source = [], []
    for i, path in enumerate(cache_files):
        split = read_cache(path)
        for (pose, trans), name in zip(split.clips(), split.clip_name):
            clips.append((str(name), np.concatenate([pose, trans], axis=1)))
            clip_source.append(i)
    names = tuple(Path(p).name.split(".")[0].rsplit("_", 1)[0] for p in cache_files)
    return windows_from_clips(clips, window, stride, clip_source, names)


H36M_TRAIN_SUBJECTS = ("S1", "S6", "S7", "S8", "S9")


def h36m_windows(h36m_dir: Path, window: int, subjects: tuple[str, ...] = H36M_TRAIN_SUBJECTS) -> WindowSet:
    """Windows of Human3.6M's raw 99 exp-map values at 25 fps; both halves of the 50 fps frames
    (even and odd) are used, doubling the data without changing the motion."""
    clips = []
    for subject in subjects:
        for path in sorted((Path(h36m_dir) / subject).glob("*.txt*")):
            raw = read_h36m_expmap_array(path)
            clips += [(f"{subject}/{path.name}@{k}", raw[k::2]) for k in (0, 1)]
    if not clips:
        raise InputError(h36m_dir, f"holds none of the subject folders {', '.join(subjects)} with exp-map files")
    return replace(windows_from_clips(clips, window), reflection=H36M_MIRROR)
