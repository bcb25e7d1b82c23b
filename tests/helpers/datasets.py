"""Shared by the tests (datasets): h36m_file."""

from __future__ import annotations

import numpy as np


def h36m_file(path, n_frames=120, seed=0):
    """A Human3.6M-format exp-map text file of smooth random motion (50 fps)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)[:, None] / 50.0
    values = 0.2 * np.sin(2 * np.pi * rng.uniform(0.2, 1.0, 99) * t + rng.uniform(0, 6, 99))
    values[:, :3] = [10.0, 0.0, 0.0]  # 10 mm a frame forward
    values[:, 3:6] *= 0.01
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(",".join(f"{v:.6f}" for v in row) for row in values) + "\n")
