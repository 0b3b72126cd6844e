"""Sweep throughput: runs per second of ``qpik.sweep`` with 1 and 2 local workers on a
panda_circle grid (kinematic, short runs, no per-run plots), and the scaling measured.

    python benchmarks/bench_sweep.py [--points 8] [--duration 1.0]

Writes its section of ``benchmarks/RESULTS.md``. Each configuration runs the same grid in a
fresh sweep directory; the time is the whole ``qpik.sweep`` call (worker start-up, spec
checks, runs, the table and its plots), so it is what a user waits for.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

from _results import versions, write_section

import qpik


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=8, help="grid points (a multiple of 2)")
    parser.add_argument("--duration", type=float, default=1.0, help="run length [s]")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    costs = [round(0.25 * (k + 1), 2) for k in range(args.points // 2)]
    grid = {"tasks.tcp.position_cost": costs, "solver.name": ["daqp", "native"]}
    rows = []
    base = None
    for workers in args.workers:
        with tempfile.TemporaryDirectory() as tmp:
            started = time.perf_counter()
            result = qpik.sweep(
                "panda_circle",
                grid,
                out=Path(tmp) / "sweep",
                duration=args.duration,
                workers=workers,
                run_plots=False,
                resume=False,
                progress=False,
            )
            wall = time.perf_counter() - started
        n = len(result.rows)
        loop = sum(float(r["loop_time"]) for r in result.rows if r.get("loop_time"))
        rate = n / wall
        base = rate if base is None else base
        rows.append(
            f"| {workers} | {n} | {result.count('passed')} | {wall:.1f} | {rate:.2f} | "
            f"{rate / base:.2f}x | {loop / n:.2f} |"
        )
        print(rows[-1], flush=True)
    load = os.getloadavg()[0]
    text = "\n".join(
        [
            "## Sweep throughput (issue 15)",
            "",
            f"`python benchmarks/bench_sweep.py --points {args.points} --duration "
            f"{args.duration}`: panda_circle, kinematic, {args.duration:g} s runs "
            f"({round(args.duration * 250)} ticks), grid tasks.tcp.position_cost x "
            "solver.name (daqp, native), no per-run plots, fresh sweep directory each time. "
            "Time: the whole qpik.sweep call (worker start-up, spec checks, runs, table, "
            "plots). The lowest position costs fail max_error[tcp.position] (2 mm): the "
            "posture task pulls harder than the tool's; a result of the grid, not a fault.",
            f"{platform.machine()}, {os.cpu_count()} cores, load average {load:.1f} at the "
            f"end (a shared machine: other processes ran). {versions()}.",
            "",
            "| workers | runs | passed | wall [s] | runs/s | vs 1 worker | loop per run [s] |",
            "|---:|---:|---:|---:|---:|---:|---:|",
            *rows,
        ]
    )
    if not args.no_write:
        write_section("bench_sweep", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
