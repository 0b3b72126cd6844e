"""Sweep throughput: runs per second of ``qpik.sweep`` with 1 and 2 local workers on a
panda_circle grid (kinematic, short runs, no per-run plots), and the scaling measured.

    python benchmarks/bench_sweep.py [--points 8] [--duration 1.0] [--repeats 3]

Writes its section of ``benchmarks/RESULTS.md``. Each configuration runs the same grid in a
fresh sweep directory; the time is the whole ``qpik.sweep`` call (worker start-up, spec
checks, runs, the table and its plots), so it is what a user waits for. The worker counts
run in an order rotated each repeat (``benchmarks/_harness.py``): before, the one-worker
sweep always went first, once, and paid the first-time costs.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import Comparison, Side, seed_all
from _results import versions, write_section

import qpik


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=8, help="grid points (a multiple of 2)")
    parser.add_argument("--duration", type=float, default=1.0, help="run length [s]")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=3, help="sweeps per worker count")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    seed_all(0)
    costs = [round(0.25 * (k + 1), 2) for k in range(args.points // 2)]
    grid: dict[str, list[Any]] = {
        "tasks.tcp.position_cost": costs,
        "solver.name": ["daqp", "native"],
    }
    record: dict[int, list[Any]] = {w: [] for w in args.workers}
    tmp = tempfile.TemporaryDirectory()

    def side(workers: int) -> Side:
        def prepare(i: int) -> Path:
            return Path(tempfile.mkdtemp(dir=tmp.name)) / "sweep"

        def sweep(out: Path) -> Any:
            return qpik.sweep(
                "panda_circle",
                grid,
                out=out,
                duration=args.duration,
                workers=workers,
                run_plots=False,
                resume=False,
                progress=False,
            )

        def after(i: int, out: Path, result: Any) -> None:
            record[workers].append(result)
            shutil.rmtree(out.parent, ignore_errors=True)

        return Side(f"{workers} workers", [(("qpik.sweep call",), sweep)], prepare, after)

    sides = [side(w) for w in args.workers]
    with tmp:
        comp = Comparison(sides).run([0], block=1, repeats=max(1, args.repeats))
    base = sides[0].name
    rows = []
    for w, s in zip(args.workers, sides, strict=True):
        result = record[w][-1]
        n = len(result.rows)
        loop = sum(float(r["loop_time"]) for r in result.rows if r.get("loop_time"))
        wall = comp.median(s.name)
        rate = n / wall
        # The speed-up is the inverse of the paired wall-time ratio.
        pair = comp.pair(s.name, base)
        lo, hi = pair.repeat_ratio_range
        walls = ", ".join(f"{t * 1e-9:.1f}" for t in comp.times[s.name])
        rows.append(
            f"| {w} | {n} | {result.count('passed')} | {wall:.1f} ({walls}) | {rate:.2f} | "
            f"{1 / pair.ratio_of_medians:.2f}x ({1 / hi:.2f}-{1 / lo:.2f}) | {loop / n:.2f} |"
        )
        print(rows[-1], flush=True)
    load = os.getloadavg()[0]
    order = " -> ".join(str(w) for w in args.workers)
    text = "\n".join(
        [
            "## Sweep throughput (issue 15)",
            "",
            f"`python benchmarks/bench_sweep.py --points {args.points} --duration "
            f"{args.duration} --repeats {args.repeats}`: panda_circle, kinematic, "
            f"{args.duration:g} s runs ({round(args.duration * 250)} ticks), grid "
            "tasks.tcp.position_cost x solver.name (daqp, native), no per-run plots, fresh "
            "sweep directory each time. Time: the whole qpik.sweep call (worker start-up, "
            "spec checks, runs, table, plots), one external `perf_counter_ns` pair "
            f"(`benchmarks/_harness.py`); {args.repeats} sweeps per worker count, the order "
            f"of the worker counts rotated each repeat (first {order}), so no count always "
            "pays the first-time costs; wall: the median (each sweep's in brackets); speed-up: "
            "the ratio of median walls to the 1-worker one (range over repeats, paired). The "
            "lowest position costs fail max_error[tcp.position] (2 mm): the posture task "
            "pulls harder than the tool's; a result of the grid, not a fault.",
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
