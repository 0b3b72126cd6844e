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

All per-tick arrays live in one preallocated :class:`~qpik.ik.qp.workspace.Workspace`
(which owns their layout). Each tick Python copies the tasks' targets and costs into it
and lets MuJoCo write the Jacobians straight into it; one compiled kernel
(:func:`qpik.ik.qp.kernels.assemble`) then computes the frame and CoM rows, the posture
term, ``H``, ``c``, the velocity box and the floating-base rows. Only tasks and limits
without a fast path (and a second frame kind or posture task) are computed in Python
around it; the task terms are in :mod:`qpik.ik.qp.terms`.

Ready for what comes next, without changing today's numbers: inequality rows are blocks
``l <= C v <= u`` converted once per assembly to the backends' ``G v <= h``
(:mod:`qpik.ik.qp.rows`); tasks may carry a priority level, and
:meth:`Assembler.level_objective` gives each level's ``(H_k, c_k)`` from the one
workspace; a limit may bound ``v`` from the previous command
(:class:`qpik.ik.problem.limits.CommandBoundLimit`, ``assemble``'s ``v_prev``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mink
import mujoco
import numpy as np

from ..._errors import InvalidInput, ModelMismatch
from ...model.frames import FRAME_KINDS, kind_info
from ..problem.collision import CollisionRows, fast_rows
from ..problem.limits import command_bounds_of
from ..problem.problem import Problem
from ..problem.support import SupportPolygonLimit
from . import kernels as _k
from .native_rows import UNSUPPORTED, CommandBounds, ContactRows, SupportRows, native_contacts
from .rows import RangeRows, one_sided
from .terms import (
    _AccelerationTerm,
    _compile_task,
    _ComTerm,
    _FrameBatch,
    _FrameTerm,
    _GenericRowTerm,
    _PostureDiag,
    _PostureTerm,
    _RowTerm,
)
from .workspace import POSTURE_GIVEN, POSTURE_NONE, POSTURE_PLAIN, Workspace


@dataclass(frozen=True)
class _Level:
    """The objective terms of one priority level: its rows of ``W`` and ``r`` (indices
    into the one workspace), its diagonal (posture/damping) terms and its dense terms."""

    rows: np.ndarray
    diag: tuple[Any, ...]
    dense: tuple[Any, ...]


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
        regularization: What the last assembly added to the Hessian's whole diagonal
            (damping and mink's Levenberg-Marquardt terms).

    Args:
        problem: The configuration the tasks read, the tasks and their priority levels,
            the limits, the exact constraints and the singularity-robust damping
            (:class:`~qpik.ik.problem.problem.Problem`). The QP is built from every level
            together; :meth:`level_objective` and :meth:`level_rows` give each level's
            part, which the lexicographic solve (:mod:`qpik.ik.control.hierarchy`) uses.
    """

    def __init__(self, problem: Problem) -> None:
        _k.warm_up()  # compile or load the kernels now, not in the first tick
        configuration = problem.configuration
        model, data = configuration.model, configuration.data
        self.problem = problem
        self._configuration = configuration
        self._model, self._data = model, data
        nv = model.nv
        self.nv = nv
        self.tasks = problem.tasks
        self.limits = problem.limits
        self.constraints = problem.constraints
        priorities = problem.priorities
        singularity_damping = problem.singularity_damping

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
        self._frame_batches = batches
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
        self.regularization = 0.0
        self._scale = 1.0
        self.finite = True
        """The last assembly's ``c`` and configuration were finite (what the kernel sees;
        dense task terms, general limit rows and equality rows are checked apart)."""

        # Equality constraints (exact tasks).
        self._eq_terms: list[tuple[Any, slice]] = []
        # Active contacts alone: their rows are the tick kernel's (after the workspace).
        self._contact_rows: ContactRows | None = None
        native_eq = native_contacts(self.constraints)
        p = 0
        for i, task in enumerate(() if native_eq else self.constraints):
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
        if native_eq:
            self._contact_rows = ContactRows(self.constraints, configuration, self._tick)
            self.A, self.b = self._contact_rows.A, self._contact_rows.b
            self._eq_terms = list(self._contact_rows.terms)
        self.finite_flag_is_complete = not (
            self._other_terms
            or self._has_dynamic_rows
            or (self.A is not None and self._contact_rows is None)
        )
        """Without dense task terms, general limit rows or equality rows, the kernel's own
        finiteness flag (``finite``) covers the whole QP (see :meth:`is_finite`)."""
        self._levels = self._group_levels(priorities)
        if singularity_damping is not None:
            for batch in self._frame_batches:
                batch.set_singularity_damping(*singularity_damping)

    # -- limits ---------------------------------------------------------------------

    def _setup_limits(self, model: mujoco.MjModel) -> None:
        nv = model.nv
        qadr_of_dof = np.zeros(nv, dtype=np.intp)
        for d in range(nv):
            j = model.dof_jntid[d]
            qadr_of_dof[d] = model.jnt_qposadr[j] + (d - model.jnt_dofadr[j])
        self.qpos_address = qadr_of_dof
        """The qpos address of each dof (nv,)."""
        # Position box over the limited hinge/slide dofs: rows [hi; lo] (2, n_lim).
        self._pos_dofs = np.zeros(0, dtype=np.intp)
        self._pos_range = np.zeros((2, 0))
        self._pos_gain = np.zeros(0)
        self._vel_hi = np.full(nv, np.inf)  # |v| <= vel_hi  [rad/s]
        self._generic_limits: list[Any] = []
        self._ball_limits: list[tuple[Any, int]] = []
        # Limits that bound v from the previous command: (limit, its command_bounds).
        self._command_limits: list[tuple[Any, Any]] = []
        # The first support polygon's rows are the kernel's (in the fixed rows).
        self._support: SupportPolygonLimit | None = None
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
            elif (bounds := command_bounds_of(limit)) is not None:
                self._command_limits.append((limit, bounds))
            elif isinstance(limit, SupportPolygonLimit) and self._support is None:
                self._support = limit
            else:
                lm = getattr(limit, "model", None)
                if isinstance(lm, mujoco.MjModel) and (lm.nq != model.nq or lm.nv != nv):
                    raise ModelMismatch(f"{label} was built for another model")
                # Hook: limits qpik evaluates itself (collision avoidance) are swapped
                # for an equivalent with the same compute_qp_inequalities (general rows).
                self._generic_limits.append(fast_rows(limit, model))
        # Task terms that read the previous command (qpik.AccelerationTask).
        self._prev_terms = [t for t in self._other_terms if isinstance(t, _AccelerationTerm)]
        self.command_relaxed: tuple[int, ...] = ()
        """The dofs on which a bound from the previous command gave way at the last
        assembly (``docs/acceleration.md``); empty when every bound held."""
        self.command_message = ""
        """What gave way at the last assembly, for the tick's message ("" when nothing)."""
        self.uses_previous_command = bool(self._command_limits or self._prev_terms)
        """Some limit bounds ``v`` from the previous command (``assemble``'s ``v_prev``)."""
        self.position_box_dofs = self._pos_dofs
        """The dofs whose position range the velocity box enforces."""
        self.every_velocity_bounded = bool(np.isfinite(self._vel_hi).all())
        """Every dof has a finite velocity bound (a checked command is then finite)."""
        # Full-length box [lo, hi], infinite on unlimited dofs (free joints, balls,
        # unlimited hinges), copied into the workspace.
        pos_hi = np.full(nv, np.inf)
        pos_lo = np.full(nv, -np.inf)
        pos_hi[self._pos_dofs] = self._pos_range[0]
        pos_lo[self._pos_dofs] = self._pos_range[1]
        gain_full = np.ones(nv)
        gain_full[self._pos_dofs] = self._pos_gain
        self._layout_workspace()
        w = self.workspace
        self._cmd = (
            CommandBounds(
                self._command_limits,
                model,
                self._tick,
                pos_dofs=self._pos_dofs,
                pos_gain=self._pos_gain,
                qpos_address=self.qpos_address,
                pos_hi=w.pos_hi,
                pos_lo=w.pos_lo,
                vel_hi=w.vel_max,
            )
            if self._command_limits
            else None
        )
        n_free = 6 * len(self._free_lin)
        self._support_rows = (
            SupportRows(self._support, model, self._tick, w.G_fixed[n_free:], w.h_fixed[n_free:])
            if self._support is not None
            else None
        )
        w.pos_hi[:] = pos_hi
        w.pos_lo[:] = pos_lo
        w.pos_gain[:] = gain_full
        w.vel_max[:] = self._vel_hi
        self._vel_hi = w.vel_max
        # Each base's limit is the block -v_max <= R^T v_lin <= v_max: its one-sided
        # form [R^T; -R^T] v <= [v_max; v_max] (the kernel writes the rows each tick).
        for i, (_, _, lin) in enumerate(self._free_lin):
            block = RangeRows.symmetric(np.zeros((3, nv)), lin)
            stacked = one_sided([block])
            assert stacked is not None
            w.h_fixed[6 * i : 6 * i + 6] = stacked[1]
        self._has_dynamic_rows = bool(self._generic_limits or self._ball_limits)
        # Hook: when qpik computes every general row itself (collision avoidance), they are
        # written in place into one block of fixed shape (no stacking, no new row count).
        self._direct_rows: list[CollisionRows] = []
        generic = self._generic_limits
        direct = all(isinstance(g, CollisionRows) for g in generic)
        if generic and direct and not (self._ball_limits or self._free_lin or self._support):
            m = sum(g.m for g in generic)
            self._direct_G, self._direct_h = np.zeros((m, nv)), np.full(m, np.inf)
            row = 0
            for g in generic:
                g.adopt(self._direct_G[row : row + g.m], self._direct_h[row : row + g.m])
                row += g.m
            self._direct_rows = generic
        if (self._free_lin or self._support) and not self._has_dynamic_rows:
            # The only rows: the same arrays every tick (the kernel rewrites them in place).
            self.G, self.h = w.G_fixed, w.h_fixed

    def _layout_workspace(self) -> None:
        """Allocate the workspace (:class:`~qpik.ik.qp.workspace.Workspace`) and point
        the kernel's tasks at their views of it."""
        nv, k = self.nv, self.k
        core = self._core_frames
        posture = self._core_posture
        com = self._core_com
        nf = len(core.terms) if core is not None else 0
        mode = POSTURE_NONE
        if posture is not None:
            mode = POSTURE_PLAIN if posture.term._plain else POSTURE_GIVEN
        w = Workspace(
            nv=nv,
            k=k,
            task_rows=self.task_rows,
            n_fixed_rows=6 * len(self._free_lin)
            + (SupportRows.row_count(self._support) if self._support is not None else 0),
            n_frames=nf,
            com_row=6 * nf if com is not None else None,
            posture_mode=mode,
            frame_ids=core.ids if core is not None else np.zeros(0, dtype=np.intp),
            qpos_adr=self.qpos_address,
            free_bodies=np.array([b for b, _, _ in self._free_lin], dtype=np.intp),
            free_dof0=np.array([d for _, d, _ in self._free_lin], dtype=np.intp),
        )
        self.workspace = w
        self.telemetry = w.telemetry
        """Reader of the tick's telemetry snapshots (W, r, bounds, task errors)."""
        self.W, self.r = w.W, w.r
        self.upper, self.lower = w.upper, w.lower
        self.ub, self.lb = w.ub, w.lb
        self.H, self.c = w.H, w.c
        if core is not None:
            core.adopt(
                w.frame_targets,
                w.frame_cost,
                w.frame_gain_lm,
                w.frame_jac,
                w.frame_errors,
                w.frame_srd,
            )
        if com is not None:
            o = 6 * nf
            com.adopt(w.com_inputs, w.com_error, w.W[o : o + 3])
        self._xmat_core = core.xmat if core is not None else self._data.site_xmat
        self._xpos_core = core.xpos if core is not None else self._data.site_xpos
        if posture is not None:
            w.posture_mask[:] = posture.term._mask
            posture.adopt(w.posture_d2, w.posture_coef)
            posture.term.error = w.posture_error
        self._no_target = np.zeros(self._model.nq)
        self._zero_v = np.zeros(nv)
        # The usual tick in one native call: the core frames' and the CoM's Jacobians
        # through MuJoCo's C API, then the assembly (kernels.Tick).
        self._tick = _k.Tick(
            self._model,
            self._data,
            int(kind_info(core.terms[0].task.frame_type).obj) if core is not None else 6,
            core.ids if core is not None else np.zeros(0, dtype=np.intp),
            com is not None,
        )
        # Row tasks filled in Python (all but the kernel's frames and CoM), into W's rows;
        # and the rows of each row task (for the levels).
        self._row_fill: list[tuple[Any, np.ndarray, np.ndarray]] = []
        self._rows_of: dict[int, np.ndarray] = {}  # id(term) -> its rows of W
        row = 0
        for t in self._row_terms_sorted:
            if t is not core and t is not com:
                self._row_fill.append((t.fill, w.W[row : row + t.k], w.r[row : row + t.k]))
            if isinstance(t, _FrameBatch):
                for m in t.terms:
                    self._rows_of[id(m)] = np.arange(row + 6 * m._row, row + 6 * m._row + 6)
            else:
                self._rows_of[id(t)] = np.arange(row, row + t.k)
            row += t.k
        # Where each task's error lives: a slice of the telemetry block, or None (the
        # term's own array, captured at each tick).
        tel = w.telemetry
        spec: list[slice | None] = []
        for term in self._terms:
            if core is not None and isinstance(term, _FrameTerm) and term._batch is core:
                spec.append(tel.frame_error_slice(term._row))
            elif com is not None and term is com:
                spec.append(w.com_error_slice)
            elif posture is not None and term is posture.term:
                spec.append(w.posture_error_slice)
            else:
                spec.append(None)
        self._err_spec = spec
        self._err_const: tuple[slice | np.ndarray, ...] | None = None
        if all(x is not None for x in spec):
            self._err_const = tuple(x for x in spec if x is not None)

    def _group_levels(self, priorities: Sequence[int] | None) -> list[_Level]:
        """The tasks' terms by priority level (0 first)."""
        n = len(self.tasks)
        prio = [0] * n if priorities is None else [int(p) for p in priorities]
        if len(prio) != n or any(p < 0 for p in prio):
            raise InvalidInput(f"priorities must be {n} ints >= 0 (one per task), got {prio}")
        diag_of = {id(d.term): d for d in self._diag_terms}
        levels = []
        for level in range(max(prio, default=0) + 1):
            rows: list[np.ndarray] = [np.zeros(0, dtype=np.intp)]
            diag, dense = [], []
            for term, p in zip(self._terms, prio, strict=True):
                if p != level:
                    continue
                if id(term) in diag_of:
                    diag.append(diag_of[id(term)])
                elif id(term) in self._rows_of:
                    rows.append(self._rows_of[id(term)])
                else:
                    dense.append(term)
            levels.append(_Level(np.concatenate(rows), tuple(diag), tuple(dense)))
        return levels

    @property
    def n_levels(self) -> int:
        """Number of priority levels."""
        return len(self._levels)

    def level_row_indices(self, level: int) -> np.ndarray:
        """Indices of the rows of ``W`` and ``r`` of the row tasks of priority ``level``."""
        return self._levels[level].rows

    def level_diagonals(self, level: int) -> tuple[tuple[np.ndarray, np.ndarray], ...] | None:
        """The ``(d2, c)`` arrays (nv,) of the posture/damping terms of priority ``level``
        (their Hessian diagonal and linear term, rewritten in place by each assembly: the
        same objects every tick), or None when the level has dense terms (no rows or
        diagonal: only :meth:`level_objective` and :meth:`level_rows` describe it)."""
        lv = self._levels[level]
        if lv.dense:
            return None
        w = self.workspace
        core = self._core_posture
        return tuple((w.posture_d2, w.posture_c) if d is core else (d.d2, d.c_add) for d in lv.diag)

    def level_objective(self, level: int) -> tuple[np.ndarray, np.ndarray]:
        """``(H_k, c_k)`` of the tasks of priority ``level`` at the last assembly: their
        rows' ``W_k^T W_k`` and ``r_k W_k``, their posture/damping diagonal and their
        dense terms. Without the whole-diagonal ``regularization``: the levels' objectives
        sum to ``(H - regularization I, c)``. Allocates (not for the tick)."""
        lv = self._levels[level]
        Wk, rk = self.W[lv.rows], self.r[lv.rows]
        H = Wk.T @ Wk
        c = rk @ Wk
        Hd = H.reshape(-1)[:: self.nv + 1]
        core = self._core_posture
        for d in lv.diag:
            if d is core:
                Hd += self.workspace.posture_d2
                c += self.workspace.posture_c
            else:
                Hd += d.d2
                c += d.c_add
        for term in lv.dense:
            term.fill(H, c, self._scale)  # its H and c again; its LM part is in mu
        return H, c

    def level_rows(self, level: int) -> tuple[np.ndarray, np.ndarray]:
        """``(F_k, r_k)``: the weighted rows ``(m, nv)`` and residual ``(m,)`` of the tasks
        of priority ``level`` at the last assembly, such that their objective is
        ``1/2 |F_k v + r_k|^2`` up to a constant: their rows of ``W`` and ``r``, one row
        ``sqrt(d_i) e_i`` per non-zero diagonal entry of their posture/damping terms, and
        the factor of their dense terms (from its eigen-decomposition). The residual
        ``F_k v + r_k`` is in [1/s]. Allocates (not for the tick)."""
        lv = self._levels[level]
        nv = self.nv
        rows, res = [self.W[lv.rows]], [self.r[lv.rows]]
        if lv.diag:
            d2, c = np.zeros(nv), np.zeros(nv)
            for d in lv.diag:
                if d is self._core_posture:
                    d2 += self.workspace.posture_d2
                    c += self.workspace.posture_c
                else:
                    d2 += d.d2
                    c += d.c_add
            on = np.flatnonzero(d2 > 0.0)
            s = np.sqrt(d2[on])
            block = np.zeros((on.size, nv))
            block[np.arange(on.size), on] = s
            rows.append(block)
            res.append(c[on] / s)
        if lv.dense:
            H, c = np.zeros((nv, nv)), np.zeros(nv)
            for term in lv.dense:
                term.fill(H, c, self._scale)
            lam, V = np.linalg.eigh(0.5 * (H + H.T))
            keep = lam > 1e-14 * max(float(lam.max(initial=0.0)), 1e-300)
            s = np.sqrt(lam[keep])
            rows.append(s[:, None] * V[:, keep].T)
            res.append((V[:, keep].T @ c) / s)
        return np.vstack(rows), np.concatenate(res)

    def _setup_position(self, limit: mink.ConfigurationLimit, label: str) -> None:
        model = self._model
        gain = float(limit.gain)
        idx = np.asarray(limit.indices, dtype=np.intp)
        if len(idx) == 0 and not len(limit._ball_qposadr):
            return
        qadr = self.qpos_address[idx]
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

    def assemble(self, dt: float, damping: float, v_prev: np.ndarray | None = None) -> float:
        """Build the tick's QP for the current state (velocity units): ``H``, ``c``,
        ``lb``, ``ub``, ``G``, ``h``, and ``position_margin`` / ``limit_violation`` (a
        joint outside its range: its box is then made to return it at no more than its
        velocity limit). Equality rows are built by :meth:`assemble_equalities`.

        Args:
            dt: Control period in [s].
            damping: Tikhonov damping added to the Hessian's diagonal.
            v_prev: The previous tick's command (nv,) [rad/s or m/s], read only by
                limits that bound ``v`` from it (``uses_previous_command``); None: zero.

        Returns:
            mink's summed Levenberg-Marquardt term mu (displacement units).
        """
        q_target, post_lm, mu, scale = self._prepare(dt, damping)
        w = self.workspace
        mu, c_norm2, margin = self._tick.assemble(
            w.ws,
            w.iw,
            w.lay,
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
            for pterm in self._prev_terms:
                pterm.v_prev = v_prev
            mu_other = 0.0
            for term in self._other_terms:
                mu_other += term.fill(self.H, self.c, scale)
            w.H_diag += mu_other
            mu += mu_other
        return self._finish(mu, c_norm2, margin, dt, damping, v_prev)

    def _prepare(self, dt: float, damping: float) -> tuple[np.ndarray, float, float, float]:
        """The Python part of an assembly before the kernel: the row tasks filled in
        Python, the posture tasks on the diagonal outside the kernel, and the kernel's
        inputs (frame targets, CoM, posture). Returns (posture target, its LM factor, mu
        so far, 1 / dt)."""
        scale = 1.0 / dt
        self._scale = scale
        mu = damping
        for fill, W_rows, r_rows in self._row_fill:
            mu += fill(W_rows, r_rows, scale)
        if self._py_diag:
            w = self.workspace
            diag_add, c_add = w.diag_add, w.c_add
            diag_add[:] = 0.0
            c_add[:] = 0.0
            for dterm in self._py_diag:
                mu += dterm.fill(scale)
                diag_add += dterm.d2
                c_add += dterm.c_add
        core = self._core_frames
        if core is not None:
            core.gather(False)
        if self._core_com is not None:
            self._core_com.gather(False)
        if self._contact_rows is not None:
            self._contact_rows.sync_anchors()
        if self._support_rows is not None:
            self._support_rows.sync()
        if self._cmd is not None and self._cmd.native:
            self._cmd.refresh()
        posture = self._core_posture
        q_target = self._no_target
        post_lm = 0.0
        if posture is not None:
            q_target, post_lm = posture.prepare(scale, self.workspace.posture_error)
        return q_target, post_lm, mu, scale

    def _finish(
        self,
        mu: float,
        c_norm2: float,
        margin: float,
        dt: float,
        damping: float,
        v_prev: np.ndarray | None,
        native_relaxed: int = -1,
    ) -> float:
        """The bookkeeping after the kernel: flags, the return into range, the bounds
        from the previous command (unless the kernel applied them: ``native_relaxed`` is
        then the count of dofs where they gave way) and the general rows."""
        self.c_norm2 = c_norm2
        self.regularization = mu
        self.position_margin = margin
        self.finite = c_norm2 < math.inf and margin == margin  # NaN != NaN
        self.limit_violation = margin < -1e-9
        if self.limit_violation:
            self._return_to_range()
        if self.command_relaxed or self.command_message:
            self.command_relaxed, self.command_message = (), ""
        cmd = self._cmd
        if cmd is not None:
            if native_relaxed < 0:  # the kernel did not apply them
                self.command_relaxed, self.command_message = cmd.apply(
                    self.lb, self.ub, self._data.qpos, v_prev, dt, margin
                )
            elif native_relaxed:
                self.command_relaxed, self.command_message = cmd.message(cmd.relaxed_mask)
        if self._support_rows is not None:
            self._support_rows.publish()
            if not self._support_rows.limit.supported:  # allowed, and said
                note = UNSUPPORTED
                self.command_message = (
                    f"{self.command_message}; {note}" if self.command_message else note
                )
        if self._has_dynamic_rows:
            self._general_rows(dt)
        return float(mu - damping)

    @property
    def one_call(self) -> bool:
        """The whole tick fits one native call (:meth:`step_native`): every task and
        limit is one the kernel assembles (no Python-side dense terms or general rows; of
        the bounds from the previous command only one acceleration limit; of the exact
        constraints only contacts)."""
        return not (
            self._other_terms
            or (self._cmd is not None and not self._cmd.native)
            or self._has_dynamic_rows
            or (self.A is not None and self._contact_rows is None)
        )

    def bind_native(self, qp: Any) -> None:
        """Give :meth:`step_native` its solver (a ``qpik._native.DenseQP`` of size nv)."""
        w = self.workspace
        self._tick.bind(w.ws, w.iw, w.lay, qp)

    def step_native(
        self,
        dt: float,
        damping: float,
        out: np.ndarray,
        tol2: float,
        bound_tol: float,
        v_prev: np.ndarray | None = None,
    ) -> tuple[int, int, float, float, int]:
        """Assemble, solve, check and, when all of that succeeds, integrate the data's
        configuration by ``out * dt`` and update its kinematics, in one native call
        (only when :attr:`one_call`; after :meth:`bind_native`).

        Args:
            dt: Control period in [s].
            damping: Tikhonov damping added to the Hessian's diagonal.
            out: Receives the checked command (nv,) [rad/s or m/s] (clipped into the box).
            tol2: Largest accepted ``|x - clip(x)|^2`` of the solver's answer.
            bound_tol: Largest accepted row excess (absolute, or relative to ``max |h|``).
            v_prev: The previous command (nv,) for the acceleration limit; None: zero.

        Returns:
            ``(code, iterations, solve time [s], |out|^2, active constraints)``; code 0: the
            configuration advanced; 1: the QP is not finite or a joint is outside its range;
            2: the solver failed; 3: its answer failed the check. On 1-3 the configuration
            is unchanged and the assembled QP is in place, as after :meth:`assemble`.
        """
        q_target, post_lm, mu, scale = self._prepare(dt, damping)
        if v_prev is None:
            v_prev = self._zero_v
        code, mu, c_norm2, margin, iters, solve_time, norm2, active, relaxed = self._tick.step(
            out, q_target, scale, mu, post_lm, dt, tol2, bound_tol, v_prev
        )
        self._finish(mu, c_norm2, margin, dt, damping, v_prev, relaxed)
        return code, iters, solve_time, norm2, active

    def _return_to_range(self) -> None:
        """Outside the range the position bound can demand more than the velocity limit
        allows: return toward the range at the velocity limit instead."""
        lb, ub = self.lb, self.ub
        bad = lb > ub
        if bad.any():
            above = self._data.qpos[self.qpos_address] > self.workspace.pos_hi
            fix_up = bad & above
            ub[fix_up] = lb[fix_up]
            fix_lo = bad & ~above
            lb[fix_lo] = ub[fix_lo]

    def _general_rows(self, dt: float) -> None:
        """``G``, ``h``: the floating-base rows and the rows of general limits, each a
        block of :class:`~qpik.ik.qp.rows.RangeRows` stacked into one-sided form."""
        if self._direct_rows:
            for rows in self._direct_rows:
                rows.fill_velocity(self._data, dt)
            self.G, self.h = self._direct_G, self._direct_h
            return
        w = self.workspace
        G_fixed = w.G_fixed
        blocks: list[RangeRows] = []
        if G_fixed.shape[0]:  # already one-sided: [R^T; -R^T] v <= [v_max; v_max]
            blocks.append(RangeRows.upper_only(G_fixed, w.h_fixed))
        cfg = self._configuration
        for limit, skip in self._ball_limits:
            con = limit.compute_qp_inequalities(cfg, dt)
            if con.G is not None and con.h is not None and con.G.shape[0] > skip:
                G_ball, h_ball = con.G[skip:], con.h[skip:] / dt
                if (con.h[skip:] < -1e-9).any():  # beyond 1e-9 rad, as for hinges
                    # Outside its cone: as for hinges, return at no more than the
                    # velocity limit instead of demanding a rate no bound allows (the
                    # row's axis has unit norm, so v = -v_max * axis meets the box; the
                    # 1e-6 keeps an axis-aligned row off the box's face for quadprog).
                    self.limit_violation = True
                    v_max = np.array(
                        [np.min(self._vel_hi[g != 0.0], initial=np.inf) for g in G_ball]
                    )
                    h_ball = np.maximum(h_ball, -v_max * (1.0 - 1e-6))
                blocks.append(RangeRows.upper_only(G_ball, h_ball))
        for limit in self._generic_limits:
            con = limit.compute_qp_inequalities(cfg, dt)
            if con.G is not None and con.h is not None and con.G.shape[0]:
                blocks.append(
                    RangeRows.upper_only(
                        np.asarray(con.G, dtype=float), np.asarray(con.h, dtype=float) / dt
                    )
                )
        stacked = one_sided(blocks)
        if stacked is None:
            self.G = self.h = None
        else:
            self.G, self.h = stacked

    def assemble_equalities(self, dt: float) -> None:
        """Fill ``A`` and ``b`` (velocity units) from the exact constraints."""
        if self.A is None or self.b is None or self._contact_rows is not None:
            return  # none, or the kernel's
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

    def error_spec(self) -> tuple[slice | np.ndarray, ...]:
        """Where each task's error (task order) of the last assembly is: a slice of the
        telemetry block (read from a snapshot, see ``telemetry``), or the term's own
        array (a fresh array per evaluation)."""
        const = self._err_const
        if const is not None:
            return const
        return tuple(
            [t.error if s is None else s for t, s in zip(self._terms, self._err_spec, strict=True)]
        )

    def constraint_errors(self) -> tuple[np.ndarray, ...]:
        """Unweighted error of each exact constraint from the last assembly."""
        return tuple([t.error for t, _ in self._eq_terms])

    def is_finite(self) -> bool:
        """The assembled QP has no NaN or inf where a backend would read it (infinite
        bounds and right-hand sides aside)."""
        # The assembly's own flag covers the task errors, Jacobians and configuration (its
        # kernel's |c|^2 and position margin carry any NaN/inf); H and c are checked again
        # only when dense task terms add to them. Rows of general limits and equality
        # constraints are checked on their own.
        finite = self.finite
        if finite and self._other_terms:  # they add to H and c after the kernel
            H_flat = self.H.ravel()
            finite = math.isfinite(H_flat.dot(H_flat)) and math.isfinite(self.c.dot(self.c))
        if finite and self._direct_rows:  # the collision kernel checked what it wrote
            finite = all(rows.finite for rows in self._direct_rows)
        elif finite and self._has_dynamic_rows and self.G is not None and self.h is not None:
            finite = bool(np.isfinite(self.G).all()) and not bool(np.isnan(self.h).any())
        if finite and self.A is not None and self.b is not None:
            finite = bool(np.isfinite(self.A).all() and np.isfinite(self.b).all())
        return finite

    def describe_non_finite(self) -> str:
        """Name what made the assembled QP non-finite (fault path only)."""
        q = self._data.qpos
        bad = np.flatnonzero(~np.isfinite(q))
        if bad.size:
            return f"q[{int(bad[0])}] = {q[bad[0]]} (the configuration)"
        found = []
        for i, (task, term) in enumerate(zip(self.tasks, self._terms, strict=True)):
            cost = np.asarray(getattr(task, "cost", 0.0), dtype=float)
            err = np.asarray(getattr(term, "error", ()), dtype=float)
            what = type(task).__name__
            if not np.isfinite(cost).all():
                found.append(f"tasks[{i}] ({what}) cost")
            elif not np.isfinite(err).all():
                found.append(f"tasks[{i}] ({what}) error (its target?)")
        for i, (term, _) in enumerate(self._eq_terms):
            if not np.isfinite(np.asarray(term.error, dtype=float)).all():
                found.append(f"constraints[{i}] ({type(term.task).__name__}) error")
        if (
            self.G is not None
            and self.h is not None
            and not (np.isfinite(self.G).all() and not np.isnan(self.h).any())
        ):
            found.append("inequality rows of the limits (G, h)")
        if not found and not (np.isfinite(self.H).all() and np.isfinite(self.c).all()):
            found.append("the objective (H, c)")
        return ", ".join(found) or "unknown source"

    def unmet_constraints(self, v: np.ndarray, tol: float) -> tuple[tuple[str, ...], str]:
        """The exact constraints ``v`` does not meet within ``tol`` (relative to their
        largest ``|b|``), as names ``"constraints[i] (TaskType)"`` and a detail text."""
        A, b = self.A, self.b
        if A is None or b is None:
            return (), ""
        names: list[str] = []
        parts: list[str] = []
        for i, (term, rows) in enumerate(self._eq_terms):
            residual = float(np.max(np.abs(A[rows] @ v - b[rows])))
            if residual > tol * (1.0 + float(np.max(np.abs(b[rows])))):
                name = f"constraints[{i}] ({type(term.task).__name__})"
                names.append(name)
                parts.append(f"{name} residual {residual:.3g}")
        return tuple(names), ", ".join(parts)
