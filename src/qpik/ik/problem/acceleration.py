"""Smooth commands: an acceleration limit with braking near the joint limits, and a
low-acceleration task (issue 14; ``docs/acceleration.md``).

:class:`AccelerationLimit` bounds each velocity from the previous command,
``v_prev - a dt <= v <= v_prev + a dt`` (a :class:`~qpik.ik.problem.limits.CommandBoundLimit`),
and, toward a joint's position limit, by the braking speed
(:func:`braking_speed`) from which the joint can still stop before it. The controller's
assembly intersects both with the position and velocity box each tick; where they cannot
all hold, the acceleration bound gives way first, then the braking bound, never the
position or velocity limit (``docs/acceleration.md``, "When bounds conflict").

:class:`AccelerationTask` is the soft companion: it penalizes ``v - v_prev``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import mink
import mujoco
import numpy as np
import numpy.typing as npt
from mink.limits.limit import Constraint

from ..._errors import InvalidInput, InvalidLimit, did_you_mean

__all__ = ["AccelerationLimit", "AccelerationTask", "braking_speed"]

_HINGE_SLIDE = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


def braking_speed(
    distance: np.ndarray, acceleration: np.ndarray, dt: float, gain: np.ndarray | float = 1.0
) -> np.ndarray:
    """Largest speed [rad/s or m/s] toward a limit ``distance`` away from which the joint
    can still stop before it, decelerating at ``acceleration`` per tick of ``dt``.

    The continuous-time bound is ``sqrt(2 a d)``. In discrete time the joint first moves
    a whole tick at the commanded speed and then slows down by ``a dt`` per tick; its
    stopping distance is at most ``(v + a dt / 2)^2 / (2 a)``, so the bound is
    ``sqrt(2 a d) - a dt / 2``. A position limit with ``gain`` g < 1 closes only the
    fraction g of the remaining distance per tick, so the last ticks of a stop need a
    margin ``(1 - g) / g * a dt^2`` from the limit. A speed the next tick can cancel
    outright is safe too: ``min(a dt, g d / dt)`` (then stopping is one tick away and the
    position limit holds), which matters when ``a dt^2`` is large against ``d``. With the
    larger of the two the next tick can always slow down by ``a dt`` (or stop) within the
    position, braking and acceleration bounds together (``docs/acceleration.md``).

    Args:
        distance: Distance to the limit (..., ) [rad or m] (negative: beyond it).
        acceleration: Deceleration available (...,) [rad/s^2 or m/s^2] (inf: no bound).
        dt: Control period [s].
        gain: Gain of the position limit in (0, 1] (mink's ``ConfigurationLimit.gain``).

    Returns:
        The bound (...,) >= 0 (inf where ``acceleration`` is inf).
    """
    a = np.asarray(acceleration, dtype=float)
    d = np.asarray(distance, dtype=float)
    g = np.asarray(gain, dtype=float)
    finite = np.isfinite(a)
    a_f = np.where(finite, a, 0.0)
    margin = np.maximum(1.0 - g, 0.0) / g * a_f * dt * dt
    speed = np.sqrt(2.0 * a_f * np.maximum(d - margin, 0.0)) - 0.5 * a_f * dt
    one_tick = np.minimum(a_f * dt, g * np.maximum(d, 0.0) / dt)
    return np.where(finite, np.maximum(speed, one_tick), np.inf)


def _per_dof(
    model: mujoco.MjModel, value: Any, what: str, *, partial_ok: bool
) -> tuple[np.ndarray, dict[str, float]]:
    """``value`` (a scalar, an (nv,) array or a joint name -> value mapping) as a per-dof
    array (nv,) (inf where not given) and the per-joint mapping. Every value must be
    positive and finite; joint names must be hinge or slide joints of ``model``."""
    nv = model.nv
    out = np.full(nv, np.inf)
    joints: dict[str, float] = {}
    names = {}
    for j in range(model.njnt):
        if int(model.jnt_type[j]) in _HINGE_SLIDE:
            names[model.joint(j).name] = j

    def check(label: str, x: Any) -> float:
        if isinstance(x, (bool, np.bool_)) or not isinstance(
            x, (int, float, np.integer, np.floating)
        ):
            raise InvalidLimit(f"{what}: {label} must be a number, got {x!r}")
        f = float(x)
        if not (math.isfinite(f) and f > 0.0):
            raise InvalidLimit(f"{what}: {label} must be positive and finite [rad/s^2], got {f}")
        return f

    if isinstance(value, Mapping):
        for name, x in value.items():
            if name not in names:
                raise InvalidLimit(
                    f"{what}: no hinge or slide joint {name!r} in the model"
                    f"{did_you_mean(str(name), list(names))} (joints: {', '.join(names)})"
                )
            j = names[name]
            out[int(model.jnt_dofadr[j])] = joints[name] = check(f"joint {name!r}", x)
        if not partial_ok and not joints:
            raise InvalidLimit(f"{what}: the mapping names no joint")
        return out, joints
    arr = np.asarray(value)
    if arr.ndim == 0:
        f = check("max_acceleration", value if arr.dtype.kind == "O" else arr.item())
        out[:] = f
    else:
        if arr.dtype.kind not in "iuf":
            raise InvalidLimit(f"{what}: max_acceleration must be numeric, got {value!r}")
        if arr.shape != (nv,):
            raise InvalidLimit(
                f"{what}: max_acceleration has shape {arr.shape}, expected (nv={nv},) or a "
                "scalar or a joint name -> value mapping"
            )
        for d in range(nv):
            out[d] = check(f"max_acceleration[{d}]", arr[d].item())
    for name, j in names.items():
        joints[name] = float(out[int(model.jnt_dofadr[j])])
    return out, joints


class AccelerationLimit(mink.Limit):
    """Acceleration limit with braking near the position limits.

    Each tick the command ``v`` [rad/s or m/s] is bounded by
    ``v_prev - a dt <= v <= v_prev + a dt`` (``v_prev``: the previous command; after
    ``Controller.sync(q, v=...)`` the measured velocity; zero after a hold or ``reset``)
    and, toward a position limit at distance ``d``, by ``|v| <= braking_speed(d, a, dt)``
    (about ``sqrt(2 a d)``: the joint can always stop before its limit). Away from the
    limit the braking bound does not apply.

    Args:
        model: A ``mujoco.MjModel``, or a ``qpik.Robot`` (whose metadata
            ``[acceleration_limits]`` supplies the default).
        max_acceleration: [rad/s^2] (hinge) or [m/s^2] (slide): a scalar for every dof,
            an (nv,) array, or a joint name -> value mapping (joints left out, and free
            and ball joints, are not bounded). None: the robot's metadata.

    Raises:
        InvalidLimit: A value that is not positive and finite, a joint the model lacks,
            a wrongly shaped array, or None without metadata limits.
    """

    def __init__(self, model: Any, max_acceleration: Any = None) -> None:
        mj_model = getattr(model, "model", model)
        if not isinstance(mj_model, mujoco.MjModel):
            raise TypeError(
                f"model must be a mujoco.MjModel or a qpik.Robot, got {type(model).__name__}"
            )
        what = "AccelerationLimit"
        if max_acceleration is None:
            meta = getattr(getattr(model, "metadata", None), "acceleration_limits", None)
            if not meta:
                raise InvalidLimit(
                    f"{what}: give max_acceleration [rad/s^2] (a scalar, an (nv,) array or "
                    "a joint name -> value mapping); the model has no acceleration limits in "
                    "its robot metadata"
                )
            max_acceleration = dict(meta)
        self.model = mj_model
        per_dof, joints = _per_dof(mj_model, max_acceleration, what, partial_ok=False)
        per_dof.setflags(write=False)
        self.max_acceleration = per_dof
        """Acceleration bound per dof (nv,) [rad/s^2 or m/s^2]; inf where not bounded."""
        self.joints = joints
        """Joint name -> its bound [rad/s^2 or m/s^2]."""
        self._position = mink.ConfigurationLimit(mj_model)

    # The QP assembly reads these two (the previous command and the braking bound).

    def command_bounds(self, v_prev: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The acceleration box ``(v_prev - a dt, v_prev + a dt)`` (nv,) [rad/s or m/s]."""
        step = self.max_acceleration * dt
        return v_prev - step, v_prev + step

    @property
    def braking_acceleration(self) -> np.ndarray:
        """Deceleration per dof (nv,) the braking bound uses [rad/s^2 or m/s^2]."""
        return self.max_acceleration

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        """The braking bound alone, as mink rows ``G dq <= h`` (displacement units), for
        use with ``mink.solve_ik`` (which knows no previous command). qpik's controller
        does not call this: it puts both bounds on the velocity box."""
        lim = self._position
        idx = np.asarray(lim.indices, dtype=np.intp)
        if not len(idx):
            return Constraint()
        m = self.model
        qadr = np.array(
            [m.jnt_qposadr[m.dof_jntid[d]] + d - m.jnt_dofadr[m.dof_jntid[d]] for d in idx]
        )
        q = configuration.q[qadr]
        a = self.max_acceleration[idx]
        up = braking_speed(lim.upper[qadr] - q, a, dt, lim.gain)
        down = braking_speed(q - lim.lower[qadr], a, dt, lim.gain)
        keep = np.isfinite(a)
        n = int(keep.sum())
        G = np.zeros((2 * n, m.nv))
        G[np.arange(n), idx[keep]] = 1.0
        G[n + np.arange(n), idx[keep]] = -1.0
        h = np.concatenate([up[keep], down[keep]]) * dt
        return Constraint(G=G, h=h)


class AccelerationTask(mink.Task):
    """Penalize the change of command: ``1/2 |cost * (v - v_prev)|^2`` per tick (velocity
    units; ``v_prev`` as for :class:`AccelerationLimit`), the soft companion of the limit.

    Equivalent to mink's objective ``1/2 |cost * (dq - v_prev dt)|^2 / dt^2`` on the
    displacement ``dq = v dt``. With ``mink.solve_ik`` (no previous command) it acts as
    a :class:`~qpik.DampingTask`.

    Args:
        cost: [cost] / [rad/s] (or / [m/s]): a scalar for every dof, or (nv,), finite and
            >= 0. The size is checked against the model when the controller is built.
    """

    def __init__(self, cost: npt.ArrayLike) -> None:
        super().__init__(cost=_check_task_cost(cost), gain=0.0, lm_damping=0.0)

    def set_cost(self, cost: npt.ArrayLike) -> None:
        """Set the cost: a scalar or (nv,), finite and >= 0 (the size is checked against
        the model at the next tick)."""
        self.cost = _check_task_cost(cost)

    def costs_for(self, nv: int) -> np.ndarray:
        """The cost per dof (nv,) (a scalar cost broadcast).

        Raises:
            InvalidInput: The cost has another length than 1 or ``nv``.
        """
        c = np.asarray(self.cost, dtype=float)
        if c.shape[0] == 1:
            return np.full(nv, float(c[0]))
        if c.shape[0] != nv:
            raise InvalidInput(
                f"AccelerationTask: cost has shape {c.shape}, expected (nv={nv},) or a scalar"
            )
        return c

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Zero (nv,): without a previous command, the target displacement is none."""
        return np.zeros(configuration.model.nv)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """The identity (nv, nv)."""
        return np.eye(configuration.model.nv)

    def compute_qp_objective(self, configuration: mink.Configuration) -> mink.Objective:
        """mink's objective with ``v_prev = 0``: ``H = diag(cost^2)``, ``c = 0``."""
        nv = configuration.model.nv
        c = self.costs_for(nv)
        return mink.Objective(np.diag(c * c), np.zeros(nv))


def _check_task_cost(cost: Any) -> np.ndarray:
    if isinstance(cost, (str, bytes, bool)):
        raise InvalidInput(f"AccelerationTask: cost must be numeric, got {cost!r}")
    try:
        arr = np.atleast_1d(np.array(cost, dtype=float))
    except (TypeError, ValueError):
        raise InvalidInput(f"AccelerationTask: cost must be numeric, got {cost!r}") from None
    if arr.ndim != 1 or arr.shape[0] == 0:
        raise InvalidInput(f"AccelerationTask: cost has shape {arr.shape}, expected () or (nv,)")
    bad = np.flatnonzero(~np.isfinite(arr) | (arr < 0))
    if bad.size:
        i = int(bad[0])
        raise InvalidInput(f"AccelerationTask: cost[{i}] = {arr[i]} must be finite and >= 0")
    return arr
