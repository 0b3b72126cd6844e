"""The sanity checks of a run: did the simulation stay a simulation?

Facts (``metrics["sanity"]``): MuJoCo's instability warnings (``data.warning``: bad qpos,
qvel, qacc or ctrl, after each of which MuJoCo resets the state), ticks with a non-finite
measured state, and for a floating base its lowest height above the robot's lowest point
at the start (as a fraction of the start value) and its largest tilt from its start
orientation. Every physics run is judged by them (``SANITY_DEFAULTS`` in
``experiment/specfile/schema.py``; tuned in ``[acceptance]``), with the fraction of
non-OK ticks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..specfile import Criteria
from .series import TimeSeries


def nonfinite_ticks(ts: TimeSeries) -> int:
    """Ticks whose measured configuration or velocity has a non-finite entry."""
    if len(ts) == 0:
        return 0
    bad = ~np.isfinite(ts.q).all(axis=1) | ~np.isfinite(ts.qvel).all(axis=1)
    return int(bad.sum())


def _tilt_deg(quat0: np.ndarray, quats: np.ndarray) -> np.ndarray:
    """Angle [deg] between the body z axis of ``quat0`` (w, x, y, z) and of each row of
    ``quats`` (N, 4)."""

    def zaxis(q: np.ndarray) -> np.ndarray:
        w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
        n = np.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / n, x / n, y / n, z / n
        return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)

    c = np.clip(zaxis(quats) @ zaxis(quat0), -1.0, 1.0)
    return np.degrees(np.arccos(c))


def sanity_metrics(
    ts: TimeSeries,
    *,
    warnings: Mapping[str, int] | None,
    base_qadr: int | None,
    ground: float,
) -> dict[str, Any]:
    """The sanity facts of a run.

    Args:
        ts: The run's time series (measured ``q`` and ``qvel``).
        warnings: MuJoCo's instability warning counters at the end of the run (None: a
            kinematic run, which has no simulation).
        base_qadr: Index in ``q`` of the floating base's free joint, or None.
        ground: [m] Height of the robot's lowest point at the start configuration (the
            base's height is measured from it).
    """
    out: dict[str, Any] = {
        "instability_warnings": None,
        "nonfinite_ticks": nonfinite_ticks(ts),
        "base": None,
    }
    if warnings is not None:
        out["instability_warnings"] = {**dict(warnings), "total": int(sum(warnings.values()))}
    if base_qadr is not None and len(ts) > 0:
        q = ts.q[:, base_qadr : base_qadr + 7]
        ok = np.isfinite(q).all(axis=1)
        if ok.any():
            z0 = float(q[0, 2]) - ground
            height = q[ok, 2] - ground
            tilt = _tilt_deg(q[0, 3:7], q[ok, 3:7])
            k = int(np.argmin(height))
            out["base"] = {
                "unit": {"height": "m", "tilt": "deg"},
                "ground": ground,
                "start_height": z0,
                "min_height": float(height[k]),
                "min_height_time": float(ts.t[ok][k]),
                "min_height_ratio": float(height[k] / z0) if z0 > 0 else None,
                "max_tilt": float(tilt.max()),
                "max_tilt_time": float(ts.t[ok][int(np.argmax(tilt))]),
            }
    return out


Check = tuple[str, float, float, bool, str, str, bool]
"""A checked criterion: name, value, limit, passed, unit, reason, lower (the fields of
``report.metrics.CriterionResult``)."""


def _check(
    name: str,
    value: float,
    limit: float,
    passed: bool,
    unit: str = "",
    reason: str = "",
    *,
    lower: bool = False,
) -> Check:
    return (name, float(value), float(limit), bool(passed), unit, reason, lower)


def sanity_criteria(metrics: Mapping[str, Any], criteria: Criteria) -> list[Check]:
    """The sanity criteria of ``criteria`` that are set, checked against ``metrics``
    (a base criterion on a robot without a floating base is not applicable: left out)."""
    s = metrics.get("sanity") or {}
    out: list[Check] = []
    if criteria.max_instability_warnings is not None:
        w = s.get("instability_warnings") or {}
        total = float(w.get("total", 0))
        lim = float(criteria.max_instability_warnings)
        named = ", ".join(f"{k} {v}" for k, v in w.items() if k != "total" and v)
        reason = f"MuJoCo reported an unstable simulation ({named})" if total > lim else ""
        out.append(_check("max_instability_warnings", total, lim, total <= lim, "", reason))
    if criteria.max_nonfinite_ticks is not None:
        n = float(s.get("nonfinite_ticks", 0))
        lim = float(criteria.max_nonfinite_ticks)
        out.append(_check("max_nonfinite_ticks", n, lim, n <= lim))
    base = s.get("base")
    if base is not None:
        ratio = base.get("min_height_ratio")
        if criteria.min_base_height_ratio is not None and ratio is not None:
            lim = float(criteria.min_base_height_ratio)
            ok = ratio >= lim
            reason = (
                ""
                if ok
                else f"the robot fell: base at {base['min_height']:.3g} m at "
                f"t = {base['min_height_time']:.3g} s, below {lim:g} of its start height "
                f"{base['start_height']:.3g} m"
            )
            out.append(_check("min_base_height_ratio", ratio, lim, ok, "", reason, lower=True))
        if criteria.max_base_tilt is not None:
            tilt, lim = float(base["max_tilt"]), float(criteria.max_base_tilt)
            ok = tilt <= lim
            reason = (
                ""
                if ok
                else f"the robot fell: base tilted {tilt:.3g} deg at "
                f"t = {base['max_tilt_time']:.3g} s (limit {lim:g} deg)"
            )
            out.append(_check("max_base_tilt", tilt, lim, ok, "deg", reason))
    if criteria.max_non_ok_fraction is not None:
        ticks = int(metrics.get("ticks", 0))
        frac = float(metrics.get("non_ok_ticks", 0)) / ticks if ticks else math.nan
        lim = float(criteria.max_non_ok_fraction)
        out.append(_check("max_non_ok_fraction", frac, lim, frac <= lim))
    return out
