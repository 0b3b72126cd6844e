"""The linear inverted pendulum (LIPM) in closed form."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qpik._errors import InvalidInput
from qpik.walk._geometry import Array

GRAVITY = 9.81
"""Standard gravity used by default [m/s^2]."""


@dataclass(frozen=True)
class LinearInvertedPendulum:
    """A point mass at constant height ``com_height`` over a ZMP (Kajita's LIPM):
    ``x_ddot = omega^2 (x - p)`` per horizontal axis, ``omega = sqrt(g / z_c)``.

    Attributes:
        com_height: the CoM's height ``z_c`` above the ground [m] (> 0).
        gravity: ``g`` [m/s^2] (> 0).
    """

    com_height: float
    gravity: float = GRAVITY

    def __post_init__(self) -> None:
        for name in ("com_height", "gravity"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InvalidInput(f"{name} must be > 0, got {value!r}")

    @property
    def omega(self) -> float:
        """The natural frequency ``sqrt(g / z_c)`` [1/s]."""
        return math.sqrt(self.gravity / self.com_height)

    def state(
        self,
        t: float | Array,
        *,
        position: float | Array,
        velocity: float | Array,
        zmp: float | Array,
    ) -> tuple[Array, Array]:
        """The CoM's position [m] and velocity [m/s] ``t`` [s] after a state ``(position
        [m], velocity [m/s])`` with the ZMP held at ``zmp`` [m]:
        ``x(t) = p + (x0 - p) cosh(w t) + v0 / w sinh(w t)``,
        ``v(t) = (x0 - p) w sinh(w t) + v0 cosh(w t)``.

        Scalars or arrays broadcast together (for example ``t`` of shape (n, 1) and a (2,)
        state give (n, 2))."""
        w = self.omega
        wt = w * np.asarray(t, dtype=float)
        x0 = np.asarray(position, dtype=float)
        v0 = np.asarray(velocity, dtype=float)
        p = np.asarray(zmp, dtype=float)
        c, s = np.cosh(wt), np.sinh(wt)
        return p + (x0 - p) * c + v0 / w * s, (x0 - p) * w * s + v0 * c

    def zmp(self, position: float | Array, acceleration: float | Array) -> Array:
        """The ZMP [m] of a CoM at ``position`` [m] with horizontal ``acceleration``
        [m/s^2]: ``p = x - z_c / g * x_ddot`` (the cart-table model)."""
        return np.asarray(position, dtype=float) - self.com_height / self.gravity * np.asarray(
            acceleration, dtype=float
        )

    def capture_point(self, position: float | Array, velocity: float | Array) -> Array:
        """The instantaneous capture point (divergent component of motion) [m]:
        ``x + v / omega``."""
        return np.asarray(position, dtype=float) + np.asarray(velocity, dtype=float) / self.omega
