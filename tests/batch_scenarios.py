"""Members of a batch for the tests and benchmarks/bench_batch.py: the shipped Panda and
humanoid of tests/scenarios.py (the same tasks and limits), one fresh set of tasks per
member, member i's moving targets a phase of the same trajectory."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mink
import numpy as np

import qpik


@dataclass
class Members:
    """What a batch of one robot needs: the model, the start, the factories, the targets."""

    name: str
    robot: qpik.Robot
    q0: np.ndarray
    tasks: Callable[[int], list[Any]]
    limits: Callable[[int], list[Any]]
    moving: list[int]
    """Indices of the tasks whose targets move (frame tasks)."""
    targets: Callable[[int, float], np.ndarray]
    """``targets(n, t)``: the moving tasks' targets (k, n, 7) wxyz_xyz at time t [s]."""

    def controller(self, i: int, **options: Any) -> qpik.Controller:
        """Member i as a separate controller (the reference of the batch's answers)."""
        return qpik.Controller(
            self.robot, tasks=self.tasks(i), limits=self.limits(i), q0=self.q0, **options
        )

    def move(self, controllers: list[qpik.Controller], t: float) -> None:
        """The targets at time t into each separate controller's tasks."""
        all_targets = self.targets(len(controllers), t)
        for k, task in enumerate(self.moving):
            for i, c in enumerate(controllers):
                c.tasks[task].set_target(mink.SE3(wxyz_xyz=all_targets[k, i]))

    def move_batch(self, batch: qpik.BatchController, t: float) -> None:
        all_targets = self.targets(batch.n, t)
        for k, task in enumerate(self.moving):
            batch.set_targets(task, all_targets[k])


def _phase(n: int) -> np.ndarray:
    return 2.0 * np.pi * np.arange(n) / max(n, 1)


def panda(amplitude: float = 0.1) -> Members:
    robot = qpik.load_robot("panda")
    model = robot.model
    q0 = robot.keyframe(robot.default_keyframe or "home")
    site = robot.end_effectors[0]
    cfg = mink.Configuration(model, q0)
    T0 = cfg.get_transform_frame_to_world(site, "site")

    def tasks(i: int) -> list[Any]:
        ft = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1.0)
        pt = mink.PostureTask(model, cost=1e-2)
        ft.set_target(T0)
        pt.set_target(q0)
        return [ft, pt]

    def limits(i: int) -> list[Any]:
        return [mink.ConfigurationLimit(model), mink.VelocityLimit(model, robot.velocity_limits)]

    def targets(n: int, t: float) -> np.ndarray:
        w = 2.0 * np.pi * 0.5
        out = np.empty((1, n, 7))
        for i, ph in enumerate(_phase(n)):
            off = np.array([0.0, amplitude * (np.cos(w * t + ph) - 1), amplitude * np.sin(w * t)])
            rot = mink.SO3.from_rpy_radians(0.3 * np.sin(w * t + ph), 0.2 * np.sin(0.5 * w * t), 0)
            T = mink.SE3.from_translation(off) @ T0 @ mink.SE3.from_rotation(rot)
            out[0, i] = T.wxyz_xyz
        return out

    return Members("panda", robot, q0, tasks, limits, [0], targets)


def humanoid(amplitude: float = 0.12) -> Members:
    robot = qpik.load_robot("humanoid")
    model = robot.model
    q0 = robot.keyframe("stand")
    feet, hands = list(robot.feet), list(robot.end_effectors)
    cfg = mink.Configuration(model, q0)
    H0 = [cfg.get_transform_frame_to_world(h, "site") for h in hands]
    free = robot.free_joint_velocity_limit or (1.0, 3.0)

    def tasks(i: int) -> list[Any]:
        foot = [mink.FrameTask(f, "site", position_cost=10.0, orientation_cost=10.0) for f in feet]
        hand = [
            mink.FrameTask(h, "site", position_cost=1.0, orientation_cost=0.2, lm_damping=1.0)
            for h in hands
        ]
        com = mink.ComTask(cost=10.0)
        posture = mink.PostureTask(model, cost=1e-1)
        out = [*foot, com, *hand, posture]
        for t in out:
            t.set_target_from_configuration(cfg)
        return out

    def limits(i: int) -> list[Any]:
        return [
            mink.ConfigurationLimit(model),
            mink.VelocityLimit(model, robot.velocity_limits),
            mink.FreeJointVelocityLimit(
                model, max_linear_velocity=free[0], max_angular_velocity=free[1]
            ),
        ]

    moving = [len(feet) + 1 + k for k in range(len(hands))]

    def targets(n: int, t: float) -> np.ndarray:
        w = 2.0 * np.pi * 0.4
        out = np.empty((len(hands), n, 7))
        for i, ph in enumerate(_phase(n)):
            for k in range(len(hands)):
                side = 1.0 if k else -1.0
                off = amplitude * np.array(
                    [np.sin(w * t + ph), side * 0.5 * np.sin(2 * w * t), 0.8 * np.sin(w * t + side)]
                )
                out[k, i] = (mink.SE3.from_translation(off) @ H0[k]).wxyz_xyz
        return out

    return Members("humanoid", robot, q0, tasks, limits, moving, targets)
