"""The package's layers, checked from its source (docs/architecture.md describes them).

Imports point one way, base <- model <- kinematics <- ik <- experiment <- viewer <- cli, with no
cycle (kinematics may use the model layer's frame lookup; ik may use kinematics, never the
reverse); the
concepts the architecture gives one owner are defined once.
"""

from __future__ import annotations

import ast
import re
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
    "retarget": 4,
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
    if top in ("model", "kinematics", "ik", "walk", "experiment", "retarget", "viewer", "cli"):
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


# -- sizes, one-way imports inside ik/, knowledge defined once (issue 20, round two) ------

MAX_MODULE_LINES = 700
"""No Python module or C++ file longer: past it a file holds more than one concept."""
MAX_CLASS_LINES = 500
"""No class longer (the controller included): its stages live in their own modules."""

IK_RANKS = {"inputs": 0, "problem": 1, "qp": 2, "backends": 2, "control": 3, "solve": 4}
"""Inside ``ik/``: the one conversion module, the problem's vocabulary, the QP layer and the
backends (independent of each other), the tick, the one-shot solvers. A sub-package may
import only from ranks at or below its own (the same rank: only itself)."""

ONE_DEFINITION = (
    "QUAT_MIN_NORM",
    "MIN_PERIOD",
    "MAX_PERIOD",
    "SINGULARITY_DAMPING",
    "DEFAULT_STUCK_TOLERANCE",
    "DEFAULT_POSITION_TOLERANCE",
    "DEFAULT_ORIENTATION_TOLERANCE",
    "CACHE_SIZE",
)
"""Constants that have one owner: assigned at module level in exactly one module."""


def _sources() -> list[Path]:
    py = sorted(SRC.rglob("*.py"))
    cpp = sorted(
        p for ext in ("*.cpp", "*.hpp", "*.h") for p in (REPO / "src" / "native").glob(ext)
    )
    return py + cpp


def test_no_module_over_the_line_limit() -> None:
    long = [
        f"{p.relative_to(REPO)}: {n} lines"
        for p in _sources()
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
    ]
    assert not long, f"files over {MAX_MODULE_LINES} lines:\n" + "\n".join(long)


def test_no_class_over_the_line_limit() -> None:
    long = []
    for path in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > MAX_CLASS_LINES:
                    long.append(f"{path.relative_to(REPO)}:{node.lineno} {node.name}: {n} lines")
    assert not long, f"classes over {MAX_CLASS_LINES} lines:\n" + "\n".join(long)


def test_ik_is_sub_packages_by_concept() -> None:
    ik = SRC / "ik"
    plain = sorted(p.name for p in ik.glob("*.py"))
    assert len(plain) <= 4, f"plain modules directly in ik/: {plain} (at most four)"
    packages = sorted(p.name for p in ik.iterdir() if (p / "__init__.py").is_file())
    assert set(packages) <= set(IK_RANKS), f"ik sub-packages without a rank: {packages}"


def _ik_part(module: str) -> str | None:
    parts = module.split(".")
    if len(parts) < 3 or parts[1] != "ik":
        return None
    return parts[2]


def test_ik_sub_packages_import_one_way() -> None:
    bad = []
    for module, path in _modules().items():
        mine = _ik_part(module)
        if mine is None or mine not in IK_RANKS:
            continue
        for target, line in _imports(module, path):
            theirs = _ik_part(target)
            if theirs is None or theirs == mine or theirs not in IK_RANKS:
                continue
            if IK_RANKS[theirs] >= IK_RANKS[mine]:
                bad.append(f"{path.relative_to(REPO)}:{line} (ik/{mine}) imports {target}")
    assert not bad, "\n".join(bad)


def test_constants_defined_once() -> None:
    owners: dict[str, list[str]] = {name: [] for name in ONE_DEFINITION}
    for path in SRC.rglob("*.py"):
        for node in ast.parse(path.read_text()).body:
            targets: list[ast.expr] = []
            if isinstance(node, ast.Assign):
                targets = list(node.targets)
            elif isinstance(node, ast.AnnAssign):
                targets = [node.target]
            for t in targets:
                if isinstance(t, ast.Name) and t.id.lstrip("_") in owners:
                    owners[t.id.lstrip("_")].append(f"{path.relative_to(REPO)}:{node.lineno}")
    twice = {k: v for k, v in owners.items() if len(v) > 1}
    missing = [k for k, v in owners.items() if not v]
    assert not twice, f"defined more than once: {twice}"
    assert not missing, f"no longer defined (update ONE_DEFINITION): {missing}"


def test_no_folder_named_spec() -> None:
    """Tools that follow RSpec/Jasmine conventions read a folder named ``spec`` as tests."""
    found = [p for p in REPO.joinpath("src").rglob("*") if p.is_dir() and p.name == "spec"]
    assert not found, found


def test_one_native_dot_and_finiteness_helper() -> None:
    """The C++ dot product and finiteness test live in one header (two dots that rounded
    differently gave two answers to one question); an overload there forwards to it."""
    native = REPO / "src" / "native"
    for what, pattern in (
        ("dot", r"^\s*(?:inline\s+|static\s+)*double\s+dot\s*\("),
        ("finiteness helper", r"^\s*(?:inline\s+|static\s+)*bool\s+\w*finite\w*\s*\("),
    ):
        rx = re.compile(pattern, re.MULTILINE)
        files = sorted({p.name for p in native.glob("*.[ch]pp") if rx.search(p.read_text())})
        assert files == ["numeric.hpp"], f"native {what} defined in {files}"
