"""The walk driver: a spec's ``[walk]`` table made live.

It plans the walk once (``qpik.walk``: footsteps from the command, the contact schedule,
swing feet, the preview-controlled CoM) from the robot's standing state, then on every
tick releases and re-anchors the two foot contacts on schedule and holds the targets of
the swing tasks (the planned foot poses), of the CoM task (the planned CoM at the
walking CoM height) and of the pelvis and torso orientation tasks (the planned yaw).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from ..._errors import InvalidInput
from ...ik.problem.contacts import Contact
from ...model.frames import FrameKind, kind_info, resolve_frame
from ...walk import (
    SIDES,
    ContactSchedule,
    FootstepPlan,
    Side,
    WalkPattern,
    plan_footsteps,
    plan_schedule,
    plan_walk,
)
from ..build import TaskBinding
from ..specfile import Spec, spec_error
from ..specfile.walk_schema import WalkSpec
from .footprints import Footprint, Footprints
from .stabilizer import DcmStabilizer

LOWERING_TIME = 1.0
"""[s] The CoM moves from its standing height to the walking height over this time."""


def _blend(tau: float) -> float:
    """Minimum-jerk blend ``10 t^3 - 15 t^4 + 6 t^5`` on [0, 1]."""
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def yaw_of(R: np.ndarray) -> float:
    """Heading [rad] of the x axis of rotation matrix ``R`` (3, 3) in the world plane."""
    return math.atan2(float(R[1, 0]), float(R[0, 0]))


def rot_z(angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` [rad] about the world z axis."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Foot:
    """One foot of the walk.

    Attributes:
        side: ``"left"`` or ``"right"``.
        contact: Its contact binding.
        swing: Its swing frame task binding.
        frame: The contact frame's name and type.
        T0: ``T_world_foot`` at the start, (4, 4).
    """

    side: Side
    contact: TaskBinding
    swing: TaskBinding
    frame: tuple[str, str]
    T0: np.ndarray


def leg_reach(
    model: mujoco.MjModel, data: mujoco.MjData, frames: Sequence[tuple[str, str]]
) -> float:
    """The largest distance [m] between the two feet the legs allow at the standing hip
    height: each foot within ``sqrt(L^2 - h^2)`` of its hip horizontally (``L`` the hip
    joint to sole distance with the leg straight, ``qpos0``; ``h`` the standing hip height
    above the sole), plus the distance between the hips."""
    hips, heights, lengths = [], [], []
    zero = mujoco.MjData(model)
    mujoco.mj_kinematics(model, zero)
    for name, kind in frames:
        fid = resolve_frame(model, name, kind)
        info = kind_info(kind)
        body = fid if kind == FrameKind.BODY.value else int(getattr(model, f"{kind}_bodyid")[fid])
        chain = [body]
        while model.body_parentid[chain[-1]] != 0:
            chain.append(int(model.body_parentid[chain[-1]]))
        # The hip: the first jointed body below the root (the floating base).
        hip_body = chain[-2] if len(chain) >= 2 else chain[-1]
        j = int(model.body_jntadr[hip_body])
        hip, hip0 = (d.xanchor[j] if j >= 0 else d.xpos[hip_body] for d in (data, zero))
        xpos, xpos0 = getattr(data, info.xpos), getattr(zero, info.xpos)
        hips.append(np.array(hip))
        heights.append(float(hip[2] - xpos[fid][2]))
        lengths.append(float(np.linalg.norm(hip0 - xpos0[fid])))
    radius = min(math.sqrt(max(L * L - h * h, 0.0)) for L, h in zip(lengths, heights, strict=True))
    return float(np.linalg.norm(hips[0][:2] - hips[1][:2])) + 2.0 * radius


def _walking_height(spec: Spec, walk: WalkSpec, standing: float) -> float:
    """The CoM height [m] above the soles while walking (``walk.com_height`` or
    ``standing``), checked to lie between 20% of the standing height and that height."""
    height = standing if walk.com_height is None else walk.com_height
    if not 0.2 * standing <= height <= standing + 1e-9:
        raise spec_error(
            spec,
            "walk.com_height",
            f"{height:g} m is not between 20% of the standing CoM height and that height "
            f"({standing:.4f} m above the soles)",
        )
    return height


def _footsteps(
    spec: Spec,
    walk: WalkSpec,
    left: np.ndarray,
    right: np.ndarray,
    reach: float,
    sole: tuple[float, float],
) -> FootstepPlan:
    """The footsteps of ``walk`` from the feet's start poses ``left``, ``right`` (4, 4),
    steps within ``reach`` [m], feet at least the sole width plus 1 cm apart."""
    yaw = 0.5 * (yaw_of(left[:3, :3]) + yaw_of(right[:3, :3]))
    mid = 0.5 * (left[:2, 3] + right[:2, 3])
    rel = rot_z(yaw)[:2, :2].T @ (left[:2, 3] - right[:2, 3])
    if abs(rel[0]) > 1e-3 or rel[1] <= 0.0 or abs(yaw_of(left) - yaw_of(right)) > 1e-3:
        raise spec_error(
            spec,
            "walk.feet",
            f"the feet must start side by side, the left one on the left (the left foot is "
            f"{rel[0]:+.4f} m ahead and {rel[1]:+.4f} m to the left of the right one)",
        )
    try:
        return plan_footsteps(
            steps=walk.steps,
            step_length=walk.step_length,
            width=float(rel[1]),
            turn=math.radians(walk.turn),
            lateral=walk.lateral,
            start=(float(mid[0]), float(mid[1]), yaw),
            max_reach=reach,
            min_width=sole[1] + 0.01,
        )
    except InvalidInput as err:
        sideways = "beside" in str(err) or abs(walk.lateral) > abs(walk.step_length)
        key = "walk.lateral" if sideways else "walk.step_length"
        raise spec_error(spec, key, f"{err} (the legs' reach, hips included)") from None


class WalkDriver:
    """Plans a spec's walk and drives its contacts and targets tick by tick.

    Args:
        spec: The spec (with its ``walk`` table, checked against the model).
        bindings: The experiment's task bindings.
        config: The configuration at the start (kinematics updated).
        dt: The control period [s].

    Raises:
        SpecError: An impossible plan: a step beyond the legs' reach, feet that would
            cross, durations that are not whole numbers of ticks, feet that do not start
            side by side, a run shorter than the walk.
    """

    def __init__(
        self, spec: Spec, bindings: list[TaskBinding], config: mink.Configuration, *, dt: float
    ) -> None:
        walk = spec.walk
        if walk is None:
            raise InvalidInput(f"spec {spec.name!r} has no [walk] table")
        self.walk: WalkSpec = walk
        self.dt = dt
        by_name = {b.spec.name: b for b in bindings}
        model, data = config.model, config.data
        feet: dict[Side, Foot] = {}
        for side, contact, swing in zip(SIDES, walk.feet, walk.swing, strict=True):
            b = by_name[contact]
            frame = (str(b.spec.frame), str(b.spec.frame_type))
            T0 = config.get_transform_frame_to_world(*frame).as_matrix()
            feet[side] = Foot(side, b, by_name[swing], frame, T0)
        self.feet = feet
        self._contacts: dict[Side, Contact] = {}
        for side, name in zip(SIDES, walk.feet, strict=True):
            task = feet[side].contact.task
            if not isinstance(task, Contact):
                raise InvalidInput(f"walk foot {name!r} is not a Contact: {task!r}")
            self._contacts[side] = task
        sole = by_name[walk.feet[0]].spec.sole or (0.0, 0.0)  # the reader requires one
        self.sole = (float(sole[0]), float(sole[1]))
        left, right = feet["left"].T0, feet["right"].T0
        self.ground = 0.5 * float(left[2, 3] + right[2, 3])
        com0 = np.array(data.subtree_com[1])
        self.com_height = _walking_height(spec, walk, float(com0[2] - self.ground))
        self.reach = leg_reach(model, data, [feet[s].frame for s in SIDES])
        self.plan: FootstepPlan = _footsteps(spec, walk, left, right, self.reach, self.sole)
        try:
            self.schedule: ContactSchedule = plan_schedule(
                self.plan,
                single_support=walk.single_support,
                double_support=walk.double_support,
                dt=dt,
            )
        except InvalidInput as err:
            key = "walk.single_support" if "single" in str(err) else "walk.double_support"
            raise spec_error(spec, key, str(err)) from None
        if spec.duration + 1e-9 < self.schedule.duration:
            first, last = self.schedule.phases[0], self.schedule.phases[-1]
            raise spec_error(
                spec,
                "run.duration",
                f"{spec.duration:g} s is shorter than the walk ({self.schedule.duration:g} s: "
                f"{len(self.plan.steps)} steps with {(first.end - first.start) * dt:g} s of "
                f"double support before them and {(last.end - last.start) * dt:g} s after)",
            )
        self.pattern: WalkPattern = plan_walk(
            self.schedule,
            com_height=self.com_height,
            step_height=walk.step_height,
            sole=self.sole,
            ground_height=self.ground,
            com_start=com0[:2],
        )
        self.com = by_name[walk.com]
        # The CoM lowers to the walking height over the first second (while the preview
        # controller holds it still above the feet), then stays there.
        t = self.pattern.time
        s_lower = np.array([_blend(min(tk / LOWERING_TIME, 1.0)) for tk in t])
        self.com_z = com0[2] + s_lower * (self.ground + self.com_height - com0[2])
        self.upright = [by_name[name] for name in walk.pelvis]
        """The tasks whose yaw follows the feet (the pelvis, the torso)."""
        self._upright_T0 = [
            config.get_transform_frame_to_world(
                str(b.spec.frame), str(b.spec.frame_type)
            ).as_matrix()
            for b in self.upright
        ]
        self._com0 = com0
        self._yaw0 = {s: yaw_of(feet[s].T0[:3, :3]) for s in SIDES}
        self._pelvis_yaw0 = float(self.pattern.pelvis_yaw[0])
        self._targets = [self._tick_targets(k) for k in range(self.pattern.time.shape[0])]
        self.footprints = _footprints(self)
        """Planned and achieved footprints (for the video and the viewer)."""
        self.stabilizer: DcmStabilizer | None = None
        """Physics mode: the DCM feedback on the CoM target (set by the experiment)."""

    @property
    def n_ticks(self) -> int:
        """Ticks of the planned walk."""
        return int(self.pattern.time.shape[0])

    def _tick_targets(self, k: int) -> tuple[mink.SE3, mink.SE3, np.ndarray, list[mink.SE3]]:
        """(left foot, right foot, CoM, upright tasks) targets of tick ``k``."""
        pat = self.pattern
        poses = []
        for side in SIDES:
            track = pat.feet[side]
            T = np.eye(4)
            R0 = self.feet[side].T0[:3, :3]
            T[:3, :3] = rot_z(float(track.yaw[k]) - self._yaw0[side]) @ R0
            T[:3, 3] = track.position[k]
            poses.append(mink.SE3.from_matrix(T))
        com = np.array([*pat.com.position[k], self.com_z[k]])
        turn = rot_z(float(pat.pelvis_yaw[k]) - self._pelvis_yaw0)
        upright = []
        for T0 in self._upright_T0:
            T = T0.copy()
            T[:3, :3] = turn @ T0[:3, :3]
            T[:2, 3] += pat.com.position[k] - self._com0[:2]
            upright.append(mink.SE3.from_matrix(T))
        return poses[0], poses[1], com, upright

    def update(self, tick: int, config: mink.Configuration | None = None) -> None:
        """Switch the contacts and hold the targets of tick ``tick`` (the last planned
        tick's after the walk); with the measured ``config`` (kinematics up to date),
        record the footprint of a foot landing at this tick."""
        k = min(tick, self.n_ticks - 1)
        if config is not None:
            poses = {}
            for s in SIDES:
                T = config.get_transform_frame_to_world(*self.feet[s].frame).as_matrix()
                poses[s] = (T[:3, 3], yaw_of(T[:3, :3]))
            self.footprints.record(tick, poses)
        left, right, com, upright = self._targets[k]
        for side, target in (("left", left), ("right", right)):
            foot = self.feet[side]  # type: ignore[index]
            self._contacts[side].active = bool(self.pattern.feet[side].contact[k])  # type: ignore[index]
            foot.swing.hold(target)
        if self.stabilizer is not None:
            pat = self.pattern
            com = com.copy()
            com[:2] += self.stabilizer.update(
                pat.com.position[k], pat.com.velocity[k], pat.com.zmp[k], pat.support_polygon(k)
            )
        self.com.hold(com)
        for binding, target in zip(self.upright, upright, strict=True):
            binding.hold(target)


def _footprints(driver: WalkDriver) -> Footprints:
    """The planned footprints of ``driver``'s walk (on the ground) and its landing ticks
    (the end of each single support)."""
    z = driver.ground
    planned = [
        Footprint(f.side, np.array([f.position[0], f.position[1], z]), float(f.yaw), True)
        for f in (*driver.plan.initial.values(), *driver.plan.steps)
    ]
    singles = [p for p in driver.schedule.phases if p.kind == "single"]
    landings = [(p.end, step.side) for p, step in zip(singles, driver.plan.steps, strict=True)]
    return Footprints(planned, landings, driver.sole)
