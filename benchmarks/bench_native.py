"""Benchmark: the native backend (qpik._native.DenseQP) against daqp, on the controller's
own QPs.

The QPs are recorded from qpik.Controller closed loops on the test scenarios (Panda,
nv = 7; the shipped humanoid, nv = 35; moving targets that make the limits bind), then
replayed in order through each persistent adapter (daqp warm-started as in the
controller; native cold, as its dual method always is). Per backend: the solve call's
wall-clock time (median and p95 over the sequence, each tick the fastest of a few
repeats) and the largest distance to daqp's answer with tight tolerances.

Run from the repository root, with the extension built::

    PYTHONPATH=src python benchmarks/bench_native.py [--ticks 300] [--repeats 5]
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import qpik
from qpik.ik.backends.base import Backend, QPData
from qpik.ik.backends.registry import make_backend, register_backend, unregister_backend

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
from scenarios import all_scenarios  # noqa: E402

TIGHT = {"primal_tol": 1e-12, "dual_tol": 1e-12}


def record(name: str, ticks: int) -> list[QPData]:
    """The QPs a daqp controller solves on scenario ``name``."""
    problems: list[QPData] = []
    inner: list[Backend] = []

    class Recorder(Backend):
        name = "recorder"
        package = "qpik"

        @classmethod
        def _setting_rules(cls) -> dict[str, Any]:
            return {}

        def reset(self) -> None:
            self._daqp = make_backend("daqp", self.n)
            inner.append(self._daqp)

        def _solve(self, qp: QPData, warm_start: Any) -> Any:
            problems.append(QPData(*(None if a is None else np.array(a) for a in qp)))
            return self._daqp.solve(*qp, check=False)

    register_backend("recorder", Recorder, replace=True)
    try:
        sc = all_scenarios()[name]()
        ctrl = qpik.Controller(
            sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0, solver="recorder"
        )
        for k in range(ticks):
            sc.move(k * 0.01)
            ctrl.step(dt=0.01)
    finally:
        unregister_backend("recorder")
    nv = problems[-1].c.size  # drop the 1-variable settings probe
    return [p for p in problems if p.c.size == nv]


def replay(backend: str, problems: list[QPData], repeats: int, settings: Any = None):
    times, xs = [], []
    be = make_backend(backend, problems[0].c.size, settings=settings)
    for qp in problems:
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = be.solve(*qp, check=False)
            best = min(best, time.perf_counter() - t0)
        times.append(best)
        xs.append(res.x)
    return np.array(times), xs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    import daqp  # noqa: F401

    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print("| scenario | nv | rows | backend | median [us] | p95 [us] | max dx vs daqp-tight |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name in ("panda", "humanoid"):
        problems = record(name, args.ticks)
        _, ref = replay("daqp", problems, 1, TIGHT)
        rows = 0 if problems[0].G is None else problems[0].G.shape[0]
        for backend in ("daqp", "native"):
            t, xs = replay(backend, problems, args.repeats)
            dx = max(float(np.abs(a - b).max()) for a, b in zip(xs, ref, strict=True))
            print(
                f"| {name} | {problems[0].c.size} | {rows} | {backend} | "
                f"{1e6 * np.median(t):.1f} | {1e6 * np.percentile(t, 95):.1f} | {dx:.1e} |"
            )


if __name__ == "__main__":
    main()
