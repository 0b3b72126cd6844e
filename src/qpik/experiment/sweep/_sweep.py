""":func:`sweep`: specs x a parameter grid, every point a normal run directory, run on a
local process pool or Ray, collected in one table (``docs/sweeps.md``)."""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..._errors import InvalidInput, shorten, shown
from ..._files import atomic_write
from ._executors import default_workers, run_pool, run_ray, run_serial
from ._grid import GridAxis, RunPoint, check_axes, parse_grid, plan_sweep
from ._results import summary_table, write_sweep_plots, write_table
from ._runner import FINISHED, ROW_FILE, RunStatus

EXIT_OK = 0
"""Every run passed its acceptance criteria."""
EXIT_FAILED = 1
"""A run failed an acceptance criterion (and none raised)."""
EXIT_ERROR = 3
"""A run raised (its row has the message); takes precedence over :data:`EXIT_FAILED`."""

_TABLE_EVERY = 2.0
"""Seconds between rewrites of the table while a sweep runs [s]."""


@dataclass
class SweepResult:
    """The outcome of :func:`sweep`.

    Attributes:
        out: The sweep directory.
        rows: One dict per run (the columns of ``sweep.csv``), in run id order.
        files: ``csv``, ``parquet`` (with pyarrow) and ``plots:<grid key>`` paths.
        planned: Runs in the sweep (``len(rows)`` unless interrupted).
        resumed: Runs found finished in ``out`` and not run again.
        interrupted: The sweep was stopped (Ctrl-C) before every run finished.
    """

    out: Path
    rows: list[dict[str, Any]]
    files: dict[str, Path] = field(default_factory=dict)
    planned: int = 0
    resumed: int = 0
    interrupted: bool = False

    def count(self, status: RunStatus | str) -> int:
        """Runs with ``status`` (``"passed"``, ``"failed"``, ``"error"``)."""
        value = RunStatus(status).value
        return sum(1 for r in self.rows if r.get("status") == value)

    @property
    def passed(self) -> bool:
        """Every planned run finished and passed."""
        return len(self.rows) == self.planned and self.count(RunStatus.PASSED) == self.planned

    @property
    def exit_code(self) -> int:
        """:data:`EXIT_OK`, :data:`EXIT_FAILED` or :data:`EXIT_ERROR` (``qpik sweep``'s)."""
        if self.count(RunStatus.ERROR):
            return EXIT_ERROR
        if self.count(RunStatus.FAILED):
            return EXIT_FAILED
        return EXIT_OK


def sweep(
    specs: str | Path | Sequence[str | Path],
    grid: Mapping[str, Sequence[Any]] | Sequence[str] | None = None,
    *,
    out: str | Path,
    repeat: int = 1,
    workers: int | None = None,
    ray: str | None = None,
    mode: str | None = None,
    duration: float | None = None,
    run_plots: bool = True,
    resume: bool = True,
    progress: bool = True,
) -> SweepResult:
    """Run every spec at every point of a parameter grid and collect one table.

    Each point is a normal run directory ``out/runs/<id>`` (``metrics.json``,
    ``timeseries.npz``, plots, and ``spec.toml``: the spec with the point's values), run
    by the one run loop (:func:`qpik.run`). Every point is read by the spec reader before
    anything runs, so a typo or a bad value fails at once with the reader's message.

    Args:
        specs: Spec files or shipped spec names.
        grid: Key -> values (``{"tasks.tcp.position_cost": [0.5, 1.0]}``), or
            ``"KEY=V1,V2"`` strings as on the command line (values parsed as TOML).
            The grid is the Cartesian product; None or empty: one point per spec.
        out: The sweep directory: ``sweep.csv``, ``sweep.parquet`` (with pyarrow),
            ``plots/``, ``runs/``.
        repeat: Runs per point (the spec format has no random element: repeats measure
            timing spread).
        workers: Local worker processes (default: the cores; 0 runs in this process);
            with ``ray="local"``, the local cluster's CPUs.
        ray: None for the local pool; ``"local"`` starts a local Ray cluster;
            ``HOST:PORT``, ``ray://HOST:PORT`` or ``"auto"`` joins one.
        mode: ``"kinematic"`` or ``"physics"`` for every run (``run.mode``).
        duration: Run length [s] for every run (``run.duration``).
        run_plots: Write each run's PNG plots (most of a short run's time).
        resume: Keep the runs ``out`` already holds for this grid (same resolved spec,
            same id) instead of running them again; error rows run again.
        progress: Progress bar and summary table on stderr.

    Returns:
        The :class:`SweepResult` (``exit_code`` is ``qpik sweep``'s).

    Raises:
        SpecError: A grid point is not a valid spec (before anything runs).
        InvalidInput: Bad grid syntax, an unusable ``out``, Ray missing or unreachable.
        KeyboardInterrupt: After writing the table of the runs that finished.
    """
    from rich.console import Console

    spec_list = [specs] if isinstance(specs, (str, Path)) else list(specs)
    axes = _axes(grid)
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 0
    ):
        raise InvalidInput(f"--workers must be an integer >= 0, got {shown(workers)}")
    fixed: dict[str, Any] = {}
    if mode is not None:
        fixed["run.mode"] = str(getattr(mode, "value", mode))
    if duration is not None:
        fixed["run.duration"] = duration
    if not str(out).strip():
        raise InvalidInput("--out: the sweep directory must not be empty")
    out_dir = Path(out).absolute()
    plan = plan_sweep(spec_list, axes, out=out_dir, repeat=repeat, fixed=fixed, plots=run_plots)
    _make_dir(out_dir, shown_as=str(out))  # only once every point is valid
    _check_writable(out_dir, shown_as=str(out))  # before any run: a read-only or full disk
    keys = [a.key for a in plan.axes]
    done = _finished_rows(plan.points) if resume else {}
    todo = [p for p in plan.points if p.run_id not in done]
    rows: list[dict[str, Any]] = list(done.values())
    console = Console(stderr=True)
    result = SweepResult(out_dir, rows, planned=len(plan.points), resumed=len(done))
    last_write = [time.monotonic()]

    def on_row(row: dict[str, Any]) -> None:
        rows.append(row)
        if time.monotonic() - last_write[0] > _TABLE_EVERY:
            # A failed rewrite keeps the last table; the final one reports the error.
            with contextlib.suppress(OSError):
                write_table(rows, keys, out_dir)
            last_write[0] = time.monotonic()

    try:
        with _Progress(console, total=len(plan.points), done=rows, enabled=progress) as bar:

            def on_row_shown(row: dict[str, Any]) -> None:
                on_row(row)
                bar.update()

            if not todo:
                pass
            elif ray is not None:
                run_ray(todo, on_row_shown, address=ray, workers=workers)
            elif workers == 0:
                run_serial(todo, on_row_shown)
            else:
                n = min(workers or default_workers(), len(todo))
                run_pool(todo, on_row_shown, workers=n)
    except KeyboardInterrupt:
        result.interrupted = True
        # Runs a worker finished while the parent was stopping: their rows are on disk.
        have = {r["run_id"] for r in rows}
        rows.extend(_finished_rows([p for p in todo if p.run_id not in have]).values())
        _finish(result, keys, console, progress)
        console.print(
            f"[yellow]interrupted: {len(rows)} of {len(plan.points)} runs finished "
            f"(rows in {result.files.get('csv')}); the same command resumes[/yellow]",
            soft_wrap=True,
        )
        raise
    _finish(result, keys, console, progress)
    return result


def _axes(grid: Mapping[str, Sequence[Any]] | Sequence[str] | None) -> list[GridAxis]:
    if not grid:
        return []
    if isinstance(grid, Mapping):
        axes = []
        for key, values in grid.items():
            if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
                raise InvalidInput(
                    f"grid {shown(key)}: expected a list of values, got {shown(values)}"
                )
            axes.append(GridAxis(str(key), tuple(_toml_value(key, v) for v in values)))
        return check_axes(axes)
    if isinstance(grid, str):
        return parse_grid([grid])
    return parse_grid(grid)


def _toml_value(key: str, value: Any) -> Any:
    """A Python grid value as the TOML value it stands for (numpy scalars, tuples)."""
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_toml_value(key, v) for v in value]
    item = getattr(value, "item", None)  # numpy scalar
    if callable(item):
        return _toml_value(key, item())
    raise InvalidInput(
        f"grid {shown(key)}: {shown(value)} is not a TOML value (number, boolean, string, array)"
    )


def _make_dir(path: Path, *, shown_as: str) -> None:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InvalidInput(
            f"sweep directory {shorten(shown_as, 120)}: cannot create it: {err.strerror or err}"
        ) from None


def _check_writable(path: Path, *, shown_as: str) -> None:
    """Write and remove a probe file in the sweep directory (a read-only directory or a
    full disk fails here, before any run, and the table there is left as it was)."""
    probe = path / f".qpik-sweep-probe.{os.getpid()}"
    try:
        atomic_write(probe, "")
        probe.unlink()
    except OSError as err:
        raise InvalidInput(
            f"sweep directory {shorten(shown_as, 120)}: cannot write in it: {err.strerror or err}"
        ) from None


def _finished_rows(points: Sequence[RunPoint]) -> dict[str, dict[str, Any]]:
    """Rows of runs a previous sweep finished (same id: same resolved spec and repeat)."""
    found: dict[str, dict[str, Any]] = {}
    for p in points:
        path = Path(p.out) / ROW_FILE
        try:
            row = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if (
            isinstance(row, dict)
            and row.get("run_id") == p.run_id
            and row.get("status") in FINISHED
        ):
            found[p.run_id] = row
    return found


def _finish(result: SweepResult, keys: list[str], console: Any, progress: bool) -> None:
    result.rows.sort(key=lambda r: str(r.get("run_id", "")))
    try:
        result.files.update(write_table(result.rows, keys, result.out))
        plots = write_sweep_plots(result.rows, keys, result.out)
    except OSError as err:
        raise InvalidInput(
            f"sweep directory {shorten(str(result.out), 120)}: cannot write the table: "
            f"{err.strerror or err} (each finished run's row is in its run directory: "
            "the same command resumes)"
        ) from None
    result.files.update({f"plots:{k}": p for k, p in plots.items()})
    if progress and result.rows:
        console.print(summary_table(result.rows, keys))
        passed = result.count(RunStatus.PASSED)
        failed = result.count(RunStatus.FAILED)
        errors = result.count(RunStatus.ERROR)
        resumed = f" ({result.resumed} from an earlier sweep)" if result.resumed else ""
        console.print(
            f"{len(result.rows)}/{result.planned} runs{resumed}: {passed} passed, "
            f"{failed} failed acceptance, {errors} errors; table in {result.files['csv']}",
            soft_wrap=True,
        )


class _Progress:
    """The sweep's rich progress bar: runs done, failed, elapsed and ETA."""

    def __init__(
        self, console: Any, *, total: int, done: list[dict[str, Any]], enabled: bool
    ) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.rows = done
        self.progress = Progress(
            TextColumn("[bold]sweep[/bold]"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("runs, [red]{task.fields[failed]} failed[/red]"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=console,
            disable=not enabled,
        )
        self.job = self.progress.add_task("sweep", total=total, completed=len(done), failed=0)
        self.update()

    def update(self) -> None:
        failed = sum(1 for r in self.rows if r.get("status") != RunStatus.PASSED.value)
        self.progress.update(self.job, completed=len(self.rows), failed=failed)

    def __enter__(self) -> _Progress:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.__exit__(*exc)  # type: ignore[arg-type]
