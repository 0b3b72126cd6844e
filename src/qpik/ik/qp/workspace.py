"""The tick's memory layout: one preallocated buffer, every offset computed once.

The tick kernel (:func:`qpik.ik.qp.kernels.assemble`) reads and writes one float buffer
``ws`` and one int buffer ``iw``, laid out by an int vector ``lay``. This module is the
single definition of that layout: the slots of ``lay`` (``L_*``, which the kernels
import as compile-time constants), the order and size of every region, and the named
views the assembler, the backends' binding, the telemetry and
:class:`~qpik.ik.control.result.StepResult` use. Nothing else computes an offset.

Layout of ``ws`` (in this order)::

    telemetry block  W (k, nv) | r (k) | upper (nb) | lower (nb) | E (nf, 6) | CE (3) | PE (nv)
    objective        H (nv, nv) | c (nv) | d_add | c_add | posture coef | mask | d2 | c_post
    box inputs       pos_hi | pos_lo | pos_gain | vel_max            (nv each)
    frame inputs     targets (nf, 7) | cost (nf, 6) | gain_lm (nf, 2) | CoM inputs (8)
                     frame Jacobians (nf, 6, nv)
    fixed rows       G of the floating bases (n_lin, nv)

``upper = [ub; h_fixed]`` and ``lower = [lb; -inf]`` are the variable bounds stacked on
the floating bases' one-sided rows, the form daqp reads in place. The telemetry block is
what a tick's :class:`Telemetry` snapshot copies.

``iw`` holds the kernel's frame ids, the qpos address of each dof, the floating bases'
bodies and their first dofs.
"""

from __future__ import annotations

import numpy as np

# Slots of ``lay``: counts, modes and the offset of each region. The kernels import
# these; the extension numbers them the same way (src/native/tick.hpp, checked by
# kernels.warm_up).
(
    L_NV,  # number of dofs
    L_K,  # rows of W
    L_NB,  # length of upper / lower (nv + fixed rows)
    L_NF,  # frames computed in the kernel
    L_W,
    L_R,
    L_UP,
    L_LO,
    L_E,
    L_PE,
    L_H,
    L_C,
    L_DADD,
    L_CADD,
    L_COEF,
    L_MASK,
    L_D2P,
    L_HI,
    L_LOW,
    L_PGAIN,
    L_VMAX,
    L_TGT,
    L_COST,
    L_GL,
    L_JAC,
    L_G,
    L_MODE,  # posture mode: 0 none, 1 hinge/slide error in the kernel, 2 error given
    L_IDS,  # iw: frame ids
    L_QADR,  # iw: qpos address of each dof
    L_FB,  # iw: floating-base bodies, then their first dofs
    L_NFREE,  # number of floating bases with a linear-velocity limit
    L_NCOM,  # 1 when the kernel computes a CoM task
    L_COMROW,  # first row of the CoM task in W
    L_CE,
    L_CIN,
    L_CPOST,
    L_SRD,  # the frames' singularity-robust damping: lambda_max, eps in; sigma, lambda^2 out
    L_SIZE,
) = range(38)

SLOTS = tuple(range(L_SIZE + 1))
"""The slot values above, as the kernels must have compiled them."""

POSTURE_NONE, POSTURE_PLAIN, POSTURE_GIVEN = 0, 1, 2


class Telemetry:
    """Reads a tick's snapshot (a copy of the workspace's telemetry block, taken by
    :meth:`snapshot`): the weighted task Jacobian and residual of the task rows, the
    variable bounds and the task errors. One per workspace; the snapshots are per tick."""

    __slots__ = ("_block", "_e", "_lo", "_r", "_up", "k", "nb", "nv", "task_rows")

    def __init__(self, block: np.ndarray, lay: np.ndarray, task_rows: int) -> None:
        self._block = block
        self.k, self.nv, self.nb = int(lay[L_K]), int(lay[L_NV]), int(lay[L_NB])
        self.task_rows = task_rows
        self._r, self._up, self._lo = int(lay[L_R]), int(lay[L_UP]), int(lay[L_LO])
        self._e = int(lay[L_E])

    def snapshot(self) -> np.ndarray:
        """A copy of the block as the last assembly left it."""
        return self._block.copy()

    def task_jacobian(self, snap: np.ndarray) -> np.ndarray:
        """``W`` of the task rows (task_rows, nv): cost-weighted Jacobian (posture and
        damping excluded, they sit on the Hessian's diagonal)."""
        return snap[: self.task_rows * self.nv].reshape(self.task_rows, self.nv)

    def task_residual(self, snap: np.ndarray) -> np.ndarray:
        """``r`` of the task rows (task_rows,): ``cost * gain * e / dt`` [1/s]."""
        return snap[self._r : self._r + self.task_rows]

    def upper_bounds(self, snap: np.ndarray) -> np.ndarray:
        """Variable upper bounds ``ub`` (nv,) [rad/s or m/s]."""
        return snap[self._up : self._up + self.nv]

    def lower_bounds(self, snap: np.ndarray) -> np.ndarray:
        """Variable lower bounds ``lb`` (nv,) [rad/s or m/s]."""
        return snap[self._lo : self._lo + self.nv]

    def frame_error_slice(self, row: int) -> slice:
        """Where the error (6,) of the kernel's ``row``-th frame task is in a snapshot."""
        o = self._e + 6 * row
        return slice(o, o + 6)


class Workspace:
    """Owns the tick's buffers and their layout.

    Args:
        nv: Number of dofs.
        k: Rows of ``W`` (all row tasks).
        task_rows: The first rows of ``W`` that are tasks (telemetry's W and r).
        n_fixed_rows: Rows of the floating bases' linear-velocity limits (6 per base).
        n_frames: Frame tasks computed in the kernel.
        com_row: First row in ``W`` of the CoM task computed in the kernel, or None.
        posture_mode: ``POSTURE_NONE``, ``POSTURE_PLAIN`` or ``POSTURE_GIVEN``.
        frame_ids, qpos_adr, free_bodies, free_dof0: Contents of the int workspace.
    """

    def __init__(
        self,
        *,
        nv: int,
        k: int,
        task_rows: int,
        n_fixed_rows: int,
        n_frames: int,
        com_row: int | None,
        posture_mode: int,
        frame_ids: np.ndarray,
        qpos_adr: np.ndarray,
        free_bodies: np.ndarray,
        free_dof0: np.ndarray,
    ) -> None:
        nb = nv + n_fixed_rows
        nf = n_frames
        ncom = 0 if com_row is None else 1
        n_pe = nv if posture_mode else 0
        sizes = (  # the one order of the regions: the telemetry block first
            (L_W, k * nv),
            (L_R, k),
            (L_UP, nb),
            (L_LO, nb),
            (L_E, 6 * nf),
            (L_CE, 3 * ncom),
            (L_PE, n_pe),
            (L_SRD, 4 * nf),
            (L_H, nv * nv),
            (L_C, nv),
            (L_DADD, nv),
            (L_CADD, nv),
            (L_COEF, nv),
            (L_MASK, nv),
            (L_D2P, nv),
            (L_CPOST, nv),
            (L_HI, nv),
            (L_LOW, nv),
            (L_PGAIN, nv),
            (L_VMAX, nv),
            (L_TGT, 7 * nf),
            (L_COST, 6 * nf),
            (L_GL, 2 * nf),
            (L_CIN, 8 * ncom),
            (L_JAC, 6 * nf * nv),
            (L_G, n_fixed_rows * nv),
        )
        lay = np.zeros(L_SIZE, dtype=np.intp)
        size = dict(sizes)
        off = 0
        for slot, n in sizes:
            lay[slot] = off
            off += n
        self.ws = np.zeros(off)
        """The float buffer (the kernel's ``ws``)."""
        ws = self.ws

        def view(slot: int, *shape: int) -> np.ndarray:
            return ws[lay[slot] : lay[slot] + size[slot]].reshape(shape)

        lay[L_NV], lay[L_K], lay[L_NB], lay[L_NF] = nv, k, nb, nf
        lay[L_MODE] = posture_mode
        lay[L_NCOM], lay[L_COMROW] = ncom, 0 if com_row is None else com_row
        lay[L_NFREE] = len(free_bodies)
        lay[L_IDS] = 0
        lay[L_QADR] = len(frame_ids)
        lay[L_FB] = len(frame_ids) + nv
        self.iw = np.concatenate([frame_ids, qpos_adr, free_bodies, free_dof0]).astype(np.intp)
        """The int buffer (the kernel's ``iw``)."""
        self.lay = lay
        """The layout vector (the kernel's ``lay``)."""
        self.nv, self.k, self.nb = nv, k, nb

        # Objective rows and objective.
        self.W = view(L_W, k, nv)
        """Cost-weighted Jacobian of all row tasks (k, nv)."""
        self.r = view(L_R, k)
        """Residuals ``cost * gain * e / dt`` (k,) [1/s]."""
        self.H = view(L_H, nv, nv)
        self.H_diag = self.H.reshape(-1)[:: nv + 1]
        """The diagonal of ``H`` (a strided view)."""
        self.c = view(L_C, nv)
        self.diag_add = view(L_DADD, nv)
        """Added to ``H``'s diagonal by the kernel (posture tasks assembled in Python)."""
        self.c_add = view(L_CADD, nv)
        """Added to ``c`` by the kernel (posture tasks assembled in Python)."""
        # Bounds and the floating bases' rows.
        self.upper = view(L_UP, nb)
        """``[ub; h_fixed]`` (nb,)."""
        self.lower = view(L_LO, nb)
        """``[lb; -inf]`` (nb,)."""
        self.upper[:] = np.inf
        self.lower[:] = -np.inf
        self.ub = self.upper[:nv]
        self.lb = self.lower[:nv]
        self.h_fixed = self.upper[nv:]
        """Right-hand sides of the floating bases' rows (n_fixed_rows,) [m/s]."""
        self.G_fixed = view(L_G, n_fixed_rows, nv)
        """The floating bases' rows ``[R^T; -R^T]`` (rewritten by the kernel)."""
        # Velocity box inputs (infinite where a dof has no such limit).
        self.pos_hi = view(L_HI, nv)
        self.pos_lo = view(L_LOW, nv)
        self.pos_gain = view(L_PGAIN, nv)
        self.vel_max = view(L_VMAX, nv)
        # Inputs and errors of the kernel's tasks.
        self.frame_targets = view(L_TGT, nf, 7)
        self.frame_cost = view(L_COST, nf, 6)
        self.frame_gain_lm = view(L_GL, nf, 2)
        self.frame_srd = view(L_SRD, nf, 4)
        """Singularity-robust damping per frame: lambda_max, epsilon (inputs), sigma_min
        of the task Jacobian and the lambda^2 applied (outputs of the last assembly)."""
        self.frame_jac = view(L_JAC, nf, 6, nv)
        self.frame_errors = view(L_E, nf, 6)
        self.com_inputs = view(L_CIN, 8 * ncom)
        """CoM target (3), cost (3), gain, LM damping."""
        self.com_error = view(L_CE, 3 * ncom)
        self.posture_mask = view(L_MASK, nv)
        self.posture_d2 = view(L_D2P, nv)
        """The posture task's ``cost^2`` per dof (masked)."""
        self.posture_coef = view(L_COEF, nv)
        """The posture task's ``cost^2 gain / dt`` per dof."""
        self.posture_c = view(L_CPOST, nv)
        """The posture task's part of ``c`` (``coef e``), written by the kernel."""
        self.posture_error = view(L_PE, n_pe)
        self.telemetry = Telemetry(ws[: lay[L_H]], lay, task_rows)
        """Reader of the telemetry block and its snapshots."""
        self.com_error_slice = slice(int(lay[L_CE]), int(lay[L_CE]) + 3 * ncom)
        """Where the kernel's CoM error is in a snapshot."""
        self.posture_error_slice = slice(int(lay[L_PE]), int(lay[L_PE]) + n_pe)
        """Where the kernel's posture error is in a snapshot."""
