"""Physics walking: feedback from the measured state onto the walk's CoM target.

In physics mode the walk's whole-body IK runs on its own reference state (the controller
is not synced to the measurement: ``PhysicsPlant.closed_loop`` is off), and the joints'
position servos track that reference, as on position-controlled humanoids (Kajita et al.,
2010; Caron et al., 2019). What closes the loop on balance is a divergent component of
motion (DCM, capture point) feedback (Englsberger et al., 2015) on the CoM target:

    xi = c + c_dot / omega,        omega = sqrt(g / z_c)
    c_target = c_ref + k (xi_ref - xi_measured)        (horizontal components)

with ``c`` the CoM, ``z_c`` the walking CoM height and ``k`` the spec's ``walk.dcm_gain``.
The measured CoM and its velocity are the simulation's (``subtree_com`` and
``subtree_linvel`` of the floating base's body).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

GRAVITY = 9.81
"""[m/s^2]"""


def dcm(com: np.ndarray, velocity: np.ndarray, omega: float) -> np.ndarray:
    """The divergent component of motion ``c + c_dot / omega`` [m] of a CoM ``com`` [m]
    moving at ``velocity`` [m/s], with the pendulum's ``omega`` [1/s]."""
    return np.asarray(com, dtype=float) + np.asarray(velocity, dtype=float) / omega


class DcmStabilizer:
    """The DCM feedback of a physics walk, read from a simulation.

    Args:
        model: The simulated model.
        data: Its data (the plant's, read each tick).
        body: The floating base's body in ``model`` (its subtree is the robot).
        com_height: [m] The walking CoM height above the soles (``omega``'s).
        gain: The feedback gain ``k`` (dimensionless; 0: no feedback).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        body: int,
        *,
        com_height: float,
        gain: float,
    ) -> None:
        self.model, self.data, self.body = model, data, int(body)
        self.omega = math.sqrt(GRAVITY / com_height)
        self.gain = float(gain)

    def measured(self) -> tuple[np.ndarray, np.ndarray]:
        """The measured CoM (3,) [m] and its velocity (3,) [m/s]."""
        mujoco.mj_subtreeVel(self.model, self.data)
        return (
            np.array(self.data.subtree_com[self.body], dtype=float),
            np.array(self.data.subtree_linvel[self.body], dtype=float),
        )

    def offset(self, com_ref: np.ndarray, velocity_ref: np.ndarray) -> np.ndarray:
        """The horizontal CoM target correction (2,) [m] for the reference CoM
        ``com_ref`` (2,) [m] moving at ``velocity_ref`` (2,) [m/s]."""
        if self.gain == 0.0:
            return np.zeros(2)
        c, v = self.measured()
        error = dcm(com_ref[:2], velocity_ref[:2], self.omega) - dcm(c[:2], v[:2], self.omega)
        return self.gain * error
