"""``qpik.solve_poses`` on the native thread pool: every solve of a list of targets in one
native call (``qpik._native.solve_many``, src/native/pose.cpp on src/native/batch.cpp's
pool), without the GIL and without Python between the solves.

Each worker thread has its own cached problem (its own ``MjData``) and runs whole solves
(:func:`qpik.solve_pose`'s native search, restarts included) taken in turn from a shared
counter; the results land at their input index. Target ``i``'s restarts draw from the
``i``-th child of ``numpy.random.SeedSequence(seed)`` (:mod:`qpik.ik.solve.seeds`), seeded
natively as numpy's PCG64 seeds from it, so each result equals ``solve_pose(model,
{frame: target_i}, seed=numpy.random.default_rng(child_i), ...)`` whatever the number of
workers. The targets are checked and converted for all at once (the usual kinds:
``mink.SE3`` poses, 3-vector positions), else one by one as ``solve_pose`` does.
"""

from __future__ import annotations

import importlib
import inspect
import threading
from collections.abc import Callable, Sequence
from typing import Any

import mink
import mujoco
import numpy as np

from ..._errors import InvalidInput
from .. import inputs
from ..backends.registry import resolve_name
from . import pose_native
from .pose_problem import cached_settings, initial_configuration, problem_for
from .pose_search import PoseResult
from .pose_targets import resolve_targets
from .seeds import child_states

__all__ = ["solve_many"]

_CHUNK = 256
"""Solves per native call while a progress bar is shown (it advances between calls)."""


def _solve_many() -> Any:
    try:
        return importlib.import_module("qpik._native").solve_many
    except (ImportError, AttributeError):
        return None


def solve_many(
    solve_pose: Callable[..., PoseResult],
    model: mujoco.MjModel,
    frame: str,
    items: Sequence[Any],
    *,
    q0: Any,
    seed: int | None,
    workers: int,
    options: dict[str, Any],
    done: Callable[[int], None] | None = None,
) -> list[PoseResult] | None:
    """``solve_poses``' results through the native pool, or None when it does not apply
    (no built extension, a QP backend the native search does not reproduce).

    Args:
        solve_pose: :func:`qpik.solve_pose` (its keywords and defaults are the options').
        model, frame, items, q0, seed, workers: As :func:`qpik.solve_poses` takes them.
        options: The other keywords of :func:`qpik.solve_pose`.
        done: Called with the number of solves finished after each native call.
    """
    native = _solve_many()
    if native is None or not items:
        return None
    bound = inspect.signature(solve_pose).bind(model, {}, q0=q0, **options)
    bound.apply_defaults()
    a = bound.arguments
    orientation_only = bool(a["orientation_only"])
    settings = cached_settings(
        a["method"],
        a["position_tolerance"],
        a["orientation_tolerance"],
        a["max_iterations"],
        a["max_restarts"],
        a["time_limit"],
        a["damping"],
        a["lm_gain"],
        a["stall_window"],
        a["stall_ratio"],
    )
    first = resolve_targets(model, {frame: items[0]}, orientation_only)[0]
    positions, quats = _targets(model, frame, items, orientation_only)
    frames = (
        (first.name, first.kind, first.fid, first.position is not None, first.quat is not None),
    )
    solver = resolve_name(a["solver"])
    n = len(items)
    slots = max(1, min(workers, n))
    searches = [
        pose_native.prepared(problem_for(model, frames, solver, slot=k + 1), settings)
        for k in range(slots)
    ]
    if any(s is None for s in searches):
        return None
    q_init = np.ascontiguousarray(np.broadcast_to(initial_configuration(model, q0), (n, model.nq)))
    words = child_states(seed, n)
    q_out = np.empty((n, model.nq))
    out = np.empty((n, 9))
    pipelined = slots > 1 and n >= 4 * _CHUNK
    step = _CHUNK if done is not None else max(_CHUNK, -(-n // 16)) if pipelined else n
    chunks = [(lo, min(n, lo + step)) for lo in range(0, n, step)]

    def solve(lo: int, hi: int) -> None:
        native(
            searches,
            q_init[lo:hi],
            positions[lo:hi],
            quats[lo:hi],
            settings.time_limit,
            words[lo:hi],
            q_out[lo:hi],
            out[lo:hi],
        )

    results: list[PoseResult] = []
    if not pipelined:
        for lo, hi in chunks:
            solve(lo, hi)
            _results(settings, q_out[lo:hi], out[lo:hi], results)
            if done is not None:
                done(hi - lo)
        return results
    # With several workers the results of a chunk are built while the pool solves the
    # next: a thread makes the native calls (each releases the GIL for its solves).
    ready = [threading.Event() for _ in chunks]
    failed: list[BaseException] = []

    def feed() -> None:
        try:
            for (lo, hi), event in zip(chunks, ready, strict=True):
                solve(lo, hi)
                event.set()
        except BaseException as err:  # raised by the caller below
            failed.append(err)
            for event in ready:
                event.set()

    feeder = threading.Thread(target=feed, name="qpik-solve_poses", daemon=True)
    feeder.start()
    try:
        for (lo, hi), event in zip(chunks, ready, strict=True):
            event.wait()
            if failed:
                break
            _results(settings, q_out[lo:hi], out[lo:hi], results)
            if done is not None:
                done(hi - lo)
    finally:
        feeder.join()
    if failed:
        raise failed[0]
    return results


def _results(
    settings: Any, q_block: np.ndarray, out: np.ndarray, results: list[PoseResult]
) -> None:
    """The PoseResults of one block of solves (q (k, nq), the native numbers (k, 9)),
    appended to ``results``; ``q_block`` becomes read-only (each result's q a row)."""
    q_block.flags.writeable = False
    message = pose_native.outcome_message
    said: dict[tuple[float, ...], str] = {}  # the converged messages differ only by counts
    new = object.__new__
    for q_i, row in zip(q_block, out.tolist(), strict=True):
        ok, stop, iters, restarts, pos, rot, failed, _, t = row
        if ok:
            key = (iters, restarts)
            text = said.get(key)
            if text is None:
                text = said[key] = message(
                    settings, True, 0, int(iters), int(restarts), 0, 0, False
                )
        else:
            text = message(
                settings, False, int(stop), int(iters), int(restarts), pos, rot, failed != 0.0
            )
        r = new(PoseResult)  # the fields set as PoseResult's frozen __init__ sets them
        r.__dict__.update(
            success=ok != 0.0,
            q=q_i,
            iterations=int(iters),
            restarts=int(restarts),
            position_error=pos,
            orientation_error=rot,
            time=t,
            message=text,
        )
        results.append(r)


def _quaternion_norms(q: np.ndarray) -> np.ndarray:
    """``mujoco.mju_norm`` of each row of q (n, 4), for all at once: MuJoCo sums the squares
    as (q0^2 + q2^2) + (q1^2 + q3^2) (its vectorized dot product's order). Checked against
    ``mju_norm`` on the first rows; row by row should they ever differ."""
    sq = q * q
    norms = np.sqrt((sq[:, 0] + sq[:, 2]) + (sq[:, 1] + sq[:, 3]))
    check = min(len(q), 4)
    if all(mujoco.mju_norm(q[i]) == norms[i] for i in range(check)):
        return norms
    return np.array([mujoco.mju_norm(r) for r in q])


def _targets(
    model: mujoco.MjModel, frame: str, items: Sequence[Any], orientation_only: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 1, 3) [m] and unit quaternions (n, 1, 4) wxyz of every item, as
    ``resolve_targets`` makes them (zeros where a kind of target is absent); raises what
    it raises for the first bad item."""
    n = len(items)
    positions, quats = np.zeros((n, 1, 3)), np.zeros((n, 1, 4))
    if not orientation_only and all(type(t) is mink.SE3 for t in items):
        try:
            arr = np.concatenate([t.wxyz_xyz for t in items]).astype(np.float64, copy=False)
        except ValueError:
            arr = np.zeros(0)
        arr = arr.reshape(n, 7) if arr.size == 7 * n else arr
        if arr.shape == (n, 7) and np.isfinite(arr).all():
            norms = _quaternion_norms(arr[:, :4])
            if (norms >= inputs.QUAT_MIN_NORM).all():  # what _split_target's fast path does
                quats[:, 0] = arr[:, :4] / norms[:, None]
                positions[:, 0] = arr[:, 4:]
                return positions, quats
    elif not orientation_only and not any(isinstance(t, (mink.SE3, mink.SO3)) for t in items):
        try:
            arr = np.asarray(items, dtype=np.float64)
        except (TypeError, ValueError):
            arr = np.zeros(0)
        if arr.shape == (n, 3) and np.isfinite(arr).all():
            positions[:, 0] = arr
            return positions, quats
    kinds = None
    for i, item in enumerate(items):  # one by one, as solve_pose checks them
        t = resolve_targets(model, {frame: item}, orientation_only)[0]
        kind = (t.position is not None, t.quat is not None)
        if kinds is not None and kind != kinds:
            raise InvalidInput(
                f"solve_poses: target {i} is not the same kind of target as target 0 "
                "(a pose, a position or an orientation for every target)"
            )
        kinds = kind
        if t.position is not None:
            positions[i, 0] = t.position
        if t.quat is not None:
            quats[i, 0] = t.quat
    return positions, quats
