"""The Python around the native call: Controller.step minus its native Tick call, per tick.

Run from the repository root:

    python benchmarks/bench_overhead.py            # full run, writes benchmarks/RESULTS.md
    python benchmarks/bench_overhead.py --quick    # short run, prints only
    python benchmarks/bench_overhead.py --blocks 1 --block 8 --no-write   # smoke run

Scenarios: the two of ``benchmarks/bench_tick.py`` (``tests/scenarios.py``: the Panda
tracking a moving TCP target with a posture task; the humanoid with both feet, the CoM,
both hands moving and a posture task), default controller (``solver="native"``, the
one-call path), dt = 5 ms.

Per tick the benchmark times ``Controller.step`` and, inside it, the one native call
(``Tick.run`` on the fast tick, ``Tick.step`` on the one-call path without it), with
``time.perf_counter_ns`` around each. "Python" is step minus the native call minus the
cost of the timing wrapper itself (calibrated in the same run on a no-op call with the same
arguments). Two controllers run the same closed loop side by side in blocks (paired):

- ``fast``: the default, the fast tick (``qpik.ik.control.fast``: the tasks' inputs read by
  the native call, the tick's record written by it, StepResult over that record);
- ``one-call``: the same controller with the fast tick switched off, i.e. the Python
  gather (``Assembler._prepare``) and ``Assembler.step_native``, the path before it.

Their velocities are compared every tick (they must agree exactly: the same arithmetic).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mink
import numpy as np

import qpik

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))
from _results import versions, write_section  # noqa: E402

from scenarios import Scenario, shipped_arm, shipped_humanoid  # noqa: E402

pc = time.perf_counter_ns
DT = 0.005


class _Timed:
    """Wraps one native callable; ``ns`` is the last call's duration."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn = fn
        self.ns = 0

    def __call__(self, *args: Any) -> Any:
        t0 = pc()
        out = self.fn(*args)
        self.ns = pc() - t0
        return out


def _wrapper_cost(n: int = 20000) -> float:
    """Median extra [ns] of calling through :class:`_Timed` (outside its own timed
    window) over a direct call of a builtin with six arguments."""
    direct: Callable[..., Any] = max
    wrapped = _Timed(direct)
    args = (0.005, 1e-12, 1e-12, 1e-6, 1.0, 2.0)
    extra = []
    for _ in range(n):
        t0 = pc()
        direct(*args)
        t1 = pc()
        wrapped(*args)
        t2 = pc()
        extra.append((t2 - t1) - wrapped.ns - (t1 - t0))
    return max(0.0, float(statistics.median(extra)))


def _controller(sc: Scenario, *, fast: bool) -> tuple[qpik.Controller, _Timed]:
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0)
    if not ctrl.one_call:
        raise RuntimeError(f"{sc.name}: not on the one-call path")
    f = ctrl._fast
    if fast:
        if f is None:
            raise RuntimeError(f"{sc.name}: no fast tick")
        timed = _Timed(f._run)
        f._run = timed
    else:
        ctrl._fast = None  # the one-call path: Python gather + Assembler.step_native
        qp = ctrl._binding.qp
        timed = _Timed(qp._tick.step)

        class _Tick:  # the same Tick, its step timed
            def __init__(self, tick: Any) -> None:
                self._t = tick
                self.step = timed

            def __getattr__(self, name: str) -> Any:
                return getattr(self._t, name)

        qp._tick = _Tick(qp._tick)
    return ctrl, timed


def _warm(ctrl: qpik.Controller, timed: _Timed, ticks: int = 4000) -> float:
    """Median [ns] of a fast step whose native call does nothing (it returns the last
    committed outcome again): the Python code's own cost with warm caches, without the
    cache misses the native work leaves behind (run after the measured ticks)."""
    fast = ctrl._fast
    assert fast is not None
    sc_out = fast._run(
        DT, fast._damping, fast._tol2, fast._bound_tol, fast._records, 0, time.perf_counter()
    )
    timed.fn = lambda *args: sc_out
    per = []
    for _ in range(ticks):
        t0 = pc()
        ctrl.step(dt=DT)
        per.append(pc() - t0 - timed.ns)
    return float(statistics.median(per[ticks // 10 :]))


def run(make: Callable[[], Scenario], *, blocks: int, block: int, wrap_ns: float) -> dict:
    sc_f, sc_o = make(), make()
    fast, t_fast = _controller(sc_f, fast=True)
    slow, t_slow = _controller(sc_o, fast=False)
    tot: dict[str, list[float]] = {"fast": [], "one-call": []}
    nat: dict[str, list[float]] = {"fast": [], "one-call": []}
    max_dv = 0.0
    k_f = k_o = 0
    for b in range(blocks + 1):  # block 0 is warm-up
        bt: dict[str, list[float]] = {"fast": [], "one-call": []}
        bn: dict[str, list[float]] = {"fast": [], "one-call": []}
        vf = []
        for _ in range(block):
            sc_f.move(k_f * DT)
            t0 = pc()
            r = fast.step(dt=DT)
            bt["fast"].append(pc() - t0)
            bn["fast"].append(t_fast.ns)
            vf.append(r.velocity)
            k_f += 1
            if not r.status.moves:
                raise RuntimeError(f"fast tick failed: {r.status} {r.message}")
        for i in range(block):
            sc_o.move(k_o * DT)
            t0 = pc()
            r = slow.step(dt=DT)
            bt["one-call"].append(pc() - t0)
            bn["one-call"].append(t_slow.ns)
            k_o += 1
            max_dv = max(max_dv, float(np.abs(r.velocity - vf[i]).max()))
        if b == 0:
            continue
        for key in tot:
            tot[key] += bt[key]
            nat[key] += bn[key]
    row: dict[str, Any] = {"name": sc_f.name, "nv": sc_f.model.nv, "max_dv": max_dv}
    row["warm"] = _warm(fast, t_fast) / 1e3
    for key in tot:
        py = np.array(tot[key]) - np.array(nat[key]) - wrap_ns
        row[key] = {
            "step": statistics.median(tot[key]) / 1e3,
            "native": statistics.median(nat[key]) / 1e3,
            "py_med": float(np.median(py)) / 1e3,
            "py_p95": float(np.percentile(py, 95)) / 1e3,
        }
    return row


def setters(*, repeat: int, number: int) -> list[tuple[str, float, float]]:
    """Median time [us] per call of the target setters, interleaved: qpik's fast
    ``FrameTask.set_target(SE3)``, ``set_target_matrix``, ``set_target_position`` against
    the full check they skip (``tasks._pose_target``, the path before) and mink's
    unchecked ``mink.FrameTask.set_target``."""
    import timeit

    from qpik.ik.problem import tasks as _tasks

    task = qpik.FrameTask("ee", "site", 1.0, 1.0)
    plain = mink.FrameTask("ee", "site", 1.0, 1.0)
    T = mink.SE3.from_rotation_and_translation(
        mink.SO3.from_rpy_radians(0.1, 0.2, 0.3), np.array([0.3, 0.1, 0.5])
    )
    M, p = T.as_matrix(), np.array([0.3, 0.1, 0.5])

    def full(target: object = None, position: object = None) -> None:
        pose = _tasks._pose_target(
            task, task.transform_target_to_world, target, position, None, None
        )
        mink.FrameTask.set_target(task, pose)

    calls = {
        "set_target(SE3)": lambda: task.set_target(T),
        "full check of an SE3 (before)": lambda: full(T),
        "mink.FrameTask.set_target (no check)": lambda: plain.set_target(T),
        "set_target_matrix(T 4x4)": lambda: task.set_target_matrix(M),
        "full check of a 4x4 (set_target(T 4x4))": lambda: full(M),
        "set_target_position(p)": lambda: task.set_target_position(p),
        "full check of a position (set_target(position=p))": lambda: full(None, p),
    }
    times: dict[str, list[float]] = {k: [] for k in calls}
    for _ in range(repeat):
        for name, fn in calls.items():
            times[name].append(timeit.timeit(fn, number=number) / number)
    med = {k: statistics.median(v) * 1e6 for k, v in times.items()}
    base = med["full check of an SE3 (before)"]
    return [(k, v, v / base) for k, v in med.items()]


def _setter_table(rows: list[tuple[str, float, float]]) -> str:
    lines = ["| call | median [us] | / full check of an SE3 |", "|---|---|---|"]
    lines += [f"| `{k}` | **{v:.2f}** | {r:.2f} |" for k, v, r in rows]
    return "\n".join(lines)


STAGES = ("jacobians", "rows", "gram", "bounds", "solve", "check", "integrate", "kinematics")


def stages(make: Callable[[], Scenario], *, ticks: int) -> dict[str, Any]:
    """Per-tick median of each native stage (``Tick.timing``), the whole step, and
    bench_tick.py's floor (MuJoCo's kinematics and Jacobians plus the raw daqp solve of
    the same QP), all in one run on one controller."""
    from bench_tick import _floor_fn

    sc = make()
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0)
    tick = ctrl._binding.qp._tick
    for k in range(200):
        sc.move(k * DT)
        ctrl.step(dt=DT)
    floor = _floor_fn(sc, ctrl.configuration, ctrl)
    per: dict[str, list[float]] = {name: [] for name in (*STAGES, "step", "floor")}
    for k in range(200, 200 + ticks):
        sc.move(k * DT)
        tick.timing = True
        tick.reset_stage_times()
        ctrl.step(dt=DT)
        for name, (total, _) in tick.stage_times().items():
            per[name].append(total)
        tick.timing = False
        sc.move((k + 0.5) * DT)
        t0 = pc()
        ctrl.step(dt=DT)
        per["step"].append((pc() - t0) * 1e-9)
        t0 = pc()
        floor()
        per["floor"].append((pc() - t0) * 1e-9)
    med = {name: statistics.median(v) * 1e6 for name, v in per.items()}
    return {"name": sc.name, "nv": sc.model.nv, **med}


def _stage_table(rows: list[dict[str, Any]]) -> str:
    head = " | ".join(STAGES)
    lines = [
        f"| scenario | {head} | sum of stages | step (untimed tick) | floor | step / floor |",
        "|---|" + "---|" * (len(STAGES) + 4),
    ]
    for r in rows:
        cells = " | ".join(f"{r[name]:.2f}" for name in STAGES)
        total = sum(r[name] for name in STAGES)
        lines.append(
            f"| {r['name']} (nv={r['nv']}) | {cells} | {total:.2f} | {r['step']:.2f} | "
            f"{r['floor']:.2f} | **{r['step'] / r['floor']:.2f}** |"
        )
    return "\n".join(lines)


def _table(rows: list[dict]) -> str:
    lines = [
        "| scenario | path | step median [us] | native call median [us] | "
        "Python (step - native) median [us] | Python p95 [us] | Python, warm [us] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        for key in ("fast", "one-call"):
            d = r[key]
            warm = f"{r['warm']:.2f}" if key == "fast" else "-"
            lines.append(
                f"| {r['name']} (nv={r['nv']}) | {key} | {d['step']:.2f} | {d['native']:.2f} | "
                f"**{d['py_med']:.2f}** | {d['py_p95']:.2f} | {warm} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short run; do not write results")
    parser.add_argument("--blocks", type=int, default=20)
    parser.add_argument("--block", type=int, default=250)
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    blocks, block = (4, 200) if args.quick else (args.blocks, args.block)
    wrap_ns = _wrapper_cost()
    rows = [
        run(make, blocks=blocks, block=block, wrap_ns=wrap_ns)
        for make in (lambda: shipped_arm("panda", amplitude=0.1), shipped_humanoid)
    ]
    table = _table(rows)
    dv = max(r["max_dv"] for r in rows)
    repeat, number = max(3, min(21, blocks + 1)), min(2000, 50 * block)
    set_rows = setters(repeat=repeat, number=number)
    makes = (lambda: shipped_arm("panda", amplitude=0.1), shipped_humanoid)
    stage_rows = [stages(make, ticks=min(3000, 12 * block)) for make in makes]
    print(table)
    print(_setter_table(set_rows))
    print(_stage_table(stage_rows))
    print(f"timing wrapper: {wrap_ns:.0f} ns (subtracted); max |v_fast - v_one-call| = {dv:.1e}")
    if not (args.quick or args.no_write):
        header = (
            "## Python around the native call (Controller.step minus its native call)\n\n"
            f"Command: `python benchmarks/bench_overhead.py --blocks {blocks} --block {block}` "
            f"({blocks} paired blocks of {block} ticks, dt = 5 ms); {versions()}\n\n"
            "Goal: at most 1.5 us of Python per tick on the one-call path. `fast`: the "
            "default (the native call reads the tasks' inputs and writes the tick's record, "
            "`qpik/ik/control/fast.py`); `one-call`: the same controller with it off (the "
            "Python gather and `Assembler.step_native`, the path before). The timing "
            f"wrapper's own cost ({wrap_ns:.0f} ns, calibrated in the run) is subtracted. "
            f'max |v_fast - v_one-call| = {dv:.1e} rad/s. "Python, warm": the fast step '
            "with a native call that does nothing (returns the last outcome): the Python "
            "code's own cost, without the cache misses the native work leaves behind.\n\n"
        )
        header2 = (
            f"\n\nTarget setters (the same run; each the median over {repeat} repeats of "
            f"{number} calls, interleaved). Goal: `set_target(SE3)` at most 0.7 us with its checks "
            "kept; the full check is the path `set_target` took before "
            "(`qpik/ik/problem/tasks.py: _pose_target`), mink's call has no check.\n\n"
        )
        header3 = (
            "\n\nThe native tick's stages (the same run; per-tick medians [us] with "
            "`Tick.timing` on, every other tick; the step and bench_tick.py's floor, MuJoCo's "
            "kinematics and Jacobians plus one raw daqp solve of the same QP called from "
            "Python, on the ticks in between). Goal: step / floor at most 1.5.\n\n"
        )
        write_section(
            "overhead",
            header
            + table
            + header2
            + _setter_table(set_rows)
            + header3
            + _stage_table(stage_rows)
            + "\n",
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
