"""What a run leaves behind: time series, metrics, acceptance, plots and a summary table.

Everything here works from a :class:`TimeSeries` (and the :class:`JointTable` of the
robot), so a finished run can be re-analysed from its files alone::

    result = qpik.RunResult.load("runs/panda_circle")
    result.metrics["errors"]["ee.position"]["max"]
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from .._errors import InvalidInput
from .._status import Status
from .spec import CHANNEL_UNITS, Criteria

STATUS_NAMES: tuple[str, ...] = tuple(s.value for s in Status)
"""Status names in the order of the integer codes stored in ``timeseries.npz``."""

POSITION_TOLERANCE = 1e-8
"""A joint counts as outside its range beyond this distance [rad] or [m]."""
VELOCITY_TOLERANCE = 1e-6
"""A joint velocity counts as over its limit beyond this relative excess (plus 1e-9)."""

TIMESERIES_FILE = "timeseries.npz"
METRICS_FILE = "metrics.json"


@dataclass(frozen=True)
class JointTable:
    """The 1-dof (hinge and slide) joints of a robot, with their limits.

    Attributes:
        names: Joint names, (J,).
        qadr: Index of each joint in ``q``, (J,).
        vadr: Index of each joint in the velocity vector, (J,).
        lower: Lower position limit [rad] or [m] (-inf when unlimited), (J,).
        upper: Upper position limit (+inf when unlimited), (J,).
        vmax: Velocity limit [rad/s] or [m/s] (inf when none), (J,).
    """

    names: tuple[str, ...]
    qadr: np.ndarray
    vadr: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    vmax: np.ndarray

    @classmethod
    def from_model(
        cls, model: mujoco.MjModel, vmax: Mapping[str, float] | None = None
    ) -> JointTable:
        """Collect the hinge and slide joints of ``model``.

        Args:
            model: The model.
            vmax: Joint name -> velocity limit; joints left out have none.
        """
        names, qadr, vadr, lo, hi, vm = [], [], [], [], [], []
        vmax = vmax or {}
        for j in range(model.njnt):
            if int(model.jnt_type[j]) not in (
                int(mujoco.mjtJoint.mjJNT_HINGE),
                int(mujoco.mjtJoint.mjJNT_SLIDE),
            ):
                continue
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
            names.append(name)
            qadr.append(int(model.jnt_qposadr[j]))
            vadr.append(int(model.jnt_dofadr[j]))
            if model.jnt_limited[j]:
                lo.append(float(model.jnt_range[j, 0]))
                hi.append(float(model.jnt_range[j, 1]))
            else:
                lo.append(-math.inf)
                hi.append(math.inf)
            vm.append(float(vmax.get(name, math.inf)))
        return cls(
            tuple(names),
            np.asarray(qadr, dtype=int),
            np.asarray(vadr, dtype=int),
            np.asarray(lo, dtype=float),
            np.asarray(hi, dtype=float),
            np.asarray(vm, dtype=float),
        )


@dataclass
class TimeSeries:
    """Per-tick log of a run (N ticks).

    Attributes:
        t: Tick times [s], (N,).
        q: Configuration measured at the start of each tick, (N, nq).
        velocity: Commanded velocity [rad/s] or [m/s], (N, nv).
        qvel: Measured velocity (physics mode; the command in kinematic mode), (N, nv).
        errors: Task errors at the start of each tick, (N, C), in the units of
            :data:`qpik.experiment.spec.CHANNEL_UNITS`.
        error_names: Channel names ``"<task>.<channel>"``, (C,).
        status: Status codes (indices into :data:`STATUS_NAMES`), (N,).
        solve_time: QP solve time [s], (N,).
        tick_time: Controller tick time [s], (N,).
        sigma_min: Smallest singular value of the weighted task Jacobian, (N,).
        iterations: Backend iterations, (N,).
        joints: The robot's 1-dof joints and their limits.
    """

    t: np.ndarray
    q: np.ndarray
    velocity: np.ndarray
    qvel: np.ndarray
    errors: np.ndarray
    error_names: tuple[str, ...]
    status: np.ndarray
    solve_time: np.ndarray
    tick_time: np.ndarray
    sigma_min: np.ndarray
    iterations: np.ndarray
    joints: JointTable

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def error(self, channel: str) -> np.ndarray:
        """The (N,) error of one channel, e.g. ``"ee.position"``."""
        try:
            return np.asarray(self.errors[:, self.error_names.index(channel)])
        except ValueError:
            raise InvalidInput(
                f"no error channel {channel!r}; channels: {', '.join(self.error_names)}"
            ) from None

    def statuses(self) -> list[Status]:
        """The status of every tick."""
        return [Status(STATUS_NAMES[int(c)]) for c in self.status]

    def save(self, path: str | Path) -> None:
        """Write the series to an ``.npz`` file (no pickles)."""
        j = self.joints
        np.savez_compressed(
            path,
            t=self.t,
            q=self.q,
            velocity=self.velocity,
            qvel=self.qvel,
            errors=self.errors,
            error_names=np.asarray(self.error_names, dtype=str),
            status=self.status,
            status_names=np.asarray(STATUS_NAMES, dtype=str),
            solve_time=self.solve_time,
            tick_time=self.tick_time,
            sigma_min=self.sigma_min,
            iterations=self.iterations,
            joint_names=np.asarray(j.names, dtype=str),
            joint_qadr=j.qadr,
            joint_vadr=j.vadr,
            joint_lower=j.lower,
            joint_upper=j.upper,
            joint_vmax=j.vmax,
        )

    @classmethod
    def load(cls, path: str | Path) -> TimeSeries:
        """Read a series written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as z:
            names = tuple(str(s) for s in z["status_names"])
            codes = np.asarray(z["status"])
            # Map stored codes onto this version's status order (robust to reordering).
            remap = np.asarray([STATUS_NAMES.index(n) for n in names], dtype=np.int8)
            return cls(
                t=z["t"],
                q=z["q"],
                velocity=z["velocity"],
                qvel=z["qvel"],
                errors=z["errors"],
                error_names=tuple(str(s) for s in z["error_names"]),
                status=remap[codes] if len(codes) else codes,
                solve_time=z["solve_time"],
                tick_time=z["tick_time"],
                sigma_min=z["sigma_min"],
                iterations=z["iterations"],
                joints=JointTable(
                    tuple(str(s) for s in z["joint_names"]),
                    z["joint_qadr"],
                    z["joint_vadr"],
                    z["joint_lower"],
                    z["joint_upper"],
                    z["joint_vmax"],
                ),
            )


# ----------------------------------------------------------------------------------------
# Metrics and acceptance
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CriterionResult:
    """The outcome of one acceptance criterion.

    Attributes:
        name: What was checked, e.g. ``"max_error[ee.position]"``.
        value: The measured value.
        limit: The bound it must not exceed.
        passed: ``value <= limit``.
        unit: Unit of ``value`` and ``limit`` ("" for counts).
    """

    name: str
    value: float
    limit: float
    passed: bool
    unit: str = ""

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "value": _finite_or_none(self.value),
            "limit": self.limit,
            "passed": self.passed,
            "unit": self.unit,
        }


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _stats(x: np.ndarray) -> dict[str, float | None]:
    if x.size == 0:
        return {"rms": None, "max": None, "final": None}
    return {
        "rms": float(np.sqrt(np.mean(x**2))),
        "max": float(np.max(x)),
        "final": float(x[-1]),
    }


def _percentiles(x: np.ndarray) -> dict[str, float | None]:
    if x.size == 0:
        return {"median": None, "p99": None, "max": None, "mean": None}
    return {
        "median": float(np.median(x)),
        "p99": float(np.percentile(x, 99)),
        "max": float(np.max(x)),
        "mean": float(np.mean(x)),
    }


def joint_limit_stats(ts: TimeSeries) -> dict[str, Any]:
    """Minimum margin to the joint ranges and the count/size of range violations."""
    j = ts.joints
    limited = np.isfinite(j.lower) | np.isfinite(j.upper)
    out: dict[str, Any] = {
        "min_margin": None,
        "min_margin_joint": None,
        "violations": 0,
        "max_violation": 0.0,
        "violating_joints": [],
        "tolerance": POSITION_TOLERANCE,
        "unit": "rad or m",
    }
    if not limited.any() or len(ts) == 0:
        return out
    idx = np.flatnonzero(limited)
    q = ts.q[:, j.qadr[idx]]
    margin = np.minimum(q - j.lower[idx], j.upper[idx] - q)  # (N, J); < 0 outside
    k = np.unravel_index(int(np.argmin(margin)), margin.shape)
    out["min_margin"] = float(margin[k])
    out["min_margin_joint"] = j.names[idx[k[1]]]
    bad = margin < -POSITION_TOLERANCE
    out["violations"] = int(bad.sum())
    out["max_violation"] = float(max(0.0, -float(margin.min())))
    out["violating_joints"] = sorted({j.names[idx[c]] for c in np.flatnonzero(bad.any(axis=0))})
    return out


def velocity_limit_stats(ts: TimeSeries, velocity: np.ndarray) -> dict[str, Any]:
    """Count and size of joint velocity limit violations of ``velocity`` (N, nv)."""
    j = ts.joints
    has = np.isfinite(j.vmax)
    out: dict[str, Any] = {
        "violations": 0,
        "max_violation": 0.0,
        "max_ratio": None,
        "violating_joints": [],
        "unit": "rad/s or m/s",
    }
    if not has.any() or len(ts) == 0:
        return out
    idx = np.flatnonzero(has)
    v = np.abs(velocity[:, j.vadr[idx]])
    vmax = j.vmax[idx]
    excess = v - vmax
    bad = v > vmax * (1.0 + VELOCITY_TOLERANCE) + 1e-9
    out["violations"] = int(bad.sum())
    out["max_violation"] = float(max(0.0, float(excess.max())))
    out["max_ratio"] = float((v / vmax).max())
    out["violating_joints"] = sorted({j.names[idx[c]] for c in np.flatnonzero(bad.any(axis=0))})
    return out


def compute_metrics(
    ts: TimeSeries, criteria: Criteria, *, info: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """Every figure of ``metrics.json`` from a time series, with acceptance results.

    Args:
        ts: The run's time series.
        criteria: The acceptance criteria of the run's mode.
        info: Extra run facts copied to the top of the metrics (spec, mode, solver...).
    """
    settle = ts.t >= criteria.settling_time - 1e-12
    errors: dict[str, Any] = {}
    for c, name in enumerate(ts.error_names):
        e = ts.errors[:, c]
        unit = CHANNEL_UNITS.get(name.rsplit(".", 1)[-1], "")
        after = _stats(e[settle])
        errors[name] = {
            "unit": unit,
            **_stats(e),
            "max_after_settling": after["max"],
            "rms_after_settling": after["rms"],
        }
    codes, counts = np.unique(ts.status, return_counts=True)
    status_counts = {STATUS_NAMES[int(c)]: int(n) for c, n in zip(codes, counts, strict=True)}
    non_ok = len(ts) - status_counts.get(Status.OK.value, 0)
    finite_sigma = ts.sigma_min[np.isfinite(ts.sigma_min)]
    sigma: dict[str, Any] = {"min": None, "at_time": None, "final": None}
    if finite_sigma.size:
        i = int(np.nanargmin(np.where(np.isfinite(ts.sigma_min), ts.sigma_min, np.inf)))
        sigma = {
            "min": float(ts.sigma_min[i]),
            "at_time": float(ts.t[i]),
            "final": float(ts.sigma_min[-1]),
        }
    metrics: dict[str, Any] = dict(info or {})
    metrics.update(
        {
            "ticks": len(ts),
            "errors": errors,
            "settling_time": criteria.settling_time,
            "tick_time": {"unit": "s", **_percentiles(ts.tick_time)},
            "solve_time": {"unit": "s", **_percentiles(ts.solve_time)},
            "status_counts": status_counts,
            "non_ok_ticks": int(non_ok),
            "joint_limits": joint_limit_stats(ts),
            "velocity_limits": velocity_limit_stats(ts, ts.velocity),
            "measured_velocity_limits": velocity_limit_stats(ts, ts.qvel),
            "sigma_min": sigma,
        }
    )
    results = evaluate(metrics, criteria)
    metrics["acceptance"] = {
        "passed": all(r.passed for r in results),
        "criteria": [r.as_dict() for r in results],
    }
    return metrics


def evaluate(metrics: Mapping[str, Any], criteria: Criteria) -> list[CriterionResult]:
    """Check ``criteria`` against computed ``metrics`` (see :func:`compute_metrics`)."""
    out: list[CriterionResult] = []
    errors = metrics["errors"]
    for key, field_name in (
        ("max_error", "max_after_settling"),
        ("rms_error", "rms_after_settling"),
        ("final_error", "final"),
    ):
        for channel, limit in getattr(criteria, key).items():
            value = errors[channel][field_name]
            value = math.inf if value is None else float(value)
            out.append(
                CriterionResult(
                    f"{key}[{channel}]", value, limit, value <= limit, errors[channel]["unit"]
                )
            )
    counts = (
        ("max_joint_limit_violations", metrics["joint_limits"]["violations"]),
        ("max_velocity_limit_violations", metrics["velocity_limits"]["violations"]),
        ("max_non_ok_ticks", metrics["non_ok_ticks"]),
    )
    for key, value in counts:
        limit = getattr(criteria, key)
        if limit is not None:
            out.append(CriterionResult(key, float(value), float(limit), value <= limit))
    return out


# ----------------------------------------------------------------------------------------
# Results on disk
# ----------------------------------------------------------------------------------------


@dataclass
class RunResult:
    """The outcome of :func:`qpik.run` (or of a finished run read back with :meth:`load`).

    Attributes:
        out: The run directory.
        metrics: The content of ``metrics.json``.
        timeseries: The per-tick log.
        files: Output name -> path (``metrics``, ``timeseries``, plots, ``video``).
        spec: The spec that was run (None when loaded from disk).
    """

    out: Path
    metrics: dict[str, Any]
    timeseries: TimeSeries
    files: dict[str, Path] = field(default_factory=dict)
    spec: Any = None

    @property
    def passed(self) -> bool:
        """True when every acceptance criterion passed."""
        return bool(self.metrics["acceptance"]["passed"])

    @property
    def criteria(self) -> list[CriterionResult]:
        """The acceptance results, one per criterion."""
        return [
            CriterionResult(
                c["name"],
                math.inf if c["value"] is None else c["value"],
                c["limit"],
                c["passed"],
                c.get("unit", ""),
            )
            for c in self.metrics["acceptance"]["criteria"]
        ]

    @property
    def failures(self) -> list[CriterionResult]:
        """The criteria that failed."""
        return [c for c in self.criteria if not c.passed]

    @classmethod
    def load(cls, out: str | Path) -> RunResult:
        """Read a finished run from its directory."""
        out = Path(out)
        metrics_path = out / METRICS_FILE
        ts_path = out / TIMESERIES_FILE
        for p in (metrics_path, ts_path):
            if not p.is_file():
                raise InvalidInput(f"{out}: not a qpik run directory ({p.name} is missing)")
        metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
        files = {p.stem: p for p in sorted(out.glob("*.png"))}
        files.update(metrics=metrics_path, timeseries=ts_path)
        if (out / "video.mp4").exists():
            files["video"] = out / "video.mp4"
        return cls(out=out, metrics=metrics, timeseries=TimeSeries.load(ts_path), files=files)


def write_metrics(metrics: Mapping[str, Any], path: Path) -> None:
    """Write ``metrics.json`` (NaN and inf become null, so any JSON reader accepts it)."""
    path.write_text(json.dumps(_jsonable(metrics), indent=2, allow_nan=False) + "\n", "utf-8")


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


# ----------------------------------------------------------------------------------------
# Plots
# ----------------------------------------------------------------------------------------

PLOTS = ("errors", "joints", "velocities", "tick_time", "sigma_min")
"""The PNG plots every run writes (``<name>.png``)."""


def write_plots(ts: TimeSeries, out: Path, *, title: str = "") -> dict[str, Path]:
    """Write the PNG plots of a run into ``out`` and return them by name."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    files: dict[str, Path] = {}
    # A plot needs no more than a couple of thousand points per line.
    stride = max(1, len(ts) // 2000)

    def save(fig: Figure, name: str, *, tight: bool = True) -> None:
        if title:
            fig.suptitle(f"{title}: {name.replace('_', ' ')}")
        if tight:
            fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=90)
        files[name] = path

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

    fig = Figure(figsize=(6, 3.5))
    ax = fig.add_subplot(1, 1, 1)
    tick_us = ts.tick_time * 1e6
    solve_us = ts.solve_time * 1e6
    if len(ts):
        hi_edge = max(float(np.percentile(tick_us, 99.5)) * 1.2, 1.0)
        bins = np.linspace(0.0, hi_edge, 60)
        ax.hist(np.clip(tick_us, 0, hi_edge), bins=list(bins), alpha=0.7, label="tick")
        ax.hist(np.clip(solve_us, 0, hi_edge), bins=list(bins), alpha=0.7, label="QP solve")
        ax.axvline(float(np.median(tick_us)), color="k", lw=1, ls="--", label="tick median")
        ax.axvline(float(np.percentile(tick_us, 99)), color="r", lw=1, ls=":", label="tick p99")
        ax.legend(fontsize=7)
    ax.set_xlabel("time per tick [µs] (clipped at the 99.5th percentile x 1.2)")
    ax.set_ylabel("ticks [count]")
    save(fig, "tick_time")

    fig = Figure(figsize=(8, 3.2))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(ts.t, ts.sigma_min, lw=1.2)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("σ_min of weighted task Jacobian [-]")
    ax.grid(alpha=0.3)
    finite = ts.sigma_min[np.isfinite(ts.sigma_min)]
    if finite.size and np.all(finite > 0):
        ax.set_yscale("log")
    save(fig, "sigma_min")
    return files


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
        else:
            scale = np.where(np.isfinite(hi) & (hi > 0), hi, 1.0)
            ax.axhspan(-1.0, 1.0, color="C2", alpha=0.08)
            for y in (-1.0, 1.0):
                ax.axhline(y, color="C3", lw=0.8, ls="--")
            for i in idx:
                ax.plot(t, values[:, i] / scale[i], lw=1.0, label=names[i])
            ax.set_ylabel("v / velocity limit [-]", fontsize=8)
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


# ----------------------------------------------------------------------------------------
# Console summary
# ----------------------------------------------------------------------------------------


def _fmt(x: float | None, unit: str = "") -> str:
    if x is None:
        return "-"
    if unit == "s":
        return f"{x * 1e6:.1f} µs"
    return f"{x:.3g}" + (f" {unit}" if unit else "")


def _limit_cells(check: Any, unit: str = "") -> tuple[str, str]:
    """The "limit" and "ok" cells of a summary row for an acceptance check (or none)."""
    if not check:
        return "", ""
    return _fmt(check.limit, unit), "✓" if check.passed else "✗"


def summary_table(result: RunResult) -> Any:
    """A :class:`rich.table.Table` summarizing a run (errors, timing, limits, acceptance)."""
    from rich.table import Table

    m = result.metrics
    title = f"{m.get('spec', '')} ({m.get('mode', '')}, {m.get('solver', '')})"
    table = Table(title=title, show_lines=False)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("limit", justify="right")
    table.add_column("ok", justify="center")
    checks = {c.name: c for c in result.criteria}
    for name, e in m["errors"].items():
        c = checks.get(f"max_error[{name}]")
        table.add_row(
            f"{name} max error after {m['settling_time']:g} s",
            _fmt(e["max_after_settling"], e["unit"]),
            *_limit_cells(c, e["unit"]),
        )
        for key, label, field_name in (
            ("rms_error", "RMS", "rms_after_settling"),
            ("final_error", "final", "final"),
        ):
            c = checks.get(f"{key}[{name}]")
            if c:
                table.add_row(
                    f"{name} {label} error",
                    _fmt(e[field_name], e["unit"]),
                    _fmt(c.limit, e["unit"]),
                    "✓" if c.passed else "✗",
                )
    tt = m["tick_time"]
    table.add_row(
        "tick time median / p99 / max",
        f"{_fmt(tt['median'], 's')} / {_fmt(tt['p99'], 's')} / {_fmt(tt['max'], 's')}",
        "",
        "",
    )
    status = ", ".join(f"{k} {v}" for k, v in m["status_counts"].items())
    c = checks.get("max_non_ok_ticks")
    table.add_row("status counts", status, *_limit_cells(c))
    jl = m["joint_limits"]
    c = checks.get("max_joint_limit_violations")
    table.add_row(
        "joint-limit violations (min margin)",
        f"{jl['violations']} ({_fmt(jl['min_margin'])})",
        *_limit_cells(c),
    )
    vl = m["velocity_limits"]
    c = checks.get("max_velocity_limit_violations")
    table.add_row(
        "velocity-limit violations (max |v|/vmax)",
        f"{vl['violations']} ({_fmt(vl['max_ratio'])})",
        *_limit_cells(c),
    )
    table.add_row("σ_min (smallest seen)", _fmt(m["sigma_min"]["min"]), "", "")
    verdict = "[green]PASS[/green]" if result.passed else "[red]FAIL[/red]"
    table.add_row("acceptance", verdict, "", "")
    return table
