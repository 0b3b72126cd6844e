"""The control loop: a spec becomes an :class:`Experiment`, which :func:`run` ticks.

Both modes share one loop (:func:`run_loop`); only the *plant* differs (see
:mod:`.plant`). Each tick: measure -> (sync) -> update the task targets for time ``t`` ->
record the task errors of the measured state against those targets -> ``controller.step``
-> command the plant.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .._errors import (
    InvalidInput,
    shorten,
    shown,
)
from ..ik.qp import kernels as _kernels
from .experiment import Experiment, TickRecord
from .outputs import capture, make_run_dir, write_outputs
from .recorder import Recorder
from .report import (
    RunResult,
    TimeSeries,
    summary_table,
)
from .specfile import (
    Mode,
    Spec,
    load_spec,
    load_spec_robot,
    spec_error,
)
from .specfile.schema import run_length_problem


def run_loop(
    exp: Experiment,
    n_ticks: int,
    *,
    on_tick: Callable[[TickRecord], None] | None = None,
    progress: Callable[[int], None] | None = None,
) -> TimeSeries:
    """Tick ``exp`` ``n_ticks`` times and return the recorded time series.

    This is the one control loop of qpik (both modes; the plant makes the difference).

    Args:
        exp: The experiment to tick.
        n_ticks: Number of control ticks.
        on_tick: Called with every :class:`TickRecord` (video capture, custom logging).
        progress: Called with the number of ticks done, every few ticks.
    """
    rec = Recorder(exp, n_ticks)
    every = max(1, n_ticks // 200)
    try:
        for k in range(n_ticks):
            record = exp.tick()
            rec.add(record)
            if on_tick is not None:
                on_tick(record)
            if progress is not None and (k + 1) % every == 0:
                progress(k + 1)
    except KeyboardInterrupt:
        # The ticks recorded so far are a valid series (the interrupted tick left none).
        raise RunInterrupted(rec.series(exp), n_ticks) from None
    if progress is not None:
        progress(n_ticks)
    return rec.series(exp)


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) during :func:`run_loop`: the series of the ticks done so far.

    A ``KeyboardInterrupt``, so a caller that does not look for it stops as before;
    :func:`run` writes the run directory from ``series`` (marked interrupted) first.

    Attributes:
        series: The :class:`TimeSeries` of the completed ticks.
        planned: The ticks the run was to take.
    """

    def __init__(self, series: TimeSeries, planned: int) -> None:
        super().__init__(f"interrupted after {len(series.t)} of {planned} ticks")
        self.series = series
        self.planned = planned


def run(
    spec: Spec | str | Path,
    *,
    out: str | Path | None = None,
    mode: Mode | str | None = None,
    solver: str | None = None,
    duration: float | None = None,
    video: bool = False,
    progress: bool = True,
    plots: bool = True,
) -> RunResult:
    """Run a spec headless and write its outputs.

    Writes into ``out``: ``metrics.json``, ``timeseries.npz``, the PNG plots of
    :data:`qpik.experiment.report.PLOTS`, a copy of the spec (``spec.toml``) and, with ``video``,
    ``video.mp4``.

    Args:
        spec: A :class:`Spec`, a spec file, or the name of a shipped spec.
        out: Run directory; default ``runs/<spec name>`` relative to the working directory.
        mode: ``"kinematic"`` or ``"physics"``; default the spec's mode.
        solver: QP backend overriding the spec's: a name of
            :func:`qpik.ik.backends.registry.backend_names` (built-in or registered).
        duration: Run length [s] overriding the spec's.
        video: Also render an MP4 offscreen (refused with :class:`InvalidInput` before
            the first tick when it cannot be made: imageio missing, no offscreen OpenGL).
        progress: Show a progress bar and the summary table (rich, on stderr).
        plots: Write the PNG plots (a sweep of many runs may leave them out: they are
            most of a short run's time).

    Returns:
        The :class:`RunResult` (metrics, time series, acceptance, files).

    Raises:
        SpecError: The spec is malformed or cannot be built.
        InvalidInput: The run directory cannot be made, or a video is asked for and
            cannot be made.
        RunInterrupted: Ctrl-C during the run (a ``KeyboardInterrupt``), after the run
            directory was written with the ticks so far, marked interrupted in
            ``metrics.json`` (``interrupted``; the acceptance does not pass).
    """
    from rich.console import Console

    if video:
        from .media import check_video

        check_video()  # refused before anything is built or written
    if not isinstance(spec, Spec):
        # Checked against the model by the Experiment, on its one compiled robot.
        spec = load_spec(spec, check_model=False)
    if duration is not None:
        spec = _with_duration(spec, duration)
    console = Console(stderr=True)
    if progress:
        # Building the controller compiles qpik's kernels on first use (then cached).
        with console.status("preparing qpik's compiled kernels (first use only: about 10 s)"):
            _kernels.warm_up()
    exp = Experiment(spec, mode=mode, solver=solver)
    spec = exp.spec
    if exp.mode not in spec.modes:
        raise spec_error(
            spec,
            "run.modes",
            f"this spec does not support {exp.mode.value!r} mode "
            f"(supported: {', '.join(m.value for m in spec.modes)})",
        )
    if out is not None and not str(out).strip():
        raise InvalidInput("run directory must not be empty (omit --out for runs/<spec name>)")
    out_dir = make_run_dir(Path(out) if out is not None else Path("runs") / spec.name)
    n = exp.n_ticks()
    if abs(exp.dt - spec.dt) > 1e-9 * spec.dt:
        # Physics runs a whole number of simulation steps per control tick.
        console.print(
            f"[yellow]{spec.name}: control rate {spec.rate:g} Hz is not a divisor of the "
            f"physics rate; running at {1.0 / exp.dt:g} Hz[/yellow]"
        )
    on_tick, finish_video = capture(exp, out_dir, video=video)
    started = time.perf_counter()
    stopped: RunInterrupted | None = None
    try:
        if progress:
            ts = _run_with_progress_bar(exp, n, on_tick=on_tick, console=console)
        else:
            ts = run_loop(exp, n, on_tick=on_tick)
    except RunInterrupted as stop:
        stopped, ts = stop, stop.series
    wall = time.perf_counter() - started
    interrupted = None if stopped is None else {"ticks": len(ts.t), "planned": n}
    try:
        result = write_outputs(
            exp,
            ts,
            out_dir,
            wall=wall,
            video=finish_video(),
            plots=plots and stopped is None,
            interrupted=interrupted,
        )
    except OSError as err:
        raise InvalidInput(
            f"run directory {shorten(str(out_dir), 120)}: cannot write the outputs: "
            f"{err.strerror or err}"
        ) from None
    if stopped is not None:
        # The directory holds the ticks so far, marked interrupted; the caller stops.
        console.print(
            f"{spec.name}: {stopped}; outputs (marked interrupted) in {out_dir}",
            soft_wrap=True,
            markup=False,
            highlight=False,
        )
        raise stopped
    if progress:
        console.print(summary_table(result))
        console.print(f"outputs in {out_dir}")
    return result


def _with_duration(spec: Spec, duration: Any) -> Spec:
    """``spec`` with a ``duration`` override (``--duration``), checked like the spec's own."""
    if (
        isinstance(duration, bool)
        or not isinstance(duration, (int, float))
        or not math.isfinite(duration)
        or duration <= 0
    ):
        raise spec_error(
            spec,
            "run.duration",
            f"duration must be a positive number of seconds, got {shown(duration)}",
        )
    problem = run_length_problem(spec.rate, duration)
    if problem is not None:
        raise spec_error(spec, "run.duration", f"the override {problem}")
    return dataclasses.replace(spec, duration=float(duration))


def _run_with_progress_bar(
    exp: Experiment, n: int, *, on_tick: Callable[[TickRecord], None] | None, console: Any
) -> TimeSeries:
    """:func:`run_loop` under a rich progress bar (on ``console``)."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn(f"[bold]{exp.spec.name}[/bold] {exp.mode.value}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("ticks"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
    ) as bar:
        job = bar.add_task("run", total=n)
        return run_loop(exp, n, on_tick=on_tick, progress=lambda k: bar.update(job, completed=k))


def validate(spec: str | Path | Spec, *, modes: Sequence[Mode] | None = None) -> Spec:
    """Check a spec completely without ticking: schema, model names, and that the
    controller (and, for physics, the simulation) can be built in each of its modes.

    Raises:
        SpecError: The first problem, with the file and key path.
    """
    if not isinstance(spec, Spec):
        spec = load_spec(spec, check_model=False)  # checked below, on one compiled robot
    robot = load_spec_robot(spec)
    checked = spec
    for m in modes or spec.modes:
        checked = Experiment(spec, mode=m, robot=robot).spec
    return checked
