"""The package's layers, checked from its source (docs/architecture.md describes them).

Imports point one way, base <- model <- kinematics <- ik <- experiment <- viewer <- cli, with no
cycle (kinematics may use the model layer's frame lookup; ik may use kinematics, never the
reverse); the
concepts the architecture gives one owner are defined once.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

from paths import REPO

SRC = REPO / "src" / "qpik"

LAYERS = {
    "base": 0,
    "model": 1,
    "kinematics": 2,
    "ik": 3,
    "walk": 3,
    "experiment": 4,
    "viewer": 5,
    "cli": 6,
    "facade": 7,
}
"""Rank of each layer: a module may import only from layers of lower or equal rank."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _layer(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in ("__main__",):
        return "facade"
    top = parts[1]
    if top in ("model", "kinematics", "ik", "walk", "experiment", "viewer", "cli"):
        return top
    return "base"  # _errors, _status, _gl: imported by every layer


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in SRC.rglob("*.py")}


def _imports(module: str, path: Path) -> Iterator[tuple[str, int]]:
    """qpik modules imported by ``module`` (anywhere in the file), with line numbers."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    known = _modules()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("qpik"):
                    yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("qpik"):
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                yield (sub if sub in known else target), node.lineno


def _graph() -> dict[str, set[str]]:
    return {m: {t for t, _ in _imports(m, p) if t != m} for m, p in _modules().items()}


def test_layers_are_folders() -> None:
    for layer in ("model", "kinematics", "ik", "experiment"):
        assert (SRC / layer / "__init__.py").is_file(), layer
    assert (SRC / "cli.py").is_file()


def test_no_module_imports_from_a_layer_above_its_own() -> None:
    bad = []
    for module, path in _modules().items():
        mine = LAYERS[_layer(module)]
        for target, line in _imports(module, path):
            if LAYERS[_layer(target)] > mine:
                bad.append(f"{path.relative_to(REPO)}:{line} ({_layer(module)}) imports {target}")
    assert not bad, "\n".join(bad)


def test_no_import_cycle() -> None:
    graph = _graph()
    # Package __init__ files re-export their children: an edge child -> package is a cycle.
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                cycles.append([*stack[stack.index(t) :], t])
            elif t in graph and not state.get(t):
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if not state.get(m):
            visit(m)
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def _string_collections(path: Path) -> Iterator[tuple[int, set[str]]]:
    """Every tuple/list/set/dict-keys literal of strings in a file, as a set."""
    for node in ast.walk(ast.parse(path.read_text())):
        elts = None
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            elts = node.elts
        elif isinstance(node, ast.Dict):
            elts = [k for k in node.keys if k is not None]
        if elts:
            strs = {
                e.value for e in elts if isinstance(e, ast.Constant) and isinstance(e.value, str)
            }
            if strs:
                yield node.lineno, strs


@pytest.mark.parametrize(
    ("concept", "names", "owner"),
    [
        ("backend names", {"daqp", "osqp", "proxqp", "quadprog"}, "ik/backends"),
        ("frame kinds", {"body", "geom", "site"}, "model/frames.py"),
    ],
)
def test_one_definition(concept: str, names: set[str], owner: str) -> None:
    """No list of these names outside their owner (one name alone, as a default, is fine)."""
    bad = []
    for path in SRC.rglob("*.py"):
        if str(path.relative_to(SRC)).startswith(owner):
            continue
        for line, strs in _string_collections(path):
            if len(strs & names) >= 2:
                bad.append(f"{path.relative_to(REPO)}:{line}: {sorted(strs & names)}")
    assert not bad, f"{concept} listed outside {owner}:\n" + "\n".join(bad)
