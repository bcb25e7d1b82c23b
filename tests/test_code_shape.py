"""The layout's rules, checked: files and functions stay short, and the run path imports one way."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "vidforecast"
MAX_FILE_LINES = 400
MAX_FUNCTION_LINES = 60
# What `run` must never load: training, evaluation and the demo-sample generator are for other commands.
NOT_ON_RUN_PATH = ("vidforecast.training", "vidforecast.evaluation", "vidforecast.synthetic")


def _sources() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_no_module_over_the_line_limit():
    long = {
        str(p.relative_to(PACKAGE)): n for p in _sources() if (n := len(p.read_text().splitlines())) > MAX_FILE_LINES
    }
    assert long == {}


def test_no_function_over_the_line_limit():
    long = []
    for path in _sources():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name} ({n} lines)")
    assert long == []


def _modules_loaded_by_run(tmp_path: Path, sample_video: Path, args: list[str]) -> list[str]:
    """Run ``vidforecast run`` in a fresh interpreter and list the vidforecast modules it imported."""
    script = (
        "import sys, json\n"
        "from vidforecast.cli.app import app\n"
        "try:\n"
        f"    app({args!r})\n"
        "except SystemExit as e:\n"
        "    code = e.code\n"
        "else:\n"
        "    code = 0\n"
        "print(json.dumps({'code': code, 'modules': sorted(m for m in sys.modules if m.startswith('vidforecast'))}))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, cwd=tmp_path)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["code"] in (0, None), out.stderr
    return result["modules"]


def test_run_imports_no_training_evaluation_or_synthetic(tmp_path):
    sample = PACKAGE.parent / "samples" / "walk_turn.mp4"
    args = ["run", str(sample), "--no-video", "--json", str(tmp_path / "f.json"), "--quiet"]
    modules = _modules_loaded_by_run(tmp_path, sample, args)
    assert "vidforecast.run.pipeline" in modules and "vidforecast.forecast.predict" in modules  # it did run
    assert [m for m in modules if m.startswith(NOT_ON_RUN_PATH)] == []
    assert (tmp_path / "f.json").stat().st_size > 0
