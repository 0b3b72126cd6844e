"""Many motions at once: ``qpik retarget FOLDER|FILES... --out DIR`` on the sweep executors.

Every motion (a ``.bvh`` or keypoint ``.npz``; a folder gives those it holds, recursively)
is one run: :func:`retarget_point` retargets it and writes its usual files into
``DIR/runs/<run id>/`` (``motion.npz``, ``motion.csv``, ``metrics.json``, plots) and its
row into ``row.json`` there. The runs go to the executors ``qpik sweep`` uses (this
process, a spawned process pool, or Ray tasks: :mod:`qpik.experiment.sweep._executors`),
and the rows become ``DIR/retarget.csv``, one row per motion with the quality figures.
A motion that fails (a malformed file, a map that does not fit it, a worker that died)
is an error row with the one-line message, never the end of the batch.

Resuming: the run id is the motion's file name plus a hash of its absolute path, size
and modification time and of the settings (robot, map, options), so running the same
command again skips every motion whose ``row.json`` says ``ok`` and redoes the missing
and failed ones (``fresh=True``: redo all); an edited motion gets a new id.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from .._errors import InvalidInput, shorten
from .._files import atomic_write

TABLE_FILE = "retarget.csv"
"""The batch's table, in its output directory."""
ROW_FILE = "row.json"
"""A finished motion's row, in its run directory (what a rerun reads back)."""
SUFFIXES = (".bvh", ".npz")
"""Files a folder contributes."""
OK, ERROR = "ok", "error"
COLUMNS = [
    "run_id",
    "motion",
    "status",
    "error",
    "frames",
    "fps",
    "scale",
    "keypoint_rms_mean",
    "keypoint_rms_max",
    "stance_skating_max",
    "floor_penetration_max",
    "joint_limit_violations",
    "velocity_limit_violations",
    "sign_changes_max",
    "sign_changes_joint",
    "non_ok_ticks",
    "frames_per_second",
    "wall_time",
    "host",
    "pid",
    "out",
]
"""The table's columns: lengths [m], speeds [m/s], sign changes [1/s]."""


@dataclass(frozen=True)
class MotionPoint:
    """One motion of a batch (picklable: it goes to a worker process or a Ray task)."""

    run_id: str
    motion: str
    robot: str
    mapping: str
    out: str
    up: str = "auto"
    unit: str = "auto"
    iterations: int | None = None
    plots: bool = True


def find_motions(inputs: Sequence[str | Path]) -> list[Path]:
    """The motion files of ``inputs`` (files as given, folders searched recursively for
    ``.bvh`` and ``.npz``), sorted within each folder, duplicates dropped.

    Raises:
        InvalidInput: An input that does not exist, or no motion at all.
    """
    found: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            found += sorted(f for f in p.rglob("*") if f.is_file() and f.suffix.lower() in SUFFIXES)
        elif p.is_file():
            found.append(p)
        else:
            raise InvalidInput(f"{shorten(str(item), 200)}: no such motion file or folder")
    unique = list(dict.fromkeys(f.absolute() for f in found))
    if not unique:
        raise InvalidInput(
            f"no motion (.bvh or .npz) in {', '.join(shorten(str(i), 80) for i in inputs)}"
        )
    return unique


def _run_id(motion: Path, settings: str) -> str:
    try:
        st = motion.stat()
        stamp = f"{st.st_size}:{st.st_mtime_ns}"
    except OSError:
        stamp = "?"
    digest = hashlib.sha1(f"{motion}|{stamp}|{settings}".encode()).hexdigest()[:10]
    stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in motion.stem)[:60]
    return f"{stem}-{digest}"


def plan(
    inputs: Sequence[str | Path],
    robot: str,
    mapping: str,
    *,
    out: Path,
    up: str = "auto",
    unit: str = "auto",
    iterations: int | None = None,
    plots: bool = True,
) -> list[MotionPoint]:
    """One :class:`MotionPoint` per motion of ``inputs`` (see :func:`find_motions`)."""
    settings = json.dumps([str(robot), str(mapping), up, unit, iterations])
    return [
        MotionPoint(
            run_id=(rid := _run_id(m, settings)),
            motion=str(m),
            robot=str(robot),
            mapping=str(mapping),
            out=str(out / "runs" / rid),
            up=up,
            unit=unit,
            iterations=iterations,
            plots=plots,
        )
        for m in find_motions(inputs)
    ]


def _row(point: MotionPoint, **extra: Any) -> dict[str, Any]:
    row: dict[str, Any] = {
        "run_id": point.run_id,
        "motion": point.motion,
        "status": ERROR,
        "error": "",
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "out": point.out,
    }
    row.update(extra)
    return row


def error_row(point: MotionPoint, message: str) -> dict[str, Any]:
    """The row of a motion whose worker never returned one (it died, a lost Ray task)."""
    return _row(point, error=shorten(message, 500), host="", pid=None)


def metrics_row(m: dict[str, Any]) -> dict[str, Any]:
    """The table's figures of a run's ``metrics.json``."""
    rms = [v["rms"] for v in m["keypoints"].values() if "rms" in v]
    return {
        "frames": m["frames"],
        "fps": m["fps"],
        "scale": m["scale"],
        "keypoint_rms_mean": m["keypoint_rms_mean"],
        "keypoint_rms_max": max(rms) if rms else None,
        "stance_skating_max": m["stance_skating"]["max"],
        "floor_penetration_max": m["floor_penetration"]["max"],
        "joint_limit_violations": m["joint_limit_violations"]["count"],
        "velocity_limit_violations": m["velocity_limit_violations"]["count"],
        "sign_changes_max": m["command_sign_changes_per_s"]["max"],
        "sign_changes_joint": m["command_sign_changes_per_s"]["joint"],
        "non_ok_ticks": sum(n for s, n in m["statuses"].items() if s != "OK"),
        "frames_per_second": m["frames_per_second"],
    }


def retarget_point(point: MotionPoint) -> dict[str, Any]:
    """Retarget one motion, write its files and its row; return the row (a motion that
    raises is an error row, never an exception)."""
    from ._output import write_outputs
    from ._solve import retarget

    started = time.perf_counter()
    row = _row(point)
    try:
        result = retarget(
            point.motion,
            point.robot,
            point.mapping,
            up=point.up,  # type: ignore[arg-type]
            unit=point.unit,  # type: ignore[arg-type]
            iterations=point.iterations,
        )
        write_outputs(result, point.out, plots=point.plots)
        row.update(metrics_row(result.metrics))
        row["status"] = OK
    except Exception as err:
        row["error"] = shorten(f"{type(err).__name__}: {err}", 500)
    row["wall_time"] = time.perf_counter() - started
    if row["status"] == OK:
        try:
            atomic_write(Path(point.out) / ROW_FILE, json.dumps(row, allow_nan=False))
        except (OSError, ValueError) as err:
            row["status"] = ERROR
            row["error"] = shorten(f"cannot write {ROW_FILE}: {err}", 500)
    return row


def finished_rows(points: Sequence[MotionPoint]) -> dict[str, dict[str, Any]]:
    """Rows of motions an earlier batch finished (same id, status ``ok``)."""
    found: dict[str, dict[str, Any]] = {}
    for p in points:
        try:
            row = json.loads((Path(p.out) / ROW_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(row, dict) and row.get("run_id") == p.run_id and row.get("status") == OK:
            found[p.run_id] = row
    return found


def write_table(rows: Sequence[dict[str, Any]], out: Path) -> Path:
    """Write ``retarget.csv`` (atomically), rows ordered by motion."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in sorted(rows, key=lambda r: (str(r.get("motion")), str(r.get("run_id")))):
        writer.writerow({c: "" if row.get(c) is None else row.get(c) for c in COLUMNS})
    path = out / TABLE_FILE
    atomic_write(path, buf.getvalue())
    return path


@dataclass
class BatchResult:
    """A batch's rows (``rows``, one per motion), its table and what was skipped."""

    rows: list[dict[str, Any]]
    table: Path
    resumed: int

    @property
    def errors(self) -> int:
        """Motions that failed."""
        return sum(1 for r in self.rows if r.get("status") != OK)


def retarget_many(
    inputs: Sequence[str | Path],
    robot: str | Path,
    mapping: str | Path,
    *,
    out: str | Path,
    workers: int | None = None,
    ray: str | None = None,
    fresh: bool = False,
    up: str = "auto",
    unit: str = "auto",
    iterations: int | None = None,
    plots: bool = True,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> BatchResult:
    """Retarget many motions onto one robot, on a process pool or Ray (see the module).

    Args:
        inputs: Motion files and folders (searched recursively for ``.bvh``, ``.npz``).
        robot: A shipped robot name or an MJCF path.
        mapping: A map file, or the name of one shipped with the robot.
        out: The batch directory: ``retarget.csv`` and ``runs/<id>/``.
        workers: Local worker processes (default: the cores; 0 runs in this process);
            with ``ray="local"``, the local cluster's CPUs.
        ray: None for the local pool; ``"local"`` starts a local Ray cluster;
            ``HOST:PORT``, ``ray://HOST:PORT`` or ``"auto"`` joins one.
        fresh: Redo every motion (else those an earlier batch finished are kept).
        up, unit, iterations: As for :func:`qpik.retarget`.
        plots: Write each motion's PNG plots.
        on_row: Called with each new row as its motion finishes.

    Raises:
        InvalidInput: No motion found, a bad ``workers``, Ray missing or unreachable.
    """
    from ..experiment.sweep._executors import default_workers, run_pool, run_ray, run_serial

    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 0
    ):
        raise InvalidInput(f"--workers must be an integer >= 0, got {workers!r}")
    out_dir = Path(out).absolute()
    points = plan(
        inputs,
        str(robot),
        str(mapping),
        out=out_dir,
        up=up,
        unit=unit,
        iterations=iterations,
        plots=plots,
    )
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InvalidInput(f"--out {shorten(str(out), 120)}: {err.strerror or err}") from None
    done = {} if fresh else finished_rows(points)
    todo = [p for p in points if p.run_id not in done]
    work = cast(Any, todo)  # the executors take any picklable points
    rows = list(done.values())

    def collect(row: dict[str, Any]) -> None:
        rows.append(row)
        if on_row is not None:
            on_row(row)

    try:
        if not todo:
            pass
        elif ray is not None:
            run_ray(
                work, collect, address=ray, workers=workers, task=retarget_point, error=error_row
            )
        elif workers == 0:
            run_serial(work, collect, task=retarget_point)
        else:
            n = min(workers or default_workers(), len(todo))
            run_pool(work, collect, workers=n, task=retarget_point, error=error_row)
    finally:
        table = write_table(rows, out_dir)
    return BatchResult(rows=rows, table=table, resumed=len(done))
