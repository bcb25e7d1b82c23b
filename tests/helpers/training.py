"""Shared by the tests (training): generated inputs and what reads them back."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vidforecast.core.motion import SmplMotion
from vidforecast.datasets.convert import ClipResult, write_cache
from vidforecast.training.data import WindowSet


def generated_windows(n_frames=3000, seed=0) -> WindowSet:
    """Smooth periodic 'motion' with a drifting translation: learnable, not constant."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)[:, None] / 25.0
    motion = 0.3 * np.sin(2 * np.pi * rng.uniform(0.3, 1.2, 75) * t + rng.uniform(0, 6, 75))
    motion[:, 72:] = np.cumsum(0.03 * np.cos(0.2 * t + rng.uniform(0, 6, 3)), axis=0)
    return WindowSet(motion.astype(np.float32), np.arange(n_frames - 35), 35, ["generated"])


def smpl_clip(name: str, n_frames: int, seed: int) -> ClipResult:
    """A smooth random SMPL motion at 25 fps: small joint angles and a walk along z."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)[:, None] / 25.0
    pose = 0.2 * np.sin(2 * np.pi * rng.uniform(0.3, 1.2, 72) * t + rng.uniform(0, 6, 72))
    trans = np.concatenate([0.1 * np.sin(t), 0.9 + 0.0 * t, 1.2 * t], axis=1)
    motion = SmplMotion(pose.astype(np.float32), trans.astype(np.float32), 25.0, name)
    return ClipResult(name, "train", motion, np.zeros(0), 0.0)


def tiny_cache(folder: Path) -> Path:
    """``h36m_train.npz`` and ``cmu_expmap_train.npz``, two clips each, as ``data build`` writes them."""
    for k, name in enumerate(("h36m", "cmu_expmap")):
        write_cache(name, [smpl_clip(f"{name}/a", 60, 2 * k), smpl_clip(f"{name}/b", 50, 2 * k + 1)], folder)
    return folder


def tiny_train_args(tmp_path: Path, config: str = "tiny") -> tuple[list[str], Path]:
    """`vidforecast train` arguments for 2 steps of batch 4 on a :func:`tiny_cache` in ``tmp_path``, and
    the weights file they write."""
    cache = tiny_cache(tmp_path / "cache")
    out = tmp_path / "w.safetensors"
    args = ["train", "--config", config, "--steps", "2", "--batch", "4", "--quiet", "--out", str(out)]
    args += ["--checkpoint", str(tmp_path / "c.pt"), "--cache-dir", str(cache), "--datasets", "h36m"]
    return args, out


def h36m_folder(folder: Path) -> Path:
    """``S1/walking_1.txt``: 100 frames (50 fps) of Human3.6M's 99 comma-separated exp-map values."""
    rng = np.random.default_rng(5)
    t = np.arange(100)[:, None] / 50.0
    values = 0.2 * np.sin(2 * np.pi * rng.uniform(0.2, 1.0, 99) * t + rng.uniform(0, 6, 99))
    values[:, :3] = [10.0, 0.0, 0.0]  # 10 mm a frame forward
    (folder / "S1").mkdir(parents=True)
    (folder / "S1" / "walking_1.txt").write_text("\n".join(",".join(f"{v:.6f}" for v in r) for r in values) + "\n")
    return folder
