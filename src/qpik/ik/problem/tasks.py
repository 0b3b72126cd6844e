"""qpik's task classes: mink's tasks whose setters validate what they are given.

Each class here is a subclass of the mink task of the same name that keeps mink's math
unchanged (it overrides no ``compute_*`` method), so the controller treats it exactly as
the mink task (same fast path, same result). What it adds is validation where a value is
set, in the style of Drake's setters:

- targets: non-finite entries raise :class:`~qpik.InvalidTarget` naming the offending
  index; a zero quaternion raises; a non-unit quaternion is normalized (with one warning
  per task when its norm is off by more than ``1e-3``, or an exception with
  ``strict=True``); a rotation matrix that is not orthonormal or is a reflection raises
  with its orthonormality error and determinant; a wrongly shaped target raises with the
  expected shape and a hint (``model has a free joint: nq = nv + 1``);
- costs, gain and Levenberg-Marquardt damping: non-finite or negative values, and gains
  outside ``[0, 1]``, raise :class:`~qpik.InvalidInput` naming the parameter;
- frame types: an unknown one raises :class:`~qpik.FrameNotFound` at construction;
- frame tasks default to ``lm_damping = 2.0`` and CoM tasks to 1.5 (mink: 0), the safe
  defaults of the reliability contract (:data:`DEFAULT_LM_DAMPING`,
  :data:`DEFAULT_COM_LM_DAMPING`).

A rejected value leaves the task unchanged (the previous target and costs are kept).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import mink
import mujoco
import numpy as np
import numpy.typing as npt

from ..._errors import InvalidInput, InvalidTarget
from ...model.frames import kind_info
from .. import inputs
from .pose_setters import QUAT_UNIT_TOL, ROTATION_TOL, fast_matrix, fast_pose, fast_position
from .pose_setters import native_set_pose as _native_set_pose

_log = logging.getLogger("qpik")

DEFAULT_LM_DAMPING = 2.0
"""Default Levenberg-Marquardt damping of qpik's frame tasks (mink's is 0). The
damping is ``lm_damping * |weighted error|^2``: negligible while tracking (2e-6 at 1 mm),
strong for a far or unreachable target. There the Gauss-Newton Hessian ``J^T J`` misses
the residual's curvature ``sum_k r_k d2p_k/dq2`` (of the order of ``|r|`` times the
lever arm), so the undamped step overshoots the closest reachable point: on a single
link of length ``L`` toward a target at ``D > 2 L`` the loop factor is ``1 - D / L < -1``
and the command alternates sign every tick, held only by the velocity or acceleration
bounds (a CoM pushed against the support polygon's edge does the same). 0.1 left 12 of
100 random arms 1.5-4 m out of reach alternating, 1.0 none of 300 (0.3-4 m) but one
humanoid draw (a hand target 1 m away, 5 alternating ticks); 2.0 none
(``docs/smoothness.md``, mechanism 4)."""
DEFAULT_COM_LM_DAMPING = 1.5
"""Default Levenberg-Marquardt damping of qpik's CoM task (mink's is 0): the same
mechanism, a CoM target beyond the support polygon (0 alternated on every humanoid draw of
``benchmarks/smoothness/guard_draws.py``, 1.0 on 1 of 100, 1.5 on none). Lower than the
frame tasks' because mink's term ``mu I`` damps every joint, not only the CoM's: with a
CoM cost of 10 a measured CoM error of a few centimetres in physics mode makes it large
enough to slow the balance, and at 2.0 ``humanoid_reach`` falls in physics mode (at 1.5
it does not)."""

_POSE_LABELS = ("qw", "qx", "qy", "qz", "x", "y", "z")


# --------------------------------------------------------------------------- helpers


def _check_frame_name(owner: str, what: str, name: Any) -> None:
    if isinstance(name, bool) or not isinstance(name, (str, int, np.integer)):
        raise TypeError(f"{owner}: {what} must be a str or an int id, got {type(name).__name__}")


def _check_cost(owner: str, name: str, value: Any, sizes: tuple[int, ...]) -> np.ndarray:
    arr = np.atleast_1d(inputs.float_array(f"{owner}: {name}", value, InvalidInput))
    if arr.ndim != 1 or arr.shape[0] not in sizes:
        expected = " or ".join(f"({s},)" for s in sizes)
        raise InvalidInput(f"{owner}: {name} has shape {arr.shape}, expected {expected}")
    i = inputs.first_non_finite(arr)
    if i is not None:
        raise InvalidInput(f"{owner}: {name}[{i}] = {arr[i]} is not finite")
    if np.any(arr < 0.0):
        i = int(np.flatnonzero(arr < 0.0)[0])
        raise InvalidInput(f"{owner}: {name}[{i}] = {arr[i]} must be >= 0")
    return arr


def _check_gain(owner: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{owner}: gain must be a number, got {type(value).__name__}")
    g = float(value)
    if not (math.isfinite(g) and 0.0 <= g <= 1.0):
        raise InvalidInput(f"{owner}: gain must be in [0, 1], got {g}")
    return g


def _check_lm_damping(owner: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{owner}: lm_damping must be a number, got {type(value).__name__}")
    d = float(value)
    if not (math.isfinite(d) and d >= 0.0):
        raise InvalidInput(f"{owner}: lm_damping must be finite and >= 0, got {d}")
    return d


def _rotation_to_wxyz(owner: str, label: str, R: np.ndarray) -> np.ndarray:
    """Quaternion (4,) of an orthonormal, right-handed 3x3 matrix; raise otherwise."""
    i = inputs.first_non_finite(R)
    if i is not None:
        r, c = divmod(i, 3)
        raise InvalidTarget(f"{owner}: {label}[{r}, {c}] = {R[r, c]} is not finite")
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    det = float(np.linalg.det(R))
    if err > ROTATION_TOL or det <= 0.0:
        kind = "a reflection" if det < 0.0 else "not a rotation"
        raise InvalidTarget(
            f"{owner}: {label} is {kind}: orthonormality error max|R^T R - I| = {err:.3g} "
            f"(tolerance {ROTATION_TOL:g}), det = {det:.6g}"
        )
    wxyz = np.empty(4)
    mujoco.mju_mat2Quat(wxyz, np.ascontiguousarray(R).ravel())
    return wxyz


class _Validated:
    """Validated ``gain`` / ``lm_damping`` attributes and the quaternion-normalization
    warning shared by qpik's tasks (mixed in before the mink class)."""

    _gain: float
    _lm_damping: float
    strict: bool
    _warned_norm: bool

    @property
    def gain(self) -> float:
        """Task gain in [0, 1] (validated on assignment)."""
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        self._gain = _check_gain(type(self).__name__, value)

    @property
    def lm_damping(self) -> float:
        """Levenberg-Marquardt damping >= 0 (validated on assignment)."""
        return self._lm_damping

    @lm_damping.setter
    def lm_damping(self, value: float) -> None:
        self._lm_damping = _check_lm_damping(type(self).__name__, value)

    def _init_validation(self, gain: Any, lm_damping: Any, strict: bool) -> None:
        # Checked before mink's constructor, whose own checks raise mink exceptions (and
        # let a NaN damping through).
        owner = type(self).__name__
        _check_gain(owner, gain)
        _check_lm_damping(owner, lm_damping)
        self.strict = bool(strict)
        self._warned_norm = False

    def _unit_quaternion(self, label: str, quat: np.ndarray) -> np.ndarray:
        """``quat`` normalized; raise for a zero one, report a far-from-unit one."""
        owner = type(self).__name__
        norm = float(np.linalg.norm(quat))
        if norm < inputs.QUAT_MIN_NORM:
            raise InvalidTarget(f"{owner}: {label} quaternion norm {norm!r} < 1e-9")
        if abs(norm - 1.0) > QUAT_UNIT_TOL:
            if self.strict:
                raise InvalidTarget(
                    f"{owner}: {label} quaternion has norm {norm:.6g} (strict: must be unit "
                    f"within {QUAT_UNIT_TOL:g})"
                )
            if not self._warned_norm:
                self._warned_norm = True
                _log.warning(
                    "%s: %s quaternion has norm %.6g; normalized (reported once per task)",
                    owner,
                    label,
                    norm,
                )
        return quat / norm


def _parse_pose(owner: str, value: Any) -> np.ndarray:
    """A pose as wxyz_xyz (7,), from a mink.SE3, a (7,) vector or a (4, 4) matrix. The
    quaternion is returned as given (normalized by the caller)."""
    if isinstance(value, mink.SE3):
        arr = np.array(value.wxyz_xyz, dtype=float)
    else:
        arr = inputs.float_array(f"{owner}: target", value, InvalidTarget)
    if arr.shape == (7,):
        i = inputs.first_non_finite(arr)
        if i is not None:
            raise InvalidTarget(
                f"{owner}: target wxyz_xyz[{i}] ({_POSE_LABELS[i]}) = {arr[i]} is not finite"
            )
        return arr
    if arr.shape == (4, 4):
        i = inputs.first_non_finite(arr)
        if i is not None:
            r, c = divmod(i, 4)
            raise InvalidTarget(f"{owner}: target matrix[{r}, {c}] = {arr[r, c]} is not finite")
        if not np.allclose(arr[3], (0.0, 0.0, 0.0, 1.0), rtol=0.0, atol=1e-9):
            raise InvalidTarget(
                f"{owner}: a homogeneous target matrix must end with the row [0, 0, 0, 1], "
                f"got {arr[3].tolist()}"
            )
        wxyz = _rotation_to_wxyz(owner, "target rotation", arr[:3, :3])
        return np.concatenate([wxyz, arr[:3, 3]])
    hint = ""
    if arr.shape == (6,):
        hint = (
            "; a 6-vector is not a pose (a twist?): give wxyz_xyz (7,) or use "
            "mink.SE3.from_rotation_and_translation"
        )
    elif arr.shape == (3,):
        hint = "; to set only the position, use set_target(position=...)"
    raise InvalidTarget(
        f"{owner}: target has shape {arr.shape}, expected a mink.SE3, a (7,) wxyz_xyz "
        f"vector or a (4, 4) homogeneous matrix{hint}"
    )


def _pose_target(
    task: Any,
    current: mink.SE3 | None,
    target: Any,
    position: Any,
    wxyz: Any,
    rotation: Any,
) -> mink.SE3:
    """The validated target pose of a frame task's ``set_target``."""
    owner = type(task).__name__
    parts = position is not None or wxyz is not None or rotation is not None
    if target is not None and parts:
        raise InvalidInput(f"{owner}: give either a target pose or position/wxyz/rotation")
    if wxyz is not None and rotation is not None:
        raise InvalidInput(f"{owner}: give wxyz or rotation, not both")
    if target is None and not parts:
        raise InvalidInput(f"{owner}: set_target needs a target pose")
    if target is not None:
        pose = _parse_pose(owner, target)
    else:
        # Partial update: the parts not given are kept from the current target.
        pose = (
            np.array(current.wxyz_xyz, dtype=float)
            if current is not None
            else np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        )
        if position is not None:
            p = inputs.float_array(f"{owner}: position", position, InvalidTarget)
            if p.shape != (3,):
                raise InvalidTarget(f"{owner}: position has shape {p.shape}, expected (3,)")
            i = inputs.first_non_finite(p)
            if i is not None:
                raise InvalidTarget(f"{owner}: target position[{i}] = {p[i]} is not finite")
            pose[4:] = p
        if wxyz is not None:
            w = inputs.float_array(f"{owner}: wxyz", wxyz, InvalidTarget)
            if w.shape != (4,):
                raise InvalidTarget(f"{owner}: wxyz has shape {w.shape}, expected (4,)")
            i = inputs.first_non_finite(w)
            if i is not None:
                raise InvalidTarget(f"{owner}: target wxyz[{i}] = {w[i]} is not finite")
            pose[:4] = w
        if rotation is not None:
            R = (
                np.array(rotation.as_matrix(), dtype=float)
                if isinstance(rotation, mink.SO3)
                else inputs.float_array(f"{owner}: rotation", rotation, InvalidTarget)
            )
            if R.shape != (3, 3):
                raise InvalidTarget(f"{owner}: rotation has shape {R.shape}, expected (3, 3)")
            pose[:4] = _rotation_to_wxyz(owner, "target rotation", R)
    pose[:4] = task._unit_quaternion("target", pose[:4])
    return mink.SE3(wxyz_xyz=pose)


# ----------------------------------------------------------------------------- tasks


class _PoseCosts:
    """Validated position and orientation cost setters of the pose tasks."""

    def set_position_cost(self, position_cost: npt.ArrayLike) -> None:
        """Set the position cost [1/m]: a scalar or (3,), finite and >= 0."""
        arr = _check_cost(type(self).__name__, "position_cost", position_cost, (1, 3))
        super().set_position_cost(arr)  # type: ignore[misc]

    def set_orientation_cost(self, orientation_cost: npt.ArrayLike) -> None:
        """Set the orientation cost [1/rad]: a scalar or (3,), finite and >= 0."""
        arr = _check_cost(type(self).__name__, "orientation_cost", orientation_cost, (1, 3))
        super().set_orientation_cost(arr)  # type: ignore[misc]


class FrameTask(_PoseCosts, _Validated, mink.FrameTask):
    """``mink.FrameTask`` with validated targets, costs and parameters.

    Args:
        frame_name: Name (or id) of the body, geom or site to regulate.
        frame_type: ``"body"``, ``"geom"`` or ``"site"``.
        position_cost: Cost [1/m], scalar or (3,), finite and >= 0.
        orientation_cost: Cost [1/rad], scalar or (3,), finite and >= 0.
        gain: Task gain in [0, 1].
        lm_damping: Levenberg-Marquardt damping >= 0 (default
            :data:`DEFAULT_LM_DAMPING` = 2.0; mink's is 0).
        strict: Raise on a non-unit target quaternion instead of normalizing it.

    Raises:
        FrameNotFound: Unknown ``frame_type`` (an unknown name raises when the
            controller is built, which knows the model).
        InvalidInput: A cost, the gain or the damping is out of range.
    """

    def __init__(
        self,
        frame_name: str | int,
        frame_type: str,
        position_cost: npt.ArrayLike,
        orientation_cost: npt.ArrayLike,
        gain: float = 1.0,
        lm_damping: float = DEFAULT_LM_DAMPING,
        *,
        strict: bool = False,
    ) -> None:
        _check_frame_name(type(self).__name__, "frame_name", frame_name)
        kind_info(frame_type)  # FrameNotFound for an unknown kind
        self._init_validation(gain, lm_damping, strict)
        super().__init__(frame_name, frame_type, position_cost, orientation_cost, gain, lm_damping)

    def set_target(
        self,
        transform_target_to_world: Any = None,
        *,
        position: npt.ArrayLike | None = None,
        wxyz: npt.ArrayLike | None = None,
        rotation: Any = None,
    ) -> None:
        """Set the target pose of the frame in the world frame.

        Args:
            transform_target_to_world: A ``mink.SE3``, a wxyz_xyz vector (7,) or a
                homogeneous matrix (4, 4).
            position: Instead of a pose: the target position (3,) [m]; the orientation
                is kept from the current target (identity if none).
            wxyz: Instead of a pose: the target orientation as a quaternion (4,).
            rotation: Instead of a pose: the target orientation as a (3, 3) matrix or a
                ``mink.SO3``.

        Raises:
            InvalidTarget: Non-finite entries (the index is named), a zero quaternion,
                a rotation matrix that is not orthonormal or has det < 0, a wrong shape,
                or (``strict``) a non-unit quaternion. The previous target is kept.
        """
        if position is None and wxyz is None and rotation is None:
            if _native_set_pose is not None and _native_set_pose(self, transform_target_to_world):
                return  # a plain mink.SE3, checked and stored natively
            fast = fast_pose(transform_target_to_world)  # a mink.SE3 that needs no more
            if fast is not None:
                self.transform_target_to_world = fast
                return
        pose = _pose_target(
            self,
            self.transform_target_to_world,
            transform_target_to_world,
            position,
            wxyz,
            rotation,
        )
        super().set_target(pose)

    def set_target_matrix(self, T_world_target: npt.ArrayLike) -> None:
        """Set the target pose from a homogeneous matrix (4, 4) (rotation, translation
        [m]), for loops that already hold arrays; checked as :meth:`set_target` checks a
        matrix (finite, last row ``[0, 0, 0, 1]``, an orthonormal rotation with det > 0).

        Raises:
            InvalidTarget: Not a (4, 4) matrix, or what :meth:`set_target` refuses. The
                previous target is kept.
        """
        fast = fast_matrix(T_world_target)
        if fast is not None:
            self.transform_target_to_world = fast
            return
        owner = type(self).__name__
        arr = inputs.float_array(f"{owner}: target matrix", T_world_target, InvalidTarget)
        if arr.shape != (4, 4):
            raise InvalidTarget(
                f"{owner}: set_target_matrix needs a (4, 4) homogeneous matrix, got shape "
                f"{arr.shape}"
            )
        self.set_target(arr)

    def set_target_position(self, position: npt.ArrayLike) -> None:
        """Set the target position (3,) [m], keeping the current target's orientation
        (identity if none), for loops that already hold arrays; checked as
        ``set_target(position=...)`` (finite, shape (3,)).

        Raises:
            InvalidTarget: Not finite or not of shape (3,). The previous target is kept.
        """
        fast = fast_position(self.transform_target_to_world, position)
        if fast is not None:
            self.transform_target_to_world = fast
            return
        self.set_target(position=position)


class RelativeFrameTask(_PoseCosts, _Validated, mink.RelativeFrameTask):
    """``mink.RelativeFrameTask`` with validated targets, costs and parameters.

    Args:
        frame_name: Name (or id) of the regulated frame.
        frame_type: ``"body"``, ``"geom"`` or ``"site"``.
        root_name: Name (or id) of the frame the target is expressed in.
        root_type: ``"body"``, ``"geom"`` or ``"site"``.
        position_cost: Cost [1/m], scalar or (3,), finite and >= 0.
        orientation_cost: Cost [1/rad], scalar or (3,), finite and >= 0.
        gain: Task gain in [0, 1].
        lm_damping: Levenberg-Marquardt damping >= 0 (default 2.0; mink's is 0).
        strict: Raise on a non-unit target quaternion instead of normalizing it.
    """

    def __init__(
        self,
        frame_name: str | int,
        frame_type: str,
        root_name: str | int,
        root_type: str,
        position_cost: npt.ArrayLike,
        orientation_cost: npt.ArrayLike,
        gain: float = 1.0,
        lm_damping: float = DEFAULT_LM_DAMPING,
        *,
        strict: bool = False,
    ) -> None:
        owner = type(self).__name__
        _check_frame_name(owner, "frame_name", frame_name)
        _check_frame_name(owner, "root_name", root_name)
        kind_info(frame_type)  # FrameNotFound for an unknown kind
        kind_info(root_type)  # FrameNotFound for an unknown kind
        self._init_validation(gain, lm_damping, strict)
        super().__init__(
            frame_name,
            frame_type,
            root_name,
            root_type,
            position_cost,
            orientation_cost,
            gain,
            lm_damping,
        )

    def set_target(
        self,
        transform_target_to_root: Any = None,
        *,
        position: npt.ArrayLike | None = None,
        wxyz: npt.ArrayLike | None = None,
        rotation: Any = None,
    ) -> None:
        """Set the target pose of the frame in the root frame (see
        :meth:`FrameTask.set_target` for the accepted forms and errors)."""
        pose = _pose_target(
            self, self.transform_target_to_root, transform_target_to_root, position, wxyz, rotation
        )
        super().set_target(pose)


class ComTask(_Validated, mink.ComTask):
    """``mink.ComTask`` with a validated target and cost.

    Args:
        cost: Cost [1/m], scalar or (3,), finite and >= 0.
        gain: Task gain in [0, 1].
        lm_damping: Levenberg-Marquardt damping >= 0 (default
            :data:`DEFAULT_COM_LM_DAMPING` = 1.5; mink's is 0: a CoM target beyond the
            support polygon makes the undamped command alternate every tick).
    """

    def __init__(
        self, cost: npt.ArrayLike, gain: float = 1.0, lm_damping: float = DEFAULT_COM_LM_DAMPING
    ) -> None:
        self._init_validation(gain, lm_damping, False)
        super().__init__(cost, gain, lm_damping)

    def set_cost(self, cost: npt.ArrayLike) -> None:
        """Set the cost [1/m]: a scalar or (3,), finite and >= 0."""
        super().set_cost(_check_cost(type(self).__name__, "cost", cost, (1, 3)))

    def set_target(self, target_com: npt.ArrayLike) -> None:
        """Set the target centre of mass (3,) [m] in the world frame.

        Raises:
            InvalidTarget: Wrong shape or non-finite entries; the previous target is kept.
        """
        owner = type(self).__name__
        arr = inputs.float_array(f"{owner}: target", target_com, InvalidTarget)
        if arr.shape != (3,):
            raise InvalidTarget(f"{owner}: target has shape {arr.shape}, expected (3,)")
        i = inputs.first_non_finite(arr)
        if i is not None:
            raise InvalidTarget(f"{owner}: target[{i}] = {arr[i]} is not finite")
        super().set_target(arr)


def _nq_hint(model: mujoco.MjModel) -> str:
    n_free = int(np.sum(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE))
    n_ball = int(np.sum(model.jnt_type == mujoco.mjtJoint.mjJNT_BALL))
    if n_free == 1 and n_ball == 0:
        return "model has a free joint: nq = nv + 1"
    parts = []
    if n_free:
        parts.append(f"{n_free} free joint(s)")
    if n_ball:
        parts.append(f"{n_ball} ball joint(s)")
    return f"model has {' and '.join(parts)}: nq = nv + {model.nq - model.nv}"


class PostureTask(_Validated, mink.PostureTask):
    """``mink.PostureTask`` with a validated target and cost.

    Args:
        model: The MuJoCo model.
        cost: Cost [1/rad] per dof, scalar or (nv,), finite and >= 0.
        gain: Task gain in [0, 1].
        lm_damping: Levenberg-Marquardt damping >= 0.
        strict: Raise on a non-unit quaternion in the target instead of normalizing it.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        cost: npt.ArrayLike,
        gain: float = 1.0,
        lm_damping: float = 0.0,
        *,
        strict: bool = False,
    ) -> None:
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        self._init_validation(gain, lm_damping, strict)
        self._model_ref = model
        free, ball = int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL)
        self._quat_adr = [
            int(a) + (3 if int(t) == free else 0)
            for t, a in zip(model.jnt_type, model.jnt_qposadr, strict=True)
            if int(t) in (free, ball)
        ]
        self._nv = model.nv
        super().__init__(model, cost, gain, lm_damping)

    def set_cost(self, cost: npt.ArrayLike) -> None:
        """Set the cost [1/rad]: a scalar or (nv,), finite and >= 0."""
        super().set_cost(_check_cost(type(self).__name__, "cost", cost, (1, self._nv)))

    def set_target(self, target_q: npt.ArrayLike) -> None:
        """Set the target configuration (nq,). Quaternions of free and ball joints are
        normalized.

        Raises:
            InvalidTarget: Wrong shape (with a hint when the vector has nv entries),
                non-finite entries (the index and joint are named), a zero quaternion or
                (``strict``) a non-unit one. The previous target is kept.
        """
        owner = type(self).__name__
        model = self._model_ref
        arr = inputs.float_array(f"{owner}: target", target_q, InvalidTarget)
        if arr.shape != (model.nq,):
            hint = ""
            if model.nq != model.nv and arr.shape == (model.nv,):
                hint = f" ({_nq_hint(model)}; this looks like a velocity-sized vector)"
            raise InvalidTarget(
                f"{owner}: target has shape {arr.shape}, expected (nq={model.nq},){hint}"
            )
        i = inputs.first_non_finite(arr)
        if i is not None:
            jid = int(np.searchsorted(model.jnt_qposadr, i, side="right") - 1)
            joint = model.joint(jid).name if jid >= 0 else ""
            raise InvalidTarget(f"{owner}: target[{i}] (joint {joint!r}) = {arr[i]} is not finite")
        for a in self._quat_adr:
            arr[a : a + 4] = self._unit_quaternion(f"target[{a}:{a + 4}]", arr[a : a + 4])
        super().set_target(arr)


class DampingTask(_Validated, mink.DampingTask):
    """``mink.DampingTask`` (penalizes joint velocity) with a validated cost.

    Args:
        model: The MuJoCo model.
        cost: Cost per dof, scalar or (nv,), finite and >= 0.
    """

    def __init__(self, model: mujoco.MjModel, cost: npt.ArrayLike) -> None:
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        self._init_validation(0.0, 0.0, False)
        self._nv = model.nv
        super().__init__(model, cost)

    def set_cost(self, cost: npt.ArrayLike) -> None:
        """Set the cost: a scalar or (nv,), finite and >= 0."""
        super().set_cost(_check_cost(type(self).__name__, "cost", cost, (1, self._nv)))
