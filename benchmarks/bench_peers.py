"""Tick time against the peers: qpik vs placo (pinocchio + qpmad), pink (pinocchio) and mink.

Run from the repository root (needs the ``bench`` extra: ``pip install .[bench]``):

    python benchmarks/bench_peers.py            # full run, writes benchmarks/RESULTS.md
    python benchmarks/bench_peers.py --quick    # short run, prints only

Problems: the two of ``benchmarks/bench_tick.py`` (from ``tests/scenarios.py``):

- panda: FrameTask on site ``tcp`` tracking a 10 cm circle with wrist rotations (position
  cost 1, orientation cost 1, lm_damping 1) + PostureTask (cost 1e-2); ConfigurationLimit
  + VelocityLimit (datasheet limits).
- humanoid: both feet (FrameTask, costs 10/10), CoM (cost 10), both hands moving (costs
  1/0.2, lm_damping 1), posture (cost 0.1); ConfigurationLimit, VelocityLimit and
  FreeJointVelocityLimit (1 m/s, 3 rad/s); floating base.

What is timed (``benchmarks/_harness.py``: one ``time.perf_counter_ns`` pair around the
same stages for every library, blocks of one library at a time in rotating order,
repeated; paired per-block ratios):

- **tick** column: solve + integrate + kinematics update. qpik: ``Controller.step`` (its
  default solver, "native": the whole tick in one native call, and its default settings);
  placo: ``solver.solve(True)`` (solve + integrate) + ``robot.update_kinematics()``; pink:
  ``solve_ik`` + ``Configuration.integrate_inplace`` (which updates the kinematics); mink:
  ``solve_ik`` + ``Configuration.integrate_inplace`` (likewise). The moving targets of the
  tick are set *before* the timer, by each library's own setter, from values precomputed
  for every tick in that library's own type (numpy 4x4 for placo, ``pin.SE3`` for pink,
  ``mink.SE3`` for mink and qpik).
- **loop** column: each library's own target-setting call on those precomputed values
  (placo: ``task.T_world_frame = T``; pink: ``task.set_target(pin.SE3)``; mink:
  ``task.set_target(mink.SE3)``; qpik: ``qpik.FrameTask.set_target(mink.SE3)``, which
  validates its target) + the tick, in a fresh closed loop from the same start.

What was timed before, and why those figures were wrong: until this version the timed
``tick()`` of placo and pink called ``self.targets()``, which converted every moving mink
target with ``transform_target_to_world.as_matrix()`` in Python (and, for pink, built a
``pin.SE3``) inside the timer, while qpik's and mink's targets were moved by ``prepare()``
outside it. placo and pink were charged for mink's Python arithmetic (on the Panda about
22 µs of placo's 28 µs), so qpik/placo read 0.996 (Panda) and 0.893 (humanoid) where,
timed alike, the same work cost qpik 2.1x (Panda) and 1.3x (humanoid) placo's when this
harness was written (``benchmarks/RESULTS.md`` has the current figures).

The peers load a URDF written from the compiled ``mujoco.MjModel`` by
``benchmarks/_urdf.py``; before timing, its kinematics is checked against MuJoCo through
pinocchio (site poses and the subtree CoM of every joint, for 50 random configurations)
and the run aborts if they differ by more than 1e-9.

Every library runs the same closed loop (dt = 5 ms; the same target trajectory from
``Scenario.move``) on its own state, single-threaded. Tracking error = max over the run
of the position error of the moving frame(s) (tcp; both hands) after the tick, against
the target of that tick (tick column).

Differences between the problems (as close as each API allows):

- mink / qpik: the reference problem (qpik solves mink's QP; bench_tick checks the
  velocities agree to ~1e-12). daqp through qpsolvers for mink; mink ``damping=1e-12``.
  qpik's frame tasks are ``qpik.FrameTask`` with mink's costs, gains and lm_damping.
- pink: same formulation as mink (mink is a port of pink): same tasks, costs and
  lm_damping; ConfigurationLimit with gain 0.95 (mink's default), VelocityLimit from the
  URDF velocity limits; daqp through qpsolvers; ``damping=1e-12``. Pink has no
  free-joint velocity limit: the floating base's velocity is bounded (1 m/s, 3 rad/s) by
  setting pinocchio's ``velocityLimit`` of the free flyer, which pink's VelocityLimit
  then applies in the base's local frame (mink bounds the linear part in the world
  frame).
- placo: weighted least squares with weight = cost**2 (mink's cost multiplies the
  residual; placo's weight multiplies its square). Frame tasks are placo's position +
  orientation tasks (position error in the world frame, orientation error log(R_t R^T);
  mink uses the body-frame SE(3) log with its Jacobian, so the orientation linearisation
  differs slightly). No Levenberg-Marquardt damping (lm_damping has no placo equivalent).
  Joint limits are hard bounds q + dq in [lower, upper] (mink: 0.95 of the distance);
  velocity limits |dq| <= v_max dt from the URDF; no velocity limit on the floating base
  (placo has none); no regularisation task is added (whatever placo's solver does
  internally is kept). Solver: qpmad (placo's only one).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import mink  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import qpik  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))
from _harness import Comparison, Side, fmt_pair, seed_all  # noqa: E402
from _results import version, write_section  # noqa: E402
from _urdf import check_fk, mjcf_to_urdf, q_mj_to_pin  # noqa: E402

from scenarios import Scenario, shipped_arm, shipped_humanoid  # noqa: E402

DT = 0.005
LIBS = ("qpik", "placo", "pink", "mink")
TICK = ("solve", "integrate", "kinematics")
LOOP = ("set targets", *TICK)


def _panda() -> Scenario:
    return shipped_arm("panda", amplitude=0.1)


def _humanoid() -> Scenario:
    return shipped_humanoid()


def trajectory(make: Callable[[], Scenario], n: int) -> list[list[mink.SE3]]:
    """The moving targets of ticks 0..n-1 (``Scenario.move(k dt)``), as ``mink.SE3``."""
    sc = make()
    moving = list(sc.robot.end_effectors)  # type: ignore[union-attr]
    tasks = [t for t in sc.tasks if isinstance(t, mink.FrameTask) and t.frame_name in moving]
    out = []
    for k in range(n):
        sc.move(k * DT)
        out.append([t.transform_target_to_world.copy() for t in tasks])
    return out


# --------------------------------------------------------------------------- the runners


class _Runner:
    """One library on its own copy of the scenario, fed precomputed targets.

    ``targets[k]`` holds tick k's moving targets in the library's own type; ``set(x)`` is
    the library's own target-setting call; ``tick_calls`` the timed stages of the tick.
    """

    name = ""

    def __init__(self, make: Callable[[], Scenario], traj: list[list[mink.SE3]]) -> None:
        self.sc = make()
        self.moving = list(self.sc.robot.end_effectors)  # type: ignore[union-attr]
        self.frame_tasks = [t for t in self.sc.tasks if isinstance(t, mink.FrameTask)]
        self.ref = [[T.translation().copy() for T in Ts] for Ts in traj]
        self.targets = [self.convert(Ts) for Ts in traj]
        self.k = 0
        self.err = 0.0
        self.last: Any = None

    def convert(self, Ts: list[mink.SE3]) -> list[Any]:
        raise NotImplementedError

    def set(self, x: list[Any]) -> None:
        raise NotImplementedError

    def tick_calls(self) -> list[tuple[tuple[str, ...], Callable[[Any], Any]]]:
        raise NotImplementedError

    def positions(self) -> list[np.ndarray]:
        raise NotImplementedError

    def check(self, out: Any) -> None:
        """Untimed: the tick's own status, if the library reports one."""

    # harness hooks
    def prepare_tick(self, i: int) -> None:
        self.set(self.targets[self.k])

    def prepare_loop(self, i: int) -> list[Any]:
        return self.targets[self.k]

    def after(self, i: int, x: Any, out: Any) -> None:
        self.check(out)
        for p_t, p in zip(self.ref[self.k], self.positions(), strict=True):
            self.err = max(self.err, float(np.linalg.norm(p_t - p)))
        self.k += 1

    def side(self, column: str) -> Side:
        if column == "tick":
            return Side(self.name, self.tick_calls(), self.prepare_tick, self.after)
        return Side(
            self.name,
            [(("set targets",), self.set), *self.tick_calls()],
            self.prepare_loop,
            self.after,
        )


class _Qpik(_Runner):
    name = "qpik"

    def __init__(
        self, make: Callable[[], Scenario], traj: list[list[mink.SE3]], **controller: Any
    ) -> None:
        """``controller``: keyword arguments of ``qpik.Controller`` (default: its own)."""
        super().__init__(make, traj)
        sc = self.sc
        tasks = []
        self.moving_tasks = []
        for t in sc.tasks:
            if isinstance(t, mink.FrameTask):
                q = qpik.FrameTask(
                    t.frame_name,
                    t.frame_type,
                    t.cost[:3].copy(),
                    t.cost[3:].copy(),
                    gain=float(t.gain),
                    lm_damping=float(t.lm_damping),
                )
                q.set_target(t.transform_target_to_world)
                tasks.append(q)
                if t.frame_name in self.moving:
                    self.moving_tasks.append(q)
            else:
                tasks.append(t)
        self.ctrl = qpik.Controller(sc.model, tasks=tasks, limits=sc.limits, q0=sc.q0, **controller)
        self.ids = [sc.model.site(n).id for n in self.moving]
        self._data = self.ctrl.configuration.data

    def convert(self, Ts: list[mink.SE3]) -> list[Any]:
        return [T.copy() for T in Ts]

    def set(self, x: list[Any]) -> None:
        for task, T in zip(self.moving_tasks, x, strict=True):
            task.set_target(T)

    def tick_calls(self) -> list[tuple[tuple[str, ...], Callable[[Any], Any]]]:
        step = self.ctrl.step

        def tick(_: Any) -> Any:
            return step(dt=DT)

        return [(TICK, tick)]

    def check(self, out: Any) -> None:
        if not out.status.moves:
            raise RuntimeError(f"qpik tick failed: {out.status} {out.message}")

    def positions(self) -> list[np.ndarray]:
        return [self._data.site_xpos[i] for i in self.ids]


class _Mink(_Runner):
    name = "mink"

    def __init__(self, make: Callable[[], Scenario], traj: list[list[mink.SE3]]) -> None:
        super().__init__(make, traj)
        self.cfg = mink.Configuration(self.sc.model, self.sc.q0)
        self.ids = [self.sc.model.site(n).id for n in self.moving]
        self.moving_tasks = [t for t in self.frame_tasks if t.frame_name in self.moving]

    def convert(self, Ts: list[mink.SE3]) -> list[Any]:
        return [T.copy() for T in Ts]

    def set(self, x: list[Any]) -> None:
        for task, T in zip(self.moving_tasks, x, strict=True):
            task.set_target(T)

    def tick_calls(self) -> list[tuple[tuple[str, ...], Callable[[Any], Any]]]:
        cfg, tasks, limits = self.cfg, self.sc.tasks, self.sc.limits
        state: dict[str, Any] = {}

        def solve(_: Any) -> None:
            state["v"] = mink.solve_ik(cfg, tasks, DT, "daqp", damping=1e-12, limits=limits)

        def integrate(_: Any) -> None:
            cfg.integrate_inplace(state["v"], DT)

        return [(("solve",), solve), (("integrate", "kinematics"), integrate)]

    def positions(self) -> list[np.ndarray]:
        return [self.cfg.data.site_xpos[i] for i in self.ids]


def _posture_cost(sc: Scenario) -> float:
    return float(next(np.max(t.cost) for t in sc.tasks if isinstance(t, mink.PostureTask)))


def _com_cost(sc: Scenario) -> float | None:
    for t in sc.tasks:
        if isinstance(t, mink.ComTask):
            return float(np.max(t.cost))
    return None


def _free_limit(sc: Scenario) -> tuple[float, float] | None:
    if not any(isinstance(lim, mink.FreeJointVelocityLimit) for lim in sc.limits):
        return None
    return sc.robot.free_joint_velocity_limit or (1.0, 3.0)  # type: ignore[union-attr]


class _Pink(_Runner):
    name = "pink"

    def __init__(
        self, make: Callable[[], Scenario], traj: list[list[mink.SE3]], urdf: str, floating: bool
    ) -> None:
        import pink
        import pinocchio as pin
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import ComTask, FrameTask, PostureTask

        self.pin, self.pink = pin, pink
        super().__init__(make, traj)
        sc = self.sc
        pm = (
            pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())
            if floating
            else pin.buildModelFromUrdf(urdf)
        )
        fl = _free_limit(sc)
        if floating and fl is not None:
            pm.velocityLimit[:3] = fl[0]
            pm.velocityLimit[3:6] = fl[1]
        q = q_mj_to_pin(pm, sc.model, sc.q0, floating)
        self.cfg = pink.Configuration(pm, pm.createData(), q)
        self.tasks: list = []
        self.moving_pink = []
        for t in self.frame_tasks:
            pt = FrameTask(
                t.frame_name,
                position_cost=float(np.max(t.cost[:3])),
                orientation_cost=float(np.max(t.cost[3:])),
                lm_damping=float(t.lm_damping),
            )
            pt.set_target_from_configuration(self.cfg)
            self.tasks.append(pt)
            if t.frame_name in self.moving:
                self.moving_pink.append(pt)
        cc = _com_cost(sc)
        if cc is not None:
            ct = ComTask(cost=cc)
            ct.set_target_from_configuration(self.cfg)
            self.tasks.append(ct)
        post = PostureTask(cost=_posture_cost(sc))
        post.set_target_from_configuration(self.cfg)
        self.tasks.append(post)
        self.limits = [ConfigurationLimit(pm, config_limit_gain=0.95), VelocityLimit(pm)]
        self.fids = [pm.getFrameId(n) for n in self.moving]

    def convert(self, Ts: list[mink.SE3]) -> list[Any]:
        out = []
        for T in Ts:
            M = T.as_matrix()
            out.append(self.pin.SE3(M[:3, :3].copy(), M[:3, 3].copy()))
        return out

    def set(self, x: list[Any]) -> None:
        for task, T in zip(self.moving_pink, x, strict=True):
            task.set_target(T)

    def tick_calls(self) -> list[tuple[tuple[str, ...], Callable[[Any], Any]]]:
        cfg, tasks, limits, solve_ik = self.cfg, self.tasks, self.limits, self.pink.solve_ik
        state: dict[str, Any] = {}

        def solve(_: Any) -> None:
            state["v"] = solve_ik(cfg, tasks, DT, solver="daqp", damping=1e-12, limits=limits)

        def integrate(_: Any) -> None:
            cfg.integrate_inplace(state["v"], DT)

        return [(("solve",), solve), (("integrate", "kinematics"), integrate)]

    def positions(self) -> list[np.ndarray]:
        return [self.cfg.data.oMf[f].translation for f in self.fids]


class _Placo(_Runner):
    name = "placo"

    def __init__(
        self,
        make: Callable[[], Scenario],
        traj: list[list[mink.SE3]],
        urdf_dir: str,
        floating: bool,
    ) -> None:
        import placo

        super().__init__(make, traj)
        sc = self.sc
        self.robot = robot = placo.RobotWrapper(urdf_dir, placo.Flags.ignore_collisions)
        robot.state.q = q_mj_to_pin(robot.model, sc.model, sc.q0, floating)
        robot.update_kinematics()
        self.solver = solver = placo.KinematicsSolver(robot)
        solver.dt = DT
        solver.enable_joint_limits(True)
        solver.enable_velocity_limits(True)
        if not floating:
            solver.mask_fbase(True)
        self.moving_placo = []
        for t in self.frame_tasks:
            n = t.frame_name
            ft = solver.add_frame_task(n, robot.get_T_world_frame(n))
            ft.configure(n, "soft", float(np.max(t.cost[:3])) ** 2, float(np.max(t.cost[3:])) ** 2)
            if n in self.moving:
                self.moving_placo.append(ft)
        cc = _com_cost(sc)
        if cc is not None:
            ct = solver.add_com_task(robot.com_world())
            ct.configure("com", "soft", cc**2)
        jt = solver.add_joints_task()
        jt.set_joints({n: robot.get_joint(n) for n in robot.joint_names()})
        jt.configure("posture", "soft", _posture_cost(sc) ** 2)
        self.names = list(self.moving)

    def convert(self, Ts: list[mink.SE3]) -> list[Any]:
        return [np.ascontiguousarray(T.as_matrix()) for T in Ts]

    def set(self, x: list[Any]) -> None:
        for task, T in zip(self.moving_placo, x, strict=True):
            task.T_world_frame = T

    def tick_calls(self) -> list[tuple[tuple[str, ...], Callable[[Any], Any]]]:
        solver, robot = self.solver, self.robot

        def solve(_: Any) -> None:
            solver.solve(True)

        def kinematics(_: Any) -> None:
            robot.update_kinematics()

        return [(("solve", "integrate"), solve), (("kinematics",), kinematics)]

    def positions(self) -> list[np.ndarray]:
        return [self.robot.get_T_world_frame(n)[:3, 3] for n in self.names]


# --------------------------------------------------------------------------- the benchmark


def comparisons(
    make: Callable[[], Scenario], *, ticks: int, workdir: Path, libs: tuple[str, ...] = LIBS
) -> tuple[dict[str, list[_Runner]], float, int]:
    """Fresh runners for each column, fed the same ``ticks`` precomputed targets."""
    sc = make()
    urdf, floating = mjcf_to_urdf(sc.model, dict(sc.robot.velocity_limits))  # type: ignore[union-attr]
    d = workdir / sc.name
    d.mkdir(parents=True, exist_ok=True)
    path = d / "robot.urdf"
    path.write_text(urdf)
    fk = check_fk(str(path), sc.model, floating)
    if fk > 1e-9:
        raise RuntimeError(f"{sc.name}: URDF kinematics differ from MuJoCo's by {fk:.2e}")
    traj = trajectory(make, ticks)
    builders: dict[str, Callable[[], _Runner]] = {
        "qpik": lambda: _Qpik(make, traj),
        "placo": lambda: _Placo(make, traj, str(d), floating),
        "pink": lambda: _Pink(make, traj, str(path), floating),
        "mink": lambda: _Mink(make, traj),
    }
    runners = {col: [builders[n]() for n in libs] for col in ("tick", "loop")}
    return runners, fk, sc.model.nv


def run(
    make: Callable[[], Scenario],
    *,
    blocks: int,
    block: int,
    repeats: int,
    workdir: Path,
    libs: tuple[str, ...] = LIBS,
) -> dict[str, Any]:
    warm = block
    per_pass = blocks * block
    runners, fk, nv = comparisons(make, ticks=warm + repeats * per_pass, workdir=workdir, libs=libs)
    out: dict[str, Any] = {"name": make().name, "nv": nv, "fk": fk, "ticks": repeats * per_pass}
    for col, rs in runners.items():
        seed_all(0)
        comp = Comparison([r.side(col) for r in rs]).run(
            range(per_pass), block=block, repeats=repeats, warmup=range(warm)
        )
        out[col] = comp
        if col == "tick":
            out["err"] = {r.name: r.err for r in rs}
    return out


def _table(rows: list[dict[str, Any]], libs: tuple[str, ...]) -> str:
    lines = [
        "| scenario | library | tick median [µs] | tick p95 [µs] | qpik/lib, tick (paired median "
        "of block ratios; ratio of medians; block and repeat ranges) | loop median [µs] "
        "| qpik/lib, loop | max tracking error [mm] | vs mink's error |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        tick, loop = r["tick"], r["loop"]
        for n in libs:
            tr = "-" if n == "qpik" else fmt_pair(tick.pair("qpik", n))
            lr = "-" if n == "qpik" else fmt_pair(loop.pair("qpik", n))
            rel = f"{r['err'][n] / r['err']['mink'] - 1.0:+.2%}" if "mink" in r["err"] else "-"
            lines.append(
                f"| {r['name']} (nv {r['nv']}) | {n} | {tick.median(n) * 1e6:.1f} | "
                f"{tick.percentile(n, 95) * 1e6:.1f} | {tr} | {loop.median(n) * 1e6:.1f} | "
                f"{lr} | {r['err'][n] * 1e3:.3f} | {rel} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short run; do not write results")
    parser.add_argument("--blocks", type=int, default=12, help="blocks per repeat")
    parser.add_argument("--block", type=int, default=200, help="ticks per block")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--lib", action="append", choices=LIBS[1:], help="peers (default all)")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    blocks, block, repeats = (4, 100, 2) if args.quick else (args.blocks, args.block, args.repeats)
    libs = ("qpik", *(args.lib or LIBS[1:]))
    with tempfile.TemporaryDirectory() as tmp:
        rows = [
            run(make, blocks=blocks, block=block, repeats=repeats, workdir=Path(tmp), libs=libs)
            for make in (_panda, _humanoid)
        ]
    fk = max(r["fk"] for r in rows)
    table = _table(rows, libs)
    print(
        f"URDF vs MuJoCo kinematics (site poses, subtree CoMs; 50 random q): max abs diff {fk:.1e}"
    )
    print(table)
    if not (args.quick or args.no_write) and libs == LIBS:
        text = (
            "## Tick time against the peers: qpik vs placo, pink, mink\n\n"
            f"Command: `python benchmarks/bench_peers.py --blocks {blocks} --block {block} "
            f"--repeats {repeats}` ({repeats} repeats of {blocks} blocks of {block} ticks per "
            "library, one library per block, order rotated per block, dt = 5 ms; "
            "`benchmarks/_harness.py`)\n\n"
            f"Machine: {platform.machine()}, {os.cpu_count() or 0} cores (shared; numbers are "
            f"noisy); Python {platform.python_version()}; qpik {qpik.__version__}, "
            f"placo {version('placo')}, pin-pink {version('pin-pink')}, pin {version('pin')}, "
            f"mink {version('mink')}, mujoco {mujoco.__version__}, daqp {version('daqp')}, "
            f"numpy {np.__version__}; all single-threaded\n\n"
            "Timed, by one `time.perf_counter_ns` pair per tick for every library: **tick** = "
            "solve + integrate + kinematics update, the moving targets set before the timer "
            "by each library's own setter from values precomputed in its own type (numpy 4x4 "
            "for placo, `pin.SE3` for pink, `mink.SE3` for mink and qpik); **loop** = that "
            "setter on the precomputed values + the tick (a fresh closed loop from the same "
            "start). qpik: `Controller.step` with its defaults (native solver).\n\n"
            "Why the figures before this section were wrong (qpik/placo 0.996 Panda, 0.893 "
            "humanoid): placo's and pink's timed tick converted every moving mink target to "
            "a matrix in Python (`transform_target_to_world.as_matrix()`) inside the timer, "
            "qpik's and mink's targets were moved outside it; placo was charged for mink's "
            "arithmetic.\n\n"
            f"URDF written from the MjModel, checked against MuJoCo through pinocchio: "
            f"max abs difference of site poses and subtree CoMs over 50 random configurations "
            f"{fk:.1e}.\n\n"
            "Ratios: qpik/lib, median over blocks of the per-block ratio of median ticks "
            "(paired), then the ratio of the overall medians, the range over blocks and the "
            "range over repeats of each repeat's ratio of medians. Tracking error: max "
            "position error of the moving frame(s) (Panda: tcp; humanoid: both hands) over the "
            "tick column's run. Problem differences per library: see the docstring of "
            "`benchmarks/bench_peers.py`.\n\n"
            "Goal (issue 25): qpik/placo <= 0.8 in the tick column and <= 1.0 in the loop "
            "column, on both robots.\n\n"
        )
        write_section("peers", text + table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
