"""The layout's rules, checked: stages in folders, imports one way (no cycles, lazy imports included;
no private name used outside its module), functions short, and the run path imports one way."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vidforecast"
MAX_FUNCTION_LINES = 60
ROOT_MODULES = {"__init__", "__main__"}  # everything else lives in a stage's folder
# What `run` must never load: training, evaluation and the demo-sample generator are for other commands.
NOT_ON_RUN_PATH = ("vidforecast.training", "vidforecast.evaluation", "vidforecast.synthetic")


def _sources() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, modules: set[str]) -> list[tuple[str, str | None]]:
    """(module, name) for every import in ``path``, at the top or inside a function: ``name`` is what a
    ``from`` import takes from a module (None where it takes a module, or for a plain import)."""
    here = _module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(a.name, None) for a in node.names if a.name.startswith("vidforecast")]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            if not base.startswith("vidforecast"):
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                found.append((sub, None) if sub in modules else (base, a.name))
    return found


def _import_graph() -> dict[str, set[str]]:
    sources = {_module_name(p): p for p in _sources()}
    graph: dict[str, set[str]] = {m: set() for m in sources}
    for module, path in sources.items():
        for target, _ in _imports(path, set(sources)):
            if target in sources and target != module:
                graph[module].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_package_root_holds_no_stage():
    assert {p.stem for p in PACKAGE.glob("*.py")} == ROOT_MODULES


def test_no_import_cycle():
    assert _cycles(_import_graph()) == []


def test_the_cycle_check_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_private_name_is_imported_from_another_module():
    sources = {_module_name(p): p for p in _sources()}
    used = [
        f"{module} <- {target}.{name}"
        for module, path in sources.items()
        for target, name in _imports(path, set(sources))
        if name is not None and name.startswith("_") and not name.startswith("__") and target != module
    ]
    assert used == []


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


@pytest.mark.slow
def test_run_imports_no_training_evaluation_or_synthetic(tmp_path):
    sample = PACKAGE.parent / "samples" / "walk_turn.mp4"
    args = ["run", str(sample), "--no-video", "--json", str(tmp_path / "f.json"), "--quiet"]
    modules = _modules_loaded_by_run(tmp_path, sample, args)
    assert "vidforecast.run.pipeline" in modules and "vidforecast.forecast.predict" in modules  # it did run
    assert [m for m in modules if m.startswith(NOT_ON_RUN_PATH)] == []
    assert (tmp_path / "f.json").stat().st_size > 0


def test_the_tests_mirror_the_packages_folders():
    """Each test folder is a stage of the package (helpers/ holds what tests share); only the tests of
    the package as a whole sit at the top."""
    tests = Path(__file__).resolve().parent
    folders = {p.name for p in tests.iterdir() if p.is_dir() and not p.name.startswith((".", "__"))}
    stages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert folders - {"helpers"} <= stages, folders - {"helpers"} - stages
    assert {p.stem for p in tests.glob("test_*.py")} <= {
        "test_code_shape",
        "test_docs_code",
        "test_packaging",
        "test_results_doc",
    }
