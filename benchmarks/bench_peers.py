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

The peers load a URDF written from the compiled ``mujoco.MjModel`` by ``mjcf_to_urdf``
below (bodies -> links with their inertials, hinge/slide -> revolute/prismatic with axis,
position and velocity limits, body offsets -> joint origins, the free joint -> floating
base, sites -> fixed child links of the same name). Before timing, its kinematics is
checked against MuJoCo through pinocchio (site poses and the subtree CoM of every
joint, for 50 random configurations) and the run aborts if they differ by more than 1e-9.

Every library runs the same closed loop (dt = 5 ms; targets moved by the same
``Scenario.move`` at the same times) on its own state, single-threaded, in interleaved
blocks (order rotated each block); the ratio qpik/peer is taken per block and its median
reported. A tick is: set the moving targets, solve, integrate, update the kinematics.
Tracking error = max over the run of the position error of the moving frame(s) (tcp;
both hands) after the tick, against the target of that tick.

Differences between the problems (as close as each API allows):

- mink / qpik: the reference problem (qpik solves mink's QP; bench_tick checks the
  velocities agree to ~1e-12). daqp through qpsolvers for mink; qpik's default
  solver (its own, "native": the whole tick in one native call); mink ``damping=1e-12``.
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
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import mink  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import qpik  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from scenarios import Scenario, shipped_arm, shipped_humanoid  # noqa: E402

DT = 0.005
LIBS = ("qpik", "placo", "pink", "mink")


# --------------------------------------------------------------------------- MJCF -> URDF


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, np.asarray(q, dtype=float))
    return r.reshape(3, 3)


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy (R = Rz(y) Ry(p) Rx(r))."""
    p = float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))
    r = float(np.arctan2(R[2, 1], R[2, 2]))
    y = float(np.arctan2(R[1, 0], R[0, 0]))
    return r, p, y


def _origin(pos: np.ndarray, quat: np.ndarray) -> str:
    xyz = " ".join(repr(float(x)) for x in pos)
    rpy = " ".join(repr(x) for x in _rpy(_quat_to_mat(quat)))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def site_link(m: mujoco.MjModel, s: int) -> str:
    """URDF link of site ``s``: its name, or ``<name>_site`` if a body has that name."""
    n = m.site(s).name
    bodies = {m.body(b).name for b in range(m.nbody)}
    return f"{n}_site" if n in bodies else n


def mjcf_to_urdf(model: mujoco.MjModel, velocity: dict[str, float]) -> tuple[str, bool]:
    """URDF of a compiled model (see the module docstring); returns (text, floating)."""
    m = model
    floating = False
    for b in range(1, m.nbody):
        n = int(m.body_jntnum[b])
        if n > 1:
            raise ValueError(f"body {m.body(b).name}: {n} joints (one per body supported)")
        if n == 1:
            j = int(m.body_jntadr[b])
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                if m.body_parentid[b] != 0:
                    raise ValueError("free joint below the world")
                floating = True
            elif m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL:
                raise ValueError("ball joints are not supported")
            elif np.any(m.jnt_pos[j] != 0):
                raise ValueError(f"joint {m.joint(j).name}: pos != 0 is not supported")
    roots = [b for b in range(1, m.nbody) if m.body_parentid[b] == 0]
    if floating and len(roots) != 1:
        raise ValueError("a floating model must have a single root body")
    out = ['<?xml version="1.0"?>', '<robot name="robot">']

    def link(name: str, b: int | None) -> None:
        if b is None or m.body_mass[b] <= 0:
            out.append(f'  <link name="{name}"/>')
            return
        i = m.body_inertia[b]
        out.append(
            f'  <link name="{name}"><inertial>{_origin(m.body_ipos[b], m.body_iquat[b])}'
            f'<mass value="{float(m.body_mass[b])!r}"/><inertia ixx="{float(i[0])!r}" '
            f'iyy="{float(i[1])!r}" izz="{float(i[2])!r}" ixy="0" ixz="0" iyz="0"/>'
            "</inertial></link>"
        )

    names = {b: m.body(b).name for b in range(m.nbody)}
    if not floating:
        link(names[0], None)
    for b in range(1, m.nbody):
        link(names[b], b)
        parent = int(m.body_parentid[b])
        if floating and parent == 0:
            continue  # the root link: pinocchio / placo add the free flyer
        org = _origin(m.body_pos[b], m.body_quat[b])
        head = f'  <joint name="{{}}" type="{{}}"><parent link="{names[parent]}"/>'
        head += f'<child link="{names[b]}"/>{org}'
        if m.body_jntnum[b] == 0:
            out.append(head.format(f"{names[b]}_fixed", "fixed") + "</joint>")
            continue
        j = int(m.body_jntadr[b])
        jn = m.joint(j).name
        kind = "revolute" if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE else "prismatic"
        lo, hi = (m.jnt_range[j] if m.jnt_limited[j] else (-1e3, 1e3)).tolist()
        if not m.jnt_limited[j] and kind == "revolute":
            kind = "continuous"
        axis = " ".join(repr(float(x)) for x in m.jnt_axis[j])
        vel = float(velocity.get(jn, 1e3))
        out.append(
            head.format(jn, kind) + f'<axis xyz="{axis}"/><limit lower="{lo!r}" '
            f'upper="{hi!r}" velocity="{vel!r}" effort="1e3"/></joint>'
        )
    for s in range(m.nsite):
        sn = site_link(m, s)
        out.append(f'  <link name="{sn}"/>')
        out.append(
            f'  <joint name="{sn}_site" type="fixed"><parent link="{names[m.site_bodyid[s]]}"/>'
            f'<child link="{sn}"/>{_origin(m.site_pos[s], m.site_quat[s])}</joint>'
        )
    out.append("</robot>")
    return "\n".join(out) + "\n", floating


def _q_mj_to_pin(pmodel, m: mujoco.MjModel, q: np.ndarray, floating: bool) -> np.ndarray:
    """MuJoCo qpos -> pinocchio q (free flyer quaternion wxyz -> xyzw; joints by name)."""
    qp = np.zeros(pmodel.nq)
    for j in range(m.njnt):
        a = m.jnt_qposadr[j]
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            qp[:3] = q[a : a + 3]
            qp[3:6] = q[a + 4 : a + 7]
            qp[6] = q[a + 3]
        else:
            qp[pmodel.joints[pmodel.getJointId(m.joint(j).name)].idx_q] = q[a]
    return qp


def check_fk(urdf_path: str, m: mujoco.MjModel, floating: bool, trials: int = 50) -> float:
    """Max |pinocchio - MuJoCo| over site poses and subtree CoMs, random configurations."""
    import pinocchio as pin

    pm = (
        pin.buildModelFromUrdf(urdf_path, pin.JointModelFreeFlyer())
        if floating
        else pin.buildModelFromUrdf(urdf_path)
    )
    pd = pm.createData()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(trials):
        q = np.zeros(m.nq)
        for j in range(m.njnt):
            a = m.jnt_qposadr[j]
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                q[a : a + 3] = rng.uniform(-1, 1, 3)
                qu = rng.normal(size=4)
                q[a + 3 : a + 7] = qu / np.linalg.norm(qu)
            else:
                lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-3.0, 3.0)
                q[a] = rng.uniform(lo, hi)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        qp = _q_mj_to_pin(pm, m, q, floating)
        pin.framesForwardKinematics(pm, pd, qp)
        for s in range(m.nsite):
            T = pd.oMf[pm.getFrameId(site_link(m, s))]
            worst = max(worst, float(np.abs(T.translation - d.site_xpos[s]).max()))
            worst = max(worst, float(np.abs(T.rotation - d.site_xmat[s].reshape(3, 3)).max()))
        # Subtree CoMs of every joint (pinocchio leaves out what is welded to the universe).
        pin.centerOfMass(pm, pd, qp, True)
        for i in range(1, pm.njoints):
            b = 1 if i == 1 and floating else m.joint(pm.names[i]).bodyid
            worst = max(worst, float(np.abs(pd.oMi[i].act(pd.com[i]) - d.subtree_com[b]).max()))
    return worst


# --------------------------------------------------------------------------- the runners


def _panda() -> Scenario:
    return shipped_arm("panda", amplitude=0.1)


def _humanoid() -> Scenario:
    return shipped_humanoid()


class _Runner:
    """One library on its own copy of the scenario: prepare(k) untimed, tick() timed."""

    name = ""

    def __init__(self, make: Callable[[], Scenario]) -> None:
        self.sc = make()
        self.moving = list(self.sc.robot.end_effectors)  # type: ignore[union-attr]
        self.k = 0
        self.err = 0.0
        self.frame_tasks = [t for t in self.sc.tasks if isinstance(t, mink.FrameTask)]
        self.moving_tasks = [t for t in self.frame_tasks if t.frame_name in self.moving]

    def targets(self) -> list[np.ndarray]:
        return [t.transform_target_to_world.as_matrix() for t in self.moving_tasks]

    def prepare(self) -> None:
        self.sc.move(self.k * DT)

    def tick(self) -> None:
        raise NotImplementedError

    def positions(self) -> list[np.ndarray]:
        raise NotImplementedError

    def after(self) -> None:
        """Untimed: tracking error of the tick just done."""
        for T, p in zip(self.targets(), self.positions(), strict=True):
            self.err = max(self.err, float(np.linalg.norm(T[:3, 3] - p)))
        self.k += 1


class _Qpik(_Runner):
    name = "qpik"

    def __init__(self, make: Callable[[], Scenario]) -> None:
        super().__init__(make)
        sc = self.sc
        self.ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0)
        self.ids = [sc.model.site(n).id for n in self.moving]

    def tick(self) -> None:
        res = self.ctrl.step(dt=DT)
        if not res.status.moves:
            raise RuntimeError(f"qpik tick failed: {res.status} {res.message}")

    def positions(self) -> list[np.ndarray]:
        d = self.ctrl.configuration.data
        return [d.site_xpos[i] for i in self.ids]


class _Mink(_Runner):
    name = "mink"

    def __init__(self, make: Callable[[], Scenario]) -> None:
        super().__init__(make)
        self.cfg = mink.Configuration(self.sc.model, self.sc.q0)
        self.ids = [self.sc.model.site(n).id for n in self.moving]

    def tick(self) -> None:
        sc = self.sc
        v = mink.solve_ik(self.cfg, sc.tasks, DT, "daqp", damping=1e-12, limits=sc.limits)
        self.cfg.integrate_inplace(v, DT)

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
    return sc.robot.free_joint_velocity_limit or (1.0, 3.0)  # as shipped_humanoid


class _Pink(_Runner):
    name = "pink"

    def __init__(self, make: Callable[[], Scenario], urdf: str, floating: bool) -> None:
        super().__init__(make)
        import pink
        import pinocchio as pin
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import ComTask, FrameTask, PostureTask

        self.pin, self.pink = pin, pink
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
        q = _q_mj_to_pin(pm, sc.model, sc.q0, floating)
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

    def tick(self) -> None:
        pin = self.pin
        for task, T in zip(self.moving_pink, self.targets(), strict=True):
            task.set_target(pin.SE3(T[:3, :3], T[:3, 3]))
        v = self.pink.solve_ik(
            self.cfg, self.tasks, DT, solver="daqp", damping=1e-12, limits=self.limits
        )
        self.cfg.integrate_inplace(v, DT)

    def positions(self) -> list[np.ndarray]:
        return [self.cfg.data.oMf[f].translation for f in self.fids]


class _Placo(_Runner):
    name = "placo"

    def __init__(self, make: Callable[[], Scenario], urdf_dir: str, floating: bool) -> None:
        super().__init__(make)
        import placo

        sc = self.sc
        self.robot = robot = placo.RobotWrapper(urdf_dir, placo.Flags.ignore_collisions)
        robot.state.q = _q_mj_to_pin(robot.model, sc.model, sc.q0, floating)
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

    def tick(self) -> None:
        for task, T in zip(self.moving_placo, self.targets(), strict=True):
            task.T_world_frame = T
        self.solver.solve(True)
        self.robot.update_kinematics()

    def positions(self) -> list[np.ndarray]:
        return [self.robot.get_T_world_frame(n)[:3, 3] for n in self.names]


# --------------------------------------------------------------------------- the benchmark


def run(make: Callable[[], Scenario], *, blocks: int, block: int, workdir: Path) -> dict:
    sc = make()
    urdf, floating = mjcf_to_urdf(sc.model, dict(sc.robot.velocity_limits))  # type: ignore[union-attr]
    d = workdir / sc.name
    d.mkdir(parents=True, exist_ok=True)
    path = d / "robot.urdf"
    path.write_text(urdf)
    fk = check_fk(str(path), sc.model, floating)
    if fk > 1e-9:
        raise RuntimeError(f"{sc.name}: URDF kinematics differ from MuJoCo's by {fk:.2e}")
    runners: dict[str, _Runner] = {
        "qpik": _Qpik(make),
        "placo": _Placo(make, str(d), floating),
        "pink": _Pink(make, str(path), floating),
        "mink": _Mink(make),
    }
    pc = time.perf_counter
    times: dict[str, list[float]] = {n: [] for n in LIBS}
    ratios: dict[str, list[float]] = {n: [] for n in LIBS[1:]}
    for b in range(blocks + 1):  # block 0 is warm-up
        meds: dict[str, float] = {}
        order = LIBS[b % len(LIBS) :] + LIBS[: b % len(LIBS)]
        for n in order:
            r = runners[n]
            bt = []
            for _ in range(block):
                r.prepare()
                t0 = pc()
                r.tick()
                bt.append(pc() - t0)
                r.after()
            meds[n] = statistics.median(bt)
            if b:
                times[n] += bt
        if b:
            for n in ratios:
                ratios[n].append(meds["qpik"] / meds[n])
    return {
        "name": sc.name,
        "nv": sc.model.nv,
        "fk": fk,
        "med": {n: statistics.median(times[n]) for n in LIBS},
        "p95": {n: float(np.percentile(times[n], 95)) for n in LIBS},
        "ratio": {n: statistics.median(v) for n, v in ratios.items()},
        "ratio_rng": {n: (min(v), max(v)) for n, v in ratios.items()},
        "err": {n: runners[n].err for n in LIBS},
        "ticks": len(times["qpik"]),
    }


def _table(rows: list[dict]) -> str:
    lines = [
        "| scenario | library | median tick [us] | p95 [us] | qpik/lib (paired median; min-max) "
        "| max tracking error [mm] | vs mink's error |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        for n in LIBS:
            ratio = (
                "-"
                if n == "qpik"
                else f"**{r['ratio'][n]:.3f}** ({r['ratio_rng'][n][0]:.3f}-"
                f"{r['ratio_rng'][n][1]:.3f})"
            )
            rel = r["err"][n] / r["err"]["mink"] - 1.0
            lines.append(
                f"| {r['name']} (nv {r['nv']}) | {n} | {r['med'][n] * 1e6:.1f} | "
                f"{r['p95'][n] * 1e6:.1f} | {ratio} | {r['err'][n] * 1e3:.3f} | {rel:+.2%} |"
            )
    return "\n".join(lines)


def _ver(pkg: str) -> str:
    from importlib.metadata import version

    try:
        return version(pkg)
    except Exception:
        return "?"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short run; do not write results")
    parser.add_argument("--blocks", type=int, default=12)
    parser.add_argument("--block", type=int, default=200)
    args = parser.parse_args(argv)
    blocks, block = (3, 100) if args.quick else (args.blocks, args.block)
    with tempfile.TemporaryDirectory() as tmp:
        rows = [
            run(make, blocks=blocks, block=block, workdir=Path(tmp)) for make in (_panda, _humanoid)
        ]
    fk = max(r["fk"] for r in rows)
    table = _table(rows)
    print(
        f"URDF vs MuJoCo kinematics (site poses, subtree CoMs; 50 random q): max abs diff {fk:.1e}"
    )
    print(table)
    if not args.quick:
        text = (
            "## Tick time against the peers: qpik vs placo, pink, mink\n\n"
            f"Command: `python benchmarks/bench_peers.py --blocks {blocks} --block {block}` "
            f"({blocks} interleaved blocks of {block} ticks per library, order rotated "
            "per block, dt = 5 ms; ratio = median over blocks of the per-block ratio of "
            "median ticks)\n\n"
            f"Machine: {platform.machine()}, {platform.processor() or 'cpu'}, "
            f"{os.cpu_count() or 0} cores (shared; numbers are noisy); "
            f"Python {platform.python_version()}; qpik {qpik.__version__}, "
            f"placo {_ver('placo')}, pin-pink {_ver('pin-pink')}, pin {_ver('pin')}, "
            f"mink {_ver('mink')}, mujoco {mujoco.__version__}, daqp {_ver('daqp')}, "
            f"numpy {np.__version__}; all single-threaded\n\n"
            f"URDF written from the MjModel, checked against MuJoCo through pinocchio: "
            f"max abs difference of site poses and subtree CoMs over 50 random configurations "
            f"{fk:.1e}.\n\n"
            "Tracking error: max position error of the moving frame(s) (Panda: tcp; "
            "humanoid: both hands) over the run. Problem differences per library: see the "
            "docstring of `benchmarks/bench_peers.py`.\n\n"
            "Goal (issue 16): qpik/placo <= 1.0 on the humanoid and <= 1.5 on the Panda.\n\n"
        )
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from _results import write_section

        write_section("peers", text + table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
