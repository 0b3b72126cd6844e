"""The geometric Jacobian: of a DH chain (from its axes) and of any MuJoCo frame.

Rows are ``[v; omega]`` (linear velocity of the frame origin over angular velocity, as
MuJoCo's ``mj_jacSite`` stacks ``jacp`` over ``jacr`` and as mink's frame tasks use them).
Column i of a DH chain's Jacobian, for a frame at ``p``:

- revolute joint i: ``[z_i × (p - o_i); z_i]``,
- prismatic joint i: ``[z_i; 0]``,

with ``z_i`` the joint's world axis and ``o_i`` a point on it (see :mod:`._dh`); joints
outboard of the frame have zero columns. In local coordinates both halves are rotated
into the frame: ``J_local = diag(R^T, R^T) J_world`` (the twist of the frame in its own
axes, what MuJoCo and mink call the body frame).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from .._errors import InvalidInput
from ..model.frames import FrameKind, kind_info, resolve_frame
from ._dh import DHTable, as_floats, walk


def _to_local(J: np.ndarray, R: np.ndarray) -> np.ndarray:
    """diag(R^T, R^T) J for (N, 6, n) J and (N, 3, 3) R."""
    Rt = np.swapaxes(R, -1, -2)
    return np.concatenate([Rt @ J[:, :3], Rt @ J[:, 3:]], axis=1)


def dh_jacobian(
    table: DHTable, q: Any, *, frame: int | str = "tool", local: bool = False
) -> np.ndarray:
    """Geometric Jacobian of a DH frame (or the tool).

    Args:
        table: The chain.
        q: (n,) or (N, n) joint values [rad] or [m].
        frame: DH frame number 0..n, or ``"tool"``.
        local: Express it in the frame's own axes instead of the world's.

    Returns:
        (6, n) or (N, 6, n): rows ``[v; omega]`` in [m/s] and [rad/s] per unit joint
        velocity.
    """
    arr = table.check_q(q)
    T, J = pose_and_jacobian(table, np.atleast_2d(arr), frame=table.frame_index(frame))
    if local:
        J = _to_local(J, T[:, :3, :3])
    return J[0] if arr.ndim == 1 else J


def pose_and_jacobian(
    table: DHTable, q: np.ndarray, *, frame: int
) -> tuple[np.ndarray, np.ndarray]:
    """World pose (N, 4, 4) and world Jacobian (N, 6, n) of DH frame ``frame`` (0..n, n+1
    for the tool) for checked (N, n) configurations, in one walk along the chain."""
    N = q.shape[0]
    joints = min(frame, table.n)
    J = np.zeros((N, 6, table.n))
    axes, origins = np.empty((N, joints, 3)), np.empty((N, joints, 3))
    T = np.broadcast_to(table.T_world_base, (N, 4, 4))
    for i, step in enumerate(walk(table, q)):
        if i >= joints:
            break
        axes[:, i], origins[:, i], T = step.axis, step.origin, step.T
    if frame == table.n + 1:
        T = T @ table.T_flange_tool
    p = T[:, None, :3, 3]
    revolute = table.revolute[:joints]
    lin = np.where(revolute[None, :, None], np.cross(axes, p - origins), axes)
    J[:, :3, :joints] = np.swapaxes(lin, 1, 2)
    J[:, 3:, :joints] = np.swapaxes(axes * revolute[None, :, None], 1, 2)
    return np.asarray(T), J


def frame_jacobian(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    frame: str | int,
    *,
    kind: FrameKind | str = FrameKind.SITE,
    local: bool = False,
) -> np.ndarray:
    """Geometric Jacobian (6, nv) of a MuJoCo frame, rows ``[v; omega]``, from
    ``mj_jacSite`` / ``mj_jacBody`` / ``mj_jacGeom`` at ``data``'s current kinematics (call
    ``mj_kinematics`` and ``mj_comPos``, or ``mj_forward``, first).

    Args:
        model: The model.
        data: Its data, kinematics computed.
        frame: Frame name or id.
        kind: ``"site"``, ``"body"`` or ``"geom"``.
        local: Express it in the frame's own axes instead of the world's.

    Raises:
        FrameNotFound: No such frame (the message lists the frames of that kind).
    """
    info = kind_info(kind)
    fid = resolve_frame(model, frame, getattr(kind, "value", kind))
    J = np.zeros((6, model.nv))
    info.jacobian(model, data, J[:3], J[3:], fid)
    if local:
        R = getattr(data, info.xmat)[fid].reshape(1, 3, 3)
        J = _to_local(J[None], R)[0]
    return J


def frame_velocity(J: Any, qdot: Any) -> np.ndarray:
    """Frame twist ``x_dot = J q_dot``.

    Args:
        J: (m, n) or (N, m, n) Jacobian.
        qdot: (n,) or (N, n) joint velocities [rad/s] or [m/s].

    Returns:
        (m,) or (N, m) twist, in the Jacobian's rows and frame ([m/s], [rad/s]).
    """
    Ja, qa = _pair(J, qdot, "qdot", transpose=False)
    return np.einsum("...ij,...j->...i", Ja, qa)


def joint_torques(J: Any, wrench: Any) -> np.ndarray:
    """Joint efforts that balance a wrench at the frame, ``tau = J^T F``.

    Args:
        J: (m, n) or (N, m, n) Jacobian.
        wrench: (m,) or (N, m) wrench ``[force [N]; moment [N m]]`` for ``[v; omega]`` rows,
            in the Jacobian's frame.

    Returns:
        (n,) or (N, n) efforts [N m] (revolute) or [N] (prismatic).
    """
    Ja, Fa = _pair(J, wrench, "wrench", transpose=True)
    return np.einsum("...ij,...i->...j", Ja, Fa)


def _pair(J: Any, x: Any, what: str, *, transpose: bool) -> tuple[np.ndarray, np.ndarray]:
    Ja, xa = as_floats(J, "J"), as_floats(x, what)
    if Ja.ndim not in (2, 3):
        raise InvalidInput(f"J has shape {Ja.shape}, expected (m, n) or (N, m, n)")
    size = Ja.shape[-2] if transpose else Ja.shape[-1]
    if xa.shape[-1:] != (size,) or xa.ndim > 2:
        raise InvalidInput(f"{what} has shape {xa.shape}, expected (..., {size}) for J {Ja.shape}")
    if not (np.isfinite(Ja).all() and np.isfinite(xa).all()):
        raise InvalidInput(f"J or {what} is not finite")
    return Ja, xa
