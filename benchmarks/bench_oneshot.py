"""One-shot benchmark: qpik.solve_ik against mink.solve_ik, and collision avoidance.

Run from the repository root:

    python benchmarks/bench_oneshot.py            # full run, writes benchmarks/RESULTS.md
    python benchmarks/bench_oneshot.py --quick    # short run, prints only

1. One-shot calls (``oneshot`` section): the usual mink loop, ``v = solve_ik(cfg, tasks,
   dt, "daqp", limits=limits); cfg.integrate_inplace(v, dt)``, run with
   ``qpik.solve_ik`` and with ``mink.solve_ik`` on two identical scenarios (own tasks,
   targets and configuration) from ``tests/scenarios.py``: the Panda and the humanoid.
   Reported: the call alone and the whole tick (call + integration, the same for both).
2. Collision avoidance (``collision`` section): a closed loop with a
   ``mink.CollisionAvoidanceLimit`` (an arm between a floor and a box; two arms reaching
   into each other), ``qpik.Controller.step`` (its default solver) against
   ``mink.solve_ik`` (daqp) + ``integrate_inplace``. Accuracy on qpik's own states (every
   10th tick, outside the timed calls): qpik's collision rows against mink's
   ``compute_qp_inequalities`` (``G`` and the finite ``h``; the same pairs inactive), and
   qpik's velocity against ``mink.solve_ik`` with daqp at tight tolerances
   (``primal_tol = dual_tol = 1e-12``): at daqp's defaults mink's own answer is off by up
   to 4e-3 rad/s on some two-arm ticks, so the closed loops drift apart.

Both on the comparison harness (``benchmarks/_harness.py``): one ``time.perf_counter_ns``
pair around the same stages for both sides (one-shot: the call, and in a second run the
call + ``integrate_inplace``; collision: solve + integrate + kinematics), the targets moved
and the accuracy checks made outside the timer, blocks of one side at a time in rotating
order after a warm-up block; the ratio is taken per block (paired) and its median
reported. The one-shot velocities are compared at every tick (each side on its own closed
loop; before: at the end of each block).
"""

from __future__ import annotations

import argparse
import platform
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mink
import mujoco
import numpy as np

import qpik

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from collision_scenes import A_GEOMS, ARM, B_GEOMS, TWO_ARMS  # noqa: E402
from scenarios import Scenario, shipped_arm, shipped_humanoid  # noqa: E402

sys.path.insert(0, str(ROOT / "benchmarks"))
from _harness import Comparison, Side  # noqa: E402

DT = 0.005


def _collision_scene(name: str) -> Scenario:
    """A collision scene as a Scenario: a tip task circling through the obstacles."""
    if name == "arm-floor-box":
        model = mujoco.MjModel.from_xml_string(ARM)
        pairs = [(["g2", "g3"], ["floor", "box"])]
        site, centre = "tip", np.array([0.35, 0.0, 0.3])
        kw = {"collision_detection_distance": 0.1}
    else:
        model = mujoco.MjModel.from_xml_string(TWO_ARMS)
        a, b = A_GEOMS, B_GEOMS
        pairs = [(a, b), (a + b, ["floor"])]
        site, centre = "a_tip", np.array([0.3, 0.0, 0.2])
        kw = {"collision_detection_distance": 0.1}
    q0 = np.zeros(model.nq)
    q0[1] = -0.3
    cfg = mink.Configuration(model, q0)
    task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=0.0)
    posture = mink.PostureTask(model, cost=1e-2)
    posture.set_target_from_configuration(cfg)
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, {model.joint(j).name: 2.0 for j in range(model.njnt)}),
        mink.CollisionAvoidanceLimit(model, pairs, **kw),
    ]

    def move(t: float) -> None:
        w = 2.0 * np.pi * 0.3
        off = np.array([0.2 * np.cos(w * t), 0.2 * np.sin(w * t), 0.25 * np.sin(0.5 * w * t)])
        task.set_target(mink.SE3.from_translation(centre + off))

    move(0.0)
    return Scenario(name, model, q0, [task, posture], limits, move)


def _oneshot_sides(make: Callable[[], Scenario], *, call_only: bool) -> tuple[list[Side], dict]:
    """qpik.solve_ik and mink.solve_ik on two identical scenarios; timed: the call alone
    (``call_only``; the integration after the timer) or the call + ``integrate_inplace``."""
    rec: dict[str, Any] = {"v": {}}
    sides = []
    for name, solve_ik in (("qpik", qpik.solve_ik), ("mink", mink.solve_ik)):
        sc = make()
        cfg = mink.Configuration(sc.model, sc.q0)
        state: dict[str, Any] = {"k": 0}
        rec["v"][name] = vs = {}

        def prepare(i: int, sc: Scenario = sc, state: dict[str, Any] = state) -> None:
            sc.move(state["k"] * DT)

        def solve(
            _: Any, sc: Scenario = sc, cfg: Any = cfg, state: dict = state, f: Any = solve_ik
        ) -> None:
            state["v"] = f(cfg, sc.tasks, DT, "daqp", limits=sc.limits)

        def integrate(_: Any, cfg: Any = cfg, state: dict = state) -> None:
            cfg.integrate_inplace(state["v"], DT)

        def after(
            i: int, x: Any, out: Any, cfg: Any = cfg, state: dict = state, vs: dict = vs
        ) -> None:
            if call_only:
                cfg.integrate_inplace(state["v"], DT)
            vs[state["k"]] = np.array(state["v"])
            state["k"] += 1

        calls: list[Any] = [(("solve",), solve)]
        if not call_only:
            calls.append((("integrate", "kinematics"), integrate))
        sides.append(Side(name, calls, prepare, after))
    return sides, rec


def run_oneshot(make: Callable[[], Scenario], *, blocks: int, block: int) -> dict:
    out: dict[str, Any] = {}
    for column in ("call", "tick"):
        sides, rec = _oneshot_sides(make, call_only=column == "call")
        comp = Comparison(sides).run(range(blocks * block), block=block, warmup=range(block))
        out[column] = comp
        if column == "call":
            vq, vm = rec["v"]["qpik"], rec["v"]["mink"]
            out["max_dv"] = max(float(np.abs(vq[j] - vm[j]).max()) for j in vq.keys() & vm)
    sc = make()
    call = out["call"].pair("qpik", "mink")
    return {
        "name": sc.name,
        "nv": sc.model.nv,
        "qpik": out["call"].median("qpik"),
        "mink": out["call"].median("mink"),
        "call": call.median_of_block_ratios,
        "call_min": call.block_ratio_range[0],
        "call_max": call.block_ratio_range[1],
        "tick": out["tick"].pair("qpik", "mink").median_of_block_ratios,
        "max_dv": out["max_dv"],
        "comparisons": (out["call"], out["tick"]),
    }


def run_collision(name: str, *, blocks: int, block: int) -> dict:
    sc_q, sc_m = _collision_scene(name), _collision_scene(name)
    cfg_m = mink.Configuration(sc_m.model, sc_m.q0)
    # mink's QP exactly: these small arms spend 28% (arm-floor-box) and 76% (two-arms) of
    # their ticks below the default singularity-robust damping's epsilon, where qpik's
    # default answer differs from mink's by design.
    ctrl = qpik.Controller(
        sc_q.model, tasks=sc_q.tasks, limits=sc_q.limits, q0=sc_q.q0, singularity_damping=None
    )
    cfg_s = mink.Configuration(sc_q.model, sc_q.q0)  # qpik's state, for the accuracy checks
    ours = qpik.ik.qp.collision_rows.CollisionRows(sc_q.limits[2], sc_q.model)
    tight = {"primal_tol": 1e-12, "dual_tol": 1e-12}
    acc: dict[str, Any] = {"dv": 0.0, "dG": 0.0, "dh": 0.0, "same": True, "active": 0}
    k = {"qpik": 0, "mink": 0}

    def prepare_q(i: int) -> Any:
        """Untimed: the target, and every 10th tick the accuracy checks on qpik's state."""
        sc_q.move(k["qpik"] * DT)
        if k["qpik"] % 10:
            return None
        cfg_s.update(np.array(ctrl.q))
        v_ref = mink.solve_ik(cfg_s, sc_q.tasks, DT, "daqp", limits=sc_q.limits, **tight)
        ref = sc_q.limits[2].compute_qp_inequalities(cfg_s, DT)
        got = ours.compute_qp_inequalities(cfg_s, DT)
        fin = np.isfinite(ref.h)
        acc["same"] &= bool(np.array_equal(fin, np.isfinite(got.h)))
        acc["dG"] = max(acc["dG"], float(np.abs(got.G - ref.G).max(initial=0.0)))
        acc["dh"] = max(acc["dh"], float(np.abs(got.h[fin] - ref.h[fin]).max(initial=0.0)))
        return v_ref

    def step_q(_: Any) -> Any:
        return ctrl.step(dt=DT)

    def after_q(i: int, v_ref: Any, res: Any) -> None:
        if not res.status.moves:
            raise RuntimeError(f"qpik tick failed: {res.status} {res.message}")
        if v_ref is not None:
            acc["dv"] = max(acc["dv"], float(np.abs(res.velocity - v_ref).max()))
        k["qpik"] += 1

    state: dict[str, Any] = {}

    def prepare_m(i: int) -> None:
        sc_m.move(k["mink"] * DT)

    def solve_m(_: Any) -> None:
        state["v"] = mink.solve_ik(cfg_m, sc_m.tasks, DT, "daqp", limits=sc_m.limits)

    def integrate_m(_: Any) -> None:
        cfg_m.integrate_inplace(state["v"], DT)

    def after_m(i: int, x: Any, out: Any) -> None:
        con = sc_m.limits[2].compute_qp_inequalities(cfg_m, DT)
        acc["active"] += int(np.isfinite(con.h).sum())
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
    ).run(range(blocks * block), block=block, warmup=range(block))
    pair = comp.pair("qpik", "mink")
    return {
        "name": name,
        "solver": ctrl.solver,
        "max_dG": acc["dG"],
        "max_dh": acc["dh"],
        "same_pattern": acc["same"],
        "nv": sc_q.model.nv,
        "pairs": len(sc_q.limits[2].geom_id_pairs),
        "active": acc["active"] / max(1, k["mink"]),
        "qpik": comp.median("qpik"),
        "mink": comp.median("mink"),
        "ratio": pair.median_of_block_ratios,
        "ratio_min": pair.block_ratio_range[0],
        "ratio_max": pair.block_ratio_range[1],
        "max_dv": acc["dv"],
        "comparison": comp,
    }


def _oneshot_table(rows: list[dict]) -> str:
    lines = [
        "| scenario | nv | qpik.solve_ik median [us] | mink.solve_ik median [us] | "
        "call qpik/mink (paired median; min-max) | tick incl. integrate_inplace qpik/mink | "
        "max abs(v_qpik - v_mink) [rad/s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['name']} (daqp) | {r['nv']} | {r['qpik'] * 1e6:.1f} | {r['mink'] * 1e6:.1f} "
            f"| **{r['call']:.3f}** ({r['call_min']:.3f}-{r['call_max']:.3f}) | "
            f"{r['tick']:.3f} | {r['max_dv']:.1e} |"
        )
    return "\n".join(lines)


def _collision_table(rows: list[dict]) -> str:
    lines = [
        "| scene | nv | geom pairs | active pairs per tick | qpik step median [us] | "
        "mink tick median [us] | qpik/mink (paired median; min-max) | "
        "rows: max abs dG, dh (same inactive pairs) | "
        "max abs(v_qpik - v_mink, daqp tight) [rad/s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        pattern = "yes" if r["same_pattern"] else "NO"
        lines.append(
            f"| {r['name']} (qpik: {r['solver']}; mink: daqp) | {r['nv']} | {r['pairs']} | "
            f"{r['active']:.1f} | {r['qpik'] * 1e6:.1f} | {r['mink'] * 1e6:.1f} | "
            f"**{r['ratio']:.3f}** ({r['ratio_min']:.3f}-{r['ratio_max']:.3f}) | "
            f"{r['max_dG']:.1e}, {r['max_dh']:.1e} ({pattern}) | {r['max_dv']:.1e} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short run; do not write results")
    parser.add_argument("--no-write", action="store_true", help="print only")
    parser.add_argument("--blocks", type=int, default=10)
    parser.add_argument("--block", type=int, default=300)
    args = parser.parse_args(argv)
    blocks, block = (3, 100) if args.quick else (args.blocks, args.block)
    one = [
        run_oneshot(make, blocks=blocks, block=block)
        for make in (lambda: shipped_arm("panda", amplitude=0.1), shipped_humanoid)
    ]
    col = [
        run_collision(name, blocks=blocks, block=block) for name in ("arm-floor-box", "two-arms")
    ]
    t1, t2 = _oneshot_table(one), _collision_table(col)
    print(t1)
    print()
    print(t2)
    if not (args.quick or args.no_write):
        from importlib.metadata import version

        machine = (
            f"Machine: {platform.machine()}, {platform.processor() or 'cpu'}; Python "
            f"{platform.python_version()}; mink {version('mink')}, mujoco {mujoco.__version__}, "
            f"numpy {np.__version__}, daqp {version('daqp')}, qpik {qpik.__version__}\n\n"
        )
        cmd = f"`python benchmarks/bench_oneshot.py --blocks {blocks} --block {block}`"
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from _results import write_section

        write_section(
            "oneshot",
            "## One-shot calls: qpik.solve_ik vs mink.solve_ik\n\n"
            f"Command: {cmd} ({blocks} paired blocks of {block} ticks per side, order rotated "
            "per block, after a warm-up block, dt = 5 ms; `benchmarks/_harness.py`)\n\n"
            + machine
            + "Goal: call qpik/mink <= 0.35 on the Panda and the humanoid.\n\n"
            + t1
            + "\n",
        )
        write_section(
            "collision",
            "## Collision avoidance: qpik.Controller.step vs mink.solve_ik\n\n"
            f"Command: {cmd}\n\n"
            + machine
            + "Goal: qpik/mink <= 0.35 with a mink.CollisionAvoidanceLimit in the problem.\n\n"
            + t2
            + "\n",
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
