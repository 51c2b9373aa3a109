"""The layers point one way: the simulator imports nothing of learning or of the command line,
learning imports nothing of the command line, and only the command line parses arguments."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def imported_modules(package: str) -> dict[str, set[str]]:
    """Every module each file of ``package`` imports, at module level or inside functions."""
    found: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
        found[str(path.relative_to(ROOT))] = names
    return found


def offenders(package: str, forbidden: tuple[str, ...]) -> dict[str, list[str]]:
    return {
        path: sorted(n for n in names if n.split(".")[0] in forbidden)
        for path, names in imported_modules(package).items()
        if any(n.split(".")[0] in forbidden for n in names)
    }


def test_the_simulator_imports_nothing_from_learning_or_the_command_line():
    assert offenders("shepherd_phys", ("agents", "shepherd_cli", "torch", "argparse")) == {}


def test_learning_imports_nothing_from_the_command_line_and_parses_no_arguments():
    assert offenders("agents", ("shepherd_cli", "argparse")) == {}


def test_the_check_itself_sees_imports_inside_functions(tmp_path, monkeypatch):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "m.py").write_text("def f():\n    from agents.x import y\n    import argparse\n", encoding="utf-8")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert offenders("pkg", ("agents", "argparse")) == {"pkg/m.py": ["agents.x", "argparse"]}


@pytest.mark.parametrize("command", [["simulate", "--episodes", "1", "--max-steps", "5"]])
def test_simulator_commands_do_not_import_torch(command):
    code = (
        f"import sys; from shepherd_cli.main import main; main({command!r}); "
        "sys.exit(1 if 'torch' in sys.modules or 'agents' in sys.modules else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, cwd=ROOT).returncode == 0


def _module_graph(package: str) -> dict[str, set[str]]:
    """Each module of ``package`` and the modules of ``package`` it imports (inside functions too)."""
    modules = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph = {}
    for name, path in modules.items():
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            deps.update(t for t in targets if t in modules and t != name)
        graph[name] = deps
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every import circle of ``graph`` as a path that comes back to its start (depth-first search)."""
    cycles, state = [], {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = "open"
        for dep in sorted(graph[node]):
            if state.get(dep) == "open":
                cycles.append(path[path.index(dep) :] + [dep])
            elif dep not in state:
                visit(dep, [*path, dep])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return cycles


@pytest.mark.parametrize("package", ["agents", "shepherd_phys"])
def test_no_import_circles(package):
    assert import_cycles(_module_graph(package)) == []


def test_the_circle_check_finds_a_circle_through_imports_inside_functions(tmp_path, monkeypatch):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "a.py").write_text("from pkg.b import f\n", encoding="utf-8")
    (package / "b.py").write_text("def f():\n    from pkg import c\n", encoding="utf-8")
    (package / "c.py").write_text("import pkg.a\n", encoding="utf-8")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert import_cycles(_module_graph("pkg")) == [["pkg.a", "pkg.b", "pkg.c", "pkg.a"]]


TRAINERS = {
    "agents.bc": {"train_bc", "save_bc"},
    "agents.irl.al_irl": {"train_al_irl", "ALIRL"},
    "agents.rl.ddpg": {"DDPG"},
}
"""What trains a policy; outside the algorithms themselves only ``agents.registry`` may import it."""


@pytest.mark.parametrize("folder", ["agents/evaluation", "agents/sweeps", "shepherd_cli", "benchmarks"])
def test_reproduce_sweep_cli_and_benchmarks_train_through_the_registry(folder):
    offending = {}
    for path in sorted((ROOT / folder).rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        typing_only = {
            id(inner)
            for node in ast.walk(tree)
            if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"
            for inner in ast.walk(node)
        }
        for node in ast.walk(tree):
            if id(node) in typing_only:  # annotations only: nothing runs
                continue
            if isinstance(node, ast.ImportFrom) and node.module in TRAINERS:
                names = {a.name for a in node.names} & TRAINERS[node.module]
                if names:
                    offending[str(path.relative_to(ROOT))] = sorted(names)
    assert offending == {}
