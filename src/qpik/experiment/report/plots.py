"""The PNG plots of a run (:data:`PLOTS`), drawn from its :class:`TimeSeries`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .balance import pelvis_height_figure
from .series import TimeSeries

# ----------------------------------------------------------------------------------------
# Plots
# ----------------------------------------------------------------------------------------

PLOTS = ("errors", "joints", "velocities", "accelerations", "tick_time", "sigma_min")
"""The PNG plots every run writes (``<name>.png``)."""
BALANCE_PLOTS = ("pelvis_height",)
"""The PNG plots a run with contacts on a floating base writes besides :data:`PLOTS`."""


def write_plots(
    ts: TimeSeries, out: Path, *, title: str = "", height_band: Any = None
) -> dict[str, Path]:
    """Write the PNG plots of a run into ``out`` and return them by name.

    Args:
        ts: The run's time series.
        out: The run directory.
        title: Prefix of every plot's title.
        height_band: ``(low, high)`` [m] of the pelvis height criterion, drawn on
            ``pelvis_height.png``.
    """
    files: dict[str, Path] = {}
    for name, fig in run_figures(ts, title=title, height_band=height_band).items():
        path = out / f"{name}.png"
        fig.savefig(path, dpi=90)
        files[name] = path
    return files


def run_figures(ts: TimeSeries, *, title: str = "", height_band: Any = None) -> dict[str, Any]:
    """The figures of :func:`write_plots` (matplotlib ``Figure`` objects), by plot name."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    files: dict[str, Figure] = {}
    # A plot needs no more than a couple of thousand points per line.
    stride = max(1, len(ts) // 2000)

    def save(fig: Figure, name: str, *, tight: bool = True) -> None:
        if title:
            fig.suptitle(f"{title}: {name.replace('_', ' ')}")
        if tight:
            fig.tight_layout()
        files[name] = fig

    # Task errors: one panel per kind of error, so metres, radians of a frame and radians
    # of a whole posture do not share an axis.
    kinds = [
        ("position", ("position",), "position error [m]"),
        ("orientation", ("orientation", "angle"), "orientation error [rad]"),
        ("joints", ("joints",), "posture error [rad]"),
    ]
    present = [
        k for k in kinds if any(n.rsplit(".", 1)[-1] in k[1] for n in ts.error_names)
    ] or kinds[:1]
    fig = Figure(figsize=(8, 2.4 * len(present) + 0.6))
    for i, (_, channels, ylabel) in enumerate(present):
        ax = fig.add_subplot(len(present), 1, i + 1)
        for c, name in enumerate(ts.error_names):
            if name.rsplit(".", 1)[-1] in channels:
                ax.plot(ts.t, ts.errors[:, c], label=name, lw=1.2)
        ax.set_ylabel(ylabel)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        if ts.error_names:
            ax.legend(fontsize=7, loc="upper right")
    save(fig, "errors")

    j = ts.joints
    for name, values, lo, hi, ylabel in (
        ("joints", ts.q[:, j.qadr] if len(j.names) else None, j.lower, j.upper, "q [rad]"),
        (
            "velocities",
            ts.velocity[:, j.vadr] if len(j.names) else None,
            -j.vmax,
            j.vmax,
            "v [rad/s]",
        ),
    ):
        measured = (
            ts.qvel[:, j.vadr]
            if name == "velocities" and len(j.names) and not np.array_equal(ts.qvel, ts.velocity)
            else None
        )
        if len(j.names) > _GRID_MAX:
            fig = _joint_bands(stride, ts.t, values, lo, hi, j.names, name)
        else:
            fig = _joint_grid(stride, ts.t, values, lo, hi, j.names, ylabel, measured=measured)
        # tight_layout on dozens of axes costs seconds; the grid sets its own spacing.
        save(fig, name, tight=False)

    save(_accelerations(ts, stride), "accelerations", tight=False)

    fig = Figure(figsize=(6, 3.5))
    ax = fig.add_subplot(1, 1, 1)
    tick_us = ts.tick_time * 1e6
    solve_us = ts.solve_time * 1e6
    # Log bins on a log axis: a few slow ticks (the first, a setup) would otherwise squash
    # every other tick into the first bin.
    positive = np.concatenate([tick_us, solve_us])
    positive = positive[np.isfinite(positive) & (positive > 0)]
    if positive.size:
        bins = np.geomspace(float(positive.min()) * 0.9, float(positive.max()) * 1.1, 60)
        ax.hist(tick_us[tick_us > 0], bins=list(bins), alpha=0.7, label="tick")
        ax.hist(solve_us[solve_us > 0], bins=list(bins), alpha=0.7, label="QP solve")
        ax.axvline(float(np.median(tick_us)), color="k", lw=1, ls="--", label="tick median")
        ax.axvline(float(np.percentile(tick_us, 99)), color="r", lw=1, ls=":", label="tick p99")
        ax.set_xscale("log")
        _plain_log_ticks(ax.xaxis)
        ax.legend(fontsize=7)
    ax.set_xlabel("time per tick [µs] (log scale)")
    ax.set_ylabel("ticks [count]")
    save(fig, "tick_time")

    fig = Figure(figsize=(8, 3.2))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(ts.t, ts.sigma_min, lw=1.2)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("σ_min of weighted\ntask Jacobian [-]")
    ax.grid(alpha=0.3)
    finite = ts.sigma_min[np.isfinite(ts.sigma_min)]
    if finite.size and np.all(finite > 0):
        ax.set_yscale("log")
        _plain_log_ticks(ax.yaxis)
    save(fig, "sigma_min")

    b = ts.balance
    if b is not None and len(ts) and np.isfinite(b.base_height).all():
        save(pelvis_height_figure(b, ts.t, height_band), "pelvis_height")
    return files


def _plain_log_ticks(axis: Any) -> None:
    """Readable labels on a log axis, in plain numbers (``0.02``, ``150``): evenly spaced
    ones when it spans up to a decade, 1, 2 and 5 of each decade up to two, else at most
    seven decades, and none on the other minor ticks. (matplotlib's default labels every
    minor tick of an axis spanning less than a decade, ``2.6x10^-1``, ``2.7x10^-1``, ...,
    crowded into each other, and may label none inside a narrow span.)"""
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    lo, hi = sorted(axis.get_view_interval())
    decades = math.log10(hi / lo) if lo > 0 and hi > lo else 0.0
    if decades <= 1.0:
        axis.set_major_locator(MaxNLocator(nbins=5))
    else:
        subs = (1.0, 2.0, 5.0) if decades <= 2.0 else (1.0,)
        axis.set_major_locator(LogLocator(base=10.0, subs=subs, numticks=7))
    axis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:.3g}"))
    axis.set_minor_locator(LogLocator(base=10.0, subs=tuple(range(1, 10))))
    axis.set_minor_formatter(NullFormatter())


def _accelerations(ts: TimeSeries, stride: int) -> Any:
    """Command (and measured) acceleration per joint, with the acceleration limits."""
    from .metrics import command_derivatives

    j = ts.joints
    if not len(j.names):
        return _joint_grid(stride, ts.t, None, j.vmax, j.vmax, j.names, "")
    acc, _ = command_derivatives(ts.t, ts.velocity[:, j.vadr])
    measured = None
    if not np.array_equal(ts.qvel, ts.velocity):
        measured, _ = command_derivatives(ts.t, ts.qvel[:, j.vadr])
    amax = j.amax if j.amax is not None else np.full(len(j.names), np.inf)
    if len(j.names) > _GRID_MAX:
        return _joint_bands(stride, ts.t, acc, -amax, amax, j.names, "accelerations")
    return _joint_grid(stride, ts.t, acc, -amax, amax, j.names, "a [rad/s²]", measured=measured)


_GRID_MAX = 12
"""Robots with more 1-dof joints get normalized plots (one panel per ten joints)."""


def _joint_bands(
    stride: int,
    t: np.ndarray,
    values: np.ndarray | None,
    lo: np.ndarray,
    hi: np.ndarray,
    names: Sequence[str],
    kind: str,
) -> Any:
    """Many joints: each one normalized to its limits, ten per panel (a grid of dozens of
    panels takes seconds to draw and is hard to read)."""
    from matplotlib.figure import Figure

    assert values is not None  # callers pass values whenever there are joints
    groups = [list(range(i, min(i + 10, len(names)))) for i in range(0, len(names), 10)]
    fig = Figure(figsize=(10, 2.8 * len(groups) + 0.6))
    t = t[::stride]
    values = values[::stride]
    for g, idx in enumerate(groups):
        ax = fig.add_subplot(len(groups), 1, g + 1)
        if kind == "joints":
            span = np.where(np.isfinite(hi - lo) & (hi > lo), hi - lo, 1.0)
            base = np.where(np.isfinite(lo), lo, 0.0)
            ax.axhspan(0.0, 1.0, color="C2", alpha=0.08)
            for y in (0.0, 1.0):
                ax.axhline(y, color="C3", lw=0.8, ls="--")
            for i in idx:
                ax.plot(t, (values[:, i] - base[i]) / span[i], lw=1.0, label=names[i])
            ax.set_ylabel("q in joint range [-]\n(0 = lower, 1 = upper limit)", fontsize=8)
        elif kind == "accelerations" and not np.all(np.isfinite(hi) & (hi > 0)):
            # Without an acceleration limit for every joint there is nothing to normalize by.
            for i in idx:
                ax.plot(t, values[:, i], lw=1.0, label=names[i])
            ax.set_ylabel("a [rad/s²]", fontsize=8)
        else:
            scale = np.where(np.isfinite(hi) & (hi > 0), hi, 1.0)
            ax.axhspan(-1.0, 1.0, color="C2", alpha=0.08)
            for y in (-1.0, 1.0):
                ax.axhline(y, color="C3", lw=0.8, ls="--")
            for i in idx:
                ax.plot(t, values[:, i] / scale[i], lw=1.0, label=names[i])
            limit = "acceleration" if kind == "accelerations" else "velocity"
            symbol = "a" if kind == "accelerations" else "v"
            ax.set_ylabel(f"{symbol} / {limit} limit [-]", fontsize=8)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.subplots_adjust(left=0.08, right=0.8, hspace=0.45)
    return fig


def _joint_grid(
    stride: int,
    t: np.ndarray,
    values: np.ndarray | None,
    lo: np.ndarray,
    hi: np.ndarray,
    names: Sequence[str],
    ylabel: str,
    *,
    measured: np.ndarray | None = None,
) -> Any:
    from matplotlib.figure import Figure

    n = max(len(names), 1)
    cols = min(n, 4 if n <= 16 else 6)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(2.6 * cols + 0.6, 1.9 * rows + 0.8))
    fig.subplots_adjust(
        left=0.07,
        right=0.98,
        bottom=0.5 / (1.9 * rows + 0.8),
        top=1 - 0.6 / (1.9 * rows + 0.8),
        wspace=0.3,
        hspace=0.55,
    )
    if values is None:
        ax = fig.add_subplot(1, 1, 1)
        ax.text(0.5, 0.5, "no hinge or slide joints", ha="center", va="center")
        return fig
    t = t[::stride]
    values = values[::stride]
    if measured is not None:
        measured = measured[::stride]
    for i, name in enumerate(names):
        ax = fig.add_subplot(rows, cols, i + 1)
        ax.locator_params(nbins=4)
        if measured is not None:
            ax.plot(t, measured[:, i], lw=0.8, color="0.6", label="measured")
        ax.plot(
            t, values[:, i], lw=1.0, color="C0", label="command" if measured is not None else None
        )
        span = float(np.ptp(values[:, i])) if len(t) else 0.0
        if np.isfinite(lo[i]) and np.isfinite(hi[i]):
            ax.axhspan(lo[i], hi[i], color="C2", alpha=0.08)
            ax.axhline(lo[i], color="C3", lw=0.8, ls="--")
            ax.axhline(hi[i], color="C3", lw=0.8, ls="--")
            # Keep the band visible but do not squash the signal when the range is wide.
            vmin = float(np.min(values[:, i])) if len(t) else lo[i]
            vmax = float(np.max(values[:, i])) if len(t) else hi[i]
            pad = max(0.15 * (hi[i] - lo[i]), span, 1e-3)
            ax.set_ylim(
                max(lo[i] - 0.05 * (hi[i] - lo[i]), vmin - pad),
                min(hi[i] + 0.05 * (hi[i] - lo[i]), vmax + pad),
            )
        if np.isfinite(lo[i]) and np.isfinite(hi[i]):
            ax.set_title(f"{name}  [{lo[i]:.3g}, {hi[i]:.3g}]", fontsize=8)
        else:
            ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=6)
        if i % cols == 0:
            ax.set_ylabel(ylabel, fontsize=7)
        if i >= n - cols:
            ax.set_xlabel("time [s]", fontsize=7)
        if measured is not None and i == 0:
            ax.legend(fontsize=6)
    return fig
