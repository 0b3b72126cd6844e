"""IK-to-convergence benchmark: qpik.solve_pose (NR, DLS, LM) vs the Robotics Toolbox's
``ik_LM`` and a loop of ``mink.solve_ik``, on random reachable poses.

Run from the repository root:

    python benchmarks/bench_ik.py                    # 1000 poses per robot, writes RESULTS.md
    python benchmarks/bench_ik.py --poses 20 --no-write   # smoke run

Poses: forward kinematics of configurations drawn uniformly within the joint limits
(``numpy.random.default_rng(seed)``, seed 0), for the shipped Panda (site ``tcp``) and UR5e
(site ``tool``). A solve succeeds when the returned configuration is within the joint
limits and its pose, recomputed by forward kinematics, is within 1e-5 m and 1e-4 rad of
the target.

Solvers, interleaved pose by pose so that the machine's noise hits all of them alike:

- ``qpik.solve_pose`` with each method (defaults otherwise: initial guess the model's
  keyframe, random restarts within the limits, time limit 1 s);
- ``roboticstoolbox-python``'s ``Robot.ik_LM`` (C++) on the toolbox's own Panda model
  (``rtb.models.Panda()``, the same joint limits), for the same joint configurations
  (their poses by the toolbox's own forward kinematics), when the package is installed.
  Its defaults except ``tol = 5e-11`` (its error measure is ``E = 0.5 |e|^2``, so this is
  ``|e| <= 1e-5``, enough for both tolerances); its own random initial guesses and
  restarts (``np.random.seed(seed)`` first);
- a loop of ``mink.solve_ik`` (daqp) to convergence, as users write it: one FrameTask
  (``lm_damping=0.1``) and a ``ConfigurationLimit``, ``dt = 1``, at most 200 iterations
  from the keyframe, no restarts;
- the same loop on a ``qpik.Controller`` (``step(dt=1)``, ``max_dt=1``): the other way to
  build solve_pose on qpik's QP, measured to choose between them (its per-iteration time
  against solve_pose's).

Times are wall clock per solve around the call. Ratio: median time / ``ik_LM``'s median
time on the same poses in the same run.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mink
import mujoco
import numpy as np

import qpik

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _results import versions  # noqa: E402

ROBOTS = {"panda": "tcp", "ur5e": "tool"}
POS_TOL, ROT_TOL = 1e-5, 1e-4
MINK_ITERATIONS = 200
RTB_TOL = 0.5 * POS_TOL**2


@dataclass
class Tally:
    """One solver's record over the poses."""

    label: str
    times: list[float] = field(default_factory=list)
    successes: int = 0
    out_of_limits: int = 0
    restarts: list[int] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)

    def add(self, dt: float, ok: bool, in_limits: bool, restarts: int, iterations: int) -> None:
        self.times.append(dt)
        self.successes += bool(ok and in_limits)
        self.out_of_limits += not in_limits
        self.restarts.append(restarts)
        self.iterations.append(iterations)

    def row(self) -> dict[str, Any]:
        n = len(self.times)
        return {
            "label": self.label,
            "n": n,
            "success": self.successes / n if n else float("nan"),
            "out_of_limits": self.out_of_limits,
            "median": statistics.median(self.times),
            "p95": float(np.percentile(self.times, 95)),
            "restarts": float(np.mean(self.restarts)),
            "iterations": float(np.mean(self.iterations)),
            "per_iteration": sum(self.times) / max(1, sum(self.iterations)),
        }


def _pose_errors(
    p: np.ndarray, R: np.ndarray, p_t: np.ndarray, R_t: np.ndarray
) -> tuple[float, float]:
    """Position [m] and rotation angle [rad] between two poses (rotation matrices)."""
    pos = float(np.linalg.norm(p - p_t))
    cos = (np.trace(R.T @ R_t) - 1.0) / 2.0
    # arccos is ill-conditioned near 0: use the skew part for small angles.
    skew = R.T @ R_t - R_t.T @ R
    sin = np.linalg.norm([skew[2, 1], skew[0, 2], skew[1, 0]]) / 2.0
    return pos, float(np.arctan2(sin, np.clip(cos, -1.0, 1.0)))


class MujocoArm:
    """One shipped arm: random poses, FK checks, and the MuJoCo-side solvers."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.frame = ROBOTS[name]
        self.model = qpik.load_model(name)
        self.data = mujoco.MjData(self.model)
        self.sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, self.frame)
        self.lower = self.model.jnt_range[:, 0].copy()
        self.upper = self.model.jnt_range[:, 1].copy()
        self.q_home = self.model.key_qpos[0].copy()

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.sid].copy(), self.data.site_xmat[self.sid].reshape(
            3, 3
        ).copy()

    def in_limits(self, q: np.ndarray) -> bool:
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def check(self, q: np.ndarray, target: tuple[np.ndarray, np.ndarray]) -> bool:
        pos, rot = _pose_errors(*self.fk(q), *target)
        return pos <= POS_TOL and rot <= ROT_TOL

    def qpik_solver(
        self, method: str
    ) -> Callable[[tuple[np.ndarray, np.ndarray]], tuple[Any, ...]]:
        rng = np.random.default_rng(1)

        def solve(target: tuple[np.ndarray, np.ndarray]) -> tuple[Any, ...]:
            T = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target[1]), target[0])
            t0 = time.perf_counter()
            res = qpik.solve_pose(self.model, {self.frame: T}, method=method, seed=rng)
            dt = time.perf_counter() - t0
            return dt, res.q, res.restarts, res.iterations

        return solve

    def controller_solver(self) -> Callable[[tuple[np.ndarray, np.ndarray]], tuple[Any, ...]]:
        """qpik.Controller stepped with dt = 1 to convergence: the other way to build IK on
        qpik's QP (measured here to choose: it pays a control tick's checks per iteration)."""
        task = qpik.FrameTask(self.frame, "site", 1.0, 1.0, gain=1.0, lm_damping=0.1)
        ctrl = qpik.Controller(
            self.model,
            tasks=[task],
            limits=[mink.ConfigurationLimit(self.model)],
            q0=self.q_home,
            max_dt=1.0,
        )

        def solve(target: tuple[np.ndarray, np.ndarray]) -> tuple[Any, ...]:
            T = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target[1]), target[0])
            t0 = time.perf_counter()
            ctrl.reset(q=self.q_home)
            task.set_target(T)
            k = 0
            for k in range(MINK_ITERATIONS + 1):
                err = task.compute_error(ctrl.configuration)
                if np.linalg.norm(err[:3]) <= POS_TOL and np.linalg.norm(err[3:]) <= ROT_TOL:
                    break
                if k == MINK_ITERATIONS:
                    break
                ctrl.step(dt=1.0)
            dt = time.perf_counter() - t0
            return dt, ctrl.q.copy(), 0, k

        return solve

    def mink_solver(self) -> Callable[[tuple[np.ndarray, np.ndarray]], tuple[Any, ...]]:
        cfg = mink.Configuration(self.model, self.q_home)
        task = mink.FrameTask(
            self.frame, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=0.1
        )
        limits = [mink.ConfigurationLimit(self.model)]

        def solve(target: tuple[np.ndarray, np.ndarray]) -> tuple[Any, ...]:
            T = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target[1]), target[0])
            t0 = time.perf_counter()
            cfg.update(self.q_home)
            task.set_target(T)
            k = 0
            for k in range(MINK_ITERATIONS + 1):
                err = task.compute_error(cfg)
                if np.linalg.norm(err[:3]) <= POS_TOL and np.linalg.norm(err[3:]) <= ROT_TOL:
                    break
                if k == MINK_ITERATIONS:
                    break
                v = mink.solve_ik(cfg, [task], 1.0, "daqp", damping=1e-12, limits=limits)
                cfg.integrate_inplace(v, 1.0)
            dt = time.perf_counter() - t0
            return dt, cfg.q.copy(), 0, k

        return solve


class RtbPanda:
    """The Robotics Toolbox's own Panda and its ``ik_LM``."""

    def __init__(self, seed: int) -> None:
        import roboticstoolbox as rtb

        self.robot = rtb.models.Panda()
        self.lower, self.upper = self.robot.qlim[0].copy(), self.robot.qlim[1].copy()
        np.random.seed(seed)  # ik_LM draws its initial guesses from numpy's global generator

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T = np.asarray(self.robot.fkine(q).A)
        return T[:3, 3].copy(), T[:3, :3].copy()

    def solve(self, target: tuple[np.ndarray, np.ndarray]) -> tuple[Any, ...]:
        Tep = np.eye(4)
        Tep[:3, :3], Tep[:3, 3] = target[1], target[0]
        t0 = time.perf_counter()
        sol = self.robot.ik_LM(Tep, tol=RTB_TOL)
        dt = time.perf_counter() - t0
        return (
            dt,
            np.asarray(sol.q, dtype=float),
            max(0, int(sol.searches) - 1),
            int(sol.iterations),
        )

    def in_limits(self, q: np.ndarray) -> bool:
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def check(self, q: np.ndarray, target: tuple[np.ndarray, np.ndarray]) -> bool:
        pos, rot = _pose_errors(*self.fk(q), *target)
        return pos <= POS_TOL and rot <= ROT_TOL


def _rtb_available() -> bool:
    try:
        import roboticstoolbox  # noqa: F401
    except ImportError:
        return False
    return True


def run_robot(
    name: str, *, poses: int, seed: int, methods: list[str], rtb: bool, with_mink: bool
) -> list[dict[str, Any]]:
    arm = MujocoArm(name)
    rng = np.random.default_rng(seed)
    configs = [rng.uniform(arm.lower, arm.upper) for _ in range(poses)]
    targets = [arm.fk(q) for q in configs]
    solvers: list[tuple[Tally, Callable[..., tuple[Any, ...]], Any, list[Any]]] = []
    for m in methods:
        solvers.append((Tally(f"qpik.solve_pose {m}"), arm.qpik_solver(m), arm, targets))
    if rtb and name == "panda":
        tb = RtbPanda(seed)
        tb_targets = [tb.fk(q) for q in configs]
        solvers.append((Tally("rtb ik_LM (C++)"), tb.solve, tb, tb_targets))
    if with_mink:
        solvers.append((Tally("qpik.Controller loop"), arm.controller_solver(), arm, targets))
        solvers.append((Tally("mink.solve_ik loop"), arm.mink_solver(), arm, targets))
    # Warm up every solver (caches, first-call imports) on a pose outside the sample.
    for _, solve, _, tg in solvers:
        solve(tg[0])
    for i in range(poses):
        for tally, solve, owner, tg in solvers:
            dt, q, restarts, iterations = solve(tg[i])
            tally.add(dt, owner.check(q, tg[i]), owner.in_limits(q), restarts, iterations)
    rows = [t.row() for t, _, _, _ in solvers]
    for r in rows:
        r["robot"] = name
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    ref = {r["robot"]: r["median"] for r in rows if r["label"].startswith("rtb")}
    ref_panda = ref.get("panda")
    lines = [
        "| robot | solver | poses | success [%] | out of limits | median [µs] | p95 [µs] "
        "| mean restarts | mean iterations | µs per iteration | median / ik_LM median (Panda) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        ratio = f"{r['median'] / ref_panda:.2f}" if ref_panda else "-"
        lines.append(
            f"| {r['robot']} | {r['label']} | {r['n']} | {100 * r['success']:.1f} "
            f"| {r['out_of_limits']} | {r['median'] * 1e6:.0f} | {r['p95'] * 1e6:.0f} "
            f"| {r['restarts']:.2f} | {r['iterations']:.1f} | {r['per_iteration'] * 1e6:.0f} "
            f"| {ratio} |"
        )
    return "\n".join(lines)


def goals(rows: list[dict[str, Any]]) -> str:
    lm = [r for r in rows if r["label"] == "qpik.solve_pose lm"]
    ref = [r for r in rows if r["label"].startswith("rtb")]
    out = []
    for r in lm:
        ok = r["success"] >= 0.995 and r["out_of_limits"] == 0
        out.append(
            f"- {r['robot']}: solve_pose (LM) success {100 * r['success']:.1f}% (goal >= 99.5%), "
            f"{r['out_of_limits']} solutions out of limits (goal 0): {'met' if ok else 'NOT met'}"
        )
        if ref:
            ratio = r["median"] / ref[0]["median"]
            out.append(
                f"- {r['robot']}: median {r['median'] * 1e6:.0f} µs = {ratio:.2f}x ik_LM's "
                f"Panda median {ref[0]['median'] * 1e6:.0f} µs (goal <= 2x): "
                f"{'met' if ratio <= 2 else 'NOT met'}"
            )
    if not ref:
        out.append("- ik_LM: roboticstoolbox-python is not installed; no ratio measured")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--poses", type=int, default=1000, help="poses per robot")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--robot", action="append", default=None, choices=sorted(ROBOTS))
    parser.add_argument("--method", action="append", default=None, choices=["nr", "dls", "lm"])
    parser.add_argument("--no-rtb", action="store_true", help="skip the Robotics Toolbox")
    parser.add_argument("--no-mink", action="store_true", help="skip the mink loop")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    methods = args.method or ["nr", "dls", "lm"]
    rtb = not args.no_rtb and _rtb_available()
    rows: list[dict[str, Any]] = []
    started = time.perf_counter()
    for name in args.robot or list(ROBOTS):
        rows += run_robot(
            name,
            poses=args.poses,
            seed=args.seed,
            methods=methods,
            rtb=rtb,
            with_mink=not args.no_mink,
        )
    wall = time.perf_counter() - started
    text = table(rows) + "\n\n" + goals(rows)
    print(text)
    if not args.no_write:
        sys.path.insert(0, str(ROOT))
        import os

        from _results import write_section

        load = " ".join(f"{x:.2f}" for x in os.getloadavg())
        header = (
            "## IK to convergence: qpik.solve_pose vs ik_LM and a mink loop\n\n"
            f"Command: `python benchmarks/bench_ik.py --poses {args.poses} --seed {args.seed}` "
            f"({args.poses} random reachable poses per robot; whole run {wall:.0f} s)\n\n"
            f"Machine: 2-core shared CPU ({platform.machine()}; other work ran at the same "
            f"time, load average at the end {load}: absolute times are noisy, the ratios of "
            f"solvers interleaved pose by pose less so); "
            f"{versions('mink', 'daqp', 'roboticstoolbox-python')}\n\n"
            "Success: in the joint limits and within 1e-5 m / 1e-4 rad by forward kinematics "
            "of the returned configuration. ik_LM runs on the toolbox's own Panda for the same "
            "joint configurations (no UR5e row: the comparison the issue asks for is the "
            "Panda's); the last column divides by its Panda median.\n\n"
        )
        write_section("ik", header + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
