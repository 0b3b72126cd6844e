"""A run's outputs: its directory, the metrics, time series, plots and spec copy written at
the end, and the video captured on the way.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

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
from .sim.plant import PhysicsPlant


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
    metrics = compute_metrics(
        ts,
        spec.criteria(exp.mode),
        info=info,
        channel_weights=channel_weights(exp),
        singularity_epsilon=exp.controller.singularity_damping[1]
        if exp.controller.singularity_damping
        else None,
        damping=exp.controller.damping,
    )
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


def capture(
    exp: Experiment, out: Path, *, video: bool, console: Any
) -> tuple[Callable[[TickRecord], None] | None, Callable[[], Path | None]]:
    """Per-tick hooks for the video, and a finisher returning the video."""
    hooks: list[Callable[[TickRecord], None]] = []
    finishers: list[Callable[[], Path | None]] = []
    if video:
        from .media import VideoWriter

        writer = VideoWriter.open(exp, out / "video.mp4", console=console)
        if writer is not None:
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
