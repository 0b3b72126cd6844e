"""Monte-Carlo sampling of a workspace (step 1 of :mod:`._workspace`'s method).

Joint values uniform within the limits; per sample the frame's position, its x and z axes,
and the Gram matrix ``Jp Jp^T`` of its translational Jacobian. A DH chain is sampled in
vectorised chunks (numpy); a MuJoCo model one sample at a time through ``mj_kinematics``,
``mj_comPos`` and ``mj_jacSite`` (or ``mj_jacBody``/``mj_jacGeom``) on one ``MjData``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from .._errors import InvalidInput
from ..model.frames import FrameKind, kind_info, resolve_frame
from ._dh import DHTable, as_floats
from ._jacobian import pose_and_jacobian

Progress = Callable[[int, int], None]
"""``progress(done, total)``: called after each chunk of samples."""

CHUNK = 65536
"""Samples per vectorised chunk of a DH chain (bounded memory at any sample count)."""


@dataclass(frozen=True, eq=False)
class WorkspaceSamples:
    """The sampled frame poses (N samples) and what they came from."""

    points: np.ndarray
    """(N, 3) world positions of the frame [m]."""
    x_axis: np.ndarray
    """(N, 3) world direction of the frame's x axis."""
    z_axis: np.ndarray
    """(N, 3) world direction of the frame's z axis."""
    gram: np.ndarray
    """(N, 3, 3) ``Jp Jp^T`` of the (3, n) translational Jacobian Jp [m^2/rad^2]: its
    manipulability in any subspace B is ``sqrt(det(B^T G B))``."""
    ranges: np.ndarray
    """(n, 2) joint ranges sampled [rad] or [m]."""
    joint_names: tuple[str, ...]
    """The sampled joints."""
    frame: str
    """The frame sampled."""
    source: str
    """The model or table name."""
    seconds: float
    """Wall-clock time of the sampling [s]."""


def _ranges(given: Any, default: np.ndarray, revolute: np.ndarray, full_range: bool) -> np.ndarray:
    """The (n, 2) ranges to sample: ``given``, or the limits (revolute joints over
    [-pi, pi] with ``full_range``)."""
    if given is not None and full_range:
        raise InvalidInput("give ranges or full_range=True, not both")
    if given is None:
        if full_range:
            default = default.copy()
            default[revolute] = (-math.pi, math.pi)
        return default
    arr = as_floats(given, "ranges")
    if arr.shape != default.shape or not np.isfinite(arr).all() or (arr[:, 0] >= arr[:, 1]).any():
        raise InvalidInput(
            f"ranges must be finite (lower < upper) with shape {default.shape}, got {given!r}"
        )
    return arr


def _check_samples(samples: Any) -> int:
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise InvalidInput(f"samples must be a positive integer, got {samples!r}")
    return int(samples)


def _gram(Jp: np.ndarray) -> np.ndarray:
    """(N, 3, 3) ``Jp Jp^T`` of (N, 3, n) Jacobians."""
    return Jp @ np.swapaxes(Jp, 1, 2)


def sample_dh_workspace(
    table: DHTable,
    *,
    samples: int,
    frame: int | str = "tool",
    ranges: Any = None,
    full_range: bool = False,
    seed: int = 0,
    progress: Progress | None = None,
) -> WorkspaceSamples:
    """Sample a DH chain's workspace (vectorised, in chunks of :data:`CHUNK`).

    Args:
        table: The chain.
        samples: Number of joint-space samples N.
        frame: DH frame number or ``"tool"``.
        ranges: (n, 2) joint ranges [rad] or [m] to sample instead of the table's limits
            (an unlimited revolute joint is sampled over [-pi, pi]).
        full_range: Sample every revolute joint over [-pi, pi] instead of its limits.
        seed: Seed of the random generator.
        progress: Called as ``progress(done, total)`` after each chunk.

    Raises:
        InvalidInput: Bad arguments, or a prismatic joint without limits.
    """
    n = _check_samples(samples)
    k = table.frame_index(frame)
    lim = _ranges(ranges, table.limits(), table.revolute, full_range)
    rng = np.random.default_rng(seed)
    points, xs, zs = (np.empty((n, 3)) for _ in range(3))
    grams = np.empty((n, 3, 3))
    start = time.perf_counter()
    for lo in range(0, n, CHUNK):
        hi = min(n, lo + CHUNK)
        q = rng.uniform(lim[:, 0], lim[:, 1], size=(hi - lo, table.n))
        T, J = pose_and_jacobian(table, q, frame=k)
        points[lo:hi], xs[lo:hi], zs[lo:hi] = T[:, :3, 3], T[:, :3, 0], T[:, :3, 2]
        grams[lo:hi] = _gram(J[:, :3])
        if progress is not None:
            progress(hi, n)
    name = "tool" if k == table.n + 1 else f"frame{k}"
    return WorkspaceSamples(
        points, xs, zs, grams, lim, table.joint_names, name, table.name, time.perf_counter() - start
    )


def sample_model_workspace(
    model: mujoco.MjModel,
    frame: str,
    *,
    samples: int,
    kind: FrameKind | str = FrameKind.SITE,
    ranges: Any = None,
    full_range: bool = False,
    seed: int = 0,
    progress: Progress | None = None,
    name: str = "",
) -> WorkspaceSamples:
    """Sample a MuJoCo model's workspace through MuJoCo's own kinematics.

    Hinge and slide joints are sampled uniformly within their ranges (an unlimited hinge
    over [-pi, pi]); free and ball joints stay at ``qpos0``.

    Args:
        model: Any MuJoCo model.
        frame: Name of the frame (site, body or geom).
        samples: Number of samples N.
        kind: ``"site"``, ``"body"`` or ``"geom"``.
        ranges: (n, 2) ranges of the sampled joints (in joint order) instead of theirs.
        full_range: Sample every hinge over [-pi, pi] instead of its range.
        seed: Seed of the random generator.
        progress: Called as ``progress(done, total)`` every few thousand samples.
        name: Model name for the result (default the model's own).

    Raises:
        FrameNotFound: No such frame. InvalidInput: no hinge or slide joint, an unlimited
            slide joint, or bad arguments.
    """
    n = _check_samples(samples)
    info = kind_info(kind)
    fid = resolve_frame(model, frame, getattr(kind, "value", kind))
    joints = [
        j
        for j in range(model.njnt)
        if int(model.jnt_type[j])
        in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    ]
    if not joints:
        raise InvalidInput("the model has no hinge or slide joint to sample")
    default = np.empty((len(joints), 2))
    names = []
    for i, j in enumerate(joints):
        jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        names.append(jname)
        if model.jnt_limited[j]:
            default[i] = model.jnt_range[j]
        elif int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE):
            default[i] = (-math.pi, math.pi)
        else:
            raise InvalidInput(f"slide joint {jname!r} has no range to sample")
    hinge = np.array([int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE) for j in joints])
    lim = _ranges(ranges, default, hinge, full_range)
    qadr = np.array([model.jnt_qposadr[j] for j in joints])
    dadr = np.array([model.jnt_dofadr[j] for j in joints])
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    points, xs, zs = (np.empty((n, 3)) for _ in range(3))
    grams = np.empty((n, 3, 3))
    pos, mat = getattr(data, info.xpos), getattr(data, info.xmat)
    kinematics, com, jacobian = mujoco.mj_kinematics, mujoco.mj_comPos, info.jacobian
    step = 4096
    start = time.perf_counter()
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        Q = np.tile(model.qpos0, (hi - lo, 1))
        Q[:, qadr] = rng.uniform(lim[:, 0], lim[:, 1], size=(hi - lo, len(joints)))
        J = np.empty((hi - lo, 3, model.nv))
        P, M = np.empty((hi - lo, 3)), np.empty((hi - lo, 9))
        qpos = data.qpos
        # The one per-sample loop: MuJoCo's kinematics on one MjData (no Python arithmetic).
        for s in range(hi - lo):
            qpos[:] = Q[s]
            kinematics(model, data)
            com(model, data)
            jacobian(model, data, J[s], None, fid)
            P[s] = pos[fid]
            M[s] = mat[fid]
        points[lo:hi], xs[lo:hi], zs[lo:hi] = P, M[:, 0::3], M[:, 2::3]
        grams[lo:hi] = _gram(J[:, :, dadr])
        if progress is not None:
            progress(hi, n)
    return WorkspaceSamples(
        points,
        xs,
        zs,
        grams,
        lim,
        tuple(names),
        str(frame),
        name or "model",
        time.perf_counter() - start,
    )
