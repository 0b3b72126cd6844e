"""Balance figures of a run with contacts (humanoids): contact drift and slip, the support
margin, CoM tracking, the measured base height, and the ticks a target was cut or the
robot had no support.

:class:`BalanceSeries` is the per-tick part (recorded by the loop, saved in
``timeseries.npz`` under ``balance_*`` keys); :func:`balance_metrics` turns it, with the
run's error channels, into the ``balance`` section of ``metrics.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class BalanceSeries:
    """Per-tick balance samples of a run (N ticks, C contacts), at the *measured* state.

    Attributes:
        contact_names: The contacts (task names), (C,).
        active: Each contact held on that tick, (N, C).
        position: World position of each contact frame [m], (N, C, 3).
        support_margin: Signed distance [m] of the CoM's horizontal projection inside
            the active contacts' support polygon (no margin; positive inside, -inf with
            no polygon), (N,).
        target_margin: The same for the CoM task's target (NaN without a CoM target),
            (N,).
        base_height: Height [m] of the floating base (NaN without one), (N,).
        required_margin: The support polygon limit's margin [m] (NaN without the limit).
        base_body: Name of the floating base's body ("" without one).
        com_channels: The error channels of CoM tasks.
        cop: The measured centre of pressure (x, y) [m] and the floor's normal force [N]
            (NaN x, y off the floor), (N, 3); None in kinematic mode.
        cop_margin: Its signed distance [m] inside the active contacts' support polygon
            (-inf off the floor), (N,); None in kinematic mode.
    """

    contact_names: tuple[str, ...]
    active: np.ndarray
    position: np.ndarray
    support_margin: np.ndarray
    target_margin: np.ndarray
    base_height: np.ndarray
    required_margin: float = math.nan
    base_body: str = ""
    com_channels: tuple[str, ...] = ()
    cop: np.ndarray | None = None
    cop_margin: np.ndarray | None = None

    def arrays(self) -> dict[str, Any]:
        """The ``timeseries.npz`` entries (``balance_*``)."""
        cop = {}
        if self.cop is not None and self.cop_margin is not None:
            cop = {"balance_cop": self.cop, "balance_cop_margin": self.cop_margin}
        return {
            **cop,
            "balance_contact_names": np.asarray(self.contact_names, dtype=str),
            "balance_active": self.active,
            "balance_position": self.position,
            "balance_support_margin": self.support_margin,
            "balance_target_margin": self.target_margin,
            "balance_base_height": self.base_height,
            "balance_required_margin": np.asarray(self.required_margin),
            "balance_base_body": np.asarray(self.base_body, dtype=str),
            "balance_com_channels": np.asarray(self.com_channels, dtype=str),
        }

    @classmethod
    def from_arrays(cls, z: Any) -> BalanceSeries | None:
        """Read back :meth:`arrays` from an open ``.npz`` (None when absent)."""
        if "balance_active" not in z.files:
            return None
        return cls(
            contact_names=tuple(str(s) for s in z["balance_contact_names"]),
            active=np.asarray(z["balance_active"], dtype=bool),
            position=z["balance_position"],
            support_margin=z["balance_support_margin"],
            target_margin=z["balance_target_margin"],
            base_height=z["balance_base_height"],
            required_margin=float(z["balance_required_margin"]),
            base_body=str(z["balance_base_body"]),
            com_channels=tuple(str(s) for s in z["balance_com_channels"]),
            cop=z["balance_cop"] if "balance_cop" in z.files else None,
            cop_margin=z["balance_cop_margin"] if "balance_cop_margin" in z.files else None,
        )


def _max_or_none(x: np.ndarray) -> float | None:
    return float(np.max(x)) if x.size else None


def contact_slip(series: BalanceSeries) -> np.ndarray:
    """Largest horizontal displacement [m] of each contact frame from where it was when
    its contact last became active, over the ticks it is active, (C,) (0 for a contact
    never active). In physics mode this is how far a held foot slid on the floor."""
    n, c = series.active.shape
    out = np.zeros(c)
    for k in range(c):
        start: np.ndarray | None = None
        for i in range(n):
            if not series.active[i, k]:
                start = None
                continue
            p = series.position[i, k, :2]
            if start is None:
                start = p
                continue
            out[k] = max(out[k], float(np.hypot(*(p - start))))
    return out


def _first_time(t: np.ndarray, mask: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def balance_metrics(
    series: BalanceSeries, t: np.ndarray, errors: np.ndarray, error_names: tuple[str, ...]
) -> dict[str, Any]:
    """The ``balance`` section of ``metrics.json``.

    Args:
        series: The run's balance samples.
        t: Tick times [s], (N,).
        errors: The run's task errors, (N, channels); a contact's channels are its drift
            from its anchor ([m], [rad]; 0 while released).
        error_names: Their names ``"<task>.<channel>"``.
    """
    slip = contact_slip(series)
    contacts: dict[str, Any] = {}
    for k, name in enumerate(series.contact_names):
        drift = {}
        for ch in ("position", "orientation"):
            key = f"{name}.{ch}"
            drift[ch] = (
                _max_or_none(errors[:, error_names.index(key)]) if key in error_names else None
            )
        contacts[name] = {
            "drift_position": drift["position"],
            "drift_orientation": drift["orientation"],
            "slip": float(slip[k]),
            "active_ticks": int(series.active[:, k].sum()),
        }
    margin = series.support_margin
    supported = np.isfinite(margin)
    i_min = int(np.argmin(np.where(supported, margin, np.inf))) if supported.any() else -1
    required = series.required_margin if math.isfinite(series.required_margin) else 0.0
    # A target is cut when the polygon (with the limit's margin) cannot hold it; with no
    # polygon the limit holds nothing, which counts as unsupported instead.
    cut = supported & ~np.isnan(series.target_margin) & (series.target_margin < required)
    com: dict[str, Any] = {}
    for name in series.com_channels:
        e = errors[:, error_names.index(name)]
        com[name] = {
            "rms": float(np.sqrt(np.mean(e**2))) if e.size else None,
            "max": _max_or_none(e),
            "final": float(e[-1]) if e.size else None,
        }
    h = series.base_height
    height: dict[str, Any] | None = None
    if h.size and np.isfinite(h).all():
        height = {
            "body": series.base_body,
            "unit": "m",
            "initial": float(h[0]),
            "min": float(h.min()),
            "max": float(h.max()),
            "final": float(h[-1]),
        }
    worst = int(np.argmax(slip)) if slip.size else -1
    return {
        "unit": {"drift_position": "m", "drift_orientation": "rad", "slip": "m", "margin": "m"},
        "contacts": contacts,
        "contact_drift": {
            "position": max((c["drift_position"] or 0.0 for c in contacts.values()), default=None),
            "orientation": max(
                (c["drift_orientation"] or 0.0 for c in contacts.values()), default=None
            ),
        },
        "foot_slip": {
            "max": float(slip[worst]) if worst >= 0 else None,
            "contact": series.contact_names[worst] if worst >= 0 else None,
        },
        "support_margin": {
            "min": float(margin[i_min]) if i_min >= 0 else None,
            "at_time": float(t[i_min]) if i_min >= 0 else None,
            "required": series.required_margin if math.isfinite(series.required_margin) else None,
        },
        "unsupported_ticks": int((~supported).sum()),
        "first_unsupported_time": _first_time(t, ~supported),
        "com_target_cut_ticks": int(cut.sum()),
        "first_com_target_cut_time": _first_time(t, cut),
        "com_tracking": com,
        "pelvis_height": height,
        "measured_cop": cop_metrics(series, t),
    }


COP_TOLERANCE = 1e-6
"""[m] A measured CoP this far outside the polygon still counts as inside: a foot tipping
on an edge has its CoP on the edge, at rounding distance on either side."""


def cop_metrics(series: BalanceSeries, t: np.ndarray) -> dict[str, Any] | None:
    """The measured centre of pressure's figures (None in kinematic mode): the fraction of
    ticks it lies inside the active contacts' support polygon (ticks off the floor count
    as outside), the ticks off the floor, its smallest margin and when."""
    if series.cop is None or series.cop_margin is None or not series.cop_margin.size:
        return None
    m = series.cop_margin
    inside = m >= -COP_TOLERANCE
    off = ~np.isfinite(series.cop[:, 0])
    finite = np.where(np.isfinite(m), m, np.inf)
    i = int(np.argmin(finite))
    on = ~off
    return {
        "inside_fraction": float(inside.mean()),
        "outside_ticks": int((~inside).sum()),
        "first_outside_time": _first_time(t, ~inside),
        "off_floor_ticks": int(off.sum()),
        "margin_min": float(m[i]) if math.isfinite(finite[i]) else None,
        "margin_min_time": float(t[i]) if math.isfinite(finite[i]) else None,
        "margin_median": float(np.median(m[on])) if on.any() else None,
        "normal_force_mean": float(np.mean(series.cop[on, 2])) if on.any() else None,
        "tolerance": COP_TOLERANCE,
    }


def pelvis_height_figure(series: BalanceSeries, t: np.ndarray, band: Any = None) -> Any:
    """The measured base height over time (``pelvis_height.png``), with the acceptance
    band ``(low, high)`` [m] when given."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 3.2))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, series.base_height, lw=1.2, label=f"{series.base_body or 'base'} (measured)")
    if band is not None:
        for y in band:
            ax.axhline(float(y), color="r", lw=1, ls="--")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("height [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return fig
