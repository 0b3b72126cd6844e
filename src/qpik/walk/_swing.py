"""Swing-foot trajectories: smooth lift, travel and level touch-down."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qpik._errors import InvalidInput
from qpik.walk._geometry import Array, wrap_angle


def _blend(tau: float) -> tuple[float, float]:
    """Minimum-jerk blend ``s = 10 t^3 - 15 t^4 + 6 t^5`` and ``ds/dt`` on [0, 1]: zero
    velocity and acceleration at both ends."""
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2), 30.0 * tau**2 * (1.0 - tau) ** 2


def _bump(tau: float) -> tuple[float, float]:
    """``b = 64 t^3 (1 - t)^3`` and ``db/dt``: 0 at both ends with zero velocity and
    acceleration there, 1 at its apex t = 1/2."""
    u = tau * (1.0 - tau)
    return 64.0 * u**3, 192.0 * u**2 * (1.0 - 2.0 * tau)


@dataclass(frozen=True, kw_only=True)
class SwingTrajectory:
    """A swing foot's path from lift-off to touch-down.

    The horizontal position and the yaw follow a minimum-jerk blend from start to end; the
    height is that blend plus ``height`` times a bump that is 1 at mid-swing. Position,
    velocity and acceleration are continuous and the velocity and acceleration are zero at
    lift-off and touch-down, so the foot leaves and meets the ground level (no roll or pitch
    at any time) and at rest.

    Attributes:
        start: (3,) sole position at lift-off [m].
        end: (3,) sole position at touch-down [m].
        start_yaw: yaw at lift-off [rad].
        end_yaw: yaw at touch-down [rad] (the shorter way round from ``start_yaw``).
        height: apex height above the straight line from start to end [m] (>= 0).
        t0: lift-off time [s].
        duration: swing duration [s] (> 0).
    """

    start: Array
    end: Array
    start_yaw: float
    end_yaw: float
    height: float
    t0: float
    duration: float

    def __post_init__(self) -> None:
        for name in ("start", "end"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise InvalidInput(f"{name} must be a finite 3-vector [m], got {v.tolist()}")
            object.__setattr__(self, name, v)
        if not (math.isfinite(self.height) and self.height >= 0.0):
            raise InvalidInput(f"height must be a finite length >= 0 [m], got {self.height!r}")
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise InvalidInput(f"duration must be > 0 [s], got {self.duration!r}")
        if not (math.isfinite(self.start_yaw) and math.isfinite(self.end_yaw)):
            raise InvalidInput("start_yaw and end_yaw must be finite [rad]")

    def _tau(self, t: float) -> float:
        return min(max((t - self.t0) / self.duration, 0.0), 1.0)

    def position(self, t: float) -> Array:
        """(3,) sole position [m] at time ``t`` [s] (held at the ends outside the swing)."""
        tau = self._tau(t)
        s, _ = _blend(tau)
        b, _ = _bump(tau)
        p = self.start + s * (self.end - self.start)
        p[2] += self.height * b
        return p

    def velocity(self, t: float) -> Array:
        """(3,) sole velocity [m/s] at time ``t`` [s]."""
        tau = self._tau(t)
        if tau <= 0.0 or tau >= 1.0:
            return np.zeros(3)
        _, ds = _blend(tau)
        _, db = _bump(tau)
        v = ds * (self.end - self.start)
        v[2] += self.height * db
        return v / self.duration

    def yaw(self, t: float) -> float:
        """Sole yaw [rad] at time ``t`` [s]."""
        s, _ = _blend(self._tau(t))
        return self.start_yaw + s * wrap_angle(self.end_yaw - self.start_yaw)

    def yaw_rate(self, t: float) -> float:
        """Sole yaw rate [rad/s] at time ``t`` [s]."""
        tau = self._tau(t)
        if tau <= 0.0 or tau >= 1.0:
            return 0.0
        _, ds = _blend(tau)
        return ds * wrap_angle(self.end_yaw - self.start_yaw) / self.duration
