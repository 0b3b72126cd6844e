"""The peak-acceleration part of a run's chatter diagnosis: where the command jumped the
most in one tick, why, and the setting that removes it (``docs/smoothness.md``).

The command acceleration of tick ``k`` is ``|v_k - v_{k-1}| / dt`` (the first tick from rest
included), as ``metrics.json`` ``smoothness.command`` counts it. Above :data:`PEAK_BAR`
(and above the run's own acceleration limit, when it has one) every such tick is
classified from the series alone:

- ``limit_stop``: the joint slowed down and ends the tick within two of its previous
  steps of an end of its range: it ran into its position limit, which stopped it within a
  tick (``mink.ConfigurationLimit`` lets a joint close 95 % of its distance per tick, so
  it arrives at full speed);
- ``bound_reversal``: the command reversed between (near) opposite velocity bounds;
- ``first_tick``: the first tick, from rest;
- ``step``: any other jump.

The peak tick's class gives the hint; every class is removed by bounding the command's
change, ``[limits] acceleration`` (``qpik.AccelerationLimit``, which also brakes before the
position limits).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .series import TimeSeries

PEAK_BAR = 50.0
"""[rad/s^2 or m/s^2] The command acceleration above which a run's peak is diagnosed (the
shipped specs' ``max_peak_acceleration``)."""
_NEAR = 0.9  # a command at this fraction of its velocity bound sits on it
_TOL = 1.001  # a command on its own acceleration bound is not a peak
_SETTING = "set [limits] acceleration = { max = 50.0 } (qpik.AccelerationLimit)"


def peak_diagnosis(ts: TimeSeries, *, bar: float = PEAK_BAR) -> dict[str, Any] | None:
    """The largest command acceleration of ``ts`` and its cause, or None when no tick
    exceeds ``bar`` [rad/s^2] (nor the joint's acceleration limit, where the run has one).

    Returns:
        ``{"joint", "time" [s], "acceleration" [rad/s^2], "from", "to" [rad/s], "cause",
        "ticks": {cause: count of ticks above the bar}, "hint"}``.
    """
    j = ts.joints
    if len(ts) < 2 or not j.names:
        return None
    dt = float(np.median(np.diff(ts.t)))
    v = ts.velocity[:, j.vadr]
    prev = np.concatenate([np.zeros_like(v[:1]), v[:-1]])
    acc = np.abs(v - prev) / dt
    limit = np.full(len(j.names), bar)
    if j.amax is not None:
        limit = np.maximum(limit, np.where(np.isfinite(j.amax), j.amax * _TOL, bar))
    over = acc > limit
    if not over.any():
        return None
    q = ts.q[:, j.qadr]
    q_next = q + v * dt  # the configuration the tick's command reaches
    reach = 2.0 * np.abs(prev) * dt
    at_range = ((v <= 0) & (q_next - j.lower <= reach)) | ((v >= 0) & (j.upper - q_next <= reach))
    slowed = (np.abs(v) < np.abs(prev)) & (v * prev >= 0)
    reversed_ = (v * prev < 0) & (np.minimum(np.abs(v), np.abs(prev)) >= _NEAR * j.vmax)
    cause = np.full(acc.shape, "step", dtype=object)
    cause[reversed_] = "bound_reversal"
    cause[slowed & at_range] = "limit_stop"
    cause[0] = "first_tick"
    ticks: dict[str, int] = {}
    for c in cause[over]:
        ticks[c] = ticks.get(c, 0) + 1
    k, c = np.unravel_index(int(np.argmax(np.where(over, acc, -1.0))), acc.shape)
    out: dict[str, Any] = {
        "joint": j.names[c],
        "time": float(ts.t[k]),
        "acceleration": float(acc[k, c]),
        "from": float(prev[k, c]),
        "to": float(v[k, c]),
        "cause": str(cause[k, c]),
        "ticks": ticks,
    }
    out["hint"] = _hint(out)
    return out


def _hint(peak: dict[str, Any]) -> str:
    name, a = peak["joint"], peak["acceleration"]
    what = {
        "limit_stop": (
            f"{name} ran at {peak['from']:.3g} into its position limit and the configuration "
            f"limit stopped it within a tick ({a:.0f}/s^2)"
        ),
        "bound_reversal": (
            f"{name} reversed between opposite velocity bounds in one tick "
            f"({peak['from']:.3g} -> {peak['to']:.3g}, {a:.0f}/s^2)"
        ),
        "first_tick": f"the first tick from rest ({name} at {a:.0f}/s^2)",
        "step": f"{name}'s command jumped {peak['from']:.3g} -> {peak['to']:.3g} in one tick",
    }[peak["cause"]]
    return f"{what}: {_SETTING} bounds it (braking before the position limits)"


def describe_peak(peak: dict[str, Any] | None) -> list[str]:
    """One line for the summary, or none."""
    if not peak:
        return []
    counts = ", ".join(f"{n} {c}" for c, n in sorted(peak["ticks"].items()))
    return [
        f"peak {peak['acceleration']:.0f}/s^2 at {peak['time']:.2f} s ({counts}): {peak['hint']}"
    ]
