"""The QP layer's task terms: each objective task compiled into what the assembler needs.

Every objective task writes ``k`` rows: ``W = cost * J`` (k, nv) and the residual
``r = cost * gain * e / dt`` (k,), so that mink's objective is ``H = W^T W + mu I`` and,
in velocity units, ``c = r @ W`` (mink: ``c = -(cost * (-gain e)) @ W``, divided by dt).
Posture and damping tasks go on the Hessian's diagonal instead (:class:`_PostureDiag`);
tasks without a fast path add their own dense ``(H, c)``. :func:`_compile_task` picks the
term of a task (fast paths by exact type, or a subclass that keeps mink's math).
"""

from __future__ import annotations

from typing import Any

import mink
import mujoco
import numpy as np
from mink.lie import _lie_ops_c as _native
from mink.tasks import BaseTask

from ..._errors import InvalidInput, InvalidTarget, ModelMismatch
from ...model.frames import kind_info, resolve_frame
from ..problem.acceleration import AccelerationTask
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
            np.zeros((nf, 4)),
        )

    def adopt(
        self,
        targets: np.ndarray,
        cost: np.ndarray,
        gain_lm: np.ndarray,
        jac: np.ndarray,
        errors: np.ndarray,
        srd: np.ndarray,
    ) -> None:
        """Use these arrays (views of the assembler's workspace) for the inputs; ``srd``
        (nf, 4): the singularity-robust damping's parameters and outputs (the values of
        the array used so far are kept)."""
        old = getattr(self, "srd", None)
        if old is not None:
            srd[:] = old
        self.targets, self.cost, self.gain_lm, self.jac, self.errors, self.srd = (
            targets,
            cost,
            gain_lm,
            jac,
            errors,
            srd,
        )
        self._seen = [None] * len(self.terms)
        self._inputs = [
            (t.task, t._jacfn, t._model, self._data, jac[i, :3], jac[i, 3:], t._id, i)
            for i, t in enumerate(self.terms)
        ]

    def gather(self, jacobians: bool = True) -> None:
        """Copy the tasks' targets, costs, gains and LM dampings into the input arrays
        and (unless the native tick computes them) let MuJoCo write the frames'
        Jacobians."""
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
            if jacobians:
                jacfn(m, d, jp, jr, fid)

    def fill(self, W: np.ndarray, r: np.ndarray, scale: float) -> float:
        self.gather()
        E = np.empty_like(self.errors)
        self.errors = E
        mu = _k.frame_rows(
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
        return float(mu + _k.singular_damping(self.xmat, self.ids, self.jac, self.cost, self.srd))

    def set_singularity_damping(self, lambda_max: float, epsilon: float) -> None:
        """Damping ``lambda^2 = lambda_max^2 (1 - (sigma_min / epsilon)^2)`` on each frame
        whose task Jacobian's smallest singular value falls below ``epsilon`` (0: off)."""
        self.srd[:, 0] = lambda_max
        self.srd[:, 1] = epsilon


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

    def gather(self, jacobians: bool = True) -> None:
        """Copy the task's target, cost, gain and LM damping into the kernel's inputs and
        (unless the native tick computes it) let MuJoCo write the Jacobian into W."""
        task = self.task
        target = task.target_com
        if target is None:
            raise InvalidTarget("ComTask: target not set")
        self._tgt[:] = target
        self._cost[:] = task.cost
        gl = (task.gain, task.lm_damping)
        if gl != self._seen:
            self._gl[:] = self._seen = gl
        if jacobians:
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
            flags = target.flags
            if target.dtype is _F64 and flags.c_contiguous and flags.writeable:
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
    if isinstance(task, AccelerationTask):
        return _AccelerationTerm(task, model.nv)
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


class _AccelerationTerm:
    """:class:`qpik.AccelerationTask`: ``1/2 |cost (v - v_prev)|^2`` on the Hessian's
    diagonal, in velocity units (``H += cost^2``, ``c -= cost^2 v_prev``). The assembler
    sets ``v_prev`` (the previous command, None: zero) before each :meth:`fill`."""

    def __init__(self, task: AccelerationTask, nv: int) -> None:
        self.task = task
        self.nv = nv
        task.costs_for(nv)  # the size, checked at construction
        self.v_prev: np.ndarray | None = None
        self.error = np.zeros(0)

    def fill(self, H: np.ndarray, c: np.ndarray, scale: float) -> float:
        d2 = self.task.costs_for(self.nv) ** 2
        H.reshape(-1)[:: self.nv + 1] += d2
        if self.v_prev is not None:
            c -= d2 * self.v_prev
        return 0.0
