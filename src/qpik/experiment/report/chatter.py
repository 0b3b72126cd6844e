"""The chatter diagnosis of a run: which joints reverse their command too often, when,
and what was active then (``docs/smoothness.md``).

A joint *chatters* where its command changes sign more than :data:`CHATTER_RATE` times per
second: counted over a sliding window of :data:`CHATTER_WINDOW` seconds (the sign with the
deadband of :func:`qpik.experiment.report.metrics.sign_changes`). Overlapping windows of
the joints are merged into episodes; for each episode the diagnosis names the joints, the
time window and what the series say was active then:

- the velocity bounds the command sat on (``|v| >= 0.99 vmax``), the joint ranges it was
  at (within :data:`RANGE_NEAR` of a limit), the acceleration limit where it bound;
- the support polygon when the CoM sat on the limit's margin (within
  :data:`EDGE_NEAR`);
- the smallest singular value of the weighted task Jacobian (a boundary singularity
  when below the singularity damping's ``epsilon``);
- the task with the largest share of the objective at zero command,
  ``sum_c weight_c |e_c|^2`` over its error channels (``weight_c = cost^2``);

and a hint: the setting that usually removes that kind of chatter.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .peaks import describe_peak, peak_diagnosis
from .series import TimeSeries

CHATTER_RATE = 5.0
"""[1/s] A joint chatters above this many command sign changes per second."""
CHATTER_WINDOW = 1.0
"""[s] The sliding window the rate is counted over."""
SIGN_DEADBAND = 1e-3
"""[rad/s or m/s] As the metrics' sign-change count: below this a command has no sign."""
BOUND_NEAR = 0.99
"""A command at or above this fraction of its velocity (acceleration) limit sits on it."""
RANGE_NEAR = 1e-3
"""[rad or m] A joint this close to an end of its range is at its position limit."""
EDGE_NEAR = 2e-3
"""[m] A CoM this close to the support polygon limit's margin sits on its edge."""


def _signs(v: np.ndarray) -> np.ndarray:
    return np.where(v > SIGN_DEADBAND, 1, np.where(v < -SIGN_DEADBAND, -1, 0))


def change_times(t: np.ndarray, v: np.ndarray) -> list[np.ndarray]:
    """Per column of ``v`` (N, n): the times (of the tick whose command reversed) of each
    sign change, ticks below the deadband skipped (as the metrics count them)."""
    s = _signs(v)
    out = []
    for c in range(v.shape[1]):
        idx = np.flatnonzero(s[:, c])
        nz = s[idx, c]
        out.append(t[idx[1:][nz[1:] != nz[:-1]]])
    return out


def chatter_windows(
    times: np.ndarray, *, rate: float = CHATTER_RATE, window: float = CHATTER_WINDOW
) -> list[tuple[float, float, float]]:
    """The intervals ``(start, end, peak_rate)`` [s], [s], [1/s] where more than
    ``rate * window`` of the change ``times`` fall within ``window``; overlapping ones
    merged."""
    n_max = rate * window
    spans: list[list[float]] = []
    j = 0
    for i in range(len(times)):
        while times[i] - times[j] > window:
            j += 1
        count = i - j + 1
        if count > n_max:
            start, end, peak = float(times[j]), float(times[i]), count / window
            if spans and start <= spans[-1][1]:
                spans[-1][1] = end
                spans[-1][2] = max(spans[-1][2], peak)
            else:
                spans.append([start, end, peak])
    return [(a, b, p) for a, b, p in spans]


def _merge(spans: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[list[float]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def _names(mask: np.ndarray, names: tuple[str, ...]) -> list[str]:
    return [names[i] for i in np.flatnonzero(mask)]


def chatter_diagnosis(
    ts: TimeSeries,
    *,
    channel_weights: Mapping[str, float] | None = None,
    singularity_epsilon: float | None = None,
    damping: float | None = None,
    rate: float = CHATTER_RATE,
    window: float = CHATTER_WINDOW,
) -> dict[str, Any]:
    """The chatter diagnosis of ``ts`` (the ``chatter`` entry of ``metrics.json``).

    Args:
        ts: The run's time series.
        channel_weights: Error channel -> weight (``cost^2``) of its task's objective;
            channels left out (the contacts' drift) have no share.
        singularity_epsilon: The singularity damping's ``epsilon`` (None: off).
        damping: The controller's Hessian damping (for the hint), or None (unknown).
        rate: [1/s] The sign-change rate above which a joint chatters.
        window: [s] The sliding window the rate is counted over.

    Returns:
        ``{"rate": ..., "window": ..., "joints": {name: [[t0, t1, peak], ...]},
        "episodes": [...]}``; each episode has ``start``, ``end`` [s], its ``joints``,
        ``active`` (``velocity_bounds``, ``position_limits``, ``acceleration_limits``,
        ``support_polygon_edge``, ``sigma_min``, ``sigma_min_elsewhere``: the run's
        median outside the episode), ``dominant_task`` with its
        ``shares`` and a ``hint``. Empty lists when nothing chatters. ``peak``: the
        largest command acceleration above 50 rad/s^2, its cause and the setting that
        removes it (:func:`qpik.experiment.report.peaks.peak_diagnosis`), or None.
    """
    j = ts.joints
    out: dict[str, Any] = {"rate": rate, "window": window, "joints": {}, "episodes": []}
    out["peak"] = peak_diagnosis(ts)
    if len(ts) < 2 or not j.names:
        return out
    t = ts.t
    v = ts.velocity[:, j.vadr]
    per_joint: dict[str, list[tuple[float, float, float]]] = {}
    for c, times in enumerate(change_times(t, v)):
        spans = chatter_windows(times, rate=rate, window=window)
        if spans:
            per_joint[j.names[c]] = spans
    out["joints"] = {n: [list(s) for s in spans] for n, spans in per_joint.items()}
    dt = float(np.median(np.diff(t)))
    all_spans = [(a, b) for spans in per_joint.values() for a, b, _ in spans]
    for start, end in _merge(all_spans):
        start = max(float(t[0]), start)
        sel = (t >= start - 1e-12) & (t <= end + 1e-12)
        joints = sorted(
            n for n, spans in per_joint.items() if any(a <= end and b >= start for a, b, _ in spans)
        )
        out["episodes"].append(
            _episode(ts, sel, start, end, joints, dt, channel_weights, singularity_epsilon)
        )
        out["episodes"][-1]["hint"] = _hint(out["episodes"][-1], singularity_epsilon, damping)
    return out


def _episode(
    ts: TimeSeries,
    sel: np.ndarray,
    start: float,
    end: float,
    joints: list[str],
    dt: float,
    weights: Mapping[str, float] | None,
    epsilon: float | None,
) -> dict[str, Any]:
    j = ts.joints
    v = ts.velocity[sel][:, j.vadr]
    q = ts.q[sel][:, j.qadr]
    on_bound = np.abs(v) >= BOUND_NEAR * j.vmax
    at_range = (q - j.lower <= RANGE_NEAR) | (j.upper - q <= RANGE_NEAR)
    active: dict[str, Any] = {
        "velocity_bounds": _fractions(on_bound, j.names),
        "position_limits": _fractions(at_range, j.names),
        "acceleration_limits": {},
        "support_polygon_edge": None,
        "sigma_min": None,
    }
    if j.amax is not None:
        full = ts.velocity[:, j.vadr]
        prev = np.concatenate([np.zeros_like(full[:1]), full[:-1]])
        acc = np.abs(full - prev)[sel] / dt
        active["acceleration_limits"] = _fractions(acc >= BOUND_NEAR * j.amax, j.names)
    b = ts.balance
    if b is not None and math.isfinite(b.required_margin):
        m = b.support_margin[sel]
        edge = np.isfinite(m) & (m - b.required_margin <= EDGE_NEAR)
        active["support_polygon_edge"] = {
            "fraction": float(edge.mean()),
            "min_margin": float(np.min(m)) if np.isfinite(m).any() else None,
            "limit_margin": b.required_margin,
        }
    sig = ts.sigma_min[sel]
    if np.isfinite(sig).any():
        active["sigma_min"] = float(np.nanmin(sig))
        rest = ts.sigma_min[~sel]
        rest = rest[np.isfinite(rest)]
        active["sigma_min_elsewhere"] = float(np.median(rest)) if rest.size else None
    shares = _task_shares(ts, sel, weights)
    dominant = max(shares, key=lambda k: shares[k]) if shares else None
    episode = {
        "start": start,
        "end": end,
        "joints": joints,
        "active": active,
        "dominant_task": dominant,
        "shares": shares,
    }
    episode["hint"] = _hint(episode, epsilon, None)
    return episode


def _fractions(mask: np.ndarray, names: tuple[str, ...]) -> dict[str, float]:
    """Joint -> fraction of the episode's ticks the mask (N, J) holds, where it ever does."""
    frac = mask.mean(axis=0) if mask.size else np.zeros(len(names))
    return {names[i]: float(frac[i]) for i in np.flatnonzero(frac > 0)}


def _task_shares(
    ts: TimeSeries, sel: np.ndarray, weights: Mapping[str, float] | None
) -> dict[str, float]:
    """Task -> its share (sums to 1) of ``sum_c weight_c |e_c|^2`` over the episode."""
    if not weights:
        return {}
    total: dict[str, float] = {}
    for c, name in enumerate(ts.error_names):
        w = weights.get(name)
        if w is None:
            continue
        e = ts.errors[sel, c]
        e = e[np.isfinite(e)]
        task = name.rsplit(".", 1)[0]
        if e.size:
            total[task] = total.get(task, 0.0) + float(w * np.mean(e**2))
    s = sum(total.values())
    return {k: (x / s if s > 0 else 0.0) for k, x in total.items()}


def _hint(episode: Mapping[str, Any], epsilon: float | None, damping: float | None) -> str:
    """The likely mechanism and the setting that removes it."""
    a = episode["active"]
    weak = (
        "the command reverses in directions the tasks hardly price (a light posture "
        "against heavy tasks: the step there grows tick by tick until it reverses at the "
        "bounds); "
    )
    if damping is not None and damping < 1e-9:
        weak += (
            f"[solver] damping is {damping:g} (mink's): leave it unset for qpik's floor, "
            "or set 1e-3, or raise the posture cost"
        )
    else:
        weak += "raise [solver] damping (e.g. 1e-3) or the posture cost"
    edge = a.get("support_polygon_edge") or {}
    if edge.get("fraction", 0.0) > 0.5:
        return (
            "the CoM sits on the support polygon's margin (active-set switching of its "
            "edge rows): bring the CoM target inside the polygon by more than the margin, "
            "or lower [limits] support_polygon gain"
        )
    if len(episode["joints"]) >= 5:
        return weak
    sig, elsewhere = a.get("sigma_min"), a.get("sigma_min_elsewhere")
    dips = sig is not None and (elsewhere is None or sig < 0.5 * elsewhere)
    if epsilon is not None and sig is not None and sig < epsilon and dips:
        return (
            f"a boundary singularity (sigma_min {sig:.3g} < epsilon {epsilon:g}): keep "
            "the target inside the workspace, raise [solver] singularity_damping lambda_max, "
            "or bound the command's change with [limits] acceleration"
        )
    if a.get("position_limits"):
        return (
            "a joint at its range: lower [limits] configuration gain or set "
            "[limits] acceleration (braking before the limit)"
        )
    return weak


def describe(diagnosis: Mapping[str, Any], *, limit: int = 3) -> list[str]:
    """Two lines per episode (at most ``limit``) for the summary: what, and the cause."""
    lines = []
    for ep in diagnosis.get("episodes", [])[:limit]:
        joints = ep["joints"]
        names = ", ".join(joints[:4]) + (f" +{len(joints) - 4}" if len(joints) > 4 else "")
        act = ep["active"]
        parts = []
        if act["velocity_bounds"]:
            parts.append(f"velocity bounds of {len(act['velocity_bounds'])} joints")
        if act["position_limits"]:
            parts.append(f"ranges of {', '.join(list(act['position_limits'])[:3])}")
        if act["acceleration_limits"]:
            parts.append("acceleration limit")
        edge = act.get("support_polygon_edge") or {}
        if edge.get("fraction", 0.0) > 0:
            parts.append(f"polygon edge {edge['fraction']:.0%} of ticks")
        if act.get("sigma_min") is not None:
            parts.append(f"σ_min {act['sigma_min']:.3g}")
        dom = ep.get("dominant_task")
        share = f"; largest objective share: {dom} ({ep['shares'][dom]:.0%})" if dom else ""
        lines.append(
            f"{ep['start']:.2f}-{ep['end']:.2f} s: {names}; active: "
            f"{', '.join(parts) or 'no joint bound'}{share}"
        )
        lines.append(f"cause: {ep['hint']}")
    return lines + describe_peak(diagnosis.get("peak"))
