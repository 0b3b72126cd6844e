"""Tick-time benchmark: qpik.Controller.step against mink.solve_ik, side by side.

Run from the repository root:

    python benchmarks/bench_tick.py            # full run, writes benchmarks/RESULTS.md
    python benchmarks/bench_tick.py --quick    # short run, prints only

Scenarios (shipped models, from tests/scenarios.py, the ones the tests compare to mink):
- panda: FrameTask on the TCP tracking a 10 cm circle (with wrist rotations) plus a
  PostureTask; ConfigurationLimit + VelocityLimit (datasheet limits).
- humanoid: both feet (FrameTask), CoM, both hands moving, posture; ConfigurationLimit,
  VelocityLimit and FreeJointVelocityLimit.

Both controllers run the same closed loop on their own configuration (their velocities
agree to ~1e-12 rad/s, so the trajectories are the same), on the comparison harness
(``benchmarks/_harness.py``): one ``time.perf_counter_ns`` pair around the same stages
(solve + integrate + kinematics; the targets moved by ``Scenario.move`` before the
timer), blocks of one library at a time in rotating order after a warm-up block; the
ratio is taken per block (paired) and its median reported. A mink tick is ``solve_ik`` +
``Configuration.integrate_inplace`` (which runs the kinematics); a qpik tick is
``Controller.step`` (which does the same). The velocities are compared at every tick
(before: at the end of each block only); each library runs its own closed loop, so their
states drift apart by rounding and the difference is larger than on one state
(``benchmarks/agreement.py`` compares both on qpik's state at every tick).
The floor is MuJoCo's kinematics + Jacobians + the raw backend solve of the same QP
(qpik's last one), measured right after in the same process.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import mink
import mujoco
import numpy as np

import qpik

ROOT = Path(__file__).resolve().parents[1]


sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))
from _harness import Comparison, Side  # noqa: E402

from scenarios import Scenario, shipped_arm, shipped_humanoid  # noqa: E402


def _panda() -> Scenario:
    return shipped_arm("panda", amplitude=0.1)


def _humanoid() -> Scenario:
    return shipped_humanoid()


def _frames(sc: Scenario) -> tuple[list[str], bool]:
    """Site frames and whether a CoM task is present (for the floor)."""
    frames = [t.frame_name for t in sc.tasks if isinstance(t, mink.FrameTask)]
    com = any(isinstance(t, mink.ComTask) for t in sc.tasks)
    return frames, com


def _floor_fn(sc: Scenario, cfg: mink.Configuration, ctrl: qpik.Controller) -> Callable[[], None]:
    """MuJoCo kinematics + frame/CoM Jacobians + one raw daqp.solve of the tick's QP."""
    import daqp

    m, d = sc.model, cfg.data
    nv = m.nv
    frames, has_com = _frames(sc)
    ids = [m.site(f).id for f in frames]
    jp, jr = np.zeros((3, nv)), np.zeros((3, nv))
    jc = np.zeros((3, nv))
    qp = ctrl._binding.qp
    H, c = qp.H.copy(), qp.c.copy()
    n_rows = 0 if qp.G is None else qp.G.shape[0]
    A = qp.G.copy() if qp.G is not None else np.zeros((0, nv))
    bu = np.concatenate([qp.ub, qp.h]) if n_rows else qp.ub.copy()
    bl = np.concatenate([qp.lb, np.full(n_rows, -1e30)]) if n_rows else qp.lb.copy()
    bu = np.minimum(bu, 1e30)
    bl = np.maximum(bl, -1e30)
    sense = np.zeros(nv + n_rows, dtype=np.int32)

    def floor() -> None:
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for i in ids:
            mujoco.mj_jacSite(m, d, jp, jr, i)
        if has_com:
            mujoco.mj_jacSubtreeCom(m, d, jc, 1)
        daqp.solve(H, c, A, bu, bl, sense)

    return floor


def run(make: Callable[[], Scenario], *, blocks: int, block: int, solver: str, dt: float) -> dict:
    """qpik and mink on the harness (``benchmarks/_harness.py``), then the floor."""
    # Two identical scenarios (own tasks and targets): one for qpik, one for mink.
    sc_q, sc_m = make(), make()
    cfg_m = mink.Configuration(sc_m.model, sc_m.q0)
    ctrl = qpik.Controller(
        sc_q.model, tasks=sc_q.tasks, limits=sc_q.limits, solver=solver, q0=sc_q.q0
    )
    v_q: dict[int, np.ndarray] = {}
    v_m: dict[int, np.ndarray] = {}
    k = {"qpik": 0, "mink": 0}

    def prepare_q(i: int) -> None:
        sc_q.move(k["qpik"] * dt)

    def step_q(_: object) -> qpik.StepResult:
        return ctrl.step(dt=dt)

    def after_q(i: int, x: object, res: qpik.StepResult) -> None:
        if not res.status.moves:
            raise RuntimeError(f"qpik tick failed: {res.status} {res.message}")
        v_q[k["qpik"]] = np.array(res.velocity)
        k["qpik"] += 1

    state: dict[str, np.ndarray] = {}

    def prepare_m(i: int) -> None:
        sc_m.move(k["mink"] * dt)

    def solve_m(_: object) -> None:
        state["v"] = mink.solve_ik(cfg_m, sc_m.tasks, dt, "daqp", damping=1e-12, limits=sc_m.limits)

    def integrate_m(_: object) -> None:
        cfg_m.integrate_inplace(state["v"], dt)

    def after_m(i: int, x: object, out: object) -> None:
        v_m[k["mink"]] = state["v"].copy()
        k["mink"] += 1

    stages = ("solve", "integrate", "kinematics")
    comp = Comparison(
        [
            Side("qpik", [(stages, step_q)], prepare_q, after_q),
            Side(
                "mink",
                [(("solve",), solve_m), (("integrate", "kinematics"), integrate_m)],
                prepare_m,
                after_m,
            ),
        ]
    ).run(range(blocks * block), block=block, repeats=1, warmup=range(block))
    common = v_q.keys() & v_m.keys()
    max_dv = max(float(np.abs(v_q[j] - v_m[j]).max()) for j in common)
    # The floor, on qpik's final state and QP, right after (its stages differ: not a side).
    floor = _floor_fn(sc_q, ctrl.configuration, ctrl)
    t_f: list[float] = []
    pc = time.perf_counter_ns
    for _ in range(max(1, blocks * block // 4)):
        t0 = pc()
        floor()
        t_f.append((pc() - t0) * 1e-9)
    pair = comp.pair("qpik", "mink")
    return {
        "name": sc_q.name,
        "nv": sc_q.model.nv,
        "qpik_med": comp.median("qpik"),
        "qpik_p95": comp.percentile("qpik", 95),
        "mink_med": comp.median("mink"),
        "mink_p95": comp.percentile("mink", 95),
        "floor_med": statistics.median(t_f),
        "ratio": pair.median_of_block_ratios,
        "ratio_min": pair.block_ratio_range[0],
        "ratio_max": pair.block_ratio_range[1],
        "max_dv": max_dv,
        "ticks": len(comp.times["qpik"]),
        "comparison": comp,
    }


def _table(rows: list[dict], solver: str) -> str:
    lines = [
        "| scenario | nv | qpik median [us] | qpik p95 [us] | mink median [us] | "
        "mink p95 [us] | floor median [us] | qpik/mink (paired median; min-max) | "
        "max abs(v_qpik - v_mink) [rad/s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['name']} (qpik: {solver}) | {r['nv']} | {r['qpik_med'] * 1e6:.1f} | "
            f"{r['qpik_p95'] * 1e6:.1f} | {r['mink_med'] * 1e6:.1f} | {r['mink_p95'] * 1e6:.1f} "
            f"| {r['floor_med'] * 1e6:.1f} | **{r['ratio']:.3f}** ({r['ratio_min']:.3f}-"
            f"{r['ratio_max']:.3f}) | {r['max_dv']:.1e} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short run; do not write results")
    parser.add_argument("--no-write", action="store_true", help="print only")
    parser.add_argument("--solver", default="native", help="qpik's backend (mink: daqp)")
    parser.add_argument("--blocks", type=int, default=20)
    parser.add_argument("--block", type=int, default=250)
    args = parser.parse_args(argv)
    blocks, block = (4, 100) if args.quick else (args.blocks, args.block)
    rows = [
        run(make, blocks=blocks, block=block, solver=args.solver, dt=0.005)
        for make in (_panda, _humanoid)
    ]
    table = _table(rows, args.solver)
    print(table)
    if not (args.quick or args.no_write):
        import daqp  # noqa: F401

        header = (
            "## Tick time: qpik vs mink\n\n"
            f"Command: `python benchmarks/bench_tick.py --solver {args.solver} "
            f"--blocks {blocks} --block {block}` "
            f"({blocks} paired blocks of {block} ticks per library, order rotated per block, "
            "dt = 5 ms; `benchmarks/_harness.py`)\n\n"
            f"Machine: {platform.machine()}, {platform.processor() or 'cpu'}, "
            f"{_ncpu()} cores; Python {platform.python_version()}; "
            f"mink {_ver('mink')}, mujoco {mujoco.__version__}, numpy {np.__version__}, "
            f"daqp {_ver('daqp')}, qpik {qpik.__version__}\n\n"
            "Goal: qpik/mink <= 0.25 on the Panda and <= 0.35 on the humanoid. mink solves "
            "with daqp; the floor is MuJoCo's kinematics and Jacobians plus one raw daqp "
            "solve of the same QP, called from Python, timed right after. The velocity "
            "difference is the largest over every tick of the two closed loops, each on "
            "its own state (`benchmarks/agreement.py`: on one state).\n\n"
        )
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from _results import write_section

        write_section("tick", header + table + "\n")
    return 0


def _ncpu() -> int:
    import os

    return os.cpu_count() or 0


def _ver(pkg: str) -> str:
    from importlib.metadata import version

    try:
        return version(pkg)
    except Exception:
        return "?"


if __name__ == "__main__":
    sys.exit(main())
