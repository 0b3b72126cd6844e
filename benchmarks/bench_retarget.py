"""Retargeting benchmark: qpik.retarget against a plain mink loop doing the same per-frame
solve, frames per second and quality side by side.

Run from the repository root (one core: prefix ``taskset -c 0``):

    python benchmarks/bench_retarget.py              # 5 alternating repeats, both robots
    python benchmarks/bench_retarget.py --quick      # 1 repeat, humanoid only

The motion is the tests' procedural walk (tests/retarget/walk_bvh.py: 4 s at 120 Hz,
BVH, Y up, centimetres) with the shipped map ``cmu_upleg``. Both loops get the same
per-frame targets (:func:`qpik.retarget.build_targets`: scale, heading, stance; the
lift-offs eased, :func:`~qpik.retarget._targets.release_positions`), the same tasks
(frame tasks with the map's costs, a posture task), the same limits (joint
position and velocity limits, the floating-base speed bound, the feet's floor limit)
and one solve per frame warm-started from the previous one:

- qpik: ``qpik.retarget`` (Controller.step; a stance foot is an exact ``qpik.Contact``);
- mink: ``mink.solve_ik(..., solver="daqp")`` + ``Configuration.integrate_inplace``; mink
  has no exact contact, so a stance foot is its frame task with its target on the
  floor where the stance began and its costs raised (x10 position, x10 orientation), the
  usual practice in mink-based retargeting.

Frames per second count the per-frame loop only (targets in, solve, integrate, record),
the same work in both; the warm-up to the first frame is excluded. The quality figures
are :mod:`qpik.retarget._metrics` on each loop's trajectory.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import platform
import statistics
import sys
import time
from pathlib import Path

import mink
import mujoco
import numpy as np

import qpik
from qpik.retarget import (
    FloorLimit,
    RetargetResult,
    build_targets,
    compute_metrics,
    load_mapping,
    load_motion,
)
from qpik.retarget import _solve as S
from qpik.retarget._targets import release_positions

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "retarget"))
from walk_bvh import write_walk_bvh  # noqa: E402

G1 = ROOT.parent / "shared" / "models" / "menagerie" / "g1_29dof.xml"
STANCE_BOOST = 10.0
"""mink: a stance foot's costs are its map costs times this."""


def mink_loop(motion, robot, mapping) -> RetargetResult:
    """The plain mink per-frame loop (see the module docstring)."""
    model = robot.model
    targets = build_targets(motion, mapping, model)
    feet = [(mapping.frame(n).frame, mapping.frame(n).kind) for n in mapping.feet]
    floor = FloorLimit(model, feet, floor=mapping.floor_height, sole=mapping.sole)
    q0 = S._start_pose(robot, mapping, floor)
    cfg = mink.Configuration(model, q0)
    tasks = [
        mink.FrameTask(
            f.frame,
            f.kind,
            position_cost=f.position_cost,
            orientation_cost=f.orientation_cost,
            lm_damping=S.LM_DAMPING,
        )
        for f in mapping.frames
    ]
    posture = mink.PostureTask(model, cost=mapping.posture_cost)
    posture.set_target(q0)
    vel = S._velocity_limits(robot, mapping)
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, vel),
        mink.FreeJointVelocityLimit(
            model,
            max_linear_velocity=mapping.base_linear,
            max_angular_velocity=mapping.base_angular,
        ),
        floor,
    ]
    all_tasks = [*tasks, posture]
    foot_k = [mapping.frames.index(mapping.frame(n)) for n in mapping.feet]

    def solve(dt: float) -> np.ndarray:
        v = mink.solve_ik(cfg, all_tasks, dt, solver="daqp", damping=1e-12, limits=limits)
        cfg.integrate_inplace(v, dt)
        return v

    followed = dataclasses.replace(targets, positions=release_positions(targets, mapping))
    set_targets = S._TargetSetter(tasks, followed, model, cfg.data, mapping)
    for _ in range(S.WARMUP_TICKS):
        set_targets(0)
        solve(S.WARMUP_DT)
    T, F = targets.positions.shape[:2]
    dt = 1.0 / motion.fps
    data = cfg.data
    ids = [(S.resolve_frame(model, f.frame, f.kind), S.kind_info(f.kind)) for f in mapping.frames]
    qpos = np.empty((T, model.nq))
    velocity = np.empty((T, model.nv))
    achieved = np.empty((T, F, 3))
    achieved_R = np.empty((T, F, 9))
    pts = np.empty((T, len(feet), *floor.points(data).shape[1:]))
    anchors: list[mink.SE3 | None] = [None] * len(feet)
    start = time.perf_counter()
    for t in range(T):
        set_targets(t)
        for i, k in enumerate(foot_k):
            f = mapping.frames[k]
            if targets.stance[t, i]:
                if anchors[i] is None:
                    T_foot = cfg.get_transform_frame_to_world(f.frame, f.kind)
                    R = T_foot.rotation().as_matrix()
                    p = T_foot.translation().copy()
                    p[2] = mapping.floor_height
                    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
                    anchors[i] = mink.SE3.from_rotation_and_translation(
                        mink.SO3.from_rpy_radians(0, 0, yaw), p
                    )
                    tasks[k].set_position_cost(STANCE_BOOST * f.position_cost)
                    tasks[k].set_orientation_cost(STANCE_BOOST * f.orientation_cost)
                tasks[k].set_target(anchors[i])
            elif anchors[i] is not None:
                anchors[i] = None
                tasks[k].set_position_cost(f.position_cost)
                tasks[k].set_orientation_cost(f.orientation_cost)
            floor.held[i] = False  # mink: the floor limit bounds every foot
        velocity[t] = solve(dt)
        qpos[t] = cfg.q
        for k, (fid, info) in enumerate(ids):
            achieved[t, k] = getattr(data, info.xpos)[fid]
            achieved_R[t, k] = getattr(data, info.xmat)[fid]
        pts[t] = floor.points(data)
    elapsed = time.perf_counter() - start
    from scipy.spatial.transform import Rotation

    lower, upper = S._ranges(model)
    vmax = np.full(model.nv, np.inf)
    for name, value in vel.items():
        vmax[model.jnt_dofadr[model.joint(name).id]] = value
    result = RetargetResult(
        qpos=qpos,
        velocity=velocity,
        fps=motion.fps,
        qpos_names=S.qpos_names(model),
        joint_names=[model.joint(j).name for j in range(model.njnt)],
        frames=[f.frame for f in mapping.frames],
        feet=list(mapping.feet),
        targets=targets.positions,
        achieved=achieved,
        target_wxyz=targets.wxyz,
        achieved_wxyz=Rotation.from_matrix(achieved_R.reshape(-1, 3, 3))
        .as_quat(scalar_first=True)
        .reshape(T, F, 4),
        costs=np.array([[f.position_cost, f.orientation_cost] for f in mapping.frames]),
        stance=targets.stance,
        foot_points=pts,
        statuses=["OK"] * T,
        scale=targets.scale,
        skeleton=targets.skeleton,
        human_names=list(motion.names),
        parents=None,
        solve_time=elapsed,
        floor_height=mapping.floor_height,
        model=model,
        lower=lower,
        upper=upper,
        vmax=vmax,
    )
    compute_metrics(result)
    return result


def _row(name: str, fps: list[float], m: dict) -> str:
    kp = m["keypoints"]
    return (
        f"| {name} | {statistics.median(fps):.0f} | {100 * m['stance_skating']['max']:.3f} | "
        f"{1000 * m['floor_penetration']['max']:.3f} | {m['joint_limit_violations']['count']} | "
        f"{m['command_sign_changes_per_s']['max']:.2f} | {100 * m['keypoint_rms_mean']:.2f} | "
        f"{100 * kp['pelvis']['rms']:.2f} | {100 * kp['left_foot']['rms']:.2f} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    repeats = 1 if args.quick else args.repeats
    tmp = Path(sys.argv[0]).resolve().parent / ".bench_retarget_walk.bvh"
    bvh = write_walk_bvh(tmp, naming="upleg")
    robots = [("humanoid", "humanoid", ROOT / "models/humanoid/retarget_cmu_upleg.toml")]
    if G1.is_file() and not args.quick:
        g1_map = ROOT / "models/g1_29dof/retarget_cmu_upleg.toml"
        robots.append(("G1 (Menagerie)", str(G1), g1_map))
    cpu = platform.processor() or platform.machine()
    print(
        f"# bench_retarget: {cpu}, Python {platform.python_version()}, qpik {qpik.__version__}, "
        f"mink {importlib.metadata.version('mink')}, mujoco {mujoco.__version__}"
    )
    print(f"walk: 480 frames at 120 Hz; {repeats} alternating repeats, medians of frames/s\n")
    columns = [
        "robot / loop",
        "frames/s",
        "stance skating max [cm/s]",
        "penetration max [mm]",
        "limit violations",
        "sign changes max [1/s]",
        "keypoint rms mean [cm]",
        "pelvis rms [cm]",
        "left foot rms [cm]",
    ]
    print("| " + " | ".join(columns) + " |")
    print("|---|---|---|---|---|---|---|---|---|")
    try:
        for label, robot_name, map_path in robots:
            robot = qpik.load_robot(robot_name)
            mapping = load_mapping(map_path)
            motion = load_motion(bvh)
            fq, fm = [], []
            for _ in range(repeats):
                rq = qpik.retarget(motion, robot, mapping)
                fq.append(rq.metrics["frames_per_second"])
                rm = mink_loop(motion, robot, mapping)
                fm.append(rm.metrics["frames_per_second"])
            ratios = [a / b for a, b in zip(fq, fm, strict=True)]
            print(_row(f"{label} qpik", fq, rq.metrics))
            print(_row(f"{label} mink", fm, rm.metrics))
            speed = statistics.median(ratios)
            print(f"| {label} qpik/mink speed | {speed:.2f}x (paired median) |" + " |" * 7)
    finally:
        tmp.unlink(missing_ok=True)


if __name__ == "__main__":
    main()
