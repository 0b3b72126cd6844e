"""Singularity and manipulability analysis of a task Jacobian (from the SVD).

For a task Jacobian ``J`` (m, n) with SVD ``J = U diag(sigma) V^T``:

- ``sigma_min``, ``sigma_max`` and the condition number ``sigma_max / sigma_min``;
- the rank: the number of singular values above ``tol`` (default numpy's,
  ``max(m, n) * eps * sigma_max``);
- the lost (singular) task directions: the columns of ``U`` beyond the rank, the task-space
  velocities no joint velocity produces;
- Yoshikawa's manipulability ``w = sqrt(det(J J^T)) = prod(sigma)`` (0 when m > n) and the
  velocity ellipsoid ``{J qdot : |qdot| <= 1}``, whose axes are ``U[:, i]`` with
  half-lengths ``sigma_i``;
- for a 6-row ``[v; omega]`` task, a classification of the lost subspace into
  translational, rotational and coupled directions (basis-independent: the lost basis is
  rotated so each direction's translational share ``|u_v|^2`` is stationary).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from .._errors import InvalidInput
from ..model.frames import FrameKind
from ._dh import DHTable, as_floats, parse_enum
from ._jacobian import dh_jacobian, frame_jacobian


class TaskLayout(str, enum.Enum):
    """What the rows of a task Jacobian are."""

    TWIST = "twist"
    """6 rows ``[v; omega]``: linear velocity [m/s] over angular velocity [rad/s]."""
    LINEAR = "linear"
    """Translational rows only (for example 3 for a point, 2 for a planar arm)."""
    ANGULAR = "angular"
    """Rotational rows only."""


class DirectionKind(str, enum.Enum):
    """What a lost task direction moves."""

    TRANSLATION = "translation"
    """Purely translational (within ``1e-6`` of its squared norm)."""
    ROTATION = "rotation"
    """Purely rotational."""
    COUPLED = "coupled"
    """A combination of both (its translational share is in ``translational_share``)."""


@dataclass(frozen=True, eq=False)
class LostDirection:
    """One task-space direction the Jacobian cannot produce."""

    vector: np.ndarray
    """(m,) unit task-space direction (in the Jacobian's rows)."""
    kind: DirectionKind
    """Translational, rotational or coupled."""
    translational_share: float
    """``|v part|^2`` of ``vector`` in [0, 1] (1 for a LINEAR layout, 0 for ANGULAR)."""


@dataclass(frozen=True, eq=False)
class JacobianAnalysis:
    """The SVD facts of one task Jacobian (module doc). Arrays are read-only."""

    singular_values: np.ndarray
    """(min(m, n),) in descending order."""
    sigma_min: float
    """Smallest singular value; 0 when m > n (some direction is always lost)."""
    sigma_max: float
    """Largest singular value."""
    condition_number: float
    """``sigma_max / sigma_min`` (inf when sigma_min is 0)."""
    rank: int
    """Number of singular values above ``tol``."""
    tol: float
    """The rank threshold used."""
    manipulability: float
    """Yoshikawa's ``w = sqrt(det(J J^T))`` (0 when m > n)."""
    ellipsoid_axes: np.ndarray
    """(m, min(m, n)): column i is the unit direction of the velocity ellipsoid's axis i."""
    ellipsoid_radii: np.ndarray
    """(min(m, n),) half-lengths of those axes (the singular values)."""
    lost_directions: tuple[LostDirection, ...]
    """The task directions beyond the rank (m - rank of them)."""
    layout: TaskLayout
    """How the rows were read for the classification."""

    @property
    def singular(self) -> bool:
        """True when the rank is below the number of task rows."""
        return self.rank < self.ellipsoid_axes.shape[0]

    @property
    def lost_translations(self) -> int:
        """How many lost directions are purely translational."""
        return sum(d.kind is DirectionKind.TRANSLATION for d in self.lost_directions)

    @property
    def lost_rotations(self) -> int:
        """How many lost directions are purely rotational."""
        return sum(d.kind is DirectionKind.ROTATION for d in self.lost_directions)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def _classify(lost: np.ndarray, layout: TaskLayout) -> tuple[LostDirection, ...]:
    """Rotate the lost basis (m, k) so each column's translational share is stationary,
    then classify each column."""
    k = lost.shape[1]
    if k == 0:
        return ()
    if layout is not TaskLayout.TWIST:
        share = 1.0 if layout is TaskLayout.LINEAR else 0.0
        kind = DirectionKind.TRANSLATION if share else DirectionKind.ROTATION
        return tuple(LostDirection(_frozen(lost[:, i]), kind, share) for i in range(k))
    # Eigenvectors of L_v^T L_v (k x k) give the basis in which the translational parts are
    # orthogonal; eigenvalues are the shares.
    Lv = lost[:3]
    shares, V = np.linalg.eigh(Lv.T @ Lv)
    basis = lost @ V
    out = []
    for i in reversed(range(k)):  # most translational first
        s = float(np.clip(shares[i], 0.0, 1.0))
        kind = (
            DirectionKind.TRANSLATION
            if s > 1 - 1e-6
            else DirectionKind.ROTATION
            if s < 1e-6
            else DirectionKind.COUPLED
        )
        v = basis[:, i]
        v = v / np.linalg.norm(v)
        j = int(np.argmax(np.abs(v)))
        out.append(LostDirection(_frozen(v if v[j] > 0 else -v), kind, s))
    return tuple(out)


def analyze_jacobian(
    J: Any, *, tol: float | None = None, layout: TaskLayout | str | None = None
) -> JacobianAnalysis:
    """SVD analysis of a task Jacobian (module doc).

    Args:
        J: (m, n) task Jacobian.
        tol: Rank threshold on the singular values (same units as J); default
            ``max(m, n) * eps * sigma_max``.
        layout: How to read the rows for the classification; default ``"twist"`` for 6
            rows, ``"linear"`` otherwise.

    Raises:
        InvalidInput: J is not a finite 2-D array with at least one row and column, or
            ``tol`` is negative or not finite.
    """
    Ja = as_floats(J, "J")
    if Ja.ndim != 2 or 0 in Ja.shape:
        raise InvalidInput(f"J has shape {Ja.shape}, expected (m, n) with m, n >= 1")
    if not np.isfinite(Ja).all():
        raise InvalidInput("J is not finite")
    m, n = Ja.shape
    lay = parse_enum(TaskLayout, layout or ("twist" if m == 6 else "linear"), "task layout")
    if lay is TaskLayout.TWIST and m != 6:
        raise InvalidInput(f"a twist layout needs 6 rows, J has {m}")
    U, s, _ = np.linalg.svd(Ja, full_matrices=True)
    smax = float(s[0])
    if tol is None:
        tol = max(m, n) * np.finfo(float).eps * smax
    elif not (math.isfinite(tol) and tol >= 0):
        raise InvalidInput(f"tol must be finite and >= 0, got {tol!r}")
    rank = int(np.sum(s > tol))
    smin = float(s[-1]) if m <= n else 0.0
    w = float(np.prod(s)) if m <= n else 0.0
    return JacobianAnalysis(
        singular_values=_frozen(s),
        sigma_min=smin,
        sigma_max=smax,
        condition_number=smax / smin if smin > 0 else math.inf,
        rank=rank,
        tol=float(tol),
        manipulability=w,
        ellipsoid_axes=_frozen(U[:, : len(s)]),
        ellipsoid_radii=_frozen(s),
        lost_directions=_classify(U[:, rank:], lay),
        layout=lay,
    )


def analyze_dh(
    table: DHTable,
    q: Any,
    *,
    frame: int | str = "tool",
    rows: slice | None = None,
    tol: float | None = None,
    local: bool = False,
) -> JacobianAnalysis:
    """:func:`analyze_jacobian` of a DH frame's Jacobian at one configuration.

    Args:
        table: The chain.
        q: (n,) joint values [rad] or [m].
        frame: DH frame number or ``"tool"``.
        rows: Rows of the ``[v; omega]`` Jacobian to keep (``slice(0, 3)``: position
            only, the layout becomes LINEAR; ``slice(3, 6)``: ANGULAR); default all six.
        tol: Rank threshold (see :func:`analyze_jacobian`).
        local: Use the frame's own axes.
    """
    arr = table.check_q(q)
    if arr.ndim != 1:
        raise InvalidInput(f"q has shape {arr.shape}, expected one configuration ({table.n},)")
    J = dh_jacobian(table, arr, frame=frame, local=local)
    return _analyze_rows(J, rows, tol)


def analyze_frame(
    model: mujoco.MjModel,
    q: Any,
    frame: str | int,
    *,
    kind: FrameKind | str = FrameKind.SITE,
    rows: slice | None = None,
    tol: float | None = None,
    local: bool = False,
) -> JacobianAnalysis:
    """:func:`analyze_jacobian` of a MuJoCo frame's Jacobian (``mj_jacSite`` etc.) at ``q``.

    Args:
        model: Any MuJoCo model.
        q: (nq,) configuration.
        frame: Frame name or id.
        kind: ``"site"``, ``"body"`` or ``"geom"``.
        rows: Rows to keep, as in :func:`analyze_dh`.
        tol: Rank threshold.
        local: Use the frame's own axes.

    Raises:
        FrameNotFound: No such frame. InvalidInput: q of the wrong shape or not finite.
    """
    qa = as_floats(q, "q")
    if qa.shape != (model.nq,):
        raise InvalidInput(f"q has shape {qa.shape}, expected (nq={model.nq},)")
    if not np.isfinite(qa).all():
        raise InvalidInput("q is not finite")
    data = mujoco.MjData(model)
    data.qpos[:] = qa
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    J = frame_jacobian(model, data, frame, kind=kind, local=local)
    return _analyze_rows(J, rows, tol)


def _analyze_rows(J: np.ndarray, rows: slice | None, tol: float | None) -> JacobianAnalysis:
    if rows is None:
        return analyze_jacobian(J, tol=tol, layout=TaskLayout.TWIST)
    picked = J[rows]
    idx = range(6)[rows]
    if all(i < 3 for i in idx):
        layout = TaskLayout.LINEAR
    elif all(i >= 3 for i in idx):
        layout = TaskLayout.ANGULAR
    else:
        raise InvalidInput(f"rows {rows} mix linear and angular rows; give all six or one half")
    return analyze_jacobian(picked, tol=tol, layout=layout)


def manipulability(J: Any) -> np.ndarray:
    """Yoshikawa's ``w = sqrt(det(J J^T))`` of one or a batch of Jacobians.

    Args:
        J: (m, n) or (N, m, n).

    Returns:
        () or (N,) [units of J to the power m]; 0 where m > n.
    """
    Ja = as_floats(J, "J")
    if Ja.ndim not in (2, 3):
        raise InvalidInput(f"J has shape {Ja.shape}, expected (m, n) or (N, m, n)")
    m, n = Ja.shape[-2:]
    if m > n:
        return np.zeros(Ja.shape[:-2])
    det = np.linalg.det(Ja @ np.swapaxes(Ja, -1, -2))
    return np.sqrt(np.clip(det, 0.0, None))


def singularity_damping(sigma_min: Any, *, lambda_max: float, epsilon: float) -> Any:
    """Singularity-robust damping: ``lambda^2`` from the smallest singular value.

    ``lambda^2 = lambda_max^2 (1 - (sigma_min / epsilon)^2)`` for ``sigma_min < epsilon``,
    else 0 (Nakamura and Hanafusa 1986; Chiaverini 1997's variant). It is 0 away from
    singularities (no tracking error added) and grows smoothly to ``lambda_max^2`` at a
    singularity. It is the term a damped least-squares step adds, ``(J^T J + lambda^2 I)``,
    or a QP's Levenberg-Marquardt regularisation of that task.

    Args:
        sigma_min: Smallest singular value of the task Jacobian (a float or an array),
            >= 0, in the Jacobian's units.
        lambda_max: Damping at a singularity (> = 0), same units as ``sigma_min``.
        epsilon: Size of the singular region (> 0), same units.

    Returns:
        ``lambda^2`` (a float, or an array of ``sigma_min``'s shape), units squared.

    Raises:
        InvalidInput: A negative or non-finite argument, or ``epsilon <= 0``.
    """
    if not (math.isfinite(lambda_max) and lambda_max >= 0):
        raise InvalidInput(f"lambda_max must be finite and >= 0, got {lambda_max!r}")
    if not (math.isfinite(epsilon) and epsilon > 0):
        raise InvalidInput(f"epsilon must be finite and > 0, got {epsilon!r}")
    s = as_floats(sigma_min, "sigma_min")
    if not np.isfinite(s).all() or (s < 0).any():
        raise InvalidInput(f"sigma_min must be finite and >= 0, got {sigma_min!r}")
    lam2 = np.where(s < epsilon, lambda_max**2 * (1.0 - (s / epsilon) ** 2), 0.0)
    return float(lam2) if lam2.ndim == 0 else lam2
