"""The joint-space PD that drives motor (force or torque) actuators from the plant.

For each motor-driven joint ``i`` the plant applies, every physics step,

    tau_i = kp_i (q_cmd_i - q_i) + kd_i (v_cmd_i - qdot_i) + tau_ff_i

and writes ``ctrl = tau_i / (gain * gear)`` clipped to the actuator's ``ctrlrange``.
``tau_ff`` is the gravity compensation (:mod:`qpik.experiment.sim.gravity`).

Default gains come from the model: ``M_ii``, the diagonal of the joint-space inertia
matrix (``mj_fullM``, armature included) at the start configuration, is the inertia the
joint moves when the others hold, and a second-order closed loop of bandwidth ``w`` and
damping ratio ``zeta`` on it has

    kp_i = M_ii w^2,      kd_i = 2 zeta sqrt(kp_i M_ii)   (= 2 zeta M_ii w).

A spec's ``kp`` alone sets ``kd`` by the same formula (critical damping by default).

A joint between a floating base and a support (a stance leg's ankle, knee, hip) moves
the *rest* of the robot about its axis when the foot stands, not the light links beyond
it that ``M_ii`` counts: its inertia is then the larger of ``M_ii`` and that of every body
outside its subtree about its axis (``supported_inertia``). Its ``kp`` is capped so that
the links beyond it stay stable under MuJoCo's explicit position feedback:
``kp <= M_ii (STABILITY / h)^2`` with ``h`` the time step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ..._errors import InvalidInput, shorten, shown
from .actuators import JointActuator

DEFAULT_BANDWIDTH = 30.0
"""[rad/s] Closed-loop bandwidth of the default PD gains (about 4.8 Hz)."""
DEFAULT_DAMPING_RATIO = 1.0
"""Damping ratio of the default PD gains (critically damped)."""
STABILITY = 0.5
"""``h sqrt(kp / M_ii)`` at most this for a default gain (``h``: the time step)."""

Gain = float | Mapping[str, float] | None
"""A gain as a spec gives it: one number for every joint, a table joint -> number (the
others keep the default), or None (every joint the default)."""


@dataclass(frozen=True)
class PdGains:
    """The PD gains of the motor-driven joints.

    Attributes:
        joints: Joint names, in actuator order.
        kp: Stiffness [N m/rad or N/m], (n,).
        kd: Damping [N m s/rad or N s/m], (n,).
        inertia: ``M_ii`` at the start configuration [kg m^2 or kg], (n,).
        bandwidth: ``w`` of the defaults [rad/s].
        damping_ratio: ``zeta`` of the defaults.
        from_spec: Joint names whose kp or kd the spec set.
    """

    joints: tuple[str, ...]
    kp: np.ndarray
    kd: np.ndarray
    inertia: np.ndarray
    bandwidth: float
    damping_ratio: float
    from_spec: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        """The gains for the run's metrics."""
        return {
            "bandwidth": self.bandwidth,
            "damping_ratio": self.damping_ratio,
            "rule": (
                "kp = I w^2 (at most M_ii (0.5 / timestep)^2), kd = 2 zeta sqrt(kp I); "
                "I = M_ii (mj_fullM at the start), or the rest of the robot's inertia about "
                "the joint for a joint with a support beyond it"
            ),
            "from_spec": list(self.from_spec),
            "unit": {"kp": "N m/rad or N/m", "kd": "N m s/rad or N s/m", "inertia": "kg m^2"},
            "joints": {
                j: {"kp": float(p), "kd": float(d), "inertia": float(m)}
                for j, p, d, m in zip(self.joints, self.kp, self.kd, self.inertia, strict=True)
            },
        }


def joint_inertia(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Diagonal of the joint-space inertia matrix at ``data``'s configuration, (nv,)."""
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return np.array(np.diag(M), dtype=float)


def _subtree(model: mujoco.MjModel, root: int) -> np.ndarray:
    """Mask of the bodies in the subtree of body ``root``."""
    inside = np.zeros(model.nbody, dtype=bool)
    for b in range(model.nbody):
        k = b
        while k > 0 and k != root:
            k = int(model.body_parentid[k])
        inside[b] = k == root
    return inside


def supported_inertia(
    model: mujoco.MjModel, data: mujoco.MjData, joint: int, supports: set[int]
) -> float | None:
    """[kg m^2] The inertia about ``joint``'s axis of every body outside its subtree, when
    a body of ``supports`` is inside it (the joint then carries the rest of the robot);
    None when no support is beyond the joint. ``data`` has kinematics at the start."""
    inside = _subtree(model, int(model.jnt_bodyid[joint]))
    if not any(inside[b] for b in supports):
        return None
    n = data.xaxis[joint]
    anchor = data.xanchor[joint]
    total = 0.0
    for b in np.flatnonzero(~inside):
        if b == 0:
            continue
        R = data.ximat[b].reshape(3, 3)
        local = R.T @ n
        r = data.xipos[b] - anchor
        total += float(local @ (model.body_inertia[b] * local))
        total += float(model.body_mass[b] * (r @ r - (r @ n) ** 2))
    return total


def _per_joint(value: Gain, joints: Sequence[str], key: str) -> tuple[np.ndarray, set[str]]:
    """``value`` spread over ``joints`` (NaN: the default), and the joints it set."""
    out = np.full(len(joints), np.nan)
    if value is None:
        return out, set()
    bad = f"{key}: a gain must be a number in [0, {MAX_GAIN:g}]"
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(joints), key=repr)
        if unknown:
            raise InvalidInput(
                f"{key}: no motor-driven joint named {shorten(', '.join(map(repr, unknown)), 120)} "
                f"(motor-driven joints: {shorten(', '.join(joints) or 'none', 120)})"
            )
        given = dict(value)
        seen = set(given)
    elif isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        given = dict.fromkeys(joints, value)
        seen = set(joints)
    else:
        raise InvalidInput(f"{bad} or a table joint -> number, got {shown(value)}")
    for i, j in enumerate(joints):
        if j in given:
            v = given[j]
            if not number_in(v, 0.0, MAX_GAIN):
                raise InvalidInput(f"{bad}, got {shown(v)} for {j!r}")
            out[i] = float(v)
    return out, seen


MAX_GAIN = 1e9
"""Largest PD gain [N m/rad, N m s/rad, or per metre] (``physics.kp``'s range in a spec):
beyond it ``kp * error + kd * velocity`` may overflow to infinity or NaN."""


def number_in(x: Any, lo: float, hi: float, *, lo_open: bool = False) -> bool:
    """``x`` is a real number (not a bool), finite, in [lo, hi] (or (lo, hi])."""
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        return False
    try:
        v = float(x)
    except OverflowError:  # an int beyond the floats
        return False
    return math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi


def check_default_gains(bandwidth: Any, damping_ratio: Any) -> None:
    """Raise InvalidInput unless ``bandwidth`` [rad/s] is a number in (0, 1e4] and
    ``damping_ratio`` one in [0, 100] (the spec's ranges)."""
    if not number_in(bandwidth, 0.0, 1e4, lo_open=True):
        raise InvalidInput(
            f"physics.bandwidth: expected a number in (0, 1e4] [rad/s], got {shown(bandwidth)}"
        )
    if not number_in(damping_ratio, 0.0, 100.0):
        raise InvalidInput(
            f"physics.damping_ratio: expected a number in [0, 100], got {shown(damping_ratio)}"
        )


def pd_gains(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    motors: Sequence[JointActuator],
    *,
    kp: Gain = None,
    kd: Gain = None,
    bandwidth: float = DEFAULT_BANDWIDTH,
    damping_ratio: float = DEFAULT_DAMPING_RATIO,
    supports: set[int] | frozenset[int] = frozenset(),
) -> PdGains:
    """The PD gains of ``motors`` (see the module's docstring for the defaults).

    Args:
        model: The simulated model.
        data: Its data at the start configuration (a forward pass is run on it).
        motors: The motor actuators.
        kp: Stiffness from the spec [N m/rad or N/m] (see :data:`Gain`).
        kd: Damping from the spec [N m s/rad or N s/m].
        bandwidth: ``w`` of the defaults [rad/s], > 0.
        damping_ratio: ``zeta`` of the defaults, >= 0.
        supports: Bodies of the supports of a floating base (the feet): the joints with
            one beyond them get the supported inertia (module docstring).

    Raises:
        InvalidInput: A gain table names a joint no motor drives, a gain is negative or
            not finite, or ``bandwidth`` / ``damping_ratio`` are out of range.
    """
    check_default_gains(bandwidth, damping_ratio)
    joints = tuple(m.joint for m in motors)
    diag = joint_inertia(model, data)
    own = np.array([diag[m.dofadr] for m in motors], dtype=float)
    inertia = own.copy()
    floating = bool(np.any(model.jnt_type == int(mujoco.mjtJoint.mjJNT_FREE)))
    if floating and supports:
        for i, m in enumerate(motors):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, m.joint)
            rest = supported_inertia(model, data, jid, set(supports))
            if rest is not None:
                inertia[i] = max(own[i], rest + float(model.dof_armature[m.dofadr]))
    p, p_set = _per_joint(kp, joints, "physics.kp")
    d, d_set = _per_joint(kd, joints, "physics.kd")
    cap = own * (STABILITY / model.opt.timestep) ** 2
    p = np.where(np.isnan(p), np.minimum(inertia * bandwidth**2, cap), p)
    d = np.where(np.isnan(d), 2.0 * damping_ratio * np.sqrt(p * inertia), d)
    return PdGains(
        joints=joints,
        kp=p,
        kd=d,
        inertia=inertia,
        bandwidth=float(bandwidth),
        damping_ratio=float(damping_ratio),
        from_spec=tuple(j for j in joints if j in p_set | d_set),
    )
