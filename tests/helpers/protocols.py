"""Shared by the tests (protocols): generated inputs and what reads them back."""

from __future__ import annotations

import lzma
from pathlib import Path

import numpy as np
import pytest

from vidforecast.forecast.model import ModelConfig


def smooth_expmaps(n_frames: int, seed: int, n_windows: int | None = None) -> np.ndarray:
    """(F, 99) smooth random exp-map motion in the H3.6M layout (some joints held at zero)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / 50.0
    freq = rng.uniform(0.2, 1.5, size=99)
    phase = rng.uniform(0, 2 * np.pi, size=99)
    amp = rng.uniform(0.05, 0.8, size=99)
    x = amp * np.sin(2 * np.pi * freq * t[:, None] + phase) + rng.uniform(-0.5, 0.5, size=99)
    x[:, :3] = 10 * np.sin(t)[:, None] + rng.normal(0, 1, size=(n_frames, 3))  # root increments (mm)
    x[:, 3:6] *= 0.05
    x[:, 3 * 11 : 3 * 11 + 3] = 0.0  # constant joints, as in the release (left out by the std test)
    x[:, 3 * 25 : 3 * 25 + 3] = 0.3
    return x


def write_expmap_file(path: Path, frames: np.ndarray) -> None:
    text = "\n".join(",".join(f"{v:.6f}" for v in row) for row in frames) + "\n"
    if path.suffix == ".xz":
        path.write_bytes(lzma.compress(text.encode()))
    else:
        path.write_text(text)


def make_tiny_subject(root: Path) -> Path:
    """A subject folder S99: 3 complete actions (.txt, .txt.xz and mixed), one without its _2, one too short."""
    subject = root / "S99"
    subject.mkdir()
    files = {
        "walking": (".txt", ".txt"),
        "eating": (".txt.xz", ".txt.xz"),
        "smoking": (".txt", ".txt.xz"),
    }
    for i, (action, exts) in enumerate(files.items()):
        for sub, ext in zip((1, 2), exts):
            write_expmap_file(subject / f"{action}_{sub}{ext}", smooth_expmaps(400 + 20 * sub, seed=10 * i + sub))
    write_expmap_file(subject / "discussion_1.txt", smooth_expmaps(400, seed=99))  # its _2 is missing
    write_expmap_file(subject / "greeting_1.txt.xz", smooth_expmaps(300, seed=98))  # too short even if paired
    write_expmap_file(subject / "greeting_2.txt.xz", smooth_expmaps(300, seed=97))
    return subject


TINY_99 = ModelConfig(n_params=99, d_model=16, n_heads=2, n_layers=1, d_ff=16)


@pytest.fixture
def tiny_subject(tmp_path: Path) -> Path:
    return make_tiny_subject(tmp_path)
