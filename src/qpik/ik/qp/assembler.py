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

The set-up done once (which term computes each task, which limits are bounds or rows, the
workspace's layout, the priority levels) is :class:`~qpik.ik.qp.layout.AssemblyLayout`'s;
this module fills that layout each tick. Inequality rows are blocks ``l <= C v <= u``
converted once per assembly to the backends' ``G v <= h`` (:mod:`qpik.ik.qp.rows`); each
priority level's ``(H_k, c_k)`` and rows come from the one workspace
(:meth:`Assembler.level_objective`, :meth:`Assembler.level_rows`), which the
lexicographic solve uses (:mod:`qpik.ik.control.hierarchy`); a limit may bound ``v`` from
the previous command (:class:`qpik.ik.problem.limits.CommandBoundLimit`, ``assemble``'s
``v_prev``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .layout import AssemblyLayout
from .native_rows import UNSUPPORTED
from .rows import RangeRows, one_sided


class Assembler(AssemblyLayout):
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

    # -- limits ---------------------------------------------------------------------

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
        if self.native_inputs:
            self._forget_inputs()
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

    def bind_sources(self) -> Any:
        """The fast tick (after :meth:`bind_native`): when the tasks' inputs are all ones
        the native tick can read itself (the core frames, the CoM and the posture task;
        no row task, posture term, contact, support polygon or bound from the previous
        command filled in Python), bind them and return ``Tick.run`` (``(dt, damping,
        tol2, bound_tol, records, row)``: :meth:`step_native` with the inputs read
        natively and the tick's record written into ``records[row]``, ``record_width``
        wide); else None."""
        if (
            self._row_fill
            or self._py_diag
            or self._contact_rows is not None
            or self._support_rows is not None
            or self._cmd is not None
            or self.uses_previous_command
            or self.A is not None
        ):
            return None
        core, com, posture = self._core_frames, self._core_com, self._core_posture
        self._tick.set_sources(
            [t.task for t in core.terms] if core is not None else [],
            com.task if com is not None else None,
            posture.task if posture is not None else None,
            self.task_rows,
        )
        self.native_inputs = True
        self.record_width = int(self._tick.record_width)
        return self._tick.run

    def _forget_inputs(self) -> None:
        """The native tick wrote the tasks' inputs: the Python gather's caches of what it
        last wrote (gain and LM damping, the posture's factors) no longer hold."""
        core = self._core_frames
        if core is not None:
            core._seen = [None] * len(core.terms)
        if self._core_com is not None:
            self._core_com._seen = None
        if self._core_posture is not None:
            self._core_posture._key = ()

    def finish_native(
        self, dt: float, damping: float, mu: float, c_norm2: float, margin: float, relaxed: int
    ) -> None:
        """The bookkeeping of a fast tick that did not commit: as after :meth:`step_native`
        (the assembled QP is in place)."""
        self._scale = 1.0 / dt
        self._finish(mu, c_norm2, margin, dt, damping, self._zero_v, relaxed)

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
