"""The measured centre of pressure: where the floor's contact forces on the robot act.

Each tick of a physics run, every contact between a world geom (the floor: geoms of the
world body) and a robot geom gives its force with ``mj_contactForce`` (in the contact
frame, the force of ``geom1`` on ``geom2``), turned to the world frame. The centre of
pressure on the floor plane ``z = h`` (``h`` the mean height of the contact points) is the
point about which the contact forces have no horizontal moment:

    p_x = sum(x_i f_z,i - (z_i - h) f_x,i) / sum f_z,i
    p_y = sum(y_i f_z,i - (z_i - h) f_y,i) / sum f_z,i

For a robot in static equilibrium on a flat floor it is the CoM's projection; it always
lies in the convex hull of the contact points carrying load (normal forces are not
negative), so against the *scheduled* support polygon (the held feet's soles) it leaves
only when an unscheduled contact carries load or the feet are not where the schedule has
them.
"""

from __future__ import annotations

import mujoco
import numpy as np

MIN_NORMAL_FORCE = 1e-6
"""[N] Below this total normal force the robot is off the floor: no centre of pressure."""


class MeasuredCop:
    """The centre of pressure of the floor's forces on the robot in a simulation.

    Args:
        model: The simulated model (the robot's scene, with its floor).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        world = np.asarray(model.geom_bodyid) == 0
        self._world = world
        """Each geom is the world's (the floor, fixed scenery)."""
        self._force = np.zeros(6)

    def measure(self, data: mujoco.MjData) -> tuple[np.ndarray, float]:
        """``(p, f_z)``: the centre of pressure ``p`` (3,) [m] (its height the floor's)
        and the total normal force ``f_z`` [N] of the floor on the robot at ``data``'s
        contacts (after ``mj_step`` or ``mj_forward``); ``p`` is NaN when ``f_z`` is
        below :data:`MIN_NORMAL_FORCE` (the robot is off the floor)."""
        m, world, f6 = self.model, self._world, self._force
        moment = np.zeros(2)
        fz = 0.0
        zf = 0.0
        rows: list[tuple[np.ndarray, np.ndarray]] = []
        for i in range(data.ncon):
            c = data.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if world[g1] == world[g2]:
                continue  # robot-robot, or world-world
            mujoco.mj_contactForce(m, data, i, f6)
            f = c.frame.reshape(3, 3).T @ f6[:3]  # of geom1 on geom2, world frame
            if not world[g1]:
                f = -f  # the force on the robot
            rows.append((np.array(c.pos, dtype=float), f))
        for pos, f in rows:
            fz += float(f[2])
            zf += float(pos[2] * f[2])
        if fz < MIN_NORMAL_FORCE:
            return np.full(3, np.nan), max(fz, 0.0)
        h = zf / fz
        for pos, f in rows:
            moment += pos[:2] * f[2] - (pos[2] - h) * f[:2]
        return np.array([moment[0] / fz, moment[1] / fz, h]), fz
