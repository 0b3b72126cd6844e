"""Walk pattern generation: qpik.walk vs placo.WalkPatternGenerator on the same footsteps.

Run from the repository root (needs the ``bench`` extra for placo: ``pip install .[bench]``):

    python benchmarks/bench_walk.py            # writes its section of benchmarks/RESULTS.md
    python benchmarks/bench_walk.py --quick    # fewer repeats, prints only

Robot: the shipped humanoid (models/humanoid). placo's ``HumanoidRobot`` needs a URDF; it
is written from the compiled MJCF by ``bench_peers.mjcf_to_urdf`` and its kinematics
checked against MuJoCo (``bench_peers.check_fk``, aborts above 1e-9). The walk plan does
not use the robot beyond construction; the CoM height, the feet and their spacing come
from the standing keyframe (CoM 0.6875 m above the soles, feet 0.237 m apart, soles
0.18 x 0.07 m).

Commands (10 advancing steps plus the closing step, single support 0.6 s, double support
0.2 s, 2.4 s of double support at the start and at the end): straight (15 cm per step),
turning (10 cm and 9 degrees per step), sideways (5 cm per step to the left). Both
libraries get the same footstep list, planned by ``qpik.walk.plan_footsteps``; placo's
own ``FootstepsPlannerRepetitive`` is run on the same command and its footsteps compared
to ours (largest position and yaw difference).

Inside the timer:

- qpik: ``plan_schedule`` + ``plan_walk`` at the control tick dt = 5 ms (preview gains
  from the Riccati equation, the ZMP reference, the preview-controlled CoM, both feet's
  tracks and the pelvis yaw for every tick); also at dt = 50 ms, placo's planning step.
- placo: ``FootstepsPlanner.make_supports`` + ``WalkPatternGenerator.plan`` (a QP over
  the whole walk: the LIPM at 12 steps per single support, 50 ms, with the ZMP held in each
  support polygon with a 1 cm margin and pulled to the foot centres; feet splines). The
  footsteps are converted to placo objects before the timer.

The tick's cost: ``tick_cost`` runs the shipped ``humanoid_walk`` and the same spec
standing (its ``[walk]`` tables removed, the two swing tasks the walk adds written out
and held), interleaved, and times every tick: the controller's own ``tick_time`` and the
whole ``Experiment.tick`` (the walk driver's contact switches and held targets included).

Planning time per step = the call's time / 11 steps (median over interleaved repeats).
The CoM difference is the largest horizontal distance between the two CoM trajectories
sampled every 5 ms over the walk (placo's ``get_p_world_CoM``), and the same for the
ZMPs (placo's ``get_p_world_ZMP``). The two methods differ (an infinite-horizon
preview controller tracking a reference ZMP that moves during double support vs a QP
with soft ZMP targets at the foot centres and hard polygon constraints), so the
difference measures how far apart two valid plans are, not an error: placo's reference
ZMP sits at the feet's midpoint during double support and jumps to the support foot at
lift-off, so its weight transfer starts later (the largest CoM difference is in the
initial double support). The ZMP margins are the distance of each plan's ZMP inside the
support polygon of qpik's schedule (the same phases as placo's parts), on every 5 ms
sample and, for placo, also at the knots where its QP constrains it (its ZMP is linear
between knots and leaves the foot within the first 50 ms step after a support switch).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from qpik.walk import FootstepPlan, plan_footsteps, plan_schedule, plan_walk, polygon_margin

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _results import versions, write_section  # noqa: E402
from bench_peers import check_fk, mjcf_to_urdf  # noqa: E402

MODEL = ROOT.parent / "models" / "humanoid" / "humanoid.xml"
DT = 0.005  # [s] the control tick
SS, DS, START_END = 0.6, 0.2, 2.4  # [s]
SOLE = (0.18, 0.07)  # [m]
STEPS = 10
COMMANDS = {
    "straight": {"step_length": 0.15, "turn": 0.0, "lateral": 0.0},
    "turning": {"step_length": 0.10, "turn": math.radians(9.0), "lateral": 0.0},
    "sideways": {"step_length": 0.0, "turn": 0.0, "lateral": 0.05},
}


def _standing() -> tuple[mujoco.MjModel, np.ndarray, float, float]:
    """The model, the standing CoM (3,), the CoM height over the soles [m], feet spacing [m]."""
    m = mujoco.MjModel.from_xml_path(str(MODEL))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    mujoco.mj_forward(m, d)
    left, right = d.site("left_foot").xpos, d.site("right_foot").xpos
    return (
        m,
        d.subtree_com[1].copy(),
        float(d.subtree_com[1][2] - left[2]),
        float(np.linalg.norm(left - right)),
    )


def _placo_setup(m: mujoco.MjModel, com_height: float, width: float):
    import placo

    velocity = {m.joint(j).name: 30.0 for j in range(m.njnt)}
    text, floating = mjcf_to_urdf(m, velocity)
    tmp = Path(tempfile.mkdtemp())
    urdf = tmp / "humanoid.urdf"
    # placo's HumanoidRobot wants a frame named "trunk": the pelvis, as a fixed child link.
    trunk = (
        '<link name="trunk"/><joint name="trunk_frame" type="fixed"><parent link="pelvis"/>'
        '<child link="trunk"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>'
    )
    urdf.write_text(text.replace("</robot>", trunk + "\n</robot>"))
    err = check_fk(str(urdf), m, floating)
    if err > 1e-9:
        raise SystemExit(f"URDF kinematics differ from MuJoCo by {err:.2e}")
    robot = placo.HumanoidRobot(str(urdf))
    p = placo.HumanoidParameters()
    p.single_support_duration = SS
    p.single_support_timesteps = 12
    p.double_support_ratio = DS / SS
    p.startend_double_support_ratio = START_END / SS
    p.planned_timesteps = 1000
    p.walk_com_height = com_height
    p.walk_foot_height = 0.05
    p.walk_trunk_pitch = 0.0
    p.foot_length, p.foot_width = SOLE
    p.feet_spacing = width
    p.zmp_margin = 0.01
    p.walk_max_dx_forward = 0.3
    p.walk_max_dx_backward = 0.3
    p.walk_max_dy = 0.2
    p.walk_max_dtheta = 1.0
    return placo, robot, p, err


def _placo_footsteps(placo, plan: FootstepPlan):
    def step(side: str, pos: np.ndarray, yaw: float):
        f = placo.Footstep(SOLE[1], SOLE[0])
        f.side = getattr(placo.HumanoidRobot_Side, side)
        T = np.eye(4)
        T[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
        T[:2, 3] = pos
        f.frame = T
        return f

    first = plan.first_side
    other = "right" if first == "left" else "left"
    fs = placo.Footsteps()
    for s in (plan.initial[first], plan.initial[other], *plan.steps):
        fs.append(step(s.side, s.position, s.yaw))
    return fs


def _footstep_agreement(placo, params, plan: FootstepPlan, command: dict) -> tuple[float, float]:
    """Largest position [m] and yaw [rad] difference between placo's repetitive planner and
    qpik's on the same command."""
    rep = placo.FootstepsPlannerRepetitive(params)
    rep.configure(command["step_length"], command["lateral"], command["turn"], STEPS + 1)
    T = {}
    for side in ("left", "right"):
        f = plan.initial[side]
        M = np.eye(4)
        M[:2, :2] = [[math.cos(f.yaw), -math.sin(f.yaw)], [math.sin(f.yaw), math.cos(f.yaw)]]
        M[:2, 3] = f.position
        T[side] = M
    theirs = list(
        rep.plan(getattr(placo.HumanoidRobot_Side, plan.first_side), T["left"], T["right"])
    )[2:]
    if len(theirs) != len(plan.steps):
        return math.inf, math.inf
    dp = max(
        float(np.linalg.norm(t.frame[:2, 3] - s.position))
        for t, s in zip(theirs, plan.steps, strict=True)
    )
    dyaw = max(
        abs(math.remainder(math.atan2(t.frame[1, 0], t.frame[0, 0]) - s.yaw, 2 * math.pi))
        for t, s in zip(theirs, plan.steps, strict=True)
    )
    return dp, dyaw


_SWING_TASKS = """
[[tasks]]
name = "left_foot_swing"
type = "frame"
frame = "left_foot"
position_cost = 10.0
orientation_cost = 10.0
lm_damping = 1e-3

[[tasks]]
name = "right_foot_swing"
type = "frame"
frame = "right_foot"
position_cost = 10.0
orientation_cost = 10.0
lm_damping = 1e-3
"""


def _standing_text(walk_text: str) -> str:
    """The walk spec without its ``[walk]`` tables and with the two swing tasks it adds
    written out (held where the feet stand): the same QP, standing."""
    head, rest = walk_text.split("[walk]", 1)
    tasks = rest[rest.index("[[tasks]]") :]
    return head + tasks.replace("[acceptance]", _SWING_TASKS + "\n[acceptance]", 1)


def tick_cost(repeats: int) -> dict[str, dict[str, float]]:
    """Per-tick cost of the shipped walk against the same spec standing, in interleaved
    runs: the controller's tick (``StepResult.tick_time``) and the whole experiment tick
    (``Experiment.tick``: the walk driver's contact switches and targets, the task errors,
    the step). Medians, means and p99 over all ticks of all runs [us]."""
    from qpik.experiment.loop import Experiment
    from qpik.experiment.specfile import loads_spec, shipped_specs

    path = shipped_specs()["humanoid_walk"]
    text = path.read_text()
    specs = {
        "walk": loads_spec(text, source=path),
        "stand": loads_spec(_standing_text(text), source=path.with_name("humanoid_stand.toml")),
    }
    samples: dict[str, dict[str, list[float]]] = {
        k: {"controller": [], "experiment": []} for k in specs
    }
    for r in range(repeats):
        for key in ("walk", "stand") if r % 2 == 0 else ("stand", "walk"):
            exp = Experiment(specs[key])
            for _ in range(exp.n_ticks()):
                t0 = time.perf_counter()
                rec = exp.tick()
                samples[key]["experiment"].append(time.perf_counter() - t0)
                samples[key]["controller"].append(rec.result.tick_time)
    out: dict[str, dict[str, float]] = {}
    for key, by in samples.items():
        for what, xs in by.items():
            a = np.asarray(xs) * 1e6
            out[f"{key}.{what}"] = {
                "median": float(np.median(a)),
                "mean": float(a.mean()),
                "p99": float(np.percentile(a, 99)),
            }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    repeats = 3 if args.quick else 15
    m, com0, com_height, width = _standing()
    placo, robot, params, fk_err = _placo_setup(m, com_height, width)
    rows = []
    for name, command in COMMANDS.items():
        plan = plan_footsteps(steps=STEPS, width=width, **command)
        steps = len(plan.steps)
        fs = _placo_footsteps(placo, plan)
        wpg = placo.WalkPatternGenerator(robot, params)
        com_start = np.array([*com0[:2], com_height])

        def ours(dt: float, plan: FootstepPlan = plan):
            sch = plan_schedule(
                plan,
                single_support=SS,
                double_support=DS,
                dt=dt,
                initial_double_support=START_END,
                final_double_support=START_END,
            )
            return plan_walk(
                sch, com_height=com_height, step_height=0.05, sole=SOLE, com_start=com0[:2]
            )

        def theirs(fs=fs, wpg=wpg, com_start=com_start):
            supports = placo.FootstepsPlanner.make_supports(fs, 0.0, True, True, True)
            return wpg.plan(supports, com_start, 0.0)

        times: dict[str, list[float]] = {"qpik": [], "qpik50": [], "placo": []}
        for _ in range(repeats):
            for key, fn in (
                ("qpik", lambda: ours(DT)),
                ("qpik50", lambda: ours(0.05)),
                ("placo", theirs),
            ):
                t0 = time.perf_counter()
                fn()
                times[key].append(time.perf_counter() - t0)
        pattern = ours(DT)
        traj = theirs()
        t_end = min(pattern.time[-1], traj.t_end)
        ks = np.arange(int(t_end / DT) + 1)
        theirs_com = np.array([traj.get_p_world_CoM(k * DT)[:2] for k in ks])
        omega = math.sqrt(9.81 / com_height)
        theirs_zmp = np.array([traj.get_p_world_ZMP(k * DT, omega) for k in ks])
        d_com = np.linalg.norm(pattern.com.position[ks] - theirs_com, axis=1)
        d_zmp = np.linalg.norm(pattern.com.zmp[ks] - theirs_zmp, axis=1)
        placo_margin = min(
            polygon_margin(theirs_zmp[i], pattern.support_polygon(k)) for i, k in enumerate(ks)
        )
        # placo constrains its ZMP at the end of each 50 ms LIPM step, in that step's support.
        knots = [k for k in ks[1:] if k % round(0.05 / DT) == 0]
        knot_margin = min(
            polygon_margin(traj.get_p_world_ZMP(k * DT, omega), pattern.support_polygon(k - 1))
            for k in knots
        )
        dp, dyaw = _footstep_agreement(placo, params, plan, command)
        med = {k: statistics.median(v) / steps * 1e3 for k, v in times.items()}
        rows.append(
            f"| {name} | {med['qpik']:.2f} | {med['qpik50']:.3f} | {med['placo']:.3f} | "
            f"{d_com.max() * 1e3:.1f} (t = {ks[d_com.argmax()] * DT:.2f} s) | "
            f"{d_zmp.max() * 1e3:.1f} | {pattern.zmp_margin().min() * 1e3:.1f} | "
            f"{placo_margin * 1e3:.1f} ({knot_margin * 1e3:.1f}) | "
            f"{dp:.1e} / {math.degrees(dyaw):.1e} |"
        )
        print(rows[-1], flush=True)
    header = (
        "## Walk pattern: qpik.walk vs placo.WalkPatternGenerator (`benchmarks/bench_walk.py`)\n\n"
        f"{versions('placo')}; {sys.platform}, {repeats} interleaved repeats, medians. "
        f"URDF vs MuJoCo kinematics: {fk_err:.1e}. 11 steps per walk (10 + closing), "
        f"single/double support {SS}/{DS} s, {START_END} s at the start and end, CoM height "
        f"{com_height:.4f} m.\n\n"
        "| command | qpik, dt 5 ms [ms/step] | qpik, dt 50 ms [ms/step] | placo [ms/step] | "
        "largest CoM difference [mm] | largest ZMP difference [mm] | qpik ZMP margin, min "
        "[mm] | placo ZMP margin, min [mm] (at its 50 ms knots) | placo's planner vs ours: "
        "position [m] / yaw [deg] |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    cost = tick_cost(2 if args.quick else 4)
    lines = [
        "",
        "The walking tick against the standing tick (`humanoid_walk` against the same spec "
        "without `[walk]`, its two swing tasks written out and held: the same QP; "
        "interleaved runs of 2600 ticks, all ticks pooled) [us]:",
        "",
        "| tick | standing median / mean / p99 | walking median / mean / p99 | "
        "walk / stand (median, mean) |",
        "|---|---|---|---|",
    ]
    for what in ("controller", "experiment"):
        st, wk = cost[f"stand.{what}"], cost[f"walk.{what}"]
        lines.append(
            f"| {what} | {st['median']:.0f} / {st['mean']:.0f} / {st['p99']:.0f} | "
            f"{wk['median']:.0f} / {wk['mean']:.0f} / {wk['p99']:.0f} | "
            f"{wk['median'] / st['median']:.2f}, {wk['mean'] / st['mean']:.2f} |"
        )
    text = header + "\n".join(rows) + "\n" + "\n".join(lines) + "\n"
    print(text)
    if not args.quick:
        write_section("walk", text)


if __name__ == "__main__":
    main()
