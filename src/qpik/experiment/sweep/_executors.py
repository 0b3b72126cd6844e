"""Where the runs of a sweep execute: this process, a local process pool, or Ray.

Every executor takes the run points and a callback, calls the callback with each run's
row as the run finishes (in completion order), and shares nothing with its workers but
the output folder: a point carries its resolved spec as text, a row comes back as a dict.
On ``KeyboardInterrupt`` an executor stops its workers (the rows already delivered stay)
and re-raises. ``task`` and ``error`` (default: a sweep's run and error rows) let other
batches (``qpik retarget`` over many motions) run on the same executors: ``task(point)``
returns a row, ``error(point, message)`` is the row of a point whose worker failed.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import socket
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from ..._errors import InvalidInput, shorten
from ._grid import RunPoint
from ._runner import error_row, run_point

OnRow = Callable[[dict[str, Any]], None]
Task = Callable[[Any], dict[str, Any]]
ErrorRow = Callable[[Any, str], dict[str, Any]]

RAY_CONNECT_TIMEOUT = 5.0
"""Seconds to wait for a Ray cluster's address to accept a connection [s]."""

LOCAL_RAY_OBJECT_STORE = 256 * 2**20
"""Object store of a ``--ray local`` cluster [bytes]: rows are small; Ray's default (30 %
of the memory) would reserve gigabytes of shared memory on a shared machine."""


RAY_RETRIES = 1
"""Times Ray runs a task again whose worker died (killed, out of memory, a lost node):
a run retried that then finishes is a normal row; one whose worker dies every time is an
error row (``Ray task failed: ...``), run again by a resumed sweep. A run that raises is
never retried: its exception is its row."""


def default_workers() -> int:
    """Worker processes by default: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def run_serial(points: Sequence[RunPoint], on_row: OnRow, *, task: Task = run_point) -> None:
    """Run every point in this process, one after the other (``workers=0``: debugging)."""
    for point in points:
        on_row(task(point))


WORKER_START_TIMEOUT = 60.0
"""Seconds a pool worker waits for the others to have started before it takes runs [s]."""


def _start_worker(barrier: Any) -> None:
    # Ctrl-C reaches the whole process group: the parent alone decides what stops.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Every worker takes runs from the moment all of them are up, so that one that
    # started first does not take every short run while the others still import.
    # (A worker that did not start breaks the barrier: the others go on without it.)
    with contextlib.suppress(threading.BrokenBarrierError):
        barrier.wait(WORKER_START_TIMEOUT)


def run_pool(
    points: Sequence[RunPoint],
    on_row: OnRow,
    *,
    workers: int,
    task: Task = run_point,
    error: ErrorRow = error_row,
) -> None:
    """Run the points on ``workers`` spawned processes, rows streamed back as runs finish.

    A worker that dies (killed, out of memory, a crash in native code) breaks the pool:
    its run and every run not yet started become error rows (a resumed sweep runs them).
    """
    before = set(multiprocessing.active_children())
    ctx = multiprocessing.get_context("spawn")
    # The pool starts one worker per submitted run up to ``workers``.
    barrier = ctx.Barrier(max(1, min(workers, len(points))))
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,
        initializer=_start_worker,
        initargs=(barrier,),
    )
    futures: dict[Future[dict[str, Any]], RunPoint] = {}
    try:
        futures = {pool.submit(task, p): p for p in points}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    row = fut.result()
                except Exception as err:
                    row = error(futures[fut], f"worker failed: {type(err).__name__}: {err}")
                on_row(row)
    except BaseException:
        for fut in futures:
            fut.cancel()
        # The workers of this pool only (children this process had before are left alone).
        for child in set(multiprocessing.active_children()) - before:
            child.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def run_ray(
    points: Sequence[RunPoint],
    on_row: OnRow,
    *,
    address: str,
    workers: int | None,
    task: Task = run_point,
    error: ErrorRow = error_row,
) -> None:
    """Run the points as Ray tasks (one per run), rows streamed back as tasks finish.

    Args:
        points: The runs.
        on_row: Called with each row.
        address: ``"local"`` starts a local cluster (``workers`` CPUs) for this sweep and
            stops it after; anything else is a cluster address (``HOST:PORT``,
            ``ray://HOST:PORT`` or ``auto``) to join.
        workers: CPUs of a local cluster (default: the cores).

    Raises:
        InvalidInput: Ray is not installed, or the address does not answer within
            :data:`RAY_CONNECT_TIMEOUT`.
    """
    try:
        import ray
    except ImportError:
        raise InvalidInput(
            "--ray needs Ray: pip install 'qpik[ray]' (or use the local process pool: omit --ray)"
        ) from None
    started = False
    if not ray.is_initialized():
        if address == "local":
            ray.init(
                num_cpus=workers or default_workers(),
                include_dashboard=False,
                object_store_memory=LOCAL_RAY_OBJECT_STORE,
                log_to_driver=False,
            )
        else:
            check_reachable(address)
            ray.init(address=address, log_to_driver=False)
        started = True
    remote = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(task)
    refs: dict[Any, RunPoint] = {}
    try:
        refs = {remote.remote(p): p for p in points}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    row = ray.get(ref)
                except Exception as err:
                    row = error(refs[ref], f"Ray task failed: {type(err).__name__}: {err}")
                on_row(row)
    except BaseException:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


def check_reachable(address: str, *, timeout: float = RAY_CONNECT_TIMEOUT) -> None:
    """Fail fast on a Ray address nothing listens on (Ray itself retries for a minute).

    Raises:
        InvalidInput: A malformed address, or no connection within ``timeout`` [s].
    """
    if address == "auto":
        return
    host_port = address.split("://", 1)[-1]
    host, sep, port_text = host_port.rpartition(":")
    if not sep or not host or not port_text.isdigit():
        raise InvalidInput(
            f"--ray {shorten(address, 80)!r}: expected HOST:PORT, ray://HOST:PORT, 'auto' or "
            "'local'"
        )
    try:
        with socket.create_connection((host.strip("[]"), int(port_text)), timeout=timeout):
            pass
    except OSError as err:
        reason = "timed out" if isinstance(err, TimeoutError) else (err.strerror or str(err))
        raise InvalidInput(
            f"--ray {shorten(address, 80)}: no Ray cluster answers there ({reason} within "
            f"{timeout:g} s); start one with 'ray start --head' or use --ray local"
        ) from None
