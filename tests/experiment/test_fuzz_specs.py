"""Fuzzers of the spec reader and the ``qpik`` command line (issue 19).

Hypothesis mutates the shipped specs -- value types, magnitudes, structure, raw bytes --
and the command-line arguments, and runs each mutant through ``qpik validate`` (and a
sample through a bounded ``qpik run --duration 0.05``) in-process, asserting the contract
of ``docs/reliability.md``:

- the exit code is 0, 1 or 2 (never an exception escaping ``main``: no traceback);
- a failure is one line of at most ``LINE_LIMIT`` characters naming the file;
- no case takes longer than its time budget (no hang; enforced with a timer signal);
- a run's recorded series and ``metrics.json`` hold no NaN or infinity.

The default run tries a few hundred inputs (about 40 s); the ``fuzz`` marker, deselected
by default, tries thousands::

    PYTHONPATH=src python -m pytest -q -p no:cacheprovider -s tests/experiment/test_fuzz_specs.py
    PYTHONPATH=src python -m pytest -q -p no:cacheprovider -s -m fuzz \
        tests/experiment/test_fuzz_specs.py

Both print the inputs tried per category and the outcomes by exit code (``-s`` shows them).
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import tempfile
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomllib
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzz_contract import qpik_exit
from qpik.experiment.specfile import shipped_specs

"""Longest stderr line [characters] (``qpik._errors.MESSAGE_LIMIT``)."""

BUDGET = {"validate": 20.0, "run": 90.0}
"""Time budget of one case [s] (validate takes about 0.05 s, a 0.05 s run about 3 s)."""

SPECS = {name: path.read_text() for name, path in shipped_specs().items()}
RUN_SPECS = ("planar_2link_reach", "planar_3link_redundancy", "panda_circle")

# (category, exit code) -> count, printed at the end of the module.
TALLY: Counter[tuple[str, int]] = Counter()

# Default run: a few hundred inputs; -m fuzz: thousands.
EXAMPLES = {
    "types": (100, 2000),
    "magnitudes": (100, 2000),
    "structure": (80, 1500),
    "bytes": (100, 2000),
    "cli": (40, 600),
    "run": (4, 60),
}

_LEVELS = [
    pytest.param(0, id="default"),
    pytest.param(1, id="thousands", marks=pytest.mark.fuzz),
]


# ----------------------------------------------------------------------- the contract


def qpik_main(category: str, argv: list[str], *, names: str | None = None) -> tuple[int, str]:
    """Run ``qpik argv`` in-process under the time budget; check the contract; tally."""
    verb = argv[0] if argv and argv[0] in BUDGET else "validate"
    code, text = qpik_exit(argv, budget=BUDGET[verb])
    lines = text.splitlines()
    if code == 2 and names is not None:
        assert names in lines[0], lines[0]
    if code == 1:  # after any warnings of the run (a rate the physics cannot keep...)
        assert lines, text
        assert lines[-1].startswith("qpik run: acceptance failed: "), text
    TALLY[(category, code)] += 1
    return code, text


@pytest.fixture(autouse=True)
def _elsewhere(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Run every case from a scratch directory: a fuzzed command line that names a
    relative run directory (``--out .``) must not write into the checkout."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="module", autouse=True)
def report(request: pytest.FixtureRequest) -> Iterator[None]:
    """Print the inputs tried per category and the outcomes by exit code."""
    from qpik.ik.qp import kernels

    kernels.warm_up()
    yield
    if not TALLY:
        return
    lines = ["", "spec/CLI fuzzers: inputs tried per category, outcomes by exit code"]
    for category in EXAMPLES:
        codes = {c: n for (cat, c), n in TALLY.items() if cat == category}
        if codes:
            shown = ", ".join(f"exit {c}: {n}" for c, n in sorted(codes.items()))
            lines.append(f"  {category:<11} {sum(codes.values()):>6} inputs  ({shown})")
    lines.append(f"  {'total':<11} {sum(TALLY.values()):>6} inputs, 0 crashes, 0 hangs")
    sys.stderr.write("\n".join(lines) + "\n")


def run_settings(category: str, level: int) -> Callable[[Any], Any]:
    return settings(
        max_examples=EXAMPLES[category][level],
        deadline=None,
        database=None,
        derandomize=level == 0,  # the default run's draws are fixed; the fuzz run's new
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


# ------------------------------------------------------------------------- TOML out


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string (lone surrogates make invalid TOML: fine)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return (
            "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
        )
    return json.dumps(str(v))


def to_toml(data: dict[str, Any]) -> str:
    """Every top-level key as ``key = <inline value>``: any nesting survives."""
    return "\n".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in data.items()) + "\n"


# --------------------------------------------------------------------- the mutations

Path_ = tuple[Any, ...]


def nodes(data: Any, path: Path_ = ()) -> Iterator[tuple[Path_, Any]]:
    """Every (path, value) below ``data`` (not the root)."""
    items = data.items() if isinstance(data, dict) else enumerate(data)
    for k, v in items:
        yield (*path, k), v
        if isinstance(v, (dict, list)):
            yield from nodes(v, (*path, k))


def parent_of(data: Any, path: Path_) -> Any:
    for k in path[:-1]:
        data = data[k]
    return data


def parsed(name: str) -> dict[str, Any]:
    return tomllib.loads(SPECS[name])


ODD_VALUES = st.one_of(
    st.text(max_size=12),
    st.booleans(),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.lists(st.one_of(st.integers(), st.floats(), st.text(max_size=4)), max_size=4),
    st.dictionaries(st.text(min_size=1, max_size=6), st.integers(), max_size=3),
    st.sampled_from(["x" * 100_000, "", " ", "..", "tcp", "posture", "kinematic", "daqp"]),
)

EXTREMES = st.one_of(
    st.sampled_from(
        [
            0,
            0.0,
            -0.0,
            -1,
            1e-300,
            -1e-300,
            5e-324,
            1e-7,
            1e300,
            -1e300,
            1.7976931348623157e308,
            math.nan,
            math.inf,
            -math.inf,
            10**4000,
            -(10**4000),
            2**63,
            2**31,
            86_400.0,
            86_400.5,
            1e5,
            1e7,
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
)


@st.composite
def type_mutants(draw: st.DrawFn) -> tuple[str, str]:
    name = draw(st.sampled_from(sorted(SPECS)))
    data = parsed(name)
    for _ in range(draw(st.integers(1, 3))):
        path, _old = draw(st.sampled_from(list(nodes(data))))
        parent_of(data, path)[path[-1]] = draw(ODD_VALUES)
    return name, to_toml(data)


@st.composite
def magnitude_mutants(draw: st.DrawFn) -> tuple[str, str]:
    name = draw(st.sampled_from(sorted(SPECS)))
    data = parsed(name)
    numbers = [
        (p, v) for p, v in nodes(data) if isinstance(v, (int, float)) and not isinstance(v, bool)
    ]
    for _ in range(draw(st.integers(1, 2))):
        path, old = draw(st.sampled_from(numbers))
        if draw(st.booleans()):
            new: Any = draw(EXTREMES)
        else:  # scale the real value by a power of ten, keep its type
            k = draw(st.integers(-320, 320))
            new = old * 10**k if isinstance(old, int) and k >= 0 else float(f"{old}e{k}")
        parent_of(data, path)[path[-1]] = new
    return name, to_toml(data)


@st.composite
def structure_mutants(draw: st.DrawFn) -> tuple[str, str]:
    name = draw(st.sampled_from(sorted(SPECS)))
    data = parsed(name)
    for _ in range(draw(st.integers(1, 3))):
        every = list(nodes(data))
        tables = [((), data)] + [(p, v) for p, v in every if isinstance(v, dict)]
        lists = [(p, v) for p, v in every if isinstance(v, list)]
        op = draw(st.sampled_from(["delete", "add", "duplicate", "empty", "wrap", "swap", "move"]))
        if op == "delete" and every:
            path, _ = draw(st.sampled_from(every))
            del parent_of(data, path)[path[-1]]
        elif op == "add":
            _, table = draw(st.sampled_from(tables))
            key = draw(st.one_of(st.text(min_size=1, max_size=10), st.sampled_from(["x" * 5000])))
            table[key] = draw(ODD_VALUES)
        elif op == "duplicate" and lists:
            _, items = draw(st.sampled_from(lists))
            if items:
                items.append(json.loads(json.dumps(draw(st.sampled_from(items)))))
        elif op == "empty":
            path, value = draw(st.sampled_from(tables[1:] + lists or [((), data)]))
            if path:
                parent_of(data, path)[path[-1]] = type(value)()
        elif op == "wrap" and every:
            path, value = draw(st.sampled_from(every))
            parent_of(data, path)[path[-1]] = [value] if draw(st.booleans()) else {"v": value}
        elif op in ("swap", "move") and len(every) >= 2:
            (p1, v1), (p2, v2) = draw(st.sampled_from(every)), draw(st.sampled_from(every))
            if p1[: len(p2)] != p2 and p2[: len(p1)] != p1:  # neither inside the other
                parent_of(data, p1)[p1[-1]] = json.loads(json.dumps(v2))
                if op == "swap":
                    parent_of(data, p2)[p2[-1]] = json.loads(json.dumps(v1))
    return name, to_toml(data)


@st.composite
def byte_mutants(draw: st.DrawFn) -> tuple[str, bytes]:
    name = draw(st.sampled_from(sorted(SPECS)))
    raw = bytearray(SPECS[name].encode())
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["insert", "delete", "replace", "truncate", "repeat"]))
        i = draw(st.integers(0, len(raw)))
        if op == "insert":
            raw[i:i] = draw(
                st.one_of(
                    st.binary(min_size=1, max_size=8),
                    st.sampled_from([b"[", b"]", b"{", b"=", b'"', b"\n", b"\x00", b"\xff"]),
                )
            )
        elif op == "delete":
            del raw[i : i + draw(st.integers(1, 16))]
        elif op == "replace" and i < len(raw):
            raw[i] = draw(st.integers(0, 255))
        elif op == "truncate":
            del raw[i:]
        elif op == "repeat":
            raw[i:i] = raw[i : i + draw(st.integers(1, 40))] * draw(st.integers(2, 50))
    return name, bytes(raw)


def validate_text(category: str, content: str | bytes) -> int:
    with tempfile.TemporaryDirectory(prefix="qf") as tmp:
        path = Path(tmp) / "m.toml"
        if isinstance(content, str):
            path.write_text(content, encoding="utf-8", errors="surrogatepass")
        else:
            path.write_bytes(content)
        code, _ = qpik_main(category, ["validate", str(path)], names=str(path))
    assert code in (0, 2)
    return code


# ------------------------------------------------------------------------- the tests


@pytest.mark.parametrize("level", _LEVELS)
def test_value_types(level: int) -> None:
    @run_settings("types", level)
    @given(type_mutants())
    def case(mutant: tuple[str, str]) -> None:
        validate_text("types", mutant[1])

    case()


@pytest.mark.parametrize("level", _LEVELS)
def test_magnitudes(level: int) -> None:
    @run_settings("magnitudes", level)
    @given(magnitude_mutants())
    def case(mutant: tuple[str, str]) -> None:
        validate_text("magnitudes", mutant[1])

    case()


@pytest.mark.parametrize("level", _LEVELS)
def test_structure(level: int) -> None:
    @run_settings("structure", level)
    @given(structure_mutants())
    def case(mutant: tuple[str, str]) -> None:
        validate_text("structure", mutant[1])

    case()


@pytest.mark.parametrize("level", _LEVELS)
def test_raw_bytes(level: int) -> None:
    @run_settings("bytes", level)
    @given(byte_mutants())
    def case(mutant: tuple[str, bytes]) -> None:
        validate_text("bytes", mutant[1])

    case()


ARG_TEXT = st.one_of(
    st.text(max_size=12),
    st.sampled_from(
        ["", " ", "-1", "0", "nan", "inf", "1e300", "1e5", "86401", "1e-300", "x" * 5000, "\x00"]
    ),
)


@st.composite
def cli_args(draw: st.DrawFn, tmp: str) -> list[str]:
    verb = draw(st.sampled_from(["validate", "run", "specs", "models", "frob", ""]))
    argv = [verb] if verb else []
    if verb in ("validate", "run"):
        argv.append(draw(st.one_of(st.sampled_from(sorted(SPECS)), ARG_TEXT)))
    if verb == "run":
        # Never a long run: any --duration the parser takes is replaced by a tiny valid one
        # unless it is invalid (the invalid ones are what is tested).
        argv += [
            "--quiet",
            "--out",
            draw(st.sampled_from([f"{tmp}/run", f"{tmp}/f", f"{tmp}/f/sub", ""])),
        ]
        for flag in draw(st.lists(st.sampled_from(["--duration", "--mode", "--solver"]))):
            argv += [flag, draw(ARG_TEXT)]
        if "--duration" not in argv:
            argv += ["--duration", "1e400"]  # refused before any tick
    return argv


@pytest.mark.parametrize("level", _LEVELS)
def test_cli_arguments(level: int) -> None:
    with tempfile.TemporaryDirectory(prefix="qf") as tmp:
        Path(tmp, "f").write_text("a file in the way of --out")

        @run_settings("cli", level)
        @given(cli_args(tmp))
        def case(argv: list[str]) -> None:
            if "--duration" in argv:
                value = argv[argv.index("--duration") + 1]
                with contextlib.suppress(ValueError):
                    if 0 < float(value) <= 86_400:
                        argv[argv.index("--duration") + 1] = "0.02"
            qpik_main("cli", argv)

        case()


@pytest.mark.parametrize("level", _LEVELS)
def test_bounded_runs(level: int) -> None:
    """Mutants that validate are run for 0.05 s: exit 0/1/2, finite outputs."""

    @run_settings("run", level)
    @given(
        st.sampled_from(RUN_SPECS),
        st.sampled_from(["kinematic", "physics"]),
        st.data(),
    )
    def case(name: str, mode: str, data: st.DataObject) -> None:
        text = SPECS[name]
        if data.draw(st.booleans()):
            text = data.draw(magnitude_mutants().filter(lambda m: m[0] == name))[1]
        with tempfile.TemporaryDirectory(prefix="qf") as tmp:
            path = Path(tmp) / "m.toml"
            path.write_text(text)
            if qpik_main("run", ["validate", str(path)], names=str(path))[0] != 0:
                return
            out = Path(tmp) / "out"
            argv = ["run", str(path), "--quiet", "--duration", "0.05", "--out", str(out)]
            code, _ = qpik_main("run", [*argv, "--mode", mode], names=str(path))
            if code == 2:
                return
            series = np.load(out / "timeseries.npz")
            for key in ("t", "q", "velocity", "qvel", "errors"):
                assert np.all(np.isfinite(series[key])), key
            metrics = json.loads((out / "metrics.json").read_text())
            for value in _numbers(metrics):
                assert math.isfinite(value), metrics

    case()


def _numbers(obj: Any) -> Iterator[float]:
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _numbers(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _numbers(v)
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield float(obj)
