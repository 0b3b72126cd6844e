"""``qpik.solve_pose``: inverse kinematics to convergence, with joint limits as hard bounds.

Each iteration linearizes the frame errors at ``q`` and solves one small QP in the joint
step ``dq`` (tangent space, (nv,)):

.. code-block:: text

    minimize    0.5 |J dq - e|^2 + 0.5 lambda |dq|^2
    subject to  q_min - q <= dq <= q_max - q      (limited hinge and slide joints)

``e`` stacks, per frame, the world position error ``p_target - p`` [m] and the world
rotation error ``log(R_target R^T)`` [rad]; ``J`` the frame Jacobians (6 rows a full pose,
3 a position or orientation target). The method chooses ``lambda``:

- Newton-Raphson (``"nr"``): ``lambda = 1e-10`` (only so the QP is strictly convex; the
  step is the pseudo-inverse step);
- damped least squares (``"dls"``): a constant ``lambda = damping``;
- Levenberg-Marquardt (``"lm"``, the default): ``lambda = lm_gain |e|^2 + damping``, the
  error-adaptive damping of Sugihara (2011, "Solvability-unconcerned inverse kinematics
  by the Levenberg-Marquardt method"): strong far from the target, vanishing near it, so
  the last iterations converge quadratically.

The QP is solved exactly: when the unconstrained minimizer lies inside the bounds it *is*
the QP's solution (computed with one ``(m, m)`` solve); otherwise the bounded QP goes to a
qpik backend (:func:`qpik.make_backend`, daqp by default). The joint limits therefore
hold after every iteration, not only at the end. (A :class:`qpik.Controller` stepped with
``dt = 1`` solves the same QP but also assembles the velocity limits and the safety
checks of a control tick; its time per iteration is measured against this loop's by
``benchmarks/bench_ik.py``, see ``docs/solve_pose.md``.)

A search that has not converged within ``max_iterations``, or stalls (its error shrank by
less than ``stall_ratio`` over ``stall_window`` iterations), restarts from a configuration
drawn uniformly within the joint limits, up to ``max_restarts`` times and within
``time_limit``. The best configuration seen is returned, so an unreachable target gives
``success=False`` with the closest configuration found and its error.

The built problem (a private ``MjData``, frame ids, the limit table, preallocated arrays,
the backend) is cached per model, frames (with their kinds of target) and backend, weakly
keyed by the model. Because the problem owns that ``MjData``, calls on the same model
must not run concurrently (use one model per thread).
"""

from __future__ import annotations

import itertools
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import mujoco
import numpy as np

from ..._errors import InvalidInput
from .. import inputs
from ..backends.registry import resolve_name
from .pose_batch import solve_many
from .pose_problem import (
    DEFAULT_ORIENTATION_TOLERANCE,
    DEFAULT_POSITION_TOLERANCE,
    Method,
    cached_settings,
    clear_cache,
    initial_configuration,
    problem_for,
)
from .pose_search import PoseResult, search
from .pose_targets import resolve_targets

__all__ = ["Method", "PoseResult", "clear_cache", "solve_pose", "solve_poses"]


def solve_pose(
    model: mujoco.MjModel,
    targets: Mapping[str, Any],
    *,
    q0: Any = None,
    orientation_only: bool = False,
    method: Method | str = Method.LM,
    position_tolerance: float = DEFAULT_POSITION_TOLERANCE,
    orientation_tolerance: float = DEFAULT_ORIENTATION_TOLERANCE,
    max_iterations: int = 100,
    max_restarts: int = 50,
    time_limit: float = 1.0,
    seed: int | np.random.Generator | None = 0,
    damping: float | None = None,
    lm_gain: float = 0.1,
    stall_window: int = 5,
    stall_ratio: float = 0.5,
    solver: str = "daqp",
) -> PoseResult:
    """Find a configuration that puts each frame at its target, within the joint limits.

    Args:
        model: The MuJoCo model.
        targets: Frame name -> target. A frame is a site, body or geom of the model (looked
            up in that order, as in specs). A target is a ``mink.SE3`` (full pose, world
            frame), a 3-vector (position only [m]) or, with ``orientation_only``, a
            ``mink.SE3`` whose translation is ignored (or a ``mink.SO3``).
        q0: Initial guess (nq,); default: the model's first keyframe, else ``qpos0``.
            Clipped into the joint limits.
        orientation_only: Follow only the orientation of every ``mink.SE3`` target.
        method: ``"lm"`` (Levenberg-Marquardt, default), ``"dls"`` (damped least
            squares) or ``"nr"`` (Newton-Raphson); see :class:`Method`.
        position_tolerance: Success when every position error is at most this [m].
        orientation_tolerance: ... and every orientation error at most this [rad].
        max_iterations: Iterations per search (the first and each restart), >= 1.
        max_restarts: Random restarts after the first search, >= 0.
        time_limit: Wall-clock budget of the whole solve [s]; the best configuration found
            by then is returned.
        seed: Seed (or ``numpy.random.Generator``) of the restarts' random configurations;
            the same seed gives the same result.
        damping: ``lambda`` of DLS, and LM's floor added to ``lm_gain |e|^2``
            [m^2 or rad^2]; default 1e-4 for DLS, 1e-6 for LM. Ignored by NR.
        lm_gain: LM's gain on the squared error norm [1 / (m^2 or rad^2)].
        stall_window: Iterations over which a search must make progress, >= 1.
        stall_ratio: A search whose error did not shrink below this fraction of its value
            ``stall_window`` iterations earlier restarts (0 < ratio <= 1).
        solver: QP backend for the iterations whose step meets a joint limit.

    Returns:
        A :class:`PoseResult`.

    Raises:
        InvalidTarget: A non-finite, wrongly shaped target, or a zero quaternion.
        FrameNotFound: A frame the model lacks (the message lists the frames).
        InvalidState: A non-finite or wrongly shaped ``q0``.
        InvalidInput: Out-of-range settings, no targets, an unknown method.
        BackendUnavailable: Unknown or missing ``solver``.
    """
    start = time.perf_counter()
    resolved = resolve_targets(model, targets, orientation_only)
    settings = cached_settings(
        method,
        position_tolerance,
        orientation_tolerance,
        max_iterations,
        max_restarts,
        time_limit,
        damping,
        lm_gain,
        stall_window,
        stall_ratio,
    )
    frames = tuple(
        (t.name, t.kind, t.fid, t.position is not None, t.quat is not None) for t in resolved
    )
    problem = problem_for(model, frames, resolve_name(solver), slot=_slot())
    if not (seed is None or isinstance(seed, (int, np.integer, np.random.Generator))) or (
        isinstance(seed, bool)
    ):
        raise InvalidInput(f"seed must be an int, a numpy Generator or None, got {seed!r}")
    return search(problem, resolved, initial_configuration(model, q0), settings, seed, start)


_WORKER = threading.local()
"""Which of ``solve_poses``' worker threads runs here: its own cached problems (each has a
private ``MjData``), so solves in different threads never share one."""


def _slot() -> int:
    return int(getattr(_WORKER, "slot", 0))


def solve_poses(
    model: mujoco.MjModel,
    frame: str,
    targets: Iterable[Any],
    *,
    q0: Any = None,
    seed: int | None = 0,
    workers: int | None = None,
    progress: bool | None = None,
    **options: Any,
) -> list[PoseResult]:
    """:func:`solve_pose` for many targets of one frame, on ``workers`` threads.

    The solves run on qpik's native thread pool (:mod:`qpik.ik.solve.pose_batch`): one
    native call for all of them, without the GIL and without Python between them (with a
    QP backend the native search does not reproduce, Python threads run
    :func:`solve_pose` instead). Target
    ``i``'s restarts draw from its own random stream, the ``i``-th child of
    ``numpy.random.SeedSequence(seed)``: each result equals ``solve_pose(model, {frame:
    target_i}, seed=numpy.random.default_rng(child_i), ...)``, whatever the number of
    workers and whichever thread solves it (results stay in input order).

    Args:
        model: The MuJoCo model.
        frame: The frame (site, body or geom) every target is for.
        targets: Targets as :func:`solve_pose` takes them (``mink.SE3`` or 3-vectors).
        q0: Initial guess of every solve (default as in :func:`solve_pose`).
        seed: Seed of the targets' random streams: the same seed and targets give the
            same results; None: fresh entropy.
        workers: Threads (>= 1; default None: every core of the machine). Each has its
            own cached problem per frame; more workers than cores only add switching.
        progress: Show a progress bar on stderr; None: only for 100 targets or more and
            when stderr is a terminal.
        **options: Every other keyword of :func:`solve_pose`.

    Returns:
        One :class:`PoseResult` per target, in order.

    Raises:
        InvalidInput: ``workers`` not an int >= 1, or a bad option (as in
            :func:`solve_pose`).
    """
    items = list(targets)
    n_workers = _cores() if workers is None else inputs.count("workers", workers)
    if isinstance(seed, bool) or not (seed is None or isinstance(seed, (int, np.integer))):
        raise InvalidInput(f"seed must be an int or None, got {seed!r}")
    if progress is None:
        progress = len(items) >= 100 and sys.stderr.isatty()

    if not progress:
        found = solve_many(
            solve_pose, model, frame, items, q0=q0, seed=seed, workers=n_workers, options=options
        )
        if found is not None:
            return found
    streams = np.random.SeedSequence(seed).spawn(len(items))  # for solve_pose on threads

    def one(i: int) -> PoseResult:
        rng = np.random.default_rng(streams[i])
        return solve_pose(model, {frame: items[i]}, q0=q0, seed=rng, **options)

    if not progress:
        return _map(one, len(items), n_workers, None)
    from rich.console import Console
    from rich.progress import Progress

    with Progress(console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(f"solve_poses {frame}", total=len(items))
        found = solve_many(
            solve_pose,
            model,
            frame,
            items,
            q0=q0,
            seed=seed,
            workers=n_workers,
            options=options,
            done=lambda k: bar.advance(task, k),
        )
        if found is not None:
            return found
        return _map(one, len(items), n_workers, lambda: bar.advance(task))


def _cores() -> int:
    try:
        from qpik._native import hardware_threads
    except ImportError:  # a stale build: the machine's count as Python sees it
        import os

        return os.cpu_count() or 1
    return int(hardware_threads())


def _map(
    one: Callable[[int], PoseResult],
    n: int,
    workers: int,
    done: Callable[[], None] | None,
) -> list[PoseResult]:
    """``[one(i) for i in range(n)]`` on ``workers`` threads (each with its own slot of
    cached problems), in order; the first error is raised after every thread stopped."""
    workers = max(1, min(workers, n))
    if workers == 1:
        out = []
        for i in range(n):
            out.append(one(i))
            if done is not None:
                done()
        return out
    results: list[PoseResult | None] = [None] * n
    counter = itertools.count()
    lock = threading.Lock()
    errors: list[BaseException] = []

    def work(slot: int) -> None:
        _WORKER.slot = slot
        try:
            while not errors:
                with lock:
                    i = next(counter)
                if i >= n:
                    return
                results[i] = one(i)
                if done is not None:
                    with lock:
                        done()
        except BaseException as err:  # handed to the caller below
            errors.append(err)

    threads = [
        threading.Thread(target=work, args=(slot,), name=f"qpik-solve_poses-{slot}")
        for slot in range(1, workers + 1)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return [r for r in results if r is not None]
