"""The control loop: a spec becomes an :class:`Experiment`, which :func:`run` ticks.

Both modes share one loop (:func:`run_loop`); only the *plant* differs (see
:mod:`.plant`). Each tick: measure -> (sync) -> update the task targets for time ``t`` ->
record the task errors of the measured state against those targets -> ``controller.step``
-> command the plant.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import mink
import mujoco
import numpy as np
from mink.tasks.task import BaseTask

from .._errors import (
    BackendConfigError,
    BackendUnavailable,
    InvalidInput,
    QpikError,
    SpecError,
    did_you_mean,
    shorten,
    shown,
)
from .._status import Status
from ..ik.acceleration import AccelerationLimit
from ..ik.contacts import Contact
from ..ik.controller import Controller
from ..ik.qp import kernels as _kernels
from ..ik.support import SupportPolygonLimit
from ..model.robot import Robot
from .build import (
    TaskBinding,
    build_limits,
    build_support_limit,
    build_tasks,
    velocity_limits,
)
from .plant import KinematicPlant, PhysicsPlant, Plant, joint_actuators, robot_scene
from .probe import BalanceProbe, BalanceSample
from .report import (
    METRICS_FILE,
    TIMESERIES_FILE,
    JointTable,
    RunResult,
    TimeSeries,
    compute_metrics,
    summary_table,
    write_metrics,
    write_plots,
)
from .spec import (
    Mode,
    Spec,
    TaskType,
    check_against_model,
    load_spec,
    load_spec_robot,
    resolve_solver,
    spec_error,
)
from .spec.schema import run_length_problem, substeps_problem

_STATUS_CODE = {s: i for i, s in enumerate(Status)}


@dataclass(frozen=True)
class TickRecord:
    """What one tick of an :class:`Experiment` measured and did.

    Attributes:
        t: Time of the tick [s].
        q: Configuration measured at the start of the tick, (nq,).
        errors: Task errors at ``q`` against the targets of time ``t``, (C,).
        result: The controller's :class:`qpik.StepResult`.
        qvel: Measured velocity (physics) or None, (nv,).
        balance: Balance figures at ``q`` (a spec with contacts), or None.
    """

    t: float
    q: np.ndarray
    errors: np.ndarray
    result: Any
    qvel: np.ndarray | None
    balance: BalanceSample | None = None


class Experiment:
    """A spec made live: robot, tasks with their trajectories, limits, controller and plant.

    ``Experiment`` is what :func:`run` ticks; use it directly to step a spec by hand (for
    example to perturb the simulation between ticks)::

        exp = qpik.Experiment(qpik.load_spec("panda_circle"), mode="physics")
        record = exp.tick()
        exp.plant.data.qpos[0] += 0.05   # push the simulated arm
        exp.tick()                       # the controller has synced to the pushed state

    The robot's MJCF is compiled once: the checks of the spec against the model, the
    tasks, the limits and the controller share that model. Physics mode compiles the
    robot's scene (``scene.xml``: the robot plus a floor, another file) once more for the
    simulation; kinematic mode compiles the scene only if something renders it.

    Args:
        spec: A spec (or a path or shipped name, read with :func:`load_spec`).
        mode: ``"kinematic"`` or ``"physics"``; None uses the spec's mode.
        solver: QP backend overriding the spec's (any registered backend name).
        robot: The spec's robot, already loaded (to share one compiled model between
            experiments); default: loaded from ``spec.model``.

    Raises:
        SpecError: When the spec cannot be built (missing frames, a solver setting the
            backend rejects, a mode the spec does not allow...).
    """

    def __init__(
        self,
        spec: Spec | str | Path,
        *,
        mode: Mode | str | None = None,
        solver: str | None = None,
        robot: Robot | None = None,
    ) -> None:
        if not isinstance(spec, Spec):
            # Checked against the model below, on the one compiled robot.
            spec = load_spec(spec, check_model=False)
        self.mode = _mode(spec, mode)
        if solver is not None:
            spec = _with_solver(spec, solver)
        self.robot = robot if robot is not None else load_spec_robot(spec)
        model = self.robot.model
        self.model = model
        self.spec = spec = check_against_model(spec, model)
        # No keyframe in the spec: the robot's default keyframe (``qpik models`` marks it
        # with *), else the model's qpos0.
        if spec.keyframe is not None:
            q0 = np.array(model.key(spec.keyframe).qpos, dtype=float)
        elif self.robot.default_keyframe is not None:
            q0 = self.robot.keyframe()
        else:
            q0 = np.array(model.qpos0, dtype=float)
        self.q0 = q0
        self.scene: mujoco.MjModel | None = None
        if self.mode is Mode.PHYSICS:
            self.scene = self._physics_scene()
            self.dt = self.scene.opt.timestep * max(1, round(spec.dt / self.scene.opt.timestep))
        else:
            self.dt = spec.dt
        self._config = mink.Configuration(model, q0)
        self._bindings = build_tasks(spec, self._config, dt=self.dt)
        objectives: Any = [b.task for b in self._bindings if not b.spec.constraint]
        priorities = [b.spec.priority for b in self._bindings if not b.spec.constraint]
        if any(priorities):
            objectives = _levels(spec, objectives, priorities)
        constraints = [cast(mink.Task, b.task) for b in self._bindings if b.spec.constraint]
        self.vmax = velocity_limits(spec, self.robot)
        try:
            self.controller = Controller(
                self.robot,
                tasks=objectives,
                limits=[
                    *build_limits(spec, self.robot, self.vmax),
                    *build_support_limit(spec, [b.task for b in self._bindings]),
                ],
                constraints=constraints,
                solver=spec.solver,
                solver_settings=dict(spec.solver_settings) or None,
                damping=spec.damping,
                singularity_damping=spec.singularity_damping,
                q0=q0,
            )
        except QpikError as err:
            raise spec_error(spec, _error_key(err), str(err)) from None
        acc = [lim for lim in self.controller.limits if isinstance(lim, AccelerationLimit)]
        self.joints = JointTable.from_model(model, self.vmax, amax=acc[0].joints if acc else None)
        self.channels = spec.channels
        self.channel_levels: tuple[int, ...] = tuple(
            -1 if t.constraint else t.priority for t in spec.tasks for _ in t.channels
        )
        """Priority level of each error channel's task (-1: an exact constraint)."""
        if self.scene is not None:
            self.plant: Plant = PhysicsPlant.from_robot(
                self.robot,
                q0,
                dt=self.dt,
                scene=self.scene,
                gravity_compensation=spec.physics.gravity_compensation,
                velocity_feedforward=spec.physics.velocity_feedforward,
                supports=[t for t in self.tasks if isinstance(t, Contact)],
            )
        else:
            self.plant = KinematicPlant(self.controller, scene=self._render_scene)
        self.probe = _balance_probe(self)
        """Balance figures per tick (a spec with contacts), or None."""
        self.tick_count = 0

    @property
    def n_levels(self) -> int:
        """Number of strict priority levels of the controller (1: one weighted level)."""
        return max(self.controller.priorities, default=0) + 1

    @property
    def time(self) -> float:
        """Time of the next tick [s]."""
        return self.tick_count * self.dt

    @property
    def bindings(self) -> list[TaskBinding]:
        """The tasks with their trajectories, in spec order (``hold`` / ``resume`` a target)."""
        return self._bindings

    @property
    def tasks(self) -> list[BaseTask]:
        """The tasks, in spec order (objectives and constraints)."""
        return [b.task for b in self._bindings]

    def n_ticks(self, duration: float | None = None) -> int:
        """Ticks in ``duration`` [s] (default: the spec's)."""
        d = self.spec.duration if duration is None else duration
        return max(1, round(d / self.dt))

    def tick(self) -> TickRecord:
        """Run one control tick: measure, sync, set targets, record errors, step, command."""
        t = self.time
        q = self.plant.measure()
        if self.plant.closed_loop:
            self.controller.sync(q)
        first = self.tick_count == 0
        for b in self._bindings:
            b.update(t, first=first)
        self._config.update(q)
        errors = np.asarray([e for b in self._bindings for e in b.errors(self._config)], float)
        result = self.controller.step(dt=self.dt)
        # After the step, which computed the support polygon at q (the probe reuses it).
        balance = None if self.probe is None else self.probe.sample(self._config)
        self.plant.command(np.asarray(result.q), np.asarray(result.velocity))
        self.tick_count += 1
        return TickRecord(t, q, errors, result, self.plant.measured_velocity(), balance)

    # -- construction helpers --------------------------------------------------------

    def _render_scene(self) -> mujoco.MjModel | None:
        """The robot's scene for rendering a kinematic run (None: render the robot)."""
        try:
            return robot_scene(self.robot)
        except (QpikError, ValueError):
            return None

    def _physics_scene(self) -> mujoco.MjModel:
        spec = self.spec
        try:
            scene = robot_scene(self.robot)
        except (QpikError, ValueError) as err:
            raise spec_error(spec, "model", f"cannot load the robot's scene: {err}") from None
        if spec.physics.timestep is not None:
            scene.opt.timestep = spec.physics.timestep
        problem = substeps_problem(spec.dt, scene.opt.timestep)
        if problem is not None:
            if spec.physics.timestep is not None:
                raise spec_error(spec, "physics.timestep", problem)
            raise spec_error(spec, "run.rate", f"{problem} (the model's own time step)")
        if spec.dt < scene.opt.timestep * 0.5:
            raise spec_error(
                spec,
                "run.rate",
                f"control period {spec.dt:g} s is shorter than the physics time step "
                f"{scene.opt.timestep:g} s",
            )
        if not joint_actuators(self.robot, scene):
            raise spec_error(
                spec, "run.mode", "physics mode needs position actuators; the model has none"
            )
        return scene


def _balance_probe(exp: Experiment) -> BalanceProbe | None:
    """The balance probe of an experiment with contacts (None without)."""
    pairs = [(b.spec.name, b.task) for b in exp._bindings if isinstance(b.task, Contact)]
    if not pairs:
        return None
    support = next(
        (lim for lim in exp.controller.limits if isinstance(lim, SupportPolygonLimit)), None
    )
    com = [b for b in exp._bindings if b.spec.type is TaskType.COM]
    return BalanceProbe(
        exp.model,
        [n for n, _ in pairs],
        [c for _, c in pairs],
        support=support,
        com_target=(lambda: com[0].reference) if com else None,
        com_channels=[f"{b.spec.name}.{ch}" for b in com for ch in b.spec.type.channels],
    )


def _levels(spec: Spec, tasks: list[Any], priorities: list[int]) -> list[list[Any]]:
    """The objectives as strict levels (``priority`` 0 first), gaps refused."""
    top = max(priorities)
    levels: list[list[Any]] = [[] for _ in range(top + 1)]
    for task, p in zip(tasks, priorities, strict=True):
        levels[p].append(task)
    for k, level in enumerate(levels):
        if not level:
            raise spec_error(
                spec,
                "tasks",
                f"priority {k} has no task but priority {top} has: number the levels 0, 1, "
                f"... without gaps",
            )
    return levels


def _error_key(err: Exception) -> str:
    """The spec key a controller construction error is about."""
    if isinstance(err, BackendUnavailable):
        return "solver.name"
    if isinstance(err, BackendConfigError):
        return "solver.settings"
    return ""


def _mode(spec: Spec, mode: Mode | str | None) -> Mode:
    if mode is None:
        return spec.mode
    if isinstance(mode, str):
        names = [m.value for m in Mode]
        if mode not in names:
            raise SpecError(
                f"unknown mode {mode!r}{did_you_mean(mode, names)} (choose from {', '.join(names)})"
            )
        mode = Mode(mode)
    return mode


def _with_solver(spec: Spec, solver: str) -> Spec:
    name = resolve_solver(solver)
    if name != spec.solver:
        # Settings belong to the spec's backend; another backend starts from its defaults.
        spec = dataclasses.replace(spec, solver=name, solver_settings={})
    return spec


# ----------------------------------------------------------------------------------------
# The loop and run()
# ----------------------------------------------------------------------------------------


class _Recorder:
    """Per-tick arrays, allocated in chunks: memory follows the ticks actually run, not the
    requested duration (a run asked for a day of ticks and interrupted after a second holds
    a second of samples). Growth doubles the capacity, so it is amortized O(1) per tick
    and happens at most about 12 times in a 10^7-tick run."""

    CHUNK = 4096
    """Ticks allocated up front (at most)."""

    _FIELDS = (
        "t",
        "q",
        "velocity",
        "qvel",
        "errors",
        "status",
        "solve_time",
        "tick_time",
        "sigma_min",
        "iterations",
        "level_residuals",
    )

    def __init__(self, exp: Experiment, n: int) -> None:
        m = exp.model
        self.n = 0
        self.limit = n
        c = min(n, self.CHUNK)
        self.t = np.zeros(c)
        self.q = np.zeros((c, m.nq))
        self.velocity = np.zeros((c, m.nv))
        self.qvel = np.zeros((c, m.nv))
        self.errors = np.zeros((c, len(exp.channels)))
        self.status = np.zeros(c, dtype=np.int8)
        self.solve_time = np.zeros(c)
        self.tick_time = np.zeros(c)
        self.sigma_min = np.full(c, np.nan)
        self.iterations = np.zeros(c, dtype=np.int32)
        self.level_residuals = np.full((c, exp.n_levels), np.nan)
        self.balance: list[BalanceSample] = []

    @property
    def capacity(self) -> int:
        """Ticks the arrays hold now."""
        return len(self.t)

    def _grow(self) -> None:
        new = min(max(2 * self.capacity, 1), max(self.limit, self.n + 1))
        for name in self._FIELDS:
            old = getattr(self, name)
            fill = np.nan if name in ("sigma_min", "level_residuals") else 0
            grown = np.full((new, *old.shape[1:]), fill, dtype=old.dtype)
            grown[: self.n] = old[: self.n]
            setattr(self, name, grown)

    def add(self, rec: TickRecord) -> None:
        if self.n == self.capacity:
            self._grow()
        i = self.n
        r = rec.result
        self.t[i] = rec.t
        self.q[i] = rec.q
        self.velocity[i] = r.velocity
        self.qvel[i] = r.velocity if rec.qvel is None else rec.qvel
        self.errors[i] = rec.errors
        self.status[i] = _STATUS_CODE[r.status]
        self.solve_time[i] = r.solve_time
        self.tick_time[i] = r.tick_time
        sigma = getattr(r, "sigma_min", None)
        self.sigma_min[i] = np.nan if sigma is None else sigma
        self.iterations[i] = getattr(r, "iterations", 0) or 0
        if self.level_residuals.shape[1] > 1:  # held ticks of several levels: NaN
            levels = r.level_residuals
            if len(levels) == self.level_residuals.shape[1]:
                self.level_residuals[i] = levels
        if rec.balance is not None:
            self.balance.append(rec.balance)
        self.n += 1

    def series(self, exp: Experiment) -> TimeSeries:
        n = self.n
        return TimeSeries(
            t=self.t[:n],
            q=self.q[:n],
            velocity=self.velocity[:n],
            qvel=self.qvel[:n],
            errors=self.errors[:n],
            error_names=tuple(exp.channels),
            status=self.status[:n],
            solve_time=self.solve_time[:n],
            tick_time=self.tick_time[:n],
            sigma_min=self.sigma_min[:n],
            iterations=self.iterations[:n],
            joints=exp.joints,
            level_residuals=self.level_residuals[:n] if exp.n_levels > 1 else None,
            channel_levels=exp.channel_levels if exp.n_levels > 1 else (),
            balance=None if exp.probe is None else exp.probe.series(self.balance[:n]),
        )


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
    rec = _Recorder(exp, n_ticks)
    every = max(1, n_ticks // 200)
    for k in range(n_ticks):
        record = exp.tick()
        rec.add(record)
        if on_tick is not None:
            on_tick(record)
        if progress is not None and (k + 1) % every == 0:
            progress(k + 1)
    if progress is not None:
        progress(n_ticks)
    return rec.series(exp)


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
    """
    from rich.console import Console

    if video:
        from .media import check_video

        check_video()  # refused before anything is built or written
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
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
    out_dir = _make_run_dir(Path(out) if out is not None else Path("runs") / spec.name)
    n = exp.n_ticks()
    if abs(exp.dt - spec.dt) > 1e-9 * spec.dt:
        # Physics runs a whole number of simulation steps per control tick.
        console.print(
            f"[yellow]{spec.name}: control rate {spec.rate:g} Hz is not a divisor of the "
            f"physics rate; running at {1.0 / exp.dt:g} Hz[/yellow]"
        )
    on_tick, finish_video = _capture(exp, out_dir, video=video)
    started = time.perf_counter()
    if progress:
        ts = _run_with_progress_bar(exp, n, on_tick=on_tick, console=console)
    else:
        ts = run_loop(exp, n, on_tick=on_tick)
    wall = time.perf_counter() - started
    try:
        result = _write_outputs(exp, ts, out_dir, wall=wall, video=finish_video(), plots=plots)
    except OSError as err:
        raise InvalidInput(
            f"run directory {shorten(str(out_dir), 120)}: cannot write the outputs: "
            f"{err.strerror or err}"
        ) from None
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


def _make_run_dir(out_dir: Path) -> Path:
    """Create the run directory ``out_dir`` (and its parents); an unusable path is an
    :class:`InvalidInput` naming it, before any tick."""
    shown_dir = shorten(str(out_dir), 120)
    try:
        in_the_way = out_dir.exists() and not out_dir.is_dir()
        if not in_the_way:
            out_dir.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        if isinstance(err, FileExistsError):
            reason = "a file is in the way (a parent is not a directory)"
        raise InvalidInput(f"run directory {shown_dir}: cannot create it: {reason}") from None
    if in_the_way:
        raise InvalidInput(f"run directory {shown_dir}: exists and is not a directory")
    return out_dir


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


def _write_outputs(
    exp: Experiment,
    ts: TimeSeries,
    out_dir: Path,
    *,
    wall: float,
    video: Path | None,
    plots: bool = True,
) -> RunResult:
    """Compute the metrics of a finished run and write every output file into ``out_dir``.

    Args:
        exp: The experiment that ran.
        ts: Its time series.
        out_dir: The run directory (exists).
        wall: Wall-clock time of the loop [s].
        video: The video file written during the run, or None.
        plots: Write the PNG plots.
    """
    spec = exp.spec
    n = len(ts.t)
    info = {
        "spec": spec.name,
        "source": str(spec.source) if spec.source else None,
        "description": spec.description,
        "model": spec.model,
        "mode": exp.mode.value,
        "solver": spec.solver,
        "rate": 1.0 / exp.dt,
        "requested_rate": spec.rate,
        "dt": exp.dt,
        "duration": spec.duration,
        "wall_time": wall,
        "real_time_factor": (n * exp.dt) / wall if wall > 0 else None,
    }
    if isinstance(exp.plant, PhysicsPlant):
        info["physics"] = {
            "timestep": exp.plant.model.opt.timestep,
            "decimation": exp.plant.decimation,
            "gravity_compensation": spec.physics.gravity_compensation,
            "velocity_feedforward": spec.physics.velocity_feedforward,
        }
    metrics = compute_metrics(ts, spec.criteria(exp.mode), info=info)
    if video is not None:
        metrics["video"] = video.name
    files: dict[str, Path] = {}
    ts.save(out_dir / TIMESERIES_FILE)
    write_metrics(metrics, out_dir / METRICS_FILE)
    files["metrics"] = out_dir / METRICS_FILE
    files["timeseries"] = out_dir / TIMESERIES_FILE
    if plots:
        files.update(
            write_plots(
                ts,
                out_dir,
                title=f"{spec.name} ({exp.mode.value})",
                height_band=spec.criteria(exp.mode).pelvis_height,
            )
        )
    if spec.source is not None and spec.source.is_file():
        shutil.copyfile(spec.source, out_dir / "spec.toml")
        files["spec"] = out_dir / "spec.toml"
    if video is not None:
        files["video"] = video
    return RunResult(out=out_dir, metrics=metrics, timeseries=ts, files=files, spec=spec)


def _capture(
    exp: Experiment, out: Path, *, video: bool
) -> tuple[Callable[[TickRecord], None] | None, Callable[[], Path | None]]:
    """Per-tick hooks for the video, and a finisher returning the video."""
    hooks: list[Callable[[TickRecord], None]] = []
    finishers: list[Callable[[], Path | None]] = []
    if video:
        from .media import VideoWriter

        writer = VideoWriter.open(exp, out / "video.mp4")  # raises when it cannot
        hooks.append(writer.on_tick)
        finishers.append(writer.close)

    def on_tick(rec: TickRecord) -> None:
        for h in hooks:
            h(rec)

    def finish() -> Path | None:
        path = None
        for f in finishers:
            p = f()
            path = p if p is not None else path
        return path

    return (on_tick if hooks else None), finish


def validate(spec: str | Path | Spec, *, modes: Sequence[Mode] | None = None) -> Spec:
    """Check a spec completely without ticking: schema, model names, and that the
    controller (and, for physics, the simulation) can be built in each of its modes.

    Raises:
        SpecError: The first problem, with the file and key path.
    """
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    checked = spec
    for m in modes or spec.modes:
        checked = Experiment(spec, mode=m).spec
    return checked
