"""Tick-time benchmark: qpik.Controller.step against mink.solve_ik, side by side.

Run from the repository root:

    python benchmarks/bench_tick.py            # full run, writes benchmarks/RESULTS.md
    python benchmarks/bench_tick.py --quick    # short run, prints only

Scenarios (shipped models):
- panda: FrameTask on the TCP tracking a 10 cm circle (with a small wrist rotation) plus a
  PostureTask; ConfigurationLimit + VelocityLimit (datasheet limits).
- humanoid: both feet (FrameTask), CoM, both hands moving, posture; ConfigurationLimit,
  VelocityLimit and FreeJointVelocityLimit.

Both controllers run the same closed loop on their own configuration (their velocities
agree to ~1e-12 rad/s, so the trajectories are the same). They alternate in blocks of
ticks so that machine noise hits both alike; the ratio is taken per block (paired) and
its median reported. A mink tick is ``solve_ik`` + ``Configuration.integrate_inplace``
(which runs the kinematics); a qpik tick is ``Controller.step`` (which does the same).
The floor is MuJoCo's kinematics + Jacobians + the raw backend solve of the same QP,
measured in the same run.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mink
import mujoco
import numpy as np

import qpik

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Scenario:
    name: str
    model: mujoco.MjModel
    q0: np.ndarray
    make_tasks: Callable[[mink.Configuration], tuple[list, Callable[[float], None]]]
    make_limits: Callable[[mujoco.MjModel], list]
    frames: list[str]
    com: bool


def _panda() -> Scenario:
    robot = qpik.load_robot("panda")
    model = robot.model
    q0 = robot.keyframe("home")

    def make_tasks(cfg: mink.Configuration) -> tuple[list, Callable[[float], None]]:
        ft = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1.0)
        pt = mink.PostureTask(model, cost=1e-2)
        ft.set_target_from_configuration(cfg)
        pt.set_target_from_configuration(cfg)
        T0 = ft.transform_target_to_world.copy()

        def move(t: float) -> None:
            w = 2.0 * np.pi * 0.5
            offset = np.array([0.0, 0.1 * np.cos(w * t) - 0.1, 0.1 * np.sin(w * t)])
            rot = mink.SO3.from_rpy_radians(0.2 * np.sin(w * t), 0.0, 0.0)
            ft.set_target(mink.SE3.from_translation(offset) @ T0 @ mink.SE3.from_rotation(rot))

        return [ft, pt], move

    def make_limits(m: mujoco.MjModel) -> list:
        return [mink.ConfigurationLimit(m), mink.VelocityLimit(m, robot.velocity_limits)]

    return Scenario("panda", model, q0, make_tasks, make_limits, ["tcp"], False)


def _humanoid() -> Scenario:
    robot = qpik.load_robot("humanoid")
    model = robot.model
    q0 = robot.keyframe(robot.default_keyframe or "stand")
    feet = list(robot.feet)
    hands = ["left_hand", "right_hand"]

    def make_tasks(cfg: mink.Configuration) -> tuple[list, Callable[[float], None]]:
        foot_tasks = [
            mink.FrameTask(f, "site", position_cost=10.0, orientation_cost=10.0) for f in feet
        ]
        hand_tasks = [
            mink.FrameTask(h, "site", position_cost=1.0, orientation_cost=0.2, lm_damping=1.0)
            for h in hands
        ]
        com = mink.ComTask(cost=10.0)
        posture = mink.PostureTask(model, cost=1e-1)
        tasks = [*foot_tasks, com, *hand_tasks, posture]
        for t in tasks:
            t.set_target_from_configuration(cfg)
        H0 = [h.transform_target_to_world.copy() for h in hand_tasks]

        def move(t: float) -> None:
            w = 2.0 * np.pi * 0.4
            for i, h in enumerate(hand_tasks):
                side = 1.0 if i else -1.0
                off = np.array(
                    [
                        0.12 * np.sin(w * t),
                        side * 0.05 * np.sin(2 * w * t),
                        0.1 * np.sin(w * t + side),
                    ]
                )
                h.set_target(mink.SE3.from_translation(off) @ H0[i])

        return tasks, move

    def make_limits(m: mujoco.MjModel) -> list:
        lin, ang = robot.free_joint_velocity_limit or (1.0, 3.0)
        return [
            mink.ConfigurationLimit(m),
            mink.VelocityLimit(m, robot.velocity_limits),
            mink.FreeJointVelocityLimit(m, max_linear_velocity=lin, max_angular_velocity=ang),
        ]

    return Scenario("humanoid", model, q0, make_tasks, make_limits, [*feet, *hands], True)


def _floor_fn(sc: Scenario, cfg: mink.Configuration, ctrl: qpik.Controller) -> Callable[[], None]:
    """MuJoCo kinematics + frame/CoM Jacobians + one raw daqp.solve of the tick's QP."""
    import daqp

    m, d = sc.model, cfg.data
    nv = m.nv
    ids = [m.site(f).id for f in sc.frames]
    jp, jr = np.zeros((3, nv)), np.zeros((3, nv))
    jc = np.zeros((3, nv))
    qp = ctrl._qp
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
        if sc.com:
            mujoco.mj_jacSubtreeCom(m, d, jc, 1)
        daqp.solve(H, c, A, bu, bl, sense)

    return floor


def run(sc: Scenario, *, blocks: int, block: int, solver: str, dt: float) -> dict:
    cfg_m = mink.Configuration(sc.model, sc.q0)
    cfg_q = mink.Configuration(sc.model, sc.q0)
    tasks_m, move_m = sc.make_tasks(cfg_m)
    tasks_q, move_q = sc.make_tasks(cfg_q)
    limits_m = sc.make_limits(sc.model)
    limits_q = sc.make_limits(sc.model)
    ctrl = qpik.Controller(sc.model, tasks=tasks_q, limits=limits_q, solver=solver, q0=sc.q0)
    pc = time.perf_counter
    t_q: list[float] = []
    t_m: list[float] = []
    t_f: list[float] = []
    ratios: list[float] = []
    max_dv = 0.0
    k_q = k_m = 0
    floor = None
    for b in range(blocks + 1):  # block 0 is warm-up
        bq: list[float] = []
        bm: list[float] = []
        for _ in range(block):
            move_q(k_q * dt)
            t0 = pc()
            res = ctrl.step(dt=dt)
            bq.append(pc() - t0)
            k_q += 1
            if not res.status.moves:
                raise RuntimeError(f"qpik tick failed: {res.status} {res.message}")
        for _ in range(block):
            move_m(k_m * dt)
            t0 = pc()
            v = mink.solve_ik(cfg_m, tasks_m, dt, solver, damping=1e-12, limits=limits_m)
            cfg_m.integrate_inplace(v, dt)
            bm.append(pc() - t0)
            k_m += 1
        max_dv = max(max_dv, float(np.abs(res.velocity - v).max()))
        if floor is None:
            floor = _floor_fn(sc, ctrl.configuration, ctrl)
        bf = []
        for _ in range(block // 4):
            t0 = pc()
            floor()
            bf.append(pc() - t0)
        if b == 0:
            continue
        t_q += bq
        t_m += bm
        t_f += bf
        ratios.append(statistics.median(bq) / statistics.median(bm))
    return {
        "name": sc.name,
        "nv": sc.model.nv,
        "qpik_med": statistics.median(t_q),
        "qpik_p95": float(np.percentile(t_q, 95)),
        "mink_med": statistics.median(t_m),
        "mink_p95": float(np.percentile(t_m, 95)),
        "floor_med": statistics.median(t_f),
        "ratio": statistics.median(ratios),
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
        "max_dv": max_dv,
        "ticks": len(t_q),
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
            f"| {r['name']} ({solver}) | {r['nv']} | {r['qpik_med'] * 1e6:.1f} | "
            f"{r['qpik_p95'] * 1e6:.1f} | {r['mink_med'] * 1e6:.1f} | {r['mink_p95'] * 1e6:.1f} "
            f"| {r['floor_med'] * 1e6:.1f} | **{r['ratio']:.3f}** ({r['ratio_min']:.3f}-"
            f"{r['ratio_max']:.3f}) | {r['max_dv']:.1e} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short run; do not write results")
    parser.add_argument("--solver", default="daqp")
    parser.add_argument("--blocks", type=int, default=20)
    parser.add_argument("--block", type=int, default=250)
    args = parser.parse_args(argv)
    blocks, block = (4, 100) if args.quick else (args.blocks, args.block)
    rows = [
        run(sc(), blocks=blocks, block=block, solver=args.solver, dt=0.005)
        for sc in (_panda, _humanoid)
    ]
    table = _table(rows, args.solver)
    print(table)
    if not args.quick:
        import daqp  # noqa: F401

        header = (
            "## Tick time: qpik vs mink\n\n"
            f"Command: `python benchmarks/bench_tick.py --solver {args.solver}` "
            f"({blocks} paired blocks of {block} ticks, dt = 5 ms)\n\n"
            f"Machine: {platform.machine()}, {platform.processor() or 'cpu'}, "
            f"{_ncpu()} cores; Python {platform.python_version()}; "
            f"mink {_ver('mink')}, mujoco {mujoco.__version__}, numpy {np.__version__}, "
            f"daqp {_ver('daqp')}, qpik {qpik.__version__}\n\n"
            "Goal: qpik/mink <= 0.25 on the Panda and <= 0.35 on the humanoid (daqp).\n\n"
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
