"""Metrics of a run (errors, limit violations, timing) and its acceptance criteria;
:class:`RunResult`, the outputs of a run, and ``metrics.json``."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..._errors import InvalidInput
from ..._files import atomic_write
from ..._status import Status
from ..specfile import CHANNEL_UNITS, Criteria
from .balance import balance_metrics
from .chatter import SIGN_DEADBAND, chatter_diagnosis
from .sanity import nonfinite_ticks, sanity_criteria
from .series import (
    METRICS_FILE,
    POSITION_TOLERANCE,
    STATUS_NAMES,
    TIMESERIES_FILE,
    VELOCITY_TOLERANCE,
    TimeSeries,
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
        passed: ``value <= limit``; False when the criterion is not evaluable.
        unit: Unit of ``value`` and ``limit`` ("" for counts).
        reason: Why the criterion could not be evaluated ("" when it was): an error
            criterion after settling of a run that ended before ``settling_time`` has no
            sample; it fails with this reason and ``value`` NaN (never a made-up inf).
        lower: ``limit`` is a lower bound (``passed`` is ``value >= limit``), as for
            ``min_support_margin``.
    """

    name: str
    value: float
    limit: float
    passed: bool
    unit: str = ""
    reason: str = ""
    lower: bool = False

    def as_dict(self) -> dict[str, Any]:
        out = {
            "name": self.name,
            "value": _finite_or_none(self.value),
            "limit": self.limit,
            "passed": self.passed,
            "unit": self.unit,
        }
        if self.reason:
            out["reason"] = self.reason
        if self.lower:
            out["lower"] = True
        return out

    def describe(self) -> str:
        """One line: ``max_error[ee.position] = 0.002 > 0.001 m`` or the reason."""
        if self.reason:
            return f"{self.name}: {self.reason}"
        unit = f" {self.unit}" if self.unit else ""
        ok_op, bad_op = (">=", "<") if self.lower else ("<=", ">")
        op = ok_op if self.passed else bad_op
        return f"{self.name} = {self.value:.4g} {op} {self.limit:.4g}{unit}"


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


ACCELERATION_TOLERANCE = 1e-6
"""A command change counts as over the acceleration limit beyond this relative excess
(plus 1e-6 rad/s^2)."""


def command_derivatives(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration ``(v_k - v_{k-1}) / dt`` and jerk ``(a_k - a_{k-1}) / dt`` (N, n) of a
    velocity series ``v`` (N, n) at times ``t`` (N,), from rest (``v_{-1} = a_{-1} = 0``:
    the first tick's change from standing still counts). ``dt`` of the first tick is that
    of the second (a single sample has no period: zeros)."""
    n = len(t)
    if n < 2:
        return np.zeros_like(v), np.zeros_like(v)
    dt = np.diff(t)
    dt = np.concatenate([dt[:1], dt])[:, None]
    v_prev = np.concatenate([np.zeros_like(v[:1]), v[:-1]])
    acc = (v - v_prev) / dt
    a_prev = np.concatenate([np.zeros_like(acc[:1]), acc[:-1]])
    return acc, (acc - a_prev) / dt


def sign_changes(v: np.ndarray, deadband: float = SIGN_DEADBAND) -> np.ndarray:
    """Number of sign reversals per column of ``v`` (N, n): ``|v| < deadband`` counts as
    no sign, so a joint passing through rest once reverses once."""
    s = np.where(v > deadband, 1, np.where(v < -deadband, -1, 0))
    out = np.zeros(v.shape[1], dtype=int)
    for c in range(v.shape[1]):
        nz = s[:, c][s[:, c] != 0]
        out[c] = int(np.count_nonzero(nz[1:] != nz[:-1])) if nz.size else 0
    return out


def smoothness_stats(ts: TimeSeries, velocity: np.ndarray) -> dict[str, Any]:
    """Peak acceleration and jerk per joint, and velocity sign changes per joint per
    second (chatter), of ``velocity`` (N, nv) (the command or the measured velocity)."""
    j = ts.joints
    names = list(j.names)
    out: dict[str, Any] = {
        "unit": {"acceleration": "rad/s^2 or m/s^2", "jerk": "rad/s^3 or m/s^3"},
        "peak_acceleration": {},
        "peak_jerk": {},
        "sign_changes_per_s": {},
        "max_peak_acceleration": None,
        "max_peak_acceleration_joint": None,
        "max_peak_jerk": None,
        "max_sign_changes_per_s": None,
    }
    if not names or len(ts) == 0:
        return out
    v = velocity[:, j.vadr]
    acc, jerk = command_derivatives(ts.t, v)
    peak_a = np.abs(acc).max(axis=0)
    peak_j = np.abs(jerk).max(axis=0)
    dt = float(ts.t[1] - ts.t[0]) if len(ts) > 1 else 0.0
    span = float(ts.t[-1] - ts.t[0]) + dt
    rate = sign_changes(v) / span if span > 0 else np.zeros(len(names))
    out["peak_acceleration"] = dict(zip(names, peak_a.tolist(), strict=True))
    out["peak_jerk"] = dict(zip(names, peak_j.tolist(), strict=True))
    out["sign_changes_per_s"] = dict(zip(names, rate.tolist(), strict=True))
    k = int(np.argmax(peak_a))
    out["max_peak_acceleration"] = float(peak_a[k])
    out["max_peak_acceleration_joint"] = names[k]
    out["max_peak_jerk"] = float(peak_j.max())
    out["max_sign_changes_per_s"] = float(rate.max())
    return out


def acceleration_limit_stats(ts: TimeSeries) -> dict[str, Any]:
    """Count of (tick, joint) commands whose change exceeds the acceleration limit."""
    j = ts.joints
    out: dict[str, Any] = {
        "violations": 0,
        "max_ratio": None,
        "violating_joints": [],
        "unit": "rad/s^2 or m/s^2",
    }
    amax = j.amax
    if amax is None or not np.isfinite(amax).any() or len(ts) == 0:
        return out
    idx = np.flatnonzero(np.isfinite(amax))
    acc, _ = command_derivatives(ts.t, ts.velocity[:, j.vadr[idx]])
    a = np.abs(acc)
    lim = amax[idx]
    bad = a > lim * (1.0 + ACCELERATION_TOLERANCE) + 1e-6
    out["violations"] = int(bad.sum())
    out["max_ratio"] = float((a / lim).max())
    out["violating_joints"] = sorted({j.names[idx[c]] for c in np.flatnonzero(bad.any(axis=0))})
    return out


NO_CRITERIA = "no criteria"
"""The verdict of a run that has no acceptance criterion (never "PASS")."""


def compute_metrics(
    ts: TimeSeries,
    criteria: Criteria,
    *,
    info: Mapping[str, Any] | None = None,
    channel_weights: Mapping[str, float] | None = None,
    singularity_epsilon: float | None = None,
    damping: float | None = None,
    sanity: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Every figure of ``metrics.json`` from a time series, with acceptance results.

    Args:
        ts: The run's time series.
        criteria: The acceptance criteria of the run's mode.
        info: Extra run facts copied to the top of the metrics (spec, mode, solver...).
        channel_weights, singularity_epsilon, damping: For the chatter diagnosis (see
            :func:`qpik.experiment.report.chatter.chatter_diagnosis`).
        sanity: The sanity facts (``report.sanity.sanity_metrics``); default: the
            non-finite ticks only.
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
            "end_time": float(ts.t[-1]) if len(ts) else None,
            "tick_time": {"unit": "s", **_percentiles(ts.tick_time)},
            "solve_time": {"unit": "s", **_percentiles(ts.solve_time)},
            "status_counts": status_counts,
            "non_ok_ticks": int(non_ok),
            "joint_limits": joint_limit_stats(ts),
            "velocity_limits": velocity_limit_stats(ts, ts.velocity),
            "measured_velocity_limits": velocity_limit_stats(ts, ts.qvel),
            "sigma_min": sigma,
            "smoothness": {
                "command": smoothness_stats(ts, ts.velocity),
                "measured": (
                    None if np.array_equal(ts.qvel, ts.velocity) else smoothness_stats(ts, ts.qvel)
                ),
            },
            "acceleration_limits": acceleration_limit_stats(ts),
            "chatter": chatter_diagnosis(
                ts,
                channel_weights=channel_weights,
                singularity_epsilon=singularity_epsilon,
                damping=damping,
            ),
        }
    )
    if ts.level_residuals is not None:
        metrics["levels"] = level_stats(ts, ts.level_residuals, errors)
    if ts.balance is not None:
        metrics["balance"] = balance_metrics(ts.balance, ts.t, ts.errors, ts.error_names)
    metrics["sanity"] = (
        dict(sanity)
        if sanity is not None
        else {"instability_warnings": None, "nonfinite_ticks": nonfinite_ticks(ts), "base": None}
    )
    results = evaluate(metrics, criteria)
    passed = all(r.passed for r in results)
    metrics["acceptance"] = {
        "passed": passed,
        "verdict": verdict_of(results),
        "criteria": [r.as_dict() for r in results],
    }
    return metrics


def verdict_of(results: list[CriterionResult]) -> str:
    """``"pass"``, ``"fail"`` or :data:`NO_CRITERIA`."""
    if not results:
        return NO_CRITERIA
    return "pass" if all(r.passed for r in results) else "fail"


def level_stats(
    ts: TimeSeries, residuals: np.ndarray, errors: Mapping[str, Any]
) -> list[dict[str, Any]]:
    """Per strict priority level: its error channels with their largest error after
    settling (``errors``: the metrics' per-channel figures), and its weighted residual
    after the command [1/s] (``residuals``: (N, L), held ticks NaN and left out)."""
    out = []
    for k in range(residuals.shape[1]):
        channels = [n for n, lv in zip(ts.error_names, ts.channel_levels, strict=True) if lv == k]
        res = residuals[:, k]
        out.append(
            {
                "level": k,
                "channels": {n: errors[n]["max_after_settling"] for n in channels},
                "residual": {"unit": "1/s", **_stats(res[np.isfinite(res)])},
            }
        )
    return out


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
            unit = errors[channel]["unit"]
            name = f"{key}[{channel}]"
            if value is None:
                end = metrics.get("end_time")
                ends = "there is no sample" if end is None else f"the last sample is at {end:g} s"
                reason = (
                    f"not evaluable: no sample after settling_time = "
                    f"{metrics['settling_time']:g} s ({ends})"
                )
                if field_name == "final":
                    reason = "not evaluable: the run has no sample"
                out.append(CriterionResult(name, math.nan, limit, False, unit, reason))
                continue
            value = float(value)
            out.append(CriterionResult(name, value, limit, value <= limit, unit))
    counts = (
        ("max_joint_limit_violations", metrics["joint_limits"]["violations"]),
        ("max_velocity_limit_violations", metrics["velocity_limits"]["violations"]),
        ("max_non_ok_ticks", metrics["non_ok_ticks"]),
        (
            "max_acceleration_limit_violations",
            metrics.get("acceleration_limits", {}).get("violations", 0),
        ),
    )
    for key, value in counts:
        limit = getattr(criteria, key)
        if limit is not None:
            out.append(CriterionResult(key, float(value), float(limit), value <= limit))
    if criteria.max_sign_changes_per_s is not None:
        command = (metrics.get("smoothness") or {}).get("command") or {}
        rate = command.get("max_sign_changes_per_s")
        limit = float(criteria.max_sign_changes_per_s)
        value = math.nan if rate is None else float(rate)
        out.append(CriterionResult("max_sign_changes_per_s", value, limit, value <= limit, "1/s"))
    if criteria.max_peak_acceleration is not None:
        command = (metrics.get("smoothness") or {}).get("command") or {}
        peak = command.get("max_peak_acceleration")
        limit = float(criteria.max_peak_acceleration)
        value = math.nan if peak is None else float(peak)
        # The tolerance of the acceleration-limit count: a command on its bound passes.
        ok = value <= limit * (1.0 + ACCELERATION_TOLERANCE) + 1e-6
        out.append(CriterionResult("max_peak_acceleration", value, limit, ok, "rad/s^2"))
    out.extend(_balance_criteria(metrics.get("balance"), criteria))
    for name, value, limit, ok, unit, reason, lower in sanity_criteria(metrics, criteria):
        out.append(CriterionResult(name, value, limit, ok, unit, reason, lower))
    return out


def _balance_criteria(
    balance: Mapping[str, Any] | None, criteria: Criteria
) -> list[CriterionResult]:
    """The balance criteria (pelvis height band, foot slip, support margin); a run without
    contacts (no ``balance`` metrics) fails them with the reason."""
    b = balance or {}
    no_contacts = "not evaluable: the run has no contacts (no balance figures)"
    out: list[CriterionResult] = []

    def add(name: str, value: float | None, limit: float, *, lower: bool, why: str) -> None:
        if value is None:
            reason = no_contacts if balance is None else f"not evaluable: {why}"
            out.append(CriterionResult(name, math.nan, limit, False, "m", reason, lower=lower))
            return
        ok = value >= limit if lower else value <= limit
        out.append(CriterionResult(name, float(value), limit, ok, "m", lower=lower))

    height = b.get("pelvis_height") or {}
    if criteria.pelvis_height is not None:
        lo, hi = criteria.pelvis_height
        why = "the model has no floating base"
        add("pelvis_height[min]", height.get("min"), lo, lower=True, why=why)
        add("pelvis_height[max]", height.get("max"), hi, lower=False, why=why)
    if criteria.max_foot_slip is not None:
        slip = (b.get("foot_slip") or {}).get("max")
        add("max_foot_slip", slip, criteria.max_foot_slip, lower=False, why="no contact")
    if criteria.min_support_margin is not None:
        margin = (b.get("support_margin") or {}).get("min")
        why = "no tick had a support polygon"
        add("min_support_margin", margin, criteria.min_support_margin, lower=True, why=why)
    if criteria.min_cop_inside_fraction is not None:
        cop = (b.get("measured_cop") or {}).get("inside_fraction")
        why = "no measured centre of pressure (kinematic mode)"
        add("min_cop_inside_fraction", cop, criteria.min_cop_inside_fraction, lower=True, why=why)
        out[-1] = dataclasses.replace(out[-1], unit="")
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
    def verdict(self) -> str:
        """``"pass"``, ``"fail"`` or ``"no criteria"`` (a run with nothing to check)."""
        acc = self.metrics["acceptance"]
        return str(acc.get("verdict") or verdict_of(self.criteria))

    @property
    def criteria(self) -> list[CriterionResult]:
        """The acceptance results, one per criterion."""
        return [
            CriterionResult(
                c["name"],
                (math.nan if c.get("reason") else math.inf) if c["value"] is None else c["value"],
                c["limit"],
                c["passed"],
                c.get("unit", ""),
                c.get("reason", ""),
                bool(c.get("lower", False)),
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
    """Write ``metrics.json`` atomically (NaN and inf become null, so any JSON reader
    accepts it)."""
    atomic_write(path, json.dumps(_jsonable(metrics), indent=2, allow_nan=False) + "\n")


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
