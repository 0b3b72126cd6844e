"""One run of a sweep, as a worker process (or a Ray task) runs it: the point's resolved
spec read by the spec reader, ticked by the one run loop (:func:`..loop.run`), and turned
into a row of the sweep table. A run that raises is a row too (``status = "error"``)."""

from __future__ import annotations

import json
import os
import socket
import time
from collections.abc import Mapping
from enum import Enum
from pathlib import Path
from typing import Any

from ..._errors import shorten
from ..._files import atomic_write
from ..._status import Status

ROW_FILE = "sweep_row.json"
"""A finished run's row, in its run directory (what a resumed sweep reads back)."""


class RunStatus(str, Enum):
    """The outcome of one run of a sweep."""

    PASSED = "passed"
    """Ran; every acceptance criterion passed."""
    FAILED = "failed"
    """Ran; an acceptance criterion failed."""
    ERROR = "error"
    """Raised (the message is in the row's ``error``); run again by a resumed sweep."""


FINISHED = (RunStatus.PASSED.value, RunStatus.FAILED.value)
"""Statuses a resumed sweep keeps (an error is run again)."""


def run_point(point: Any) -> dict[str, Any]:
    """Run one :class:`~._grid.RunPoint` and return its row (never raises for the run's
    own faults: an exception inside the run is the row's ``error``)."""
    from ..loop import run
    from ..specfile import loads_spec

    started = time.perf_counter()
    row = base_row(point)
    out = Path(point.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        spec_file = out / "spec.toml"
        atomic_write(spec_file, point.toml)
        spec = loads_spec(point.toml, source=point.path, check_model=False)
        result = run(spec, out=out, progress=False, plots=point.plots)
        # run() copies the spec's source file; the run's copy is the resolved spec.
        atomic_write(spec_file, point.toml)
        row.update(metrics_row(result.metrics))
        row["status"] = (RunStatus.PASSED if result.passed else RunStatus.FAILED).value
    except Exception as err:
        row["status"] = RunStatus.ERROR.value
        row["error"] = shorten(f"{type(err).__name__}: {err}", 500)
    row["wall_time"] = time.perf_counter() - started
    if row["status"] in FINISHED:
        try:
            atomic_write(out / ROW_FILE, json.dumps(row, allow_nan=False, default=str))
        except (OSError, ValueError) as err:
            row["status"] = RunStatus.ERROR.value
            row["error"] = shorten(f"cannot write {ROW_FILE}: {err}", 500)
    return row


def base_row(point: Any, **extra: Any) -> dict[str, Any]:
    """The columns a row has whatever happened: the point, where and who ran it."""
    row: dict[str, Any] = {
        "run_id": point.run_id,
        "spec": point.spec,
        "repeat": point.repeat,
        **dict(point.values),
        "status": RunStatus.ERROR.value,
        "passed": False,
        "error": "",
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "out": point.out,
    }
    row.update(extra)
    return row


def error_row(point: Any, message: str) -> dict[str, Any]:
    """The row of a run that never returned one (a worker that died, a lost Ray task)."""
    row = base_row(point, error=shorten(message, 500), wall_time=None)
    row["host"] = ""
    row["pid"] = None
    return row


def metrics_row(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The headline columns of a run's ``metrics.json``: every acceptance criterion
    (``pass:<criterion>``), max and RMS of every error channel, tick time median and p99,
    status counts, limit violations, ticks."""
    row: dict[str, Any] = {"passed": bool(metrics["acceptance"]["passed"])}
    for c in metrics["acceptance"]["criteria"]:
        row[f"pass:{c['name']}"] = bool(c["passed"])
    for channel, e in metrics["errors"].items():
        row[f"max_error[{channel}]"] = e["max"]
        row[f"rms_error[{channel}]"] = e["rms"]
    row["tick_median"] = metrics["tick_time"]["median"]
    row["tick_p99"] = metrics["tick_time"]["p99"]
    row["solve_p99"] = metrics["solve_time"]["p99"]
    counts = metrics["status_counts"]
    for s in Status:
        row[f"ticks:{s.value}"] = int(counts.get(s.value, 0))
    row["non_ok_ticks"] = metrics["non_ok_ticks"]
    row["joint_limit_violations"] = metrics["joint_limits"]["violations"]
    row["velocity_limit_violations"] = metrics["velocity_limits"]["violations"]
    row["ticks"] = metrics["ticks"]
    row["mode"] = metrics.get("mode")
    row["solver"] = metrics.get("solver")
    row["loop_time"] = metrics.get("wall_time")
    return row
