"""The summary table of a run (rich), printed by ``qpik run``."""

from __future__ import annotations

from typing import Any

from .chatter import describe as describe_chatter
from .metrics import RunResult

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
    # A lower bound says so: a margin's "0 m" reads as "at least 0 m".
    bound = ">= " if getattr(check, "lower", False) else ""
    return bound + _fmt(check.limit, unit), "✓" if check.passed else "✗"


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
    for lv in m.get("levels", ()):
        res = lv["residual"]
        names = ", ".join(lv["channels"]) or "(posture/damping only)"
        table.add_row(
            f"level {lv['level']} ({names}) residual |F v + r| rms / max",
            f"{_fmt(res['rms'], '1/s')} / {_fmt(res['max'], '1/s')}",
            "",
            "",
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
    smooth = m.get("smoothness") or {}
    for label in ("command", "measured"):
        sm = smooth.get(label)
        if not sm or sm.get("max_peak_acceleration") is None:
            continue
        table.add_row(
            f"{label} peak acceleration (joint)",
            f"{_fmt(sm['max_peak_acceleration'], 'rad/s²')} ({sm['max_peak_acceleration_joint']})",
            "",
            "",
        )
        table.add_row(f"{label} peak jerk", _fmt(sm["max_peak_jerk"], "rad/s³"), "", "")
        check = checks.get("max_sign_changes_per_s") if label == "command" else None
        table.add_row(
            f"{label} velocity sign changes (max joint)",
            _fmt(sm["max_sign_changes_per_s"], "/s"),
            *_limit_cells(check, "/s"),
        )
    from rich.markup import escape

    for k, line in enumerate(describe_chatter(m.get("chatter") or {})):
        table.add_row("chatter diagnosis" if k == 0 else "", escape(line), "", "")
    al = m.get("acceleration_limits") or {}
    c = checks.get("max_acceleration_limit_violations")
    if al.get("max_ratio") is not None or c:
        table.add_row(
            "acceleration-limit violations (max |Δv/dt|/amax)",
            f"{al.get('violations', 0)} ({_fmt(al.get('max_ratio'))})",
            *_limit_cells(c),
        )
    table.add_row("σ_min (smallest seen)", _fmt(m["sigma_min"]["min"]), "", "")
    if m.get("balance"):
        _balance_rows(table, m["balance"], checks)
    _sanity_rows(table, checks)
    if m.get("levels"):
        table.caption = (
            "level residual |F v + r|: the part of a priority level's weighted objective "
            "(rows F, residual r) the command v leaves unmet, in task error per second "
            "[1/s]; docs/priorities.md"
        )
    verdict = {
        "pass": "[green]PASS[/green]",
        "fail": "[red]FAIL[/red]",
    }.get(result.verdict, "[yellow]no criteria[/yellow] (nothing to check)")
    table.add_row("acceptance", verdict, "", "")
    return table


_SANITY_LABELS = {
    "max_instability_warnings": ("MuJoCo instability warnings", ""),
    "max_nonfinite_ticks": ("ticks with a non-finite state", ""),
    "min_base_height_ratio": ("base height min / start (min allowed)", ""),
    "max_base_tilt": ("base tilt max", "deg"),
    "max_non_ok_fraction": ("fraction of non-OK ticks", ""),
}


def _sanity_rows(table: Any, checks: dict[str, Any]) -> None:
    """Rows of the sanity checks a run has (every physics run: see ``report.sanity``)."""
    for key, (label, unit) in _SANITY_LABELS.items():
        c = checks.get(key)
        if c is not None:
            table.add_row(f"sanity: {label}", _fmt(c.value, unit), *_limit_cells(c, unit))


def _balance_rows(table: Any, b: dict[str, Any], checks: dict[str, Any]) -> None:
    """Rows of the ``balance`` metrics: contact drift and slip, support margin, CoM
    tracking, pelvis height, and the ticks a CoM target was cut or nothing supported."""
    drift = b["contact_drift"]
    table.add_row(
        "contact drift max (position / orientation)",
        f"{_fmt(drift['position'], 'm')} / {_fmt(drift['orientation'], 'rad')}",
        "",
        "",
    )
    slip = b["foot_slip"]
    table.add_row(
        f"foot slip max ({slip['contact']})",
        _fmt(slip["max"], "m"),
        *_limit_cells(checks.get("max_foot_slip"), "m"),
    )
    sm = b["support_margin"]
    table.add_row(
        "support margin min (CoM to the support polygon's edge, > 0 inside)",
        _fmt(sm["min"], "m"),
        *_limit_cells(checks.get("min_support_margin"), "m"),
    )
    if sm["required"] is not None:
        table.add_row(
            "support limit's margin (the QP keeps the CoM this far inside)",
            _fmt(sm["required"], "m"),
            "",
            "",
        )
    for name, e in b["com_tracking"].items():
        table.add_row(
            f"{name} tracking rms / max", f"{_fmt(e['rms'], 'm')} / {_fmt(e['max'], 'm')}", "", ""
        )
    h = b.get("pelvis_height")
    if h:
        lo, hi = checks.get("pelvis_height[min]"), checks.get("pelvis_height[max]")
        band = f"[{_fmt(lo.limit)}, {_fmt(hi.limit)}] m" if lo and hi else ""
        ok = ("✓" if lo.passed and hi.passed else "✗") if lo and hi else ""
        table.add_row(
            f"{h['body']} height min / max (measured)",
            f"{_fmt(h['min'], 'm')} / {_fmt(h['max'], 'm')}",
            band,
            ok,
        )
    if b["com_target_cut_ticks"]:
        table.add_row(
            "CoM target cut by the support polygon",
            f"{b['com_target_cut_ticks']} ticks from {b['first_com_target_cut_time']:g} s",
            "",
            "",
        )
    if b["unsupported_ticks"]:
        table.add_row(
            "unsupported (no active contact polygon)",
            f"{b['unsupported_ticks']} ticks from {b['first_unsupported_time']:g} s",
            "",
            "",
        )
