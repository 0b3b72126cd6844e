"""Random serial arms from random DH tables, written as MJCF (robots no test was tuned on).

A DH row is ``(theta, d, a, alpha, kind)`` in the standard (distal) convention:
``T_{i-1,i} = Rot(z, theta) Trans(0, 0, d) Trans(a, 0, 0) Rot(x, alpha)``, with the joint
variable added to ``theta`` (revolute) or ``d`` (prismatic). The MJCF has one body per
link placed at frame ``i-1``, its joint about (or along) that frame's z axis, capsule
geoms along the links and a ``tool`` site at the last frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from scenarios import Scenario


@dataclass(frozen=True)
class DHJoint:
    theta: float  # [rad] offset (revolute: added to the joint angle)
    d: float  # [m] offset (prismatic: added to the joint displacement)
    a: float  # [m]
    alpha: float  # [rad]
    prismatic: bool
    lower: float  # [rad] or [m]
    upper: float  # [rad] or [m]
    velocity: float  # [rad/s] or [m/s]


def random_dh(rng: np.random.Generator, n: int) -> list[DHJoint]:
    """``n`` random joints: lengths 0.05-0.4 m, twists from the usual 0, ±pi/2 and random
    ones, one prismatic joint in about five, asymmetric random limits."""
    joints = []
    for _ in range(n):
        prismatic = bool(rng.random() < 0.2)
        alpha = float(rng.choice([0.0, np.pi / 2, -np.pi / 2, rng.uniform(-np.pi, np.pi)]))
        a = float(rng.uniform(0.0, 0.4)) if rng.random() < 0.8 else 0.0
        d = float(rng.uniform(0.05, 0.4)) if rng.random() < 0.6 else 0.0
        theta = float(rng.uniform(-np.pi, np.pi)) if rng.random() < 0.3 else 0.0
        if prismatic:
            lower, upper = float(rng.uniform(-0.2, 0.0)), float(rng.uniform(0.05, 0.3))
            velocity = float(rng.uniform(0.2, 1.0))
        else:
            lower, upper = float(rng.uniform(-3.0, -0.5)), float(rng.uniform(0.5, 3.0))
            velocity = float(rng.uniform(1.0, 3.0))
        joints.append(DHJoint(theta, d, a, alpha, prismatic, lower, upper, velocity))
    return joints


def _quat(theta: float, alpha: float) -> np.ndarray:
    qz = np.array([np.cos(theta / 2), 0.0, 0.0, np.sin(theta / 2)])
    qx = np.array([np.cos(alpha / 2), np.sin(alpha / 2), 0.0, 0.0])
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, qz, qx)
    return out


def dh_mjcf(joints: list[DHJoint], *, name: str = "dh_arm") -> str:
    """The MJCF of a DH chain (base at the world origin, z up)."""
    body = '<site name="tool" size="0.01"/>'
    for i in reversed(range(len(joints))):
        j = joints[i]
        p = np.array([j.a * np.cos(j.theta), j.a * np.sin(j.theta), j.d])
        q = _quat(j.theta, j.alpha)
        kind = "slide" if j.prismatic else "hinge"
        child = (
            f'<body name="link{i + 1}" pos="{p[0]:.17g} {p[1]:.17g} {p[2]:.17g}" '
            f'quat="{q[0]:.17g} {q[1]:.17g} {q[2]:.17g} {q[3]:.17g}">{body}</body>'
        )
        length = float(np.linalg.norm(p))
        geom = (
            f'<geom type="capsule" size="0.03" fromto="0 0 0 {p[0]:.6g} {p[1]:.6g} {p[2]:.6g}"/>'
            if length > 1e-6
            else '<geom type="sphere" size="0.04"/>'
        )
        body = (
            f'<joint name="j{i + 1}" type="{kind}" axis="0 0 1" '
            f'range="{j.lower:.17g} {j.upper:.17g}"/>{geom}{child}'
        )
        if i == 0:
            body = f'<body name="link0">{body}</body>'
    return (
        f'<mujoco model="{name}"><compiler angle="radian" autolimits="true"/>'
        f"<worldbody>{body}</worldbody></mujoco>"
    )


def dh_model(joints: list[DHJoint]) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(dh_mjcf(joints))


def random_arm(seed: int) -> Scenario:
    """A random arm (3 to 8 joints) with a frame task on ``tool`` tracking a moving target
    (amplitude 5-30 cm: large ones drive joints to their limits), a posture task of random
    cost, and position and velocity limits; everything drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    joints = random_dh(rng, int(rng.integers(3, 9)))
    model = dh_model(joints)
    velocity = {f"j{i + 1}": j.velocity for i, j in enumerate(joints)}
    q0 = np.array([rng.uniform(0.5 * j.lower, 0.5 * j.upper) for j in joints])
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, velocity)]
    frame = mink.FrameTask(
        "tool",
        "site",
        position_cost=1.0,
        orientation_cost=float(rng.choice([0.0, 0.1, 1.0])),
        lm_damping=float(rng.choice([0.0, 1e-3, 1.0])),
    )
    posture = mink.PostureTask(model, cost=float(rng.choice([1e-3, 1e-2, 1e-1])))
    cfg = mink.Configuration(model, q0)
    frame.set_target_from_configuration(cfg)
    posture.set_target_from_configuration(cfg)
    T_world_target0 = frame.transform_target_to_world.copy()
    amplitude = float(rng.uniform(0.05, 0.3))  # [m]

    def move(t: float) -> None:
        offset = amplitude * np.array([np.cos(3 * t) - 1.0, np.sin(3 * t), 0.5 * np.sin(2 * t)])
        frame.set_target(mink.SE3.from_translation(offset) @ T_world_target0)

    name = f"dh_arm_{seed} (nv={model.nv})"
    return Scenario(name, model, q0, [frame, posture], limits, move)
