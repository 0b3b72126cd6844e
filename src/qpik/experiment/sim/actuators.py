"""What each actuator of a simulated model is, read from the model itself.

MuJoCo writes every actuator as ``force = gain * act_or_ctrl + bias`` with
``gain = gainprm[0]`` (``gaintype`` fixed) and ``bias = biasprm[0] + biasprm[1] q +
biasprm[2] qdot`` (``biastype`` affine), then multiplies by the transmission's ``gear``.
From these the plant knows how to drive a joint:

- **position servo**: affine bias with ``biasprm[1] = -gainprm[0] = -kp`` (and
  ``biasprm[2] = -kv``): ``ctrl`` is a joint position;
- **velocity servo**: affine bias with ``biasprm[1] = 0`` and ``biasprm[2] = -gainprm[0]``:
  ``ctrl`` is a joint velocity;
- **motor**: no bias: ``ctrl`` is a force or torque (``gain * gear`` per unit).

Only actuators with a joint transmission on a hinge or slide joint, fixed gain and no
dynamics or a first-order filter (``dyntype`` none, filter, filterexact) can be driven;
any other (tendon, site, body or slider-crank transmission, muscle, integrator or user
dynamics, a bias that is neither a servo nor zero: "mixed") is reported by
:func:`classify_actuators` with its name and why.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import mujoco
import numpy as np

from ..._errors import ModelError

_REL = 1e-9
"""Relative tolerance when comparing a bias parameter to a gain."""


class ActuatorKind(enum.Enum):
    """How the plant drives an actuator's joint."""

    POSITION = "position"
    VELOCITY = "velocity"
    MOTOR = "motor"


@dataclass(frozen=True)
class JointActuator:
    """One drivable actuator of a simulated model.

    Attributes:
        actuator: Actuator id in the model.
        name: Actuator name (or ``"actuator <id>"``).
        joint: Name of the joint it drives.
        kind: Position servo, velocity servo or motor.
        qadr: Index of the joint in ``qpos``.
        dofadr: Index of the joint in ``qvel``.
        gain: ``gainprm[0]``: kp of a position servo, kv of a velocity servo, force per
            unit ``ctrl`` of a motor.
        damping: kv of a position servo (``-biasprm[2]``), else 0.
        gear: The transmission's gear (joint force per actuator force).
        ctrlrange: ``(low, high)`` of ``ctrl`` when the actuator is ctrl-limited, else None.
    """

    actuator: int
    name: str
    joint: str
    kind: ActuatorKind
    qadr: int
    dofadr: int
    gain: float
    damping: float
    gear: float
    ctrlrange: tuple[float, float] | None


class UnsupportedActuators(ModelError):
    """Actuators the physics plant cannot drive (each named with the reason)."""


_FILTERS = {
    int(mujoco.mjtDyn.mjDYN_NONE),
    int(mujoco.mjtDyn.mjDYN_FILTER),
    int(mujoco.mjtDyn.mjDYN_FILTEREXACT),
}


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= _REL * max(1.0, abs(a), abs(b))


def _reason(model: mujoco.MjModel, a: int) -> tuple[str, ActuatorKind | None]:
    """Why actuator ``a`` cannot be driven ("" if it can), and its kind."""
    trn = int(model.actuator_trntype[a])
    if trn != int(mujoco.mjtTrn.mjTRN_JOINT):
        what = {
            int(mujoco.mjtTrn.mjTRN_TENDON): "tendon",
            int(mujoco.mjtTrn.mjTRN_SITE): "site",
            int(mujoco.mjtTrn.mjTRN_BODY): "body",
            int(mujoco.mjtTrn.mjTRN_SLIDERCRANK): "slider-crank",
            int(mujoco.mjtTrn.mjTRN_JOINTINPARENT): "joint-in-parent",
        }.get(trn, f"type {trn}")
        return f"{what} transmission", None
    j = int(model.actuator_trnid[a, 0])
    if int(model.jnt_type[j]) not in (
        int(mujoco.mjtJoint.mjJNT_HINGE),
        int(mujoco.mjtJoint.mjJNT_SLIDE),
    ):
        return "drives a free or ball joint", None
    if int(model.actuator_dyntype[a]) not in _FILTERS:
        dyn = mujoco.mjtDyn(int(model.actuator_dyntype[a])).name.removeprefix("mjDYN_").lower()
        return f"{dyn} dynamics", None
    if int(model.actuator_gaintype[a]) != int(mujoco.mjtGain.mjGAIN_FIXED):
        gain = mujoco.mjtGain(int(model.actuator_gaintype[a])).name.removeprefix("mjGAIN_")
        return f"{gain.lower()} gain", None
    g = float(model.actuator_gainprm[a, 0])
    if g <= 0.0:
        return f"gain {g:g} (not positive)", None
    bias = int(model.actuator_biastype[a])
    b0, b1, b2 = (float(x) for x in model.actuator_biasprm[a, :3])
    if bias == int(mujoco.mjtBias.mjBIAS_NONE) or (b0 == 0.0 and b1 == 0.0 and b2 == 0.0):
        if int(model.actuator_dyntype[a]) != int(mujoco.mjtDyn.mjDYN_NONE):
            return "a motor behind a filter (its torque would lag)", None
        return "", ActuatorKind.MOTOR
    if bias != int(mujoco.mjtBias.mjBIAS_AFFINE):
        return "user bias", None
    if b0 == 0.0 and _close(b1, -g) and b2 <= 0.0:
        return "", ActuatorKind.POSITION
    if b0 == 0.0 and b1 == 0.0 and _close(b2, -g):
        return "", ActuatorKind.VELOCITY
    return (
        f"mixed gain and bias (gain {g:g}, bias {b0:g} + {b1:g} q + {b2:g} qdot): neither "
        "a position servo, a velocity servo nor a motor",
        None,
    )


def classify_actuators(model: mujoco.MjModel) -> list[JointActuator]:
    """Every actuator of ``model``, classified (see the module's docstring).

    Raises:
        UnsupportedActuators: Some actuator cannot be driven, or a joint has more than one
            actuator; the message names each with the reason.
    """
    out: list[JointActuator] = []
    bad: list[str] = []
    by_joint: dict[int, list[str]] = {}
    for a in range(model.nu):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator {a}"
        why, kind = _reason(model, a)
        if kind is None:
            bad.append(f"{name!r} ({why})")
            continue
        j = int(model.actuator_trnid[a, 0])
        jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint {j}"
        by_joint.setdefault(j, []).append(name)
        limited = bool(model.actuator_ctrllimited[a])
        lo, hi = (float(x) for x in model.actuator_ctrlrange[a])
        out.append(
            JointActuator(
                actuator=a,
                name=name,
                joint=jname,
                kind=kind,
                qadr=int(model.jnt_qposadr[j]),
                dofadr=int(model.jnt_dofadr[j]),
                gain=float(model.actuator_gainprm[a, 0]),
                damping=(
                    -float(model.actuator_biasprm[a, 2]) if kind is ActuatorKind.POSITION else 0.0
                ),
                gear=float(model.actuator_gear[a, 0]),
                ctrlrange=(lo, hi) if limited else None,
            )
        )
    for j, names in by_joint.items():
        if len(names) > 1:
            jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint {j}"
            bad.append(f"{', '.join(repr(n) for n in names)} (several actuators on {jname!r})")
    if bad:
        raise UnsupportedActuators(
            f"the physics plant cannot drive {len(bad)} actuator(s): {'; '.join(bad)}"
        )
    for act in out:
        if act.gear == 0.0:
            raise UnsupportedActuators(f"actuator {act.name!r} has gear 0")
    return out


def kinds_count(actuators: list[JointActuator]) -> dict[str, int]:
    """Number of actuators of each kind (for the run's metrics)."""
    return {k.value: sum(a.kind is k for a in actuators) for k in ActuatorKind}


def ctrl_limits(actuators: list[JointActuator]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper ``ctrl`` bound of each actuator (+-inf when not limited)."""
    lo = np.array([a.ctrlrange[0] if a.ctrlrange else -np.inf for a in actuators], float)
    hi = np.array([a.ctrlrange[1] if a.ctrlrange else np.inf for a in actuators], float)
    return lo, hi
