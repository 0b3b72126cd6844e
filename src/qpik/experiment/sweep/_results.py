"""The sweep table: rows to ``sweep.csv`` (and ``sweep.parquet`` with pyarrow), plots of
each headline metric against each grid key, and the terminal summary."""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ._grid import value_text
from ._runner import RunStatus, atomic_write

CSV_FILE = "sweep.csv"
PARQUET_FILE = "sweep.parquet"
PLOTS_DIR = "plots"

_LEADING = ("run_id", "spec", "repeat")
_AFTER_GRID = ("status", "passed", "error")
_TRAILING = ("wall_time", "host", "pid", "out")


def columns(rows: Sequence[Mapping[str, Any]], grid_keys: Sequence[str]) -> list[str]:
    """The table's columns: identity, grid values, outcome, acceptance, metrics, where."""
    fixed = {*_LEADING, *grid_keys, *_AFTER_GRID, *_TRAILING}
    rest: list[str] = []
    for row in rows:
        for key in row:
            if key not in fixed and key not in rest:
                rest.append(key)
    acceptance = [c for c in rest if c.startswith("pass:")]
    metrics = [c for c in rest if not c.startswith("pass:")]
    return [*_LEADING, *grid_keys, *_AFTER_GRID, *acceptance, *metrics, *_TRAILING]


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float) and not math.isfinite(value):
        return "" if math.isnan(value) else str(value)
    if isinstance(value, (list, dict)):
        return value_text(value)
    return value


def write_table(
    rows: Sequence[Mapping[str, Any]], grid_keys: Sequence[str], out: Path
) -> dict[str, Path]:
    """Write ``sweep.csv`` (always) and ``sweep.parquet`` (when pyarrow is installed),
    each atomically, rows ordered by run id; returns the files by kind."""
    cols = columns(rows, grid_keys)
    ordered = sorted(rows, key=lambda r: str(r.get("run_id", "")))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in ordered:
        writer.writerow({c: _cell(row.get(c)) for c in cols})
    files = {"csv": out / CSV_FILE}
    atomic_write(files["csv"], buf.getvalue())
    parquet = _write_parquet(ordered, cols, out / PARQUET_FILE)
    if parquet is not None:
        files["parquet"] = parquet
    return files


def _write_parquet(
    rows: Sequence[Mapping[str, Any]], cols: Sequence[str], path: Path
) -> Path | None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    data: dict[str, list[Any]] = {}
    for c in cols:
        values = [row.get(c) for row in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds == {int, float}:
            values = [None if v is None else float(v) for v in values]
        elif len(kinds) > 1 or kinds & {list, dict}:
            # A grid column mixing types (a number in one spec, a string in another).
            values = [None if v is None else value_text(v) for v in values]
        data[c] = values
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(pa.table(data), tmp)
    tmp.replace(path)
    return path


# ----------------------------------------------------------------------------------------
# Plots
# ----------------------------------------------------------------------------------------


def headline_metrics(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The metric columns plotted: errors (max, RMS), tick time, non-OK ticks, violations,
    wall time; only those some row has a number for."""
    keys: list[str] = []
    for row in rows:
        for k in row:
            if k.startswith(("max_error[", "rms_error[")) and k not in keys:
                keys.append(k)
    keys += [
        "tick_median",
        "tick_p99",
        "non_ok_ticks",
        "joint_limit_violations",
        "velocity_limit_violations",
        "wall_time",
    ]
    return [k for k in keys if any(_number(r.get(k)) is not None for r in rows)]


def _all_zero(rows: Sequence[Mapping[str, Any]], metric: str) -> bool:
    return all(_number(r.get(metric)) in (None, 0.0) for r in rows)


_UNITS = {
    "tick_median": "[s]",
    "tick_p99": "[s]",
    "wall_time": "[s]",
    "non_ok_ticks": "[ticks]",
    "joint_limit_violations": "[count]",
    "velocity_limit_violations": "[count]",
}


def _unit(metric: str) -> str:
    """``"[m]"`` for ``max_error[ee.position]`` (by the error channel), ``"[s]"`` for
    ``tick_p99``, ``""`` when unknown."""
    from ..specfile import CHANNEL_UNITS

    if metric in _UNITS:
        return _UNITS[metric]
    found = re.fullmatch(r"(?:max|rms)_error\[(.+)\]", metric)
    if found:
        unit = CHANNEL_UNITS.get(found.group(1).rsplit(".", 1)[-1])
        return f"[{unit}]" if unit else ""
    return ""


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def write_sweep_plots(
    rows: Sequence[Mapping[str, Any]], grid_keys: Sequence[str], out: Path
) -> dict[str, Path]:
    """One PNG per grid key in ``out/plots`` (:func:`sweep_figures`)."""
    figures = sweep_figures(rows, grid_keys)
    if not figures:
        return {}
    folder = out / PLOTS_DIR
    folder.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    for key, fig in figures.items():
        path = folder / f"{_file_name(key)}.png"
        fig.savefig(path, dpi=90)
        files[key] = path
    return files


def sweep_figures(rows: Sequence[Mapping[str, Any]], grid_keys: Sequence[str]) -> dict[str, Any]:
    """A matplotlib ``Figure`` per grid key with two values or more: a panel per headline
    metric (its unit in the title) against the key's values (the x axis, labelled with the
    key; a point per run, one colour per spec, the mean over the other keys and repeats as
    a line). Failed runs are drawn hollow; error rows have no metrics."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    metrics = headline_metrics(rows)
    # A count that is zero in every run is said in the title, not drawn (drawing text is
    # most of a figure's time).
    zero = [m for m in metrics if _all_zero(rows, m)]
    metrics = [m for m in metrics if m not in zero]
    if not rows or not metrics or not grid_keys:
        return {}
    specs = sorted({str(r.get("spec")) for r in rows})
    files: dict[str, Any] = {}
    for key in grid_keys:
        labels = _axis_labels([r.get(key) for r in rows])
        if len(labels) < 2:
            continue  # one value: nothing varies along this key
        n = len(metrics)
        ncols = min(3, n)
        nrows = math.ceil(n / ncols)
        fig = Figure(figsize=(4.2 * ncols, 3.0 * nrows))
        for i, metric in enumerate(metrics):
            ax = fig.add_subplot(nrows, ncols, i + 1)
            for j, spec in enumerate(specs):
                color = f"C{j % 10}"
                mine = [r for r in rows if str(r.get("spec")) == spec]
                pts: list[tuple[int, float, Mapping[str, Any]]] = []
                for r in mine:
                    y = _number(r.get(metric))
                    if y is not None and r.get(key) is not None:
                        pts.append((labels.index(value_text(r.get(key))), y, r))
                if not pts:
                    continue
                for hollow in (False, True):
                    sel = [
                        (x, y)
                        for x, y, r in pts
                        if (r.get("status") != RunStatus.PASSED.value) == hollow
                    ]
                    if sel:
                        ax.scatter(
                            [x for x, _ in sel],
                            [y for _, y in sel],
                            s=18,
                            edgecolors=color,
                            facecolors="none" if hollow else color,
                            zorder=3,
                        )
                means: dict[int, list[float]] = {}
                for x, y, _ in pts:
                    means.setdefault(x, []).append(y)
                xs = sorted(means)
                ax.plot(
                    xs,
                    [sum(means[x]) / len(means[x]) for x in xs],
                    color=color,
                    lw=1,
                    label=spec if len(specs) > 1 else None,
                )
            ax.set_xticks(range(len(labels)))
            ax.set_xlim(-0.5, len(labels) - 0.5)
            ax.ticklabel_format(axis="y", useOffset=False)
            ax.set_xticklabels(labels, rotation=30 if len(labels) > 4 else 0, fontsize=7)
            ax.set_title(f"{metric} {_unit(metric)}".strip(), fontsize=8)
            ax.set_xlabel(key, fontsize=7)
            ax.tick_params(labelsize=7)
            ax.locator_params(axis="y", nbins=4)
            ax.grid(alpha=0.3)
            if len(specs) > 1 and i == 0:
                ax.legend(fontsize=6)
        title = f"sweep: metrics against {key} (hollow: failed acceptance)"
        if zero:
            title += "\nzero in every run: " + ", ".join(zero)
        fig.suptitle(title, fontsize=9)
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.12, top=0.86, wspace=0.3, hspace=0.8)
        files[key] = fig
    return files


def _axis_labels(values: Sequence[Any]) -> list[str]:
    """Distinct values in order: numbers ascending, then the rest as first seen."""
    distinct: list[Any] = []
    for v in values:
        if v is not None and value_text(v) not in [value_text(d) for d in distinct]:
            distinct.append(v)
    numeric = [v for v in distinct if _number(v) is not None]
    other = [v for v in distinct if _number(v) is None]
    return [value_text(v) for v in sorted(numeric, key=float)] + [value_text(v) for v in other]


def _file_name(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", key)[:120] or "key"


# ----------------------------------------------------------------------------------------
# The terminal summary
# ----------------------------------------------------------------------------------------

SUMMARY_ROWS = 40
"""Rows shown in the terminal summary (failed runs first); the CSV has every row."""


def summary_table(rows: Sequence[Mapping[str, Any]], grid_keys: Sequence[str]) -> Any:
    """A rich table: a row per run (failed and errored first, at most
    :data:`SUMMARY_ROWS`) with its grid values, outcome, worst error, tick p99, wall."""
    from rich.markup import escape
    from rich.table import Table

    table = Table(title="sweep", title_justify="left")
    specs = sorted({str(r.get("spec")) for r in rows})
    if len(specs) > 1:
        table.add_column("spec")
    # Short cells are never cut; a long grid key is shown on two lines, split at its last
    # dot, rather than cut to "tasks.tcp.po…" above its short values.
    table.add_column("run", no_wrap=True)
    for key in grid_keys:
        head, dot, last = key.rpartition(".")
        header = f"{escape(head + dot)}\n{escape(last)}" if len(key) > 14 and dot else escape(key)
        table.add_column(header, justify="right", no_wrap=True)
    table.add_column("result", no_wrap=True)
    table.add_column("failed criteria / error", overflow="fold", min_width=10, max_width=60)
    table.add_column(escape("tick p99 [µs]"), justify="right")
    table.add_column(escape("wall [s]"), justify="right")
    order = {RunStatus.ERROR.value: 0, RunStatus.FAILED.value: 1, RunStatus.PASSED.value: 2}
    ordered = sorted(rows, key=lambda r: (order.get(str(r.get("status")), 0), str(r["run_id"])))
    style = {"passed": "green", "failed": "red", "error": "bold red"}
    for row in ordered[:SUMMARY_ROWS]:
        status = str(row.get("status"))
        why = str(row.get("error") or "")
        if status == RunStatus.FAILED.value:
            why = ", ".join(k[5:] for k, v in row.items() if k.startswith("pass:") and v is False)
        p99 = _number(row.get("tick_p99"))
        wall = _number(row.get("wall_time"))
        run_id = str(row["run_id"])
        spec = str(row.get("spec"))
        short = run_id[len(spec) + 1 :] if run_id.startswith(spec + "-") else run_id
        table.add_row(
            *([spec] if len(specs) > 1 else []),
            short,
            *(escape(value_text(row.get(k))) if row.get(k) is not None else "" for k in grid_keys),
            f"[{style.get(status, 'white')}]{status.upper()}[/]",
            escape(why),  # criteria such as max_error[ee.position] are not markup
            "" if p99 is None else f"{p99 * 1e6:.0f}",
            "" if wall is None else f"{wall:.2f}",
        )
    if len(rows) > SUMMARY_ROWS:
        table.caption = f"{len(rows) - SUMMARY_ROWS} more rows in {CSV_FILE}"
    return table
