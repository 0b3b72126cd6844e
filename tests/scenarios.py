"""Shared closed-loop scenarios for tests and benchmarks: models, tasks and moving targets.

Each scenario builds mink tasks and limits on a model and a function that moves the
targets with time, so that qpik and mink can be run on identical problems.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

import qpik
from paths import MENAGERIE


@dataclass
class Scenario:
    """A model with tasks, limits and a target trajectory."""

    name: str
    model: mujoco.MjModel
    q0: np.ndarray
    tasks: list
    limits: list
    move: Callable[[float], None]
    robot: qpik.Robot | None = None


def _arm(
    model: mujoco.MjModel,
    q0: np.ndarray,
    site: str,
    velocity: dict[str, float],
    *,
    amplitude: float,
    planar: bool,
    name: str,
    robot: qpik.Robot | None = None,
) -> Scenario:
    cfg = mink.Configuration(model, q0)
    ori_cost = 0.0 if planar else 1.0
    ft = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=ori_cost, lm_damping=1.0)
    pt = mink.PostureTask(model, cost=1e-2)
    ft.set_target_from_configuration(cfg)
    pt.set_target_from_configuration(cfg)
    T0 = ft.transform_target_to_world.copy()

    def move(t: float) -> None:
        w = 2.0 * np.pi * 0.5
        if planar:
            off = np.array([amplitude * (np.cos(w * t) - 1.0), amplitude * np.sin(w * t), 0.0])
            ft.set_target(mink.SE3.from_translation(off) @ T0)
        else:
            off = np.array([0.0, amplitude * (np.cos(w * t) - 1), amplitude * np.sin(w * t)])
            rot = mink.SO3.from_rpy_radians(0.3 * np.sin(w * t), 0.2 * np.sin(0.5 * w * t), 0.0)
            ft.set_target(mink.SE3.from_translation(off) @ T0 @ mink.SE3.from_rotation(rot))

    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, velocity)]
    return Scenario(name, model, q0, [ft, pt], limits, move, robot)


def shipped_arm(name: str, *, amplitude: float = 0.15) -> Scenario:
    """A shipped arm tracking a moving end-effector target with posture regularization."""
    robot = qpik.load_robot(name)
    planar = name.startswith("planar")
    return _arm(
        robot.model,
        robot.keyframe(robot.default_keyframe or "home"),
        robot.end_effectors[0],
        robot.velocity_limits,
        amplitude=amplitude,
        planar=planar,
        name=name,
        robot=robot,
    )


def humanoid(
    model: mujoco.MjModel,
    q0: np.ndarray,
    *,
    feet: list[str],
    hands: list[str],
    velocity: dict[str, float],
    free_limit: tuple[float, float] = (1.0, 3.0),
    name: str = "humanoid",
    amplitude: float = 0.12,
    robot: qpik.Robot | None = None,
) -> Scenario:
    """Both feet, CoM, both hands moving, posture; position + velocity + base limits."""
    cfg = mink.Configuration(model, q0)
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
            off = amplitude * np.array(
                [np.sin(w * t), side * 0.5 * np.sin(2 * w * t), 0.8 * np.sin(w * t + side)]
            )
            h.set_target(mink.SE3.from_translation(off) @ H0[i])

    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, velocity),
        mink.FreeJointVelocityLimit(
            model, max_linear_velocity=free_limit[0], max_angular_velocity=free_limit[1]
        ),
    ]
    return Scenario(name, model, q0, tasks, limits, move, robot)


def shipped_humanoid(**kwargs: object) -> Scenario:
    robot = qpik.load_robot("humanoid")
    return humanoid(
        robot.model,
        robot.keyframe("stand"),
        feet=list(robot.feet),
        hands=list(robot.end_effectors),
        velocity=robot.velocity_limits,
        free_limit=robot.free_joint_velocity_limit or (1.0, 3.0),
        robot=robot,
        **kwargs,  # type: ignore[arg-type]
    )


def menagerie_panda() -> Scenario:
    model = mujoco.MjModel.from_xml_path(str(MENAGERIE / "panda_nohand.xml"))
    key = model.key("home").id
    vel = {f"joint{i}": 2.175 if i <= 4 else 2.61 for i in range(1, 8)}
    return _arm(
        model,
        model.key_qpos[key].copy(),
        "attachment_site",
        vel,
        amplitude=0.15,
        planar=False,
        name="menagerie_panda",
    )


def menagerie_g1() -> Scenario:
    model = mujoco.MjModel.from_xml_path(str(MENAGERIE / "g1_29dof.xml"))
    key = model.key("knees_bent").id
    vel = {model.joint(j).name: 10.0 for j in range(1, model.njnt)}
    return humanoid(
        model,
        model.key_qpos[key].copy(),
        feet=["left_foot", "right_foot"],
        hands=["left_palm", "right_palm"],
        velocity=vel,
        name="menagerie_g1",
    )


def all_scenarios() -> dict[str, Callable[[], Scenario]]:
    """Scenario factories by name (menagerie ones only when ../shared exists)."""
    out: dict[str, Callable[[], Scenario]] = {
        name: (lambda n=name: shipped_arm(n))
        for name in ("planar_2link", "planar_3link", "panda", "ur5e")
    }
    out["humanoid"] = shipped_humanoid
    out["menagerie_panda"] = menagerie_panda
    out["menagerie_g1"] = menagerie_g1
    return out
