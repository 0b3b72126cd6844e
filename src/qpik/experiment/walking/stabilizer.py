"""Physics walking: feedback from the measured state (the stabilizer of a walk).

In physics mode the walk's whole-body IK runs on its own reference state. The controller
is not synced to the measurement (``PhysicsPlant.closed_loop`` is off), and the joints'
position servos track that reference, as on position-controlled humanoids (Kajita et al.,
2010; Caron et al., 2019). Two feedbacks from the measured CoM close the loop on balance.
Both use its divergent component of motion (DCM, capture point; Englsberger et al., 2015):

    xi = c + c_dot / omega,        omega = sqrt(g / z_c)

with ``c`` the CoM and ``z_c`` the walking CoM height. Only horizontal components are used.

1. **The CoM target** moves by ``k (xi_ref - xi_measured)`` (``walk.dcm_gain``).
2. **The supports' wrench** follows the desired ZMP

       p_d = p_ref + (1 + k_z / omega) (xi_measured - xi_ref)      (``walk.zmp_gain``)

   moved back towards the planned ZMP ``p_ref`` until it lies ``ZMP_MARGIN`` inside the
   planned support polygon. The plant's gravity compensation then holds the robot in a
   frame accelerating at ``a = f omega^2 (c - p_d)`` (``walk.feedforward`` = ``f``): the
   feet carry the inertial force ``-m a`` as well as the weight, with the centre of
   pressure at ``p_d``.

   Without this feedforward the compensation is quasi-static: it puts the centre of
   pressure under the CoM, and the servos give the dynamic ankle and hip torques through
   their position error. That sag rolls the robot about its stance foot until it falls
   (``docs/walking_physics.md``).

The measured CoM and its velocity are the simulation's ``subtree_com`` and
``subtree_linvel`` of the floating base's body.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from ...walk import polygon_margin

GRAVITY = 9.81
"""[m/s^2]"""
ZMP_MARGIN = 0.01
"""[m] The desired ZMP stays this far inside the planned support polygon."""


def dcm(com: Any, velocity: Any, omega: float) -> np.ndarray:
    """The divergent component of motion ``c + c_dot / omega`` [m] of a CoM ``com`` [m]
    moving at ``velocity`` [m/s], with the pendulum's ``omega`` [1/s]."""
    return np.asarray(com, dtype=float) + np.asarray(velocity, dtype=float) / omega


def inside(reference: np.ndarray, point: np.ndarray, polygon: np.ndarray, margin: float) -> Any:
    """``point`` moved along the segment from ``reference`` (inside ``polygon``) until it
    lies at least ``margin`` [m] inside (bisection on the segment; ``point`` itself when
    already inside)."""
    if polygon_margin(point, polygon) >= margin:
        return point
    step = point - reference
    lo, hi = 0.0, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if polygon_margin(reference + mid * step, polygon) >= margin:
            lo = mid
        else:
            hi = mid
    return reference + lo * step


class DcmStabilizer:
    """The feedbacks of a physics walk, read from a simulation.

    Args:
        model: The simulated model.
        data: Its data (the plant's, read each tick).
        body: The floating base's body in ``model`` (its subtree is the robot).
        com_height: [m] The walking CoM height above the soles (``omega``'s).
        gain: ``k`` of the CoM target (dimensionless; 0: none).
        zmp_gain: ``k_z`` of the desired ZMP [1/s].
        feedforward: ``f``, the scale of the wrench feedforward (0: none).
        support: The plant's support gravity compensation, whose ``acceleration`` the
            stabilizer sets each tick (None: no wrench feedforward).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        body: int,
        *,
        com_height: float,
        gain: float,
        zmp_gain: float = 0.0,
        feedforward: float = 0.0,
        support: Any = None,
    ) -> None:
        self.model, self.data, self.body = model, data, int(body)
        self.omega = math.sqrt(GRAVITY / com_height)
        self.gain = float(gain)
        self.zmp_gain = float(zmp_gain)
        self.feedforward = float(feedforward)
        self.support = support
        self.zmp = np.full(2, np.nan)
        """The last desired ZMP [m] (NaN before the first tick or without feedforward)."""

    def measured(self) -> tuple[np.ndarray, np.ndarray]:
        """The measured CoM (3,) [m] and its velocity (3,) [m/s]."""
        mujoco.mj_subtreeVel(self.model, self.data)
        return (
            np.array(self.data.subtree_com[self.body], dtype=float),
            np.array(self.data.subtree_linvel[self.body], dtype=float),
        )

    def update(
        self,
        com_ref: np.ndarray,
        velocity_ref: np.ndarray,
        zmp_ref: np.ndarray,
        polygon: np.ndarray,
    ) -> np.ndarray:
        """One tick: the CoM target's correction (2,) [m] for the reference CoM ``com_ref``
        (2,) [m] moving at ``velocity_ref`` (2,) [m/s]; with a support compensation, its
        acceleration set for the desired ZMP from the planned ZMP ``zmp_ref`` (2,) [m]
        and the planned support ``polygon`` (n, 2) [m]."""
        w = self.omega
        c, v = self.measured()
        error = dcm(c[:2], v[:2], w) - dcm(com_ref[:2], velocity_ref[:2], w)
        if self.support is not None and self.feedforward != 0.0:
            ref = np.asarray(zmp_ref, dtype=float)
            wanted = ref + (1.0 + self.zmp_gain / w) * error
            self.zmp = inside(ref, wanted, polygon, ZMP_MARGIN)
            a = np.zeros(3)
            a[:2] = self.feedforward * w * w * (c[:2] - self.zmp)
            self.support.acceleration[:] = a
        return -self.gain * error
