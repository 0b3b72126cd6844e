"""The cost and the gain of the exact refinement of the iterative backends (osqp, proxqp).

Run from the repository root:

    python benchmarks/bench_accuracy.py            # writes its section of RESULTS.md
    python benchmarks/bench_accuracy.py --quick    # prints only

For each scenario (the shipped Panda and humanoid of ``tests/scenarios.py``, and random
DH arms of ``tests/dh_arms.py``, seeds 2 and 3) and backend, three controllers solve the
very same tick each time: daqp (the reference, whose configuration drives the loop), the
backend with ``refine=False`` (the previous defaults) and with ``refine=True`` (the new
ones). Their tick times are taken in alternating blocks so that machine noise hits both
alike; the cost is the paired median ratio after/before. The error is the largest
|v - v_daqp| over the run [rad/s].
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import qpik

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))
from _results import write_section  # noqa: E402

from dh_arms import random_arm  # noqa: E402
from scenarios import Scenario, shipped_arm, shipped_humanoid  # noqa: E402


def _run(sc: Scenario, backend: str, blocks: int, block: int) -> dict[str, float]:
    kw = {"tasks": sc.tasks, "limits": sc.limits, "q0": sc.q0}
    ref = qpik.Controller(sc.model, **kw)
    ctrls = {
        flag: qpik.Controller(sc.model, solver=backend, solver_settings={"refine": flag}, **kw)
        for flag in (False, True)
    }
    times: dict[bool, list[float]] = {False: [], True: []}
    worst = {False: 0.0, True: 0.0}
    ratios = []
    k = 0
    for b in range(blocks):
        order = (False, True) if b % 2 == 0 else (True, False)
        block_t = {False: 0.0, True: 0.0}
        for _ in range(block):
            sc.move(0.01 * k)
            k += 1
            q = np.array(ref.q)
            expected = ref.step(dt=0.01)
            for flag in order:
                ctrl = ctrls[flag]
                ctrl.sync(q)
                t0 = time.perf_counter()
                got = ctrl.step(dt=0.01)
                dt = time.perf_counter() - t0
                block_t[flag] += dt
                times[flag].append(dt)
                err = float(np.abs(got.velocity - expected.velocity).max())
                worst[flag] = max(worst[flag], err)
        ratios.append(block_t[True] / block_t[False])
    return {
        "before_us": statistics.median(times[False]) * 1e6,
        "after_us": statistics.median(times[True]) * 1e6,
        "ratio": statistics.median(ratios),
        "err_before": worst[False],
        "err_after": worst[True],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run, print only")
    parser.add_argument("--no-write", action="store_true", help="print only")
    parser.add_argument("--blocks", type=int, default=10)
    parser.add_argument("--block", type=int, default=40)
    args = parser.parse_args()
    blocks, block = (4, 25) if args.quick else (args.blocks, args.block)
    scenarios = [
        lambda: shipped_arm("panda", amplitude=0.1),
        shipped_humanoid,
        lambda: random_arm(2),
        lambda: random_arm(3),
    ]
    rows = []
    for make in scenarios:
        for backend in ("osqp", "proxqp"):
            sc = make()
            r = _run(sc, backend, blocks, block)
            rows.append(
                f"| {sc.name} | {backend} | {r['before_us']:.0f} | {r['after_us']:.0f} | "
                f"**{r['ratio']:.2f}** | {r['err_before']:.1e} | {r['err_after']:.1e} |"
            )
            print(rows[-1], flush=True)
    cmd = "python benchmarks/bench_accuracy.py" + (" --quick" if args.quick else "")
    text = "\n".join(
        [
            "## Exact refinement of the iterative backends (issue: accuracy on any robot)",
            "",
            f"Command: `{cmd}` ({blocks} paired blocks of {block} ticks, dt = 10 ms)",
            "",
            f"Machine: {platform.machine()}, {platform.processor() or 'cpu'}; "
            f"Python {platform.python_version()}; qpik {qpik.__version__}",
            "",
            "Tick times of the same backend without (`refine=False`, the previous defaults) "
            "and with the refinement (`refine=True`, the new default), each solving the tick "
            "daqp solves; errors are max |v - v_daqp| [rad/s].",
            "",
            "| scenario | backend | before [µs] | after [µs] | after/before (paired) "
            "| error before | error after |",
            "|---|---|---:|---:|---:|---:|---:|",
            *rows,
        ]
    )
    if not (args.quick or args.no_write):
        write_section("accuracy", text)
    print(text)


if __name__ == "__main__":
    main()
