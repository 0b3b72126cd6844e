"""Textbook DH tables (Corke, Robotics Toolbox for MATLAB / Python) and small helpers.

- Puma 560, standard DH: ``mdl_puma560`` (Corke, *Robotics, Vision and Control*, 2nd ed.,
  table 7.2); limits as in ``mdl_puma560`` (degrees).
- Puma 560, modified DH: ``mdl_puma560akb`` (Armstrong, Khatib and Burdick 1986, the
  modified convention Craig uses).
- Stanford arm, standard DH: ``mdl_stanford`` (joint 3 prismatic, theta = -pi/2,
  12-48 in of travel); its modified form is derived with ``DHTable.to_modified``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

import qpik
from qpik.kinematics import DHLink, DHTable, JointType, transform_from_xyz_rpy

PI = math.pi
DEG = PI / 180


def puma560() -> DHTable:
    rows = [  # d, a, alpha, limits [deg]
        (0.0, 0.0, PI / 2, (-160, 160)),
        (0.0, 0.4318, 0.0, (-45, 225)),
        (0.15005, 0.0203, -PI / 2, (-225, 45)),
        (0.4318, 0.0, PI / 2, (-110, 170)),
        (0.0, 0.0, -PI / 2, (-100, 100)),
        (0.0, 0.0, 0.0, (-266, 266)),
    ]
    links = tuple(
        DHLink(a=a, alpha=al, d=d, lower=lo * DEG, upper=hi * DEG) for d, a, al, (lo, hi) in rows
    )
    return DHTable(links, "standard", name="puma560")


def puma560_akb() -> DHTable:
    rows = [  # a, alpha, d (modified: a_{i-1}, alpha_{i-1}, d_i)
        (0.0, 0.0, 0.0),
        (0.0, -PI / 2, 0.2435),
        (0.4318, 0.0, -0.0934),
        (-0.0203, PI / 2, 0.4331),
        (0.0, -PI / 2, 0.0),
        (0.0, PI / 2, 0.0),
    ]
    links = tuple(DHLink(a=a, alpha=al, d=d) for a, al, d in rows)
    return DHTable(links, "modified", name="puma560akb")


def stanford() -> DHTable:
    links = (
        DHLink(a=0.0, alpha=-PI / 2, d=0.412, lower=-170 * DEG, upper=170 * DEG),
        DHLink(a=0.0, alpha=PI / 2, d=0.154, lower=-170 * DEG, upper=170 * DEG),
        DHLink(
            a=0.0,
            alpha=0.0,
            d=0.0,
            theta=-PI / 2,
            joint_type=JointType.PRISMATIC,
            lower=12 * 0.0254,
            upper=48 * 0.0254,
        ),
        DHLink(a=0.0, alpha=-PI / 2, d=0.0, lower=-170 * DEG, upper=170 * DEG),
        DHLink(a=0.0, alpha=PI / 2, d=0.0, lower=-90 * DEG, upper=90 * DEG),
        DHLink(a=0.0, alpha=0.0, d=0.263, lower=-170 * DEG, upper=170 * DEG),
    )
    return DHTable(links, "standard", name="stanford")


def with_base_and_tool(table: DHTable) -> DHTable:
    """The same chain on a tilted, shifted base with an offset tool (to exercise both)."""
    base = transform_from_xyz_rpy([0.1, -0.2, 0.3], [0.2, -0.3, 0.5])
    tool = transform_from_xyz_rpy([0.01, 0.02, 0.15], [0.4, 0.1, -0.2])
    return DHTable(table.links, table.convention, base, tool, table.name)


TABLES = {
    "puma560-standard": lambda: with_base_and_tool(puma560()),
    "puma560-modified": lambda: with_base_and_tool(puma560_akb()),
    "stanford-standard": lambda: with_base_and_tool(stanford()),
    "stanford-modified": lambda: with_base_and_tool(stanford()).to_modified(),
}
"""Both conventions, revolute and prismatic joints, non-trivial base and tool."""


def random_q(table: DHTable, rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, dof) configurations within the limits ([-pi, pi] where unlimited)."""
    lim = table.limits()
    return rng.uniform(lim[:, 0], lim[:, 1], size=(n, table.n))


def pose(xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(xmat).reshape(3, 3)
    T[:3, 3] = xpos
    return T


def set_q(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> None:
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)


def planar_2link_lengths() -> tuple[float, float]:
    """l1, l2 [m] of the shipped planar_2link, read from its MJCF (joint 2's body offset
    and the ``ee`` site's offset in link 2)."""
    model = qpik.load_model("planar_2link")
    l1 = float(np.linalg.norm(model.body("link2").pos))
    l2 = float(np.linalg.norm(model.site("ee").pos))
    return l1, l2
