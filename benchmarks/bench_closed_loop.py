"""Closed-loop benchmark: every shipped spec (tasks/*.toml) in each mode it supports.

Run from the repository root:

    python benchmarks/bench_closed_loop.py            # full runs, writes benchmarks/RESULTS.md
    python benchmarks/bench_closed_loop.py --ticks 50 --no-write   # smoke run

Each run goes through qpik's one control loop (``qpik.experiment.loop.run_loop`` on a
``qpik.Experiment``, what ``qpik run`` ticks), without the plots and files of ``qpik run``,
and its metrics come from the same ``compute_metrics``. One row per (spec, mode): the
largest frame tracking errors after the spec's settling time (over the whole run when it is
shorter than the settling time), joint-limit violations (samples beyond the range by more
than 1e-8), the non-OK statuses, and the tick time (median and p99). Ratio: physics tick
time / kinematic tick time of the same spec.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
from pathlib import Path
from typing import Any

from qpik.experiment.experiment import Experiment
from qpik.experiment.loop import run_loop
from qpik.experiment.report.metrics import compute_metrics
from qpik.experiment.specfile import load_spec, shipped_specs

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _results import versions, write_section  # noqa: E402


def run_one(name: str, mode: str, *, ticks: int | None) -> dict[str, Any]:
    """Run spec ``name`` in ``mode`` (all its ticks, or the first ``ticks``)."""
    exp = Experiment(load_spec(name), mode=mode)
    n = exp.n_ticks() if ticks is None else min(ticks, exp.n_ticks())
    ts = run_loop(exp, n)
    metrics = compute_metrics(ts, exp.spec.criteria(exp.mode))

    pos = [
        (e["max"] if e["max_after_settling"] is None else e["max_after_settling"])
        for k, e in metrics["errors"].items()
        if e["unit"] == "m"
    ]
    rot = [
        (e["max"] if e["max_after_settling"] is None else e["max_after_settling"])
        for k, e in metrics["errors"].items()
        if e["unit"] == "rad" and k.endswith(".orientation")
    ]
    statuses = {k: v for k, v in metrics["status_counts"].items() if k != "ok"}
    return {
        "spec": name,
        "mode": mode,
        "nv": exp.model.nv,
        "ticks": n,
        "settled": n * exp.dt >= metrics["settling_time"],
        "pos": max(pos) if pos else math.nan,
        "rot": max(rot) if rot else math.nan,
        "violations": metrics["joint_limits"]["violations"],
        "max_violation": metrics["joint_limits"]["max_violation"],
        "non_ok": metrics["non_ok_ticks"],
        "statuses": statuses,
        "tick_med": metrics["tick_time"]["median"],
        "tick_p99": metrics["tick_time"]["p99"],
        "passed": metrics["acceptance"]["passed"],
    }


def run(*, ticks: int | None, specs: list[str] | None = None) -> list[dict[str, Any]]:
    rows = []
    for name in specs or list(shipped_specs()):
        spec = load_spec(name)
        for mode in spec.modes:
            rows.append(run_one(name, mode.value, ticks=ticks))
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    kin = {r["spec"]: r["tick_med"] for r in rows if r["mode"] == "kinematic"}
    lines = [
        "| spec | mode | nv | ticks | max position / CoM error [m] | max orientation error [rad] "
        "| limit violations (max [rad]) | non-OK ticks | tick median [µs] | tick p99 [µs] "
        "| tick / kinematic tick | acceptance |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        ratio = r["tick_med"] / kin[r["spec"]] if r["spec"] in kin else math.nan
        statuses = ", ".join(f"{k} {v}" for k, v in r["statuses"].items())
        lines.append(
            f"| {r['spec']} | {r['mode']} | {r['nv']} | {r['ticks']} | {_num(r['pos'])} "
            f"| {_num(r['rot'])} | {r['violations']} ({r['max_violation']:.1e}) "
            f"| {r['non_ok']}{f' ({statuses})' if statuses else ''} "
            f"| {r['tick_med'] * 1e6:.0f} | {r['tick_p99'] * 1e6:.0f} | {ratio:.2f} "
            f"| {'pass' if r['passed'] else 'FAIL'} |"
        )
    return "\n".join(lines)


def _num(x: float) -> str:
    return "-" if math.isnan(x) else f"{x:.2e}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=None, help="ticks per run (default: all)")
    parser.add_argument("--spec", action="append", default=None, help="only these specs")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    rows = run(ticks=args.ticks, specs=args.spec)
    text = table(rows)
    print(text)
    if not args.no_write:
        cmd = "python benchmarks/bench_closed_loop.py" + (
            f" --ticks {args.ticks}" if args.ticks else ""
        )
        header = (
            "## Closed loop: every shipped spec in each mode\n\n"
            f"Command: `{cmd}` (the specs' full durations; one run each)\n\n"
            f"Machine: 2-core shared CPU ({platform.machine()}, load from other work "
            f"varies); {versions('mink', 'daqp')}\n\n"
            "Errors are the largest frame (and CoM) errors after each spec's settling time; "
            "- : no such task. A limit "
            "violation is a sample beyond a joint range by more than 1e-8; the last column "
            "is the spec's own acceptance (`qpik run`'s verdict). Tick ratio: this mode's "
            "median tick / the kinematic median tick of the same spec.\n\n"
        )
        write_section("closed_loop", header + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
