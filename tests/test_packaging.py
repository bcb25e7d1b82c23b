"""The package list in pyproject matches the folders, and a wheel carries the weights."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_declared_packages_are_the_folders():
    declared = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "vidforecast").rglob("__init__.py")} | {
        "vidforecast.weights_data"
    }
    assert declared == found


@pytest.mark.slow
def test_wheel_installs_with_its_weights(tmp_path):
    """A non-editable install into a fresh venv (reusing this one's packages) finds the shipped weights."""
    # build from a copy: an in-tree build would leave build/ and egg-info behind in the checkout
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "build", "out", "runs", "*.egg-info"))
    wheel_dir = tmp_path / "wheel"
    pip_wheel = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheel_dir)]
    subprocess.run([*pip_wheel, str(src)], check=True)
    (wheel,) = wheel_dir.glob("vidforecast-*.whl")
    env_dir = tmp_path / "venv"
    venv.create(env_dir, system_site_packages=False, with_pip=True)
    py = env_dir / "bin" / "python"
    site = next(Path(p) for p in sys.path if p.endswith("site-packages"))
    # this venv's dependencies, without its editable vidforecast
    (next((env_dir / "lib").glob("python*")) / "site-packages" / "deps.pth").write_text(str(site) + "\n")
    subprocess.run([str(py), "-m", "pip", "install", "--no-deps", "-q", str(wheel)], check=True)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [
            str(py),
            "-c",
            "import vidforecast.forecast.weights as w; print(w.DEFAULT_WEIGHTS); print(w.DEFAULT_WEIGHTS.exists())",
        ],
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
        env=env,
    )
    path, exists = out.stdout.split()
    assert exists == "True" and str(env_dir) in path
    info = subprocess.run(
        [str(env_dir / "bin" / "vidforecast"), "info"], capture_output=True, text=True, cwd=tmp_path, env=env
    )
    assert info.returncode == 0, info.stderr
    assert "2chtr_smpl_trans.safetensors" in info.stdout
