"""QP assembly: tasks, limits and constraints into preallocated buffers.

Each tick the assembler turns the controller's tasks and limits into one quadratic
program in *velocity* units (``v = dq / dt`` in [rad/s] or [m/s] per dof)::

    minimize    1/2 v^T H v + c^T v
    subject to  lb <= v <= ub,   G v <= h,   A v = b

``H`` and the constraint matrices are exactly mink's (``mink.build_ik``); ``c``, the
bounds and the right-hand sides are mink's divided by ``dt``. The minimizer is therefore
mink's displacement divided by ``dt``, and the gradient is of order one, which suits the
absolute tolerances of iterative backends.

Fast paths exist for the common mink task types (``FrameTask``, ``RelativeFrameTask``,
``ComTask``, ``PostureTask``, ``DampingTask``, matched by exact type) and for box-shaped
limits (``ConfigurationLimit``, ``VelocityLimit``, the angular part of
``FreeJointVelocityLimit``), which become variable bounds. Every other task goes through
its own ``compute_qp_residual`` / ``compute_qp_objective`` and every other limit through
its own ``compute_qp_inequalities``, so any mink task or limit works unchanged.

All per-tick arrays live in one preallocated workspace. Each tick Python copies the
tasks' targets and costs into it and lets MuJoCo write the Jacobians straight into it;
one compiled kernel (:func:`qpik.ik.qp.kernels.assemble`) then computes the frame and CoM
rows, the posture term, ``H``, ``c``, the velocity box and the floating-base rows. Only
tasks and limits without a fast path (and a second frame kind or posture task) are
computed in Python around it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mink
import mujoco
import numpy as np
from mink.lie import _lie_ops_c as _native
from mink.tasks import BaseTask

from ..._errors import InvalidInput, InvalidTarget, ModelMismatch
from ...model.frames import FRAME_KINDS, kind_info, resolve_frame
from . import kernels as _k

_F64 = np.dtype(np.float64)


def _check_cost(task: Any, label: str) -> None:
    cost = np.asarray(getattr(task, "cost", 0.0), dtype=float)
    if not np.all(np.isfinite(cost)) or np.any(cost < 0):
        raise InvalidInput(f"{label}: cost must be finite and >= 0, got {cost}")
    gain = float(getattr(task, "gain", 1.0))
    if not (np.isfinite(gain) and 0.0 <= gain <= 1.0):
        raise InvalidInput(f"{label}: gain must be in [0, 1], got {gain}")
    lm = float(getattr(task, "lm_damping", 0.0))
    if not (np.isfinite(lm) and lm >= 0.0):
        raise InvalidInput(f"{label}: lm_damping must be finite and >= 0, got {lm}")


# --------------------------------------------------------------------------- tasks
#
# Every objective task writes k rows: W = cost * J (k, nv) and the residual
# r = cost * gain * e / dt (k,), so that mink's objective is H = W^T W + mu I and, in
# velocity units, c = r @ W (mink: c = -(cost * (-gain e)) @ W, divided by dt).


class _RowTerm:
    """A task contributing ``k`` rows to ``W`` and ``r``."""

    k: int
    task: Any
    error: np.ndarray
    """Unweighted error (k,) of the last evaluation."""

    def jacobian_error(self) -> tuple[np.ndarray, np.ndarray]:
        """Unweighted (J (k, nv), e (k,)) at the current kinematics."""
        raise NotImplementedError

    def fill(self, W: np.ndarray, r: np.ndarray, scale: float) -> float:
        """Write ``W`` (k, nv) and ``r`` (k,) with ``scale = 1/dt``; return the LM term
        ``lm_damping * |cost * gain * e|^2`` (mink's mu, displacement units)."""
        J, e = self.jacobian_error()
        task = self.task
        cost = task.cost
        np.multiply(J, cost[:, None], out=W)
        np.multiply(e, cost, out=r)
        lm = task.lm_damping
        mu = float(lm * task.gain * task.gain * r.dot(r)) if lm else 0.0
        r *= task.gain * scale
        return mu


class _FrameTerm(_RowTerm):
    """``mink.FrameTask``: computed with mink's own native SE(3) operations (as an exact
    constraint; as an objective it is computed in a :class:`_FrameBatch`)."""

    k = 6

    def __init__(self, task: mink.FrameTask, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.task = task
        fid = resolve_frame(model, task.frame_name, task.frame_type)
        kind = task.frame_type
        self._jacfn = kind_info(kind).jacobian
        self._model, self._data, self._id = model, data, fid
        self._xpos_all = getattr(data, kind_info(kind).xpos)
        self._xmat_all = getattr(data, kind_info(kind).xmat)
        self._ids = np.array([fid], dtype=np.intp)
        self._jac1 = np.zeros((1, 6, model.nv))
        self._jac = self._jac1[0]
        self._jp, self._jr = self._jac[:3], self._jac[3:]
        self._J = np.zeros((6, model.nv))
        self._unit = (np.ones((1, 6)), np.array([[1.0, 0.0]]), np.zeros(6))
        self._error = np.zeros(6)
        self._batch: _FrameBatch | None = None
        self._row = 0

    @property
    def error(self) -> np.ndarray:
        """Unweighted error (6,) [m, rad] of the last evaluation (its row of the batch's
        error array when computed in a batch)."""
        batch = self._batch
        return self._error if batch is None else batch.errors[self._row]

    @error.setter
    def error(self, value: np.ndarray) -> None:
        self._error = value

    def jacobian_error(self) -> tuple[np.ndarray, np.ndarray]:
        """Unweighted (J, e), by the same kernel as the batch (unit cost and gain)."""
        target = self.task.transform_target_to_world
        if target is None:
            raise InvalidTarget(f"FrameTask on {self.task.frame_name!r}: target not set")
        self._jacfn(self._model, self._data, self._jp, self._jr, self._id)
        cost, gain_lm, r = self._unit
        E = np.empty((1, 6))
        _k.frame_rows(
            self._xmat_all,
            self._xpos_all,
            self._ids,
            target.wxyz_xyz[None],
            self._jac1,
            cost,
            gain_lm,
            1.0,
            self._J,
            r,
            E,
        )
        self._error = E[0]
        return self._J, E[0]


class _FrameBatch(_RowTerm):
    """The ``mink.FrameTask`` rows of one frame kind (sites, bodies or geoms): MuJoCo
    writes each frame's world Jacobian, then one compiled kernel computes the errors,
    weighted rows, residuals and LM term of all of them (:func:`qpik.ik.qp.kernels.frame_rows`,
    mink's SE(3) arithmetic). The assembler's first batch is computed inside its tick
    kernel (:meth:`adopt` puts its arrays in the workspace); others by :meth:`fill`.
    Each member's ``error`` is its row of ``errors`` (of the last evaluation)."""

    def __init__(self, terms: list[_FrameTerm], nv: int) -> None:
        nf = len(terms)
        kind = terms[0].task.frame_type
        self.terms = terms
        self.k = 6 * nf
        self.task = None
        self.error = np.zeros(0)
        self._data = terms[0]._data
        self.xmat = getattr(self._data, kind_info(kind).xmat)
        self.xpos = getattr(self._data, kind_info(kind).xpos)
        self.ids = np.array([t._id for t in terms], dtype=np.intp)
        self._seen: list[tuple[float, float] | None] = [None] * nf  # (gain, lm) in gain_lm
        for i, t in enumerate(terms):
            t._batch, t._row = self, i
        self.adopt(
            np.zeros((nf, 7)),
            np.zeros((nf, 6)),
            np.zeros((nf, 2)),
            np.zeros((nf, 6, nv)),
            np.zeros((nf, 6)),
        )

    def adopt(
        self,
        targets: np.ndarray,
        cost: np.ndarray,
        gain_lm: np.ndarray,
        jac: np.ndarray,
        errors: np.ndarray,
    ) -> None:
        """Use these arrays (views of the assembler's workspace) for the inputs."""
        self.targets, self.cost, self.gain_lm, self.jac, self.errors = (
            targets,
            cost,
            gain_lm,
            jac,
            errors,
        )
        self._seen = [None] * len(self.terms)
        self._inputs = [
            (t.task, t._jacfn, t._model, self._data, jac[i, :3], jac[i, 3:], t._id, i)
            for i, t in enumerate(self.terms)
        ]

    def gather(self) -> None:
        """Copy the tasks' targets, costs, gains and LM dampings into the input arrays
        and let MuJoCo write the frames' Jacobians."""
        targets, cost, gain_lm, seen = self.targets, self.cost, self.gain_lm, self._seen
        for task, jacfn, m, d, jp, jr, fid, i in self._inputs:
            target = task.transform_target_to_world
            if target is None:
                raise InvalidTarget(f"FrameTask on {task.frame_name!r}: target not set")
            targets[i] = target.wxyz_xyz
            cost[i] = task.cost
            gl = (task.gain, task.lm_damping)
            if gl != seen[i]:
                gain_lm[i] = seen[i] = gl
            jacfn(m, d, jp, jr, fid)

    def fill(self, W: np.ndarray, r: np.ndarray, scale: float) -> float:
        self.gather()
        E = np.empty_like(self.errors)
        self.errors = E
        return float(
            _k.frame_rows(
                self.xmat,
                self.xpos,
                self.ids,
                self.targets,
                self.jac,
                self.cost,
                self.gain_lm,
                scale,
                W,
                r,
                E,
            )
        )


class _RelativeFrameTerm(_RowTerm):
    """``mink.RelativeFrameTask`` with mink's native SE(3) operations."""

    k = 6

    def __init__(
        self, task: mink.RelativeFrameTask, model: mujoco.MjModel, data: mujoco.MjData
    ) -> None:
        self.task = task
        self._f = self._frame(model, data, task.frame_name, task.frame_type)
        self._r = self._frame(model, data, task.root_name, task.root_type)
        self._model, self._data = model, data
        self._J = np.zeros((6, model.nv))
        self.error = np.zeros(6)

    @staticmethod
    def _frame(model: mujoco.MjModel, data: mujoco.MjData, name: str | int, kind: str) -> tuple:
        fid = resolve_frame(model, name, kind)
        jac = np.zeros((6, model.nv))
        return (
            kind_info(kind).jacobian,
            fid,
            getattr(data, kind_info(kind).xpos)[fid],
            getattr(data, kind_info(kind).xmat)[fid],
            jac,
            jac[:3],
            jac[3:],
        )

    def _local(self, fr: tuple) -> tuple[np.ndarray, np.ndarray]:
        jacfn, fid, xpos, xmat, jac, jp, jr = fr
        jacfn(self._model, self._data, jp, jr, fid)
        jac_local = _native.se3_rotation_adjoint_from_xmat(xmat) @ jac
        return jac_local, _native.xmat_xpos_to_wxyz_xyz(xmat, xpos)

    def jacobian_error(self) -> tuple[np.ndarray, np.ndarray]:
        target = self.task.transform_target_to_root
        if target is None:
            raise InvalidTarget(f"RelativeFrameTask on {self.task.frame_name!r}: target not set")
        jf, pose_f = self._local(self._f)
        jr, pose_r = self._local(self._r)
        frame = _native.se3_inverse_multiply(pose_r, pose_f)
        t = target.wxyz_xyz
        self.error = _native.se3_rminus(frame, t)
        T_ft = _native.se3_inverse_multiply(t, frame)
        A_rf = _native.se3_adjoint(_native.se3_inverse(frame))
        jf -= A_rf @ jr
        np.matmul(_native.se3_jlog(T_ft), jf, out=self._J)
        return self._J, self.error


class _ComTerm(_RowTerm):
    """``mink.ComTask``: the CoM of the subtree of body 1 (MuJoCo's ``mj_jacSubtreeCom``)."""

    k = 3

    def __init__(self, task: mink.ComTask, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if model.nbody < 2:
            raise InvalidInput("ComTask needs a model with at least one body")
        self.task = task
        self._model, self._data = model, data
        self._com = data.subtree_com[1]
        self._J = np.zeros((3, model.nv))
        self.error = np.zeros(3)

    def jacobian_error(self) -> tuple[np.ndarray, np.ndarray]:
        target = self.task.target_com
        if target is None:
            raise InvalidTarget("ComTask: target not set")
        mujoco.mj_jacSubtreeCom(self._model, self._data, self._J, 1)
        self.error = self._com - target
        return self._J, self.error

    def adopt(self, inputs: np.ndarray, error: np.ndarray, W: np.ndarray) -> None:
        """Computed in the tick kernel: ``inputs`` (8,) receives target, cost, gain and LM
        damping, ``W`` (its rows) the Jacobian; the kernel writes ``error``."""
        self._in, self._W = inputs, W
        self._tgt, self._cost, self._gl = inputs[:3], inputs[3:6], inputs[6:8]
        self._seen: tuple[float, float] | None = None
        self.error = error

    def gather(self) -> None:
        """Copy the task's target, cost, gain and LM damping into the kernel's inputs and
        let MuJoCo write the Jacobian into W."""
        task = self.task
        target = task.target_com
        if target is None:
            raise InvalidTarget("ComTask: target not set")
        self._tgt[:] = target
        self._cost[:] = task.cost
        gl = (task.gain, task.lm_damping)
        if gl != self._seen:
            self._gl[:] = self._seen = gl
        mujoco.mj_jacSubtreeCom(self._model, self._data, self._W, 1)

    def fill(self, W: np.ndarray, r: np.ndarray, scale: float) -> float:
        task = self.task
        target = task.target_com
        if target is None:
            raise InvalidTarget("ComTask: target not set")
        # MuJoCo writes the Jacobian straight into W's rows; weighted in place.
        mujoco.mj_jacSubtreeCom(self._model, self._data, W, 1)
        err = self._com - target
        self.error = err
        ss = _k.scale_rows(W, r, err, task.cost, task.gain * scale)
        lm = task.lm_damping
        return lm * ss / (scale * scale) if lm else 0.0


class _PostureTerm(_RowTerm):
    """``mink.PostureTask`` / ``mink.DampingTask``: J = I with the floating-base columns
    zeroed. Its rows of ``W`` are constant; they are rewritten only when the cost changes."""

    def __init__(self, task: mink.PostureTask, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if task.nq != model.nq or task.k != model.nv:
            raise ModelMismatch(
                f"{type(task).__name__} was built for a model with nq={task.nq}, nv={task.k}; "
                f"the controller's model has nq={model.nq}, nv={model.nv}"
            )
        self.task = task
        self.k = model.nv
        self._damping_only = isinstance(task, mink.DampingTask)
        self._model, self._qpos = model, data.qpos
        self._mask = np.ones(model.nv)
        self._has_free = task._v_ids is not None
        simple = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
        self._plain = model.nq == model.nv and all(int(t) in simple for t in model.jnt_type)
        if self._has_free:
            self._mask[np.asarray(task._v_ids)] = 0.0
        self.error = np.zeros(model.nv)
        self._J = np.diag(self._mask)

    def jacobian_error(self) -> tuple[np.ndarray, np.ndarray]:
        self._evaluate()
        return self._J, self.error

    def _evaluate(self, *, masked: bool = True) -> None:
        """The error ``q - q_target`` (nv,) into a fresh ``error`` array (floating-base
        dofs zeroed unless ``masked`` is False: the caller then masks it)."""
        if self._damping_only:
            return
        target = self.task.target_q
        if target is None:
            raise InvalidTarget("PostureTask: target not set")
        if self._plain:
            # Hinge/slide only: mj_differentiatePos is exactly this subtraction.
            e = self._qpos - target
        else:
            e = np.empty(self.k)
            mujoco.mj_differentiatePos(self._model, e, 1.0, target, self._qpos)
            if self._has_free and masked:
                e *= self._mask
        self.error = e


class _PostureDiag:
    """A posture or damping task added onto the Hessian diagonal (H += cost^2, c +=
    cost^2 * gain * e / dt) instead of as nv rows of W: cheaper when nv is large. ``fill``
    writes its diagonal ``d2`` and linear term ``c_add``."""

    def __init__(self, term: _PostureTerm) -> None:
        self.term = term
        self.task = term.task
        nv = term.k
        self._key: tuple = ()
        self.d2 = np.zeros(nv)
        self.c_add = np.zeros(nv)
        self._coef = np.zeros(nv)

    @property
    def error(self) -> np.ndarray:
        return self.term.error

    def adopt(self, d2: np.ndarray, coef: np.ndarray) -> None:
        """Use these arrays (views of the assembler's workspace) for ``cost^2`` and
        ``cost^2 gain / dt``: the tick kernel then computes this task."""
        self.d2, self._coef = d2, coef
        self._key = ()
        self._target_ok: np.ndarray | None = None

    def _refresh(self, scale: float) -> None:
        task = self.task
        cost = task.cost
        key = (cost.tobytes(), task.gain, scale)
        if key != self._key:
            # Cost, gain and period rarely change: cache the per-dof factors.
            self._key = key
            np.multiply(cost * cost, self.term._mask, out=self.d2)
            np.multiply(self.d2, task.gain * scale, out=self._coef)

    def prepare(self, scale: float, error: np.ndarray) -> tuple[np.ndarray, float]:
        """For the tick kernel: refresh the factors, and return the target and the LM
        factor ``lm gain^2``. Off hinge-and-slide models the error is computed here
        (``mj_differentiatePos``, into ``error``; the kernel masks it)."""
        self._refresh(scale)
        term, task = self.term, self.task
        target = task.target_q
        if target is None:
            raise InvalidTarget("PostureTask: target not set")
        if target is not self._target_ok:
            fl = target.flags
            if target.dtype is _F64 and fl.c_contiguous and fl.writeable:
                self._target_ok = target  # checked once per target array
            else:  # the kernel is compiled for writable C-contiguous float64 arrays
                target = np.array(target, dtype=np.float64)
        if not term._plain:
            mujoco.mj_differentiatePos(term._model, error, 1.0, target, term._qpos)
        return target, float(task.lm_damping * task.gain * task.gain)

    def fill(self, scale: float) -> float:
        self._refresh(scale)
        term, task = self.term, self.task
        if term._damping_only:
            return 0.0
        if term._plain:
            target = task.target_q
            if target is None:
                raise InvalidTarget("PostureTask: target not set")
            e = np.empty(term.k)
            ss = _k.posture_diag_plain(term._qpos, target, e, self.d2, self._coef, self.c_add)
            term.error = e
        else:
            term._evaluate(masked=False)
            ss = _k.posture_diag(term.error, term._mask, self.d2, self._coef, self.c_add)
        lm = task.lm_damping
        return lm * task.gain * task.gain * ss if lm else 0.0


class _GenericRowTerm(_RowTerm):
    """Any ``mink.Task`` without a fast path: its own error and Jacobian."""

    def __init__(self, task: mink.Task, configuration: mink.Configuration) -> None:
        self.task = task
        self._configuration = configuration
        self.k = int(np.asarray(task.cost).shape[0])
        self.error = np.zeros(self.k)

    def jacobian_error(self) -> tuple[np.ndarray, np.ndarray]:
        cfg = self._configuration
        self.error = np.array(self.task.compute_error(cfg), dtype=float)
        return np.asarray(self.task.compute_jacobian(cfg), dtype=float), self.error


class _ResidualTerm:
    """A ``mink.Task`` that overrides ``compute_qp_residual``: its own weighted rows."""

    def __init__(self, task: mink.Task, configuration: mink.Configuration) -> None:
        self.task = task
        self._configuration = configuration
        self.error = np.zeros(0)

    def fill(self, H: np.ndarray, c: np.ndarray, scale: float) -> float:
        Wt, wet, mu = self.task.compute_qp_residual(self._configuration)
        H += Wt.T @ Wt
        c -= (wet @ Wt) * scale
        cost = np.asarray(self.task.cost, dtype=float)
        gain = float(self.task.gain)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.error = np.where(cost * gain > 0, -wet / (cost * gain), 0.0)
        return float(mu)


class _DenseTerm:
    """A ``BaseTask`` without a residual (e.g. kinetic-energy regularization): its own
    dense (H, c)."""

    def __init__(self, task: BaseTask, configuration: mink.Configuration) -> None:
        self.task = task
        self._configuration = configuration
        self.error = np.zeros(0)

    def fill(self, H: np.ndarray, c: np.ndarray, scale: float) -> float:
        H_task, c_task = self.task.compute_qp_objective(self._configuration)
        H += H_task
        c += np.asarray(c_task) * scale
        return 0.0


_MATH = (
    "compute_error",
    "compute_jacobian",
    "compute_qp_objective",
    "compute_qp_residual",
    "_error_and_jacobian",
)


def _same_math(kind: type, base: type) -> bool:
    """True when ``kind`` is ``base`` or a subclass that keeps all of ``base``'s math (for
    example a subclass that only validates its setters): the fast path then applies."""
    if kind is base:
        return True
    if not issubclass(kind, base):
        return False
    return all(getattr(kind, m, None) is getattr(base, m, None) for m in _MATH)


def _compile_task(task: Any, configuration: mink.Configuration, label: str) -> Any:
    model, data = configuration.model, configuration.data
    if not isinstance(task, BaseTask):
        raise InvalidInput(
            f"{label}: expected a mink task (mink.Task or mink.BaseTask), got {type(task).__name__}"
        )
    if isinstance(task, mink.Task):
        _check_cost(task, label)
    kind = type(task)
    if _same_math(kind, mink.FrameTask) and isinstance(task, mink.FrameTask):
        return _FrameTerm(task, model, data)
    if _same_math(kind, mink.RelativeFrameTask) and isinstance(task, mink.RelativeFrameTask):
        return _RelativeFrameTerm(task, model, data)
    if _same_math(kind, mink.ComTask) and isinstance(task, mink.ComTask):
        return _ComTerm(task, model, data)
    if (_same_math(kind, mink.PostureTask) or _same_math(kind, mink.DampingTask)) and isinstance(
        task, mink.PostureTask
    ):
        return _PostureTerm(task, model, data)
    for attr_name, attr_type in (("frame_name", "frame_type"), ("root_name", "root_type")):
        if hasattr(task, attr_name) and hasattr(task, attr_type):
            resolve_frame(model, getattr(task, attr_name), getattr(task, attr_type))
    if isinstance(task, mink.PostureTask) and (task.nq != model.nq or task.k != model.nv):
        raise ModelMismatch(f"{label}: {kind.__name__} was built for another model")
    if isinstance(task, mink.Task):
        if type(task).compute_qp_residual is mink.Task.compute_qp_residual:
            return _GenericRowTerm(task, configuration)
        return _ResidualTerm(task, configuration)
    return _DenseTerm(task, configuration)


# -------------------------------------------------------------------------- limits


class Assembler:
    """Builds the tick's QP into preallocated buffers (velocity units).

    Attributes:
        H: Hessian (nv, nv), mink's.
        c: Linear term (nv,) = mink's / dt.
        lb, ub: Variable bounds (nv,) in [rad/s] / [m/s] (``±inf`` where unbounded).
        G, h: Inequality rows (m, nv), (m,) in velocity units, or None.
        A, b: Equality rows (p, nv), (p,) in velocity units, or None.
        W: Stacked cost-weighted Jacobian of all row tasks (k, nv); its first
            ``task_rows`` rows are all of them (posture and damping tasks go on the
            Hessian's diagonal).
        r: Stacked residual ``cost * gain * e / dt`` (k,) [1/s].
        limit_violation: The configuration is outside a joint range (beyond 1e-9).
        position_margin: Smallest distance of a limited joint to its range [rad or m].
    """

    def __init__(
        self,
        configuration: mink.Configuration,
        *,
        tasks: Sequence[Any],
        limits: Sequence[Any],
        constraints: Sequence[Any],
    ) -> None:
        _k.warm_up()  # compile or load the kernels now, not in the first tick
        model, data = configuration.model, configuration.data
        self._configuration = configuration
        self._model, self._data = model, data
        nv = model.nv
        self.nv = nv
        self.tasks = tuple(tasks)
        self.limits = tuple(limits)
        self.constraints = tuple(constraints)

        # Objective tasks.
        self._terms: list[Any] = []  # in task order, for telemetry
        row_terms: list[_RowTerm] = []
        self._other_terms: list[Any] = []  # _DenseTerm / _ResidualTerm
        for i, task in enumerate(self.tasks):
            term = _compile_task(task, configuration, f"tasks[{i}] ({type(task).__name__})")
            self._terms.append(term)
            if isinstance(term, _RowTerm):
                row_terms.append(term)
            else:
                self._other_terms.append(term)
        # Plain frame tasks are computed as one batch per frame kind: the largest batch
        # inside the tick kernel (its rows first in W), others (mixed kinds) by their own
        # fill, as are all other row tasks.
        frames = [t for t in row_terms if type(t) is _FrameTerm]
        batches = [
            _FrameBatch(group, nv)
            for kind in FRAME_KINDS
            if (group := [t for t in frames if t.task.frame_type == kind])
        ]
        batches.sort(key=lambda b: -b.k)  # the largest batch in the kernel
        self._core_frames = batches[0] if batches else None
        postures = [t for t in row_terms if isinstance(t, _PostureTerm)]
        rest = [t for t in row_terms if t not in frames and t not in postures]
        # The first CoM task too (its rows right after the kernel's frames).
        coms = [t for t in rest if type(t) is _ComTerm]
        self._core_com = coms[0] if coms else None
        row_terms = [*batches[:1], *coms[:1], *batches[1:], *(t for t in rest if t not in coms[:1])]
        # Posture and damping (J = I): on the Hessian diagonal, not as nv rows of W. The
        # first posture task's error is computed inside the kernel, others in Python.
        self._diag_terms = [_PostureDiag(t) for t in postures]
        with_error = [d for d in self._diag_terms if not d.term._damping_only]
        self._core_posture = with_error[0] if with_error else None
        self._py_diag = [d for d in self._diag_terms if d is not self._core_posture]
        self._row_terms_sorted: list[_RowTerm] = row_terms
        self.k = sum(t.k for t in row_terms)
        self.task_rows = self.k
        self.c_norm2 = 0.0
        """``|c|^2`` of the last assembly (not finite when the objective is not)."""
        self.finite = True
        """The last assembly's ``c`` and configuration were finite (what the kernel sees;
        dense task terms, general limit rows and equality rows are checked apart)."""

        # Equality constraints (exact tasks).
        self._eq_terms: list[tuple[Any, slice]] = []
        p = 0
        for i, task in enumerate(self.constraints):
            label = f"constraints[{i}] ({type(task).__name__})"
            if not isinstance(task, mink.Task):
                raise InvalidInput(f"{label}: expected a mink.Task, got {type(task).__name__}")
            term = _compile_task(task, configuration, label)
            if not isinstance(term, _RowTerm):
                term = _GenericRowTerm(task, configuration)
            self._eq_terms.append((term, slice(p, p + term.k)))
            p += term.k
        self.A: np.ndarray | None = np.zeros((p, nv)) if p else None
        self.b: np.ndarray | None = np.zeros(p) if p else None

        # Limits.
        self.G: np.ndarray | None = None
        self.h: np.ndarray | None = None
        self.limit_violation = False
        self.position_margin = np.inf
        self._setup_limits(model)

    # -- limits ---------------------------------------------------------------------

    def _setup_limits(self, model: mujoco.MjModel) -> None:
        nv = model.nv
        qadr_of_dof = np.zeros(nv, dtype=np.intp)
        for d in range(nv):
            j = model.dof_jntid[d]
            qadr_of_dof[d] = model.jnt_qposadr[j] + (d - model.jnt_dofadr[j])
        self._qadr_of_dof = qadr_of_dof
        # Position box over the limited hinge/slide dofs: rows [hi; lo] (2, n_lim).
        self._pos_dofs = np.zeros(0, dtype=np.intp)
        self._pos_range = np.zeros((2, 0))
        self._pos_gain = np.zeros(0)
        self._vel_hi = np.full(nv, np.inf)  # |v| <= vel_hi  [rad/s]
        self._generic_limits: list[Any] = []
        self._ball_limits: list[tuple[Any, int]] = []
        # Floating bases with a linear-velocity limit: (base body, first dof, limit [m/s]).
        self._free_lin: list[tuple[int, int, np.ndarray]] = []
        for i, limit in enumerate(self.limits):
            label = f"limits[{i}] ({type(limit).__name__})"
            if not isinstance(limit, mink.Limit):
                raise InvalidInput(f"{label}: expected a mink.Limit, got {type(limit).__name__}")
            kind = type(limit)
            if kind is mink.ConfigurationLimit and isinstance(limit, mink.ConfigurationLimit):
                if limit.model.nq != model.nq or limit.model.nv != nv:
                    raise ModelMismatch(f"{label} was built for another model")
                self._setup_position(limit, label)
            elif kind is mink.VelocityLimit and isinstance(limit, mink.VelocityLimit):
                self._setup_velocity(limit, label)
            elif kind is mink.FreeJointVelocityLimit and isinstance(
                limit, mink.FreeJointVelocityLimit
            ):
                self._setup_free(limit, label)
            else:
                lm = getattr(limit, "model", None)
                if isinstance(lm, mujoco.MjModel) and (lm.nq != model.nq or lm.nv != nv):
                    raise ModelMismatch(f"{label} was built for another model")
                self._generic_limits.append(limit)
        # Full-length box [lo, hi], infinite on unlimited dofs (free joints, balls,
        # unlimited hinges), copied into the workspace by _layout_workspace.
        self._pos_hi = np.full(nv, np.inf)
        self._pos_lo = np.full(nv, -np.inf)
        self._pos_hi[self._pos_dofs] = self._pos_range[0]
        self._pos_lo[self._pos_dofs] = self._pos_range[1]
        gain_full = np.ones(nv)
        gain_full[self._pos_dofs] = self._pos_gain
        self._pos_gain = gain_full
        self._pos_qadr = qadr_of_dof
        self._free_bodies = np.array([b for b, _, _ in self._free_lin], dtype=np.intp)
        self._free_dof0 = np.array([d for _, d, _ in self._free_lin], dtype=np.intp)
        self._n_lin = 6 * len(self._free_lin)
        self._layout_workspace()
        for i, (_, _, lin) in enumerate(self._free_lin):
            self._h_fixed[6 * i : 6 * i + 3] = lin
            self._h_fixed[6 * i + 3 : 6 * i + 6] = lin
        self._has_dynamic_rows = bool(self._generic_limits or self._ball_limits)
        if self._n_lin and not self._has_dynamic_rows:
            # The only rows: the same arrays every tick (the kernel rewrites G in place).
            self.G, self.h = self._G_fixed, self._h_fixed

    def _layout_workspace(self) -> None:
        """Put every per-tick array in one float workspace (and the frame ids, dof
        addresses and floating bases in one int workspace) so that the tick kernel
        (:func:`qpik.ik.qp.kernels.assemble`) takes a handful of arguments. Its first part is
        the telemetry block ``[W | r | upper | lower | E | CE | PE]``: the weighted task
        Jacobian, residuals, stacked bounds ``[ub; h]`` / ``[lb; -inf]``, and the errors of
        the kernel's frame, CoM and posture tasks; a tick's snapshot is one copy of it."""
        nv, k, n_lin = self.nv, self.k, self._n_lin
        nb = nv + n_lin
        core = self._core_frames
        nf = len(core.terms) if core is not None else 0
        posture = self._core_posture
        n_pe = nv if posture is not None else 0
        com = self._core_com
        ncom = 1 if com is not None else 0
        K = _k
        sizes = {
            K.L_W: k * nv,
            K.L_R: k,
            K.L_UP: nb,
            K.L_LO: nb,
            K.L_E: 6 * nf,
            K.L_CE: 3 * ncom,
            K.L_PE: n_pe,
            K.L_H: nv * nv,
            K.L_C: nv,
            K.L_DADD: nv,
            K.L_CADD: nv,
            K.L_COEF: nv,
            K.L_MASK: nv,
            K.L_D2P: nv,
            K.L_CPOST: nv,
            K.L_HI: nv,
            K.L_LOW: nv,
            K.L_PGAIN: nv,
            K.L_VMAX: nv,
            K.L_TGT: 7 * nf,
            K.L_COST: 6 * nf,
            K.L_GL: 2 * nf,
            K.L_CIN: 8 * ncom,
            K.L_JAC: 6 * nf * nv,
            K.L_G: n_lin * nv,
        }
        lay = np.zeros(K.L_SIZE, dtype=np.intp)
        off = 0
        for key, size in sizes.items():  # in this order: the block comes first
            lay[key] = off
            off += size
        self._block_size = lay[K.L_H]
        ws = np.zeros(off)
        self._ws = ws

        def view(key: int, *shape: int) -> np.ndarray:
            n = sizes[key]
            return ws[lay[key] : lay[key] + n].reshape(shape)

        self._block = ws[: self._block_size]
        self.W = view(K.L_W, k, nv)
        self.r = view(K.L_R, k)
        self.upper = view(K.L_UP, nb)
        self.lower = view(K.L_LO, nb)
        self.upper[:] = np.inf
        self.lower[:] = -np.inf
        self.ub = self.upper[:nv]
        self.lb = self.lower[:nv]
        self._h_fixed = self.upper[nv:]
        self.H = view(K.L_H, nv, nv)
        self._Hd = self.H.reshape(-1)[:: nv + 1]
        self.c = view(K.L_C, nv)
        self._d_add = view(K.L_DADD, nv)
        self._c_add = view(K.L_CADD, nv)
        view(K.L_HI, nv)[:] = self._pos_hi
        view(K.L_LOW, nv)[:] = self._pos_lo
        view(K.L_PGAIN, nv)[:] = self._pos_gain
        view(K.L_VMAX, nv)[:] = self._vel_hi
        self._pos_hi, self._pos_lo = view(K.L_HI, nv), view(K.L_LOW, nv)
        self._pos_gain, self._vel_hi = view(K.L_PGAIN, nv), view(K.L_VMAX, nv)
        self._G_fixed = view(K.L_G, n_lin, nv)
        if core is not None:
            core.adopt(
                view(K.L_TGT, nf, 7),
                view(K.L_COST, nf, 6),
                view(K.L_GL, nf, 2),
                view(K.L_JAC, nf, 6, nv),
                view(K.L_E, nf, 6),
            )
        if com is not None:
            o = 6 * nf
            com.adopt(view(K.L_CIN, 8), view(K.L_CE, 3), self.W[o : o + 3])
            lay[K.L_NCOM], lay[K.L_COMROW] = 1, o
        self._xmat_core = core.xmat if core is not None else self._data.site_xmat
        self._xpos_core = core.xpos if core is not None else self._data.site_xpos
        if posture is not None:
            term = posture.term
            lay[K.L_MODE] = 1 if term._plain else 2
            view(K.L_MASK, nv)[:] = term._mask
            posture.adopt(view(K.L_D2P, nv), view(K.L_COEF, nv))
            term.error = view(K.L_PE, nv)
        self._post_view = view(K.L_PE, n_pe)
        self._no_target = np.zeros(self._model.nq)
        # Int workspace: frame ids, qpos address of each dof, floating bases and their
        # first dof.
        ids = core.ids if core is not None else np.zeros(0, dtype=np.intp)
        lay[K.L_NV], lay[K.L_K], lay[K.L_NB], lay[K.L_NF] = nv, k, nb, nf
        lay[K.L_IDS] = 0
        lay[K.L_QADR] = len(ids)
        lay[K.L_FB] = len(ids) + nv
        lay[K.L_NFREE] = len(self._free_bodies)
        self._iw = np.concatenate([ids, self._pos_qadr, self._free_bodies, self._free_dof0]).astype(
            np.intp
        )
        self._lay = lay
        self.layout = (k, nv, nb)
        """(rows of W, nv, length of upper/lower) of the telemetry block."""
        # Row tasks filled in Python (all but the kernel's frames), into W's rows.
        self._row_fill: list[tuple[Any, np.ndarray, np.ndarray]] = []
        row = 0
        for t in self._row_terms_sorted:
            if t is not core and t is not com:
                self._row_fill.append((t.fill, self.W[row : row + t.k], self.r[row : row + t.k]))
            row += t.k
        # Where each task's error lives: a slice of the block, or None (the term's own
        # array, captured at each tick).
        spec: list[slice | None] = []
        for term in self._terms:
            if core is not None and isinstance(term, _FrameTerm) and term._batch is core:
                o = lay[K.L_E] + 6 * term._row
                spec.append(slice(o, o + 6))
            elif com is not None and term is com:
                spec.append(slice(lay[K.L_CE], lay[K.L_CE] + 3))
            elif posture is not None and term is posture.term:
                spec.append(slice(lay[K.L_PE], lay[K.L_PE] + nv))
            else:
                spec.append(None)
        self._err_spec = spec
        self._err_const: tuple[slice | np.ndarray, ...] | None = None
        if all(x is not None for x in spec):
            self._err_const = tuple(x for x in spec if x is not None)

    def _setup_position(self, limit: mink.ConfigurationLimit, label: str) -> None:
        model = self._model
        gain = float(limit.gain)
        idx = np.asarray(limit.indices, dtype=np.intp)
        if len(idx) == 0 and not len(limit._ball_qposadr):
            return
        qadr = self._qadr_of_dof[idx]
        lo, hi = limit.lower[qadr], limit.upper[qadr]
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            bad = [
                model.joint(int(model.dof_jntid[d])).name
                for d, a, b in zip(idx, lo, hi, strict=True)
                if not (np.isfinite(a) and np.isfinite(b))
            ]
            raise InvalidInput(f"{label}: joint(s) {bad} have a non-finite range")
        if len(limit._ball_qposadr):
            self._ball_limits.append((limit, 2 * len(idx)))
        if len(self._pos_dofs):
            # Several position limits: keep the tightest box per dof (gains must agree).
            full_hi = np.full(model.nv, np.inf)
            full_lo = np.full(model.nv, -np.inf)
            full_g = np.full(model.nv, np.nan)
            full_hi[self._pos_dofs] = self._pos_range[0]
            full_lo[self._pos_dofs] = self._pos_range[1]
            full_g[self._pos_dofs] = self._pos_gain
            clash = ~np.isnan(full_g[idx]) & (full_g[idx] != gain)
            if clash.any():
                self._generic_limits.append(limit)
                return
            full_hi[idx] = np.minimum(full_hi[idx], hi)
            full_lo[idx] = np.maximum(full_lo[idx], lo)
            full_g[idx] = gain
            dofs = np.flatnonzero(~np.isnan(full_g))
            self._pos_dofs = dofs
            self._pos_range = np.vstack([full_hi[dofs], full_lo[dofs]])
            self._pos_gain = full_g[dofs]
        else:
            self._pos_dofs = idx
            self._pos_range = np.vstack([hi, lo])
            self._pos_gain = np.full(len(idx), gain)

    def _setup_velocity(self, limit: mink.VelocityLimit, label: str) -> None:
        if limit.projection_matrix is None:
            return
        if limit.projection_matrix.shape[1] != self.nv:
            raise ModelMismatch(f"{label} was built for another model")
        lim = np.asarray(limit.limit, dtype=float)
        if not np.all(np.isfinite(lim)) or np.any(lim <= 0):
            raise InvalidInput(f"{label}: velocity limits must be positive and finite: {lim}")
        idx = np.asarray(limit.indices, dtype=np.intp)
        self._vel_hi[idx] = np.minimum(self._vel_hi[idx], lim)

    def _setup_free(self, limit: mink.FreeJointVelocityLimit, label: str) -> None:
        if limit._nv != self.nv:
            raise ModelMismatch(f"{label} was built for another model")
        dof0 = int(limit._lin_dofs[0])
        if limit.angular_max is not None:
            ang = np.arange(dof0 + 3, dof0 + 6)
            self._vel_hi[ang] = np.minimum(self._vel_hi[ang], limit.angular_max)
        if limit.linear_max is not None:
            self._free_lin.append(
                (int(limit.base_body_id), dof0, np.asarray(limit.linear_max, dtype=float))
            )

    def assemble(self, dt: float, damping: float) -> float:
        """Build the tick's QP for the current state (velocity units): ``H``, ``c``,
        ``lb``, ``ub``, ``G``, ``h``, and ``position_margin`` / ``limit_violation`` (a
        joint outside its range: its box is then made to return it at no more than its
        velocity limit). Equality rows are built by :meth:`assemble_equalities`.

        Args:
            dt: Control period in [s].
            damping: Tikhonov damping added to the Hessian's diagonal.

        Returns:
            mink's summed Levenberg-Marquardt term mu (displacement units).
        """
        scale = 1.0 / dt
        mu = damping
        for fill, Wr, rr in self._row_fill:
            mu += fill(Wr, rr, scale)
        if self._py_diag:
            d_add, c_add = self._d_add, self._c_add
            d_add[:] = 0.0
            c_add[:] = 0.0
            for dterm in self._py_diag:
                mu += dterm.fill(scale)
                d_add += dterm.d2
                c_add += dterm.c_add
        core = self._core_frames
        if core is not None:
            core.gather()
        if self._core_com is not None:
            self._core_com.gather()
        posture = self._core_posture
        q_target = self._no_target
        post_lm = 0.0
        if posture is not None:
            q_target, post_lm = posture.prepare(scale, self._post_view)
        mu, self.c_norm2, margin = _k.assemble(
            self._ws,
            self._iw,
            self._lay,
            self._xmat_core,
            self._xpos_core,
            self._data.qpos,
            q_target,
            self._data.xmat,
            self._data.subtree_com,
            scale,
            mu,
            post_lm,
        )
        if self._other_terms:
            mu_other = 0.0
            for term in self._other_terms:
                mu_other += term.fill(self.H, self.c, scale)
            self._Hd += mu_other
            mu += mu_other
        self.position_margin = margin
        self.finite = self.c_norm2 < math.inf and margin == margin
        self.limit_violation = margin < -1e-9
        if self.limit_violation:
            self._return_to_range()
        if self._has_dynamic_rows:
            self._general_rows(dt)
        return float(mu - damping)

    def _return_to_range(self) -> None:
        """Outside the range the position bound can demand more than the velocity limit
        allows: return toward the range at the velocity limit instead."""
        lb, ub = self.lb, self.ub
        bad = lb > ub
        if bad.any():
            above = self._data.qpos[self._pos_qadr] > self._pos_hi
            fix_up = bad & above
            ub[fix_up] = lb[fix_up]
            fix_lo = bad & ~above
            lb[fix_lo] = ub[fix_lo]

    def _general_rows(self, dt: float) -> None:
        """``G``, ``h``: the floating-base rows and the rows of general limits."""
        Gf = self._G_fixed
        G_parts: list[np.ndarray] = [Gf] if Gf.shape[0] else []
        h_parts: list[np.ndarray] = [self._h_fixed] if Gf.shape[0] else []
        cfg = self._configuration
        for limit, skip in self._ball_limits:
            con = limit.compute_qp_inequalities(cfg, dt)
            if con.G is not None and con.h is not None and con.G.shape[0] > skip:
                Gb, hb = con.G[skip:], con.h[skip:] / dt
                if (con.h[skip:] < -1e-9).any():  # beyond 1e-9 rad, as for hinges
                    # Outside its cone: as for hinges, return at no more than the
                    # velocity limit instead of demanding a rate no bound allows (the
                    # row's axis has unit norm, so v = -v_max * axis meets the box; the
                    # 1e-6 keeps an axis-aligned row off the box's face for quadprog).
                    self.limit_violation = True
                    vmax = np.array([np.min(self._vel_hi[g != 0.0], initial=np.inf) for g in Gb])
                    hb = np.maximum(hb, -vmax * (1.0 - 1e-6))
                G_parts.append(Gb)
                h_parts.append(hb)
        for limit in self._generic_limits:
            con = limit.compute_qp_inequalities(cfg, dt)
            if con.G is not None and con.h is not None and con.G.shape[0]:
                G_parts.append(np.asarray(con.G, dtype=float))
                h_parts.append(np.asarray(con.h, dtype=float) / dt)
        if G_parts:
            self.G = np.vstack(G_parts)
            self.h = np.concatenate(h_parts)
        else:
            self.G = self.h = None

    def assemble_equalities(self, dt: float) -> None:
        """Fill ``A`` and ``b`` (velocity units) from the exact constraints."""
        if self.A is None or self.b is None:
            return
        for term, s in self._eq_terms:
            J, e = term.jacobian_error()
            self.A[s] = J
            np.multiply(e, -term.task.gain / dt, out=self.b[s])

    def stacked_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(upper, lower) = ([ub; h], [lb; -inf])`` while the only rows are the fixed
        floating-base rows (``G`` is then always the same array); None otherwise."""
        if self._has_dynamic_rows or self.A is not None:
            return None
        return self.upper, self.lower

    def telemetry(self) -> np.ndarray:
        """A copy of the block holding W, r, [ub; h], [lb; -inf] and the kernel's task
        errors (see ``layout`` and :meth:`error_spec`)."""
        return self._block.copy()

    def error_spec(self) -> tuple[slice | np.ndarray, ...]:
        """Where each task's error (task order) of the last assembly is: a slice of the
        block (read from a :meth:`telemetry` copy), or the term's own array (a fresh
        array per evaluation)."""
        const = self._err_const
        if const is not None:
            return const
        return tuple(
            [t.error if s is None else s for t, s in zip(self._terms, self._err_spec, strict=True)]
        )

    def constraint_errors(self) -> tuple[np.ndarray, ...]:
        """Unweighted error of each exact constraint from the last assembly."""
        return tuple([t.error for t, _ in self._eq_terms])
