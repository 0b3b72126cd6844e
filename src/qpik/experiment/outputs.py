"""A run's outputs: its directory, the metrics, time series, plots and spec copy written at
the end, and the video captured on the way.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._errors import (
    InvalidInput,
    shorten,
)
from .experiment import Experiment, TickRecord
from .report import (
    METRICS_FILE,
    TIMESERIES_FILE,
    RunResult,
    TimeSeries,
    compute_metrics,
    write_metrics,
    write_plots,
)
from .report.sanity import sanity_metrics
from .sim.plant import PhysicsPlant
from .specfile.schema import with_sanity_defaults
from .walking.report import TOP_VIEW_FILE, add_walk_metrics, write_top_view


def make_run_dir(out_dir: Path) -> Path:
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


def write_outputs(
    exp: Experiment,
    ts: TimeSeries,
    out_dir: Path,
    *,
    wall: float,
    video: Path | None,
    plots: bool = True,
    interrupted: dict[str, int] | None = None,
) -> RunResult:
    """Compute the metrics of a finished run and write every output file into ``out_dir``.

    Args:
        exp: The experiment that ran.
        ts: Its time series.
        out_dir: The run directory (exists).
        wall: Wall-clock time of the loop [s].
        video: The video file written during the run, or None.
        plots: Write the PNG plots.
        interrupted: ``{"ticks": done, "planned": n}`` when the run was interrupted:
            ``metrics.json`` says so and its acceptance does not pass.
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
    criteria = spec.criteria(exp.mode)
    warnings = None
    if isinstance(exp.plant, PhysicsPlant):
        plant = exp.plant
        info["physics"] = {
            "timestep": plant.model.opt.timestep,
            "decimation": plant.decimation,
            "gravity_compensation": spec.physics.gravity_compensation,
            "velocity_feedforward": spec.physics.velocity_feedforward,
            "scene": spec.physics.scene,
            "floor": spec.physics.floor,
            "actuators": plant.kinds(),
            "pd_gains": plant.gains.as_dict() if plant.gains is not None else None,
        }
        warnings = plant.warnings()
        criteria = with_sanity_defaults(criteria)
    sanity = sanity_metrics(
        ts, warnings=warnings, base_qadr=exp.base_qadr, ground=exp.ground_height
    )
    metrics = compute_metrics(
        ts,
        criteria,
        info=info,
        sanity=sanity,
        channel_weights=channel_weights(exp),
        singularity_epsilon=exp.controller.singularity_damping[1]
        if exp.controller.singularity_damping
        else None,
        damping=exp.controller.damping,
    )
    if exp.walk is not None:
        add_walk_metrics(metrics, exp.walk, exp.model, ts)
        acceptance = metrics["acceptance"]
        if acceptance["criteria"]:
            acceptance["verdict"] = "pass" if acceptance["passed"] else "fail"
    if video is not None:
        metrics["video"] = video.name
    if interrupted is not None:
        metrics["interrupted"] = dict(interrupted)
        acceptance = metrics["acceptance"]
        acceptance["passed"] = False
        acceptance["verdict"] = "fail"
        acceptance["reason"] = (
            f"interrupted after {interrupted['ticks']} of {interrupted['planned']} ticks"
        )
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
    if plots and exp.walk is not None:
        files["walk"] = write_top_view(
            exp.walk, exp.model, ts, out_dir / TOP_VIEW_FILE, title=f"{spec.name}: top view"
        )
    if spec.source is not None and spec.source.is_file():
        shutil.copyfile(spec.source, out_dir / "spec.toml")
        files["spec"] = out_dir / "spec.toml"
    if video is not None:
        files["video"] = video
    return RunResult(out=out_dir, metrics=metrics, timeseries=ts, files=files, spec=spec)


def capture(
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


def channel_weights(exp: Experiment) -> dict[str, float]:
    """Error channel -> its task's weight ``cost^2`` (the largest of the channel's axes),
    for the chatter diagnosis's objective shares; exact constraints (contacts) have none."""
    out: dict[str, float] = {}
    for b in exp.bindings:
        if b.spec.constraint:
            continue
        cost = np.atleast_1d(np.asarray(getattr(b.task, "cost", 0.0), dtype=float))
        for ch in b.spec.type.channels:
            part = cost
            if cost.size == 6 and ch == "position":
                part = cost[:3]
            elif cost.size == 6 and ch == "orientation":
                part = cost[3:]
            w = float(np.max(part)) ** 2 if part.size else 0.0
            out[f"{b.spec.name}.{ch}"] = w
    return out
