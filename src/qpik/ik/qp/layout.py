"""The assembly's set-up, done once: classifying the tasks and limits, laying out the
workspace, grouping the priority levels.

:class:`AssemblyLayout` decides, from a :class:`~qpik.ik.problem.problem.Problem`, which
term computes each task (:mod:`qpik.ik.qp.terms`: the tick kernel's frames, CoM and
posture, the Python fills, the dense terms), which limits are variable bounds (position,
velocity, the free joint's angular speed), fixed rows (a floating base's linear speed, the
support polygon), bounds from the previous command, collision rows in place or general
rows, how the exact constraints are written (the native contacts' rows or equality
terms), and where every array of a tick lives (:class:`~qpik.ik.qp.workspace.Workspace`).
:class:`~qpik.ik.qp.assembler.Assembler` fills that layout each tick.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mink
import mujoco
import numpy as np

from ..._errors import InvalidInput, ModelMismatch
from ...model.frames import FRAME_KINDS, kind_info
from ..problem.limits import command_bounds_of
from ..problem.problem import Problem
from ..problem.support import SupportPolygonLimit
from . import kernels as _k
from .collision_rows import CollisionRows, fast_rows
from .native_rows import CommandBounds, ContactRows, SupportRows, native_contacts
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


class AssemblyLayout:
    """The set-up of one problem's assembly (see the module docstring); the per-tick
    fill is :class:`~qpik.ik.qp.assembler.Assembler`'s.

    Args:
        problem: The configuration the tasks read, the tasks and their priority levels,
            the limits, the exact constraints and the singularity-robust damping.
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
        self.native_inputs = False
        """The native tick reads the tasks' inputs itself (:meth:`Assembler.bind_sources`)."""
        self.record_width = 0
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
