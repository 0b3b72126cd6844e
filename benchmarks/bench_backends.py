"""Benchmark: qpik's persistent backend adapters vs ``qpsolvers.solve_qp``.

Both solve the same velocity-unit QPs, recorded from mink control loops on the Panda
arm (nv = 7) and the G1 humanoid (nv = 35) whose moving targets make joint and velocity
limits bind (the sequences of ``tests/ik/test_backends.py``). For each backend the table
gives the wall-clock time of one tick (median and p95 over the sequence, each tick the
fastest of a few repeats), the ratio of qpsolvers' time to the adapter's, and the
largest distance of each answer to mink's own daqp answer. qpsolvers is called with the
adapter's settings (same accuracy) and, for the last column, with the backend's defaults.

Run from the repository root (needs ``../shared/models/menagerie``)::

    PYTHONPATH=src python benchmarks/bench_backends.py [--ticks 500] [--repeats 3]

It prints a markdown table and writes it to its section of ``benchmarks/RESULTS.md``.
With ``--tolerances`` it instead prints how far each backend lands from mink's answer
under several tolerance settings (warm and cold), the measurements behind qpik's
default settings in ``docs/backends.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import importlib.metadata
import importlib.util
import os
import platform
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import qpsolvers

from qpik import available_backends, make_backend

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def _load_test_module() -> Any:
    # The problem sequences live with the tests that check them; load that file by path.
    path = REPO / "tests" / "ik" / "test_backends.py"
    sys.path.insert(0, str(REPO / "tests"))  # its helpers (paths.py)
    spec = importlib.util.spec_from_file_location("_qpik_test_backends", path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@contextlib.contextmanager
def _quiet_c_stdout() -> Iterator[None]:
    """Silence C-level prints (osqp prints 'Polishing not needed' even when not verbose)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(devnull)
        os.close(saved)


def _args(qp: dict[str, Any]) -> tuple[Any, ...]:
    return (qp["H"], qp["c"], qp["lb"], qp["ub"], qp.get("G"), qp.get("h"))


def time_adapter(name: str, seq: list[dict[str, Any]], repeats: int) -> tuple[np.ndarray, float]:
    n = seq[0]["H"].shape[0]
    times = np.full((repeats, len(seq)), np.inf)
    err = 0.0
    for r in range(repeats):
        backend = make_backend(name, n)
        for k, qp in enumerate(seq):
            args = _args(qp)
            t0 = time.perf_counter()
            result = backend.solve(*args)
            times[r, k] = time.perf_counter() - t0
            if not result.found or result.x is None:
                raise RuntimeError(f"{name} failed on tick {k}: {result.status}")
            err = max(err, float(np.abs(result.x - qp["v_mink"]).max()))
    return times.min(axis=0), err


def time_qpsolvers(
    name: str, seq: list[dict[str, Any]], repeats: int, settings: dict[str, Any]
) -> tuple[np.ndarray, float]:
    times = np.full((repeats, len(seq)), np.inf)
    err = 0.0
    for r in range(repeats):
        for k, qp in enumerate(seq):
            H, c, lb, ub, G, h = _args(qp)
            t0 = time.perf_counter()
            x = qpsolvers.solve_qp(H, c, G, h, None, None, lb, ub, solver=name, **settings)
            times[r, k] = time.perf_counter() - t0
            err = np.inf if x is None else max(err, float(np.abs(x - qp["v_mink"]).max()))
    return times.min(axis=0), err


TOLERANCE_CASES: list[tuple[str, str, dict[str, Any]]] = [
    ("daqp", "daqp defaults (qpik's)", {}),
    (
        "osqp",
        "osqp defaults: eps 1e-3, no polishing",
        {"eps_abs": 1e-3, "eps_rel": 1e-3, "polishing": False},
    ),
    ("osqp", "eps 1e-6, polishing", {"eps_abs": 1e-6, "eps_rel": 1e-6}),
    ("osqp", "eps 1e-8, polishing", {"eps_abs": 1e-8, "eps_rel": 1e-8}),
    ("osqp", "eps 1e-8, no polishing", {"eps_abs": 1e-8, "eps_rel": 1e-8, "polishing": False}),
    ("osqp", "eps 1e-9, no polishing", {"polishing": False}),
    ("osqp", "eps 1e-9, polishing (qpik)", {}),
    ("proxqp", "proxsuite defaults: eps_abs 1e-5", {"eps_abs": 1e-5}),
    ("proxqp", "eps_abs 1e-9", {"eps_abs": 1e-9}),
    ("proxqp", "eps_abs 1e-11 (qpik)", {}),
    ("quadprog", "(no settings)", {}),
]


def tolerances(tests: Any, ticks: int) -> str:
    lines = [
        "| sequence | backend | settings | warm max err [rad/s] | cold max err [rad/s] "
        "| warm / cold median iters | warm median [µs] | cold median [µs] |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for robot in ("panda", "g1"):
        seq = tests.mink_sequence(robot, ticks)
        n = seq[0]["H"].shape[0]
        for name, label, settings in TOLERANCE_CASES:
            if name not in {b.value for b in available_backends()}:
                continue
            cells = []
            iters: dict[bool, list[int]] = {True: [], False: []}
            for warm in (True, False):
                backend = make_backend(name, n, settings=settings, warm_start=warm)
                err, times = 0.0, []
                with _quiet_c_stdout():
                    for qp in seq:
                        t0 = time.perf_counter()
                        result = backend.solve(*_args(qp))
                        times.append(time.perf_counter() - t0)
                        iters[warm].append(result.iterations)
                        x = result.x if result.x is not None else result.info["x_raw"]
                        err = max(err, float(np.abs(x - qp["v_mink"]).max()))
                cells.append((err, float(np.median(times)) * 1e6))
            lines.append(
                f"| {robot} (nv={n}) | {name} | {label} | {cells[0][0]:.1e} | {cells[1][0]:.1e} "
                f"| {np.median(iters[True]):.0f} / {np.median(iters[False]):.0f} "
                f"| {cells[0][1]:.0f} | {cells[1][1]:.0f} |"
            )
    return "\n".join(lines)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    load = ""
    with contextlib.suppress(OSError):
        # Other jobs on a shared machine inflate the absolute times (less so the ratios).
        load = ", load average at start " + " ".join(Path("/proc/loadavg").read_text().split()[:3])
    return f"{cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}{load}"


def versions() -> str:
    names = ["numpy", "daqp", "osqp", "proxsuite", "quadprog", "qpsolvers", "mink", "mujoco"]
    out = [f"python {platform.python_version()}"]
    for pkg in names:
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            out.append(f"{pkg} {importlib.metadata.version(pkg)}")
    return ", ".join(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=500, help="ticks per robot sequence")
    parser.add_argument("--repeats", type=int, default=3, help="repeats per tick (min kept)")
    parser.add_argument(
        "--tolerances", action="store_true", help="print the tolerance study instead"
    )
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args()

    tests = _load_test_module()
    if not tests.MENAGERIE.is_dir():
        print("benchmark needs ../shared/models/menagerie next to the repository", file=sys.stderr)
        return 1
    warnings.filterwarnings("ignore")  # qpsolvers/osqp deprecation chatter
    if args.tolerances:
        print(tolerances(tests, args.ticks))
        return 0
    skip = 5  # first ticks include setup; reported as steady state
    rows = []
    for robot in ("panda", "g1"):
        seq = tests.mink_sequence(robot, args.ticks)
        n = seq[0]["H"].shape[0]
        for name in available_backends():
            if name.value not in qpsolvers.available_solvers:
                continue  # qpik's own solver ("native") has no qpsolvers counterpart
            settings = dict(make_backend(name, n).settings)
            # qpsolvers' proxqp wrapper takes no inner-iteration cap; ``refine`` (the exact
            # refinement on the active set) is qpik's own step, not a solver setting.
            settings.pop("max_iter_in", None)
            settings.pop("refine", None)
            with _quiet_c_stdout():
                t_ad, e_ad = time_adapter(name.value, seq, args.repeats)
                t_qs, e_qs = time_qpsolvers(name.value, seq, args.repeats, settings)
                _, e_def = time_qpsolvers(name.value, seq, 1, {})
            t_ad, t_qs = t_ad[skip:] * 1e6, t_qs[skip:] * 1e6
            rows.append(
                (
                    f"{robot} (nv={n})",
                    name.value,
                    np.median(t_ad),
                    np.percentile(t_ad, 95),
                    np.median(t_qs),
                    np.percentile(t_qs, 95),
                    np.median(t_qs) / np.median(t_ad),
                    e_ad,
                    e_qs,
                    e_def,
                )
            )
    header = (
        "| sequence | backend | adapter median [µs] | adapter p95 [µs] | qpsolvers median [µs] "
        "| qpsolvers p95 [µs] | ratio (median) | adapter max err [rad/s] "
        "| qpsolvers max err, same settings | qpsolvers max err, backend defaults |\n"
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    lines = [header]
    for r in rows:
        lines.append(
            f"| {r[0]} | {r[1]} | {r[2]:.0f} | {r[3]:.0f} | {r[4]:.0f} | {r[5]:.0f} "
            f"| {r[6]:.2f}x | {r[7]:.1e} | {r[8]:.1e} | {r[9]:.1e} |"
        )
    table = "\n".join(lines)
    command = "PYTHONPATH=src python benchmarks/bench_backends.py"
    extra = [f"--ticks {args.ticks}"] if args.ticks != 500 else []
    extra += [f"--repeats {args.repeats}"] if args.repeats != 3 else []
    report = (
        "# Backend adapters vs qpsolvers.solve_qp\n\n"
        f"Command: `{' '.join([command, *extra])}`  \n"
        f"Date: {datetime.date.today().isoformat()}  \n"
        f"Machine: {machine()}  \n"
        f"Versions: {versions()}\n\n"
        f"{args.ticks} ticks per sequence (mink control loops with binding joint and velocity "
        f"limits, dt = 0.01 s); times are wall clock per tick, each tick the fastest of "
        f"{args.repeats} runs, the first {skip} ticks (setup) left out. Ratio = qpsolvers "
        "median / adapter median (above 1: the adapter is faster). Errors are max |v - v_mink| "
        'over the sequence, v_mink being `mink.solve_ik(..., solver="daqp")`.\n\n'
        f"{table}\n"
    )
    print(report)
    if args.no_write:
        return 0
    sys.path.insert(0, str(HERE))
    from _results import write_section

    write_section("backends", report.replace("# Backend adapters", "## Backend adapters", 1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
