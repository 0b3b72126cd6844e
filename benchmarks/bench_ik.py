"""IK to convergence: ``qpik.solve_pose`` vs the Robotics Toolbox's C++ ``ETS.ik_LM``, from
the same start, on random reachable poses.

Run from the repository root (``ik_LM`` needs the ``bench`` extra):

    python benchmarks/bench_ik.py                           # 1000 poses, writes RESULTS.md
    python benchmarks/bench_ik.py --poses 20 --repeats 1 --no-write   # smoke run

Poses: forward kinematics (MuJoCo) of configurations drawn uniformly within the joint
limits, for the shipped Panda (site ``tcp``) and UR5e (site ``tool``); 10 more poses,
outside the sample, warm every solver up. Seeds: ``benchmarks/_harness.seed_all(seed)``
(numpy, Python's ``random``, the C library's ``srand``); the poses and the random starts
come from its Generator.

Both solvers work on the same kinematics: the toolbox's robot is loaded from the URDF
that ``benchmarks/_urdf.py`` writes from the MuJoCo model (``URDF_file`` +
``rtb.Robot``), its ETS to the same site taken once (``robot.ets(end=site)``), and its
forward kinematics is checked against MuJoCo's on 50 random configurations before timing
(the run aborts above 1e-9).

Starts (the same for both solvers): ``home``, the model's keyframe; ``random``, one random
in-limit configuration per pose (drawn once, shared). Restarts after a failed first search
are each solver's own: qpik's from a ``numpy.random.Generator`` seeded with ``seed + i``
for pose i, the toolbox's from ``std::rand`` after ``srand(seed + i)`` (both made before
the timer), so a pose's restarts are the same in every repeat.

Inside the timer (``benchmarks/_harness.py``: one ``time.perf_counter_ns`` pair):
qpik ``solve_pose(model, {site: mink.SE3}, q0=q0, seed=generator)`` (its defaults
otherwise: Levenberg-Marquardt, 1e-5 m / 1e-4 rad, up to 50 restarts, the joint limits as
bounds), and ``ets.ik_LM(Tep, q0=q0, tol=tol)`` with the target a numpy 4x4 (its defaults
otherwise: ``ilimit=30, slimit=100, joint_limits=True``, Chan's damping ``k=1``). The
target's conversion to each library's type is made before the timer.

Success, the same rule for both, judged after the timer: the returned configuration is in
the joint limits and its pose by MuJoCo forward kinematics is within 1e-5 m and 1e-4 rad
of the target. ``ik_LM`` stops when ``E = 0.5 (|e_p|^2 + |e_r|^2) < tol``; with
``tol = 5e-11`` every stop has ``|e_p|, |e_r| <= 1e-5``, the loosest tolerance under which
each of its stops meets the rule (qpik stops at 1e-5 m / 1e-4 rad); ``tol = 1e-12`` (as
in issue 33's measurement) is run alongside.

With ``--others``, from the home start only: ``solve_pose`` with NR and DLS, and loops of
``dt = 1`` differential IK steps as users write them (one FrameTask, ``lm_damping=0.1``, a
``ConfigurationLimit``, at most 200 iterations, no restarts) on ``qpik.Controller`` and on
``mink.solve_ik``, as further sides of the same comparison (their ratios are qpik LM over
them).

Blocks of 100 poses, one solver at a time, order rotated per block, ``--repeats`` passes.
Ratio: qpik/ik_LM, the median of the per-block ratios of median solve times (paired), the
ratio of the overall medians, and the range over repeats.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mink
import mujoco
import numpy as np

import qpik

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _harness import Comparison, Side, fmt_pair, seed_all, seed_c_rand  # noqa: E402
from _results import versions  # noqa: E402
from _urdf import mjcf_to_urdf  # noqa: E402

ROBOTS = {"panda": "tcp", "ur5e": "tool"}
POS_TOL, ROT_TOL = 1e-5, 1e-4
RTB_TOLS = (5e-11, 1e-12)
WARMUP = 10
LOOP_ITERATIONS = 200
STAGES = ("solve from q0 to tolerance (restarts included)",)


def _pose_errors(
    p: np.ndarray, R: np.ndarray, p_t: np.ndarray, R_t: np.ndarray
) -> tuple[float, float]:
    """Position [m] and rotation angle [rad] between two poses (rotation matrices)."""
    pos = float(np.linalg.norm(p - p_t))
    cos = (np.trace(R.T @ R_t) - 1.0) / 2.0
    skew = R.T @ R_t - R_t.T @ R
    sin = np.linalg.norm([skew[2, 1], skew[0, 2], skew[1, 0]]) / 2.0
    return pos, float(np.arctan2(sin, np.clip(cos, -1.0, 1.0)))


@dataclass
class Tally:
    """One solver's record over its solves."""

    solves: int = 0
    successes: int = 0
    out_of_limits: int = 0
    restarts: list[int] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)


class Arm:
    """One shipped arm in MuJoCo: the poses, the starts and the success rule."""

    def __init__(self, name: str, *, poses: int, seed: int) -> None:
        self.name = name
        self.frame = ROBOTS[name]
        self.robot = qpik.load_robot(name)
        self.model = self.robot.model
        self.data = mujoco.MjData(self.model)
        self.sid = self.model.site(self.frame).id
        self.lower = self.model.jnt_range[:, 0].copy()
        self.upper = self.model.jnt_range[:, 1].copy()
        self.home = self.model.key_qpos[0].copy()
        self.seed = seed
        self.poses = poses
        rng = seed_all(seed)
        n = poses + WARMUP
        configs = [rng.uniform(self.lower, self.upper) for _ in range(n)]
        self.targets = [self.fk(q) for q in configs]
        self.random_starts = [rng.uniform(self.lower, self.upper) for _ in range(n)]
        self.matrices = []
        for p, R in self.targets:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R, p
            self.matrices.append(T)
        self.se3 = [
            mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), p)
            for p, R in self.targets
        ]

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)
        return (
            self.data.site_xpos[self.sid].copy(),
            self.data.site_xmat[self.sid].reshape(3, 3).copy(),
        )

    def start(self, kind: str, i: int) -> np.ndarray:
        return self.home.copy() if kind == "home" else self.random_starts[i].copy()

    def judge(self, tally: Tally, i: int, q: np.ndarray, restarts: int, iterations: int) -> None:
        """Record solve ``i`` (the warm-up poses, ``i >= poses``, are not recorded)."""
        if i >= self.poses:
            return
        q = np.asarray(q, dtype=float)
        inside = bool(np.all(q >= self.lower) and np.all(q <= self.upper))
        pos, rot = _pose_errors(*self.fk(q), *self.targets[i])
        tally.solves += 1
        tally.successes += bool(inside and pos <= POS_TOL and rot <= ROT_TOL)
        tally.out_of_limits += not inside
        tally.restarts.append(restarts)
        tally.iterations.append(iterations)


def rtb_ets(arm: Arm, workdir: Path) -> Any:
    """The toolbox's ETS of the same kinematics (URDF from the MjModel), checked."""
    import roboticstoolbox as rtb
    from roboticstoolbox.models.URDF.URDFRobot import URDF_file

    urdf, _ = mjcf_to_urdf(arm.model, dict(arm.robot.velocity_limits))
    path = workdir / f"{arm.name}.urdf"
    path.write_text(urdf)
    links, robot_name, _ = URDF_file(str(path))
    ets = rtb.Robot(links, name=robot_name).ets(end=arm.frame)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(50):
        q = rng.uniform(arm.lower, arm.upper)
        T = np.asarray(ets.fkine(q))
        p, R = arm.fk(q)
        worst = max(worst, float(np.abs(T[:3, 3] - p).max()), float(np.abs(T[:3, :3] - R).max()))
    if worst > 1e-9:
        raise RuntimeError(f"{arm.name}: the toolbox's kinematics differ from MuJoCo's ({worst})")
    return ets


def qpik_side(arm: Arm, kind: str, tally: Tally, method: str = "lm") -> Side:
    model, frame = arm.model, arm.frame

    def prepare(i: int) -> tuple[dict[str, mink.SE3], np.ndarray, np.random.Generator]:
        return {frame: arm.se3[i]}, arm.start(kind, i), np.random.default_rng(arm.seed + i)

    def solve(x: tuple[Any, ...]) -> Any:
        return qpik.solve_pose(model, x[0], q0=x[1], seed=x[2], method=method)

    def after(i: int, x: Any, res: Any) -> None:
        arm.judge(tally, i, res.q, res.restarts, res.iterations)

    name = "qpik.solve_pose" + ("" if method == "lm" else f" {method}")
    return Side(name, [(STAGES, solve)], prepare, after)


def loop_side(arm: Arm, kind: str, tally: Tally, *, library: str) -> Side:
    """A loop of differential IK steps (``dt = 1``) to convergence, as users write it: one
    FrameTask (``lm_damping=0.1``) and a ``ConfigurationLimit``, at most 200 iterations,
    no restarts. ``library``: "mink" (``mink.solve_ik``, daqp) or "qpik"
    (``qpik.Controller.step``). The target is set inside the timer, as ``solve_pose``
    takes it."""
    model, frame = arm.model, arm.frame
    if library == "mink":
        task: Any = mink.FrameTask(
            frame, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=0.1
        )
        cfg = mink.Configuration(model, arm.home)
        limits = [mink.ConfigurationLimit(model)]

        def reset(q0: np.ndarray) -> None:
            cfg.update(q0)

        def step() -> None:
            v = mink.solve_ik(cfg, [task], 1.0, "daqp", damping=1e-12, limits=limits)
            cfg.integrate_inplace(v, 1.0)

        def q() -> np.ndarray:
            return cfg.q.copy()

        config = cfg
    else:
        task = qpik.FrameTask(frame, "site", 1.0, 1.0, gain=1.0, lm_damping=0.1)
        ctrl = qpik.Controller(
            model, tasks=[task], limits=[mink.ConfigurationLimit(model)], q0=arm.home, max_dt=1.0
        )

        def reset(q0: np.ndarray) -> None:
            ctrl.reset(q=q0)

        def step() -> None:
            ctrl.step(dt=1.0)

        def q() -> np.ndarray:
            return np.array(ctrl.q, dtype=float)

        config = ctrl.configuration

    def prepare(i: int) -> tuple[mink.SE3, np.ndarray]:
        return arm.se3[i], arm.start(kind, i)

    def solve(x: tuple[Any, ...]) -> int:
        reset(x[1])
        task.set_target(x[0])
        k = 0
        for k in range(LOOP_ITERATIONS + 1):
            err = task.compute_error(config)
            if np.linalg.norm(err[:3]) <= POS_TOL and np.linalg.norm(err[3:]) <= ROT_TOL:
                break
            if k == LOOP_ITERATIONS:
                break
            step()
        return k

    def after(i: int, x: Any, k: int) -> None:
        arm.judge(tally, i, q(), 0, k)

    name = "mink.solve_ik loop" if library == "mink" else "qpik.Controller loop"
    return Side(name, [(STAGES, solve)], prepare, after)


def rtb_side(arm: Arm, ets: Any, kind: str, tol: float, tally: Tally) -> Side:
    def prepare(i: int) -> tuple[np.ndarray, np.ndarray]:
        seed_c_rand(arm.seed + i)
        return arm.matrices[i], arm.start(kind, i)

    def solve(x: tuple[Any, ...]) -> Any:
        return ets.ik_LM(x[0], q0=x[1], tol=tol)

    def after(i: int, x: Any, sol: Any) -> None:
        arm.judge(tally, i, sol.q, max(0, int(sol.searches) - 1), int(sol.iterations))

    return Side(f"rtb ets.ik_LM tol {tol:g}", [(STAGES, solve)], prepare, after)


def _rtb_available() -> bool:
    try:
        import roboticstoolbox  # noqa: F401
    except ImportError:
        return False
    return True


def run_robot(
    name: str,
    *,
    poses: int,
    seed: int,
    block: int,
    repeats: int,
    rtb: bool,
    workdir: Path,
    others: bool = False,
) -> list[dict[str, Any]]:
    arm = Arm(name, poses=poses, seed=seed)
    ets = rtb_ets(arm, workdir) if rtb else None
    rows = []
    for kind in ("home", "random"):
        tallies = [Tally()]
        sides = [qpik_side(arm, kind, tallies[0])]
        for tol in RTB_TOLS if ets is not None else ():
            tallies.append(Tally())
            sides.append(rtb_side(arm, ets, kind, tol, tallies[-1]))
        if others and kind == "home":
            for method in ("nr", "dls"):
                tallies.append(Tally())
                sides.append(qpik_side(arm, kind, tallies[-1], method))
            for library in ("qpik", "mink"):
                tallies.append(Tally())
                sides.append(loop_side(arm, kind, tallies[-1], library=library))
        comp = Comparison(sides).run(
            range(poses), block=block, repeats=repeats, warmup=range(poses, poses + WARMUP)
        )
        for s, t in zip(sides, tallies, strict=True):
            rows.append(
                {
                    "robot": name,
                    "start": kind,
                    "solver": s.name,
                    "poses": poses,
                    "solves": t.solves,
                    "success": t.successes / max(1, t.solves),
                    "out_of_limits": t.out_of_limits,
                    "median": comp.median(s.name),
                    "p95": comp.percentile(s.name, 95),
                    "restarts": float(np.mean(t.restarts)),
                    "iterations": float(np.mean(t.iterations)),
                    "per_iteration": sum(comp.times[s.name]) * 1e-9 / max(1, sum(t.iterations)),
                    "pair": None if s is sides[0] else comp.pair(sides[0].name, s.name),
                    "ran": comp.ran[s.name],
                }
            )
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| robot | start (same for both) | solver | poses x repeats | success [%] "
        "| out of limits | median [µs] | p95 [µs] | mean restarts | mean iterations "
        "| µs per iteration "
        "| qpik/this (paired median of block ratios; ratio of medians; ranges) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        pair = "-" if r["pair"] is None else fmt_pair(r["pair"])
        lines.append(
            f"| {r['robot']} | {r['start']} | {r['solver']} | {r['solves']} "
            f"| {100 * r['success']:.1f} | {r['out_of_limits']} | {r['median'] * 1e6:.0f} "
            f"| {r['p95'] * 1e6:.0f} | {r['restarts']:.2f} | {r['iterations']:.1f} "
            f"| {r['per_iteration'] * 1e6:.0f} | {pair} |"
        )
    return "\n".join(lines)


def goals(rows: list[dict[str, Any]]) -> str:
    out = []
    for r in rows:
        if r["solver"] != "qpik.solve_pose":
            continue
        ok = r["success"] >= 0.995 and r["out_of_limits"] == 0
        out.append(
            f"- {r['robot']}, {r['start']} start: solve_pose success {100 * r['success']:.1f}% "
            f"(goal >= 99.5%), {r['out_of_limits']} out of limits (goal 0): "
            f"{'met' if ok else 'NOT met'}"
        )
        for o in rows:
            same = (o["robot"], o["start"]) == (r["robot"], r["start"])
            if same and o["solver"].startswith("rtb"):
                ratio = o["pair"].median_of_block_ratios
                out.append(
                    f"- {r['robot']}, {r['start']} start: qpik/{o['solver']} = {ratio:.2f} "
                    f"(goal <= 1.0): {'met' if ratio <= 1.0 else 'NOT met'}"
                )
    if not any(r["pair"] for r in rows):
        out.append("- ik_LM: roboticstoolbox-python is not installed; no ratio measured")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--poses", type=int, default=1000, help="poses per robot")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--block", type=int, default=100, help="poses per block")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--robot", action="append", default=None, choices=sorted(ROBOTS))
    parser.add_argument("--no-rtb", action="store_true", help="skip the Robotics Toolbox")
    parser.add_argument(
        "--others",
        action="store_true",
        help="from the home start also solve_pose NR and DLS and the Controller and mink loops",
    )
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    rtb = not args.no_rtb and _rtb_available()
    rows: list[dict[str, Any]] = []
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.robot or list(ROBOTS):
            rows += run_robot(
                name,
                poses=args.poses,
                seed=args.seed,
                block=min(args.block, args.poses),
                repeats=args.repeats,
                rtb=rtb,
                workdir=Path(tmp),
                others=args.others,
            )
    wall = time.perf_counter() - started
    text = table(rows) + "\n\n" + goals(rows)
    print(text)
    if not args.no_write:
        from _results import write_section

        load = " ".join(f"{x:.2f}" for x in os.getloadavg())
        header = (
            "## IK to convergence: qpik.solve_pose vs the Robotics Toolbox's ets.ik_LM\n\n"
            f"Command: `python benchmarks/bench_ik.py --poses {args.poses} --seed {args.seed} "
            f"--repeats {args.repeats}{' --others' if args.others else ''}` "
            f"({args.poses} random reachable poses per robot, "
            f"blocks of {min(args.block, args.poses)} poses, one solver per block, order "
            f"rotated, {args.repeats} repeats; whole run {wall:.0f} s; "
            "`benchmarks/_harness.py`)\n\n"
            f"Machine: 2-core shared CPU ({platform.machine()}; load average at the end "
            f"{load}); {versions('mink', 'daqp', 'roboticstoolbox-python')}\n\n"
            "Timed: the one solve call (`qpik.solve_pose(model, {site: mink.SE3}, q0=q0, "
            "seed=generator)`; `ets.ik_LM(T_4x4, q0=q0, tol=tol)` on the ETS of the same "
            "URDF-from-MJCF kinematics, held once), inputs prepared before the timer. Same "
            "start for both (home keyframe; or one random in-limit configuration per pose), "
            "restarts each solver's own, seeded per pose. Success, the same rule for both: in "
            "the joint limits and within 1e-5 m / 1e-4 rad by MuJoCo forward kinematics. "
            "What was timed before and why it was wrong: see the docstring of "
            "`benchmarks/bench_ik.py` and issue 33 (qpik from the keyframe against ik_LM from "
            "random guesses, through the `Robot`-level wrapper that rebuilds the ETS per call, "
            "RTB's C++ generator unseeded, qpik's solvers warming each other's caches).\n\n"
        )
        write_section("ik", header + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
