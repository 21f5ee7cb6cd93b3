"""The modules of each package import one another as a tree: no circle, counting imports inside functions too
(a lazy import hides a circle from Python, not from a reader)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"cleanrl_marl": ROOT / "cleanrl_marl", "tank": ROOT / "tank" / "tank"}


def imported_modules(path: Path, package: str, modules: set[str]) -> set[str]:
    """The package's own top-level modules that ``path`` imports, anywhere in the file."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name.split(".") for alias in node.names]
            found.update(parts[1] for parts in names if parts[0] == package and len(parts) > 1)
        elif isinstance(node, ast.ImportFrom):
            parts = (node.module or "").split(".") if node.module else []
            if node.level:  # from .x import y / from . import x
                found.update([parts[0]] if parts else [alias.name for alias in node.names])
            elif parts[:1] == [package]:
                found.update([parts[1]] if len(parts) > 1 else [alias.name for alias in node.names])
    return (found & modules) - {path.stem}


def import_graph(package: str) -> dict[str, set[str]]:
    paths = {path.stem: path for path in PACKAGES[package].glob("*.py")}
    return {name: imported_modules(path, package, set(paths)) for name, path in paths.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle of ``graph`` as a path that ends where it starts, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for child in sorted(graph[node]):
            if state.get(child) == 1:
                return path[path.index(child):] + [child]
            if child not in state and (cycle := visit(child)):
                return cycle
        state[node] = 2
        path.pop()
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_the_cycle_finder_finds_a_planted_circle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_the_graph_sees_lazy_and_relative_imports():
    graph = import_graph("tank")
    assert "game" in graph["observation"] and "scenario" in graph["views"]  # relative imports
    assert "opponents" in import_graph("cleanrl_marl")["envs"]  # imported inside a function


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_no_import_circle(package):
    assert find_cycle(import_graph(package)) is None
