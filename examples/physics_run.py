"""Run a shipped spec in physics mode and compare it with the same spec in kinematic mode.

Physics mode simulates the arm in MuJoCo with position actuators and closes the loop on
the measured state; kinematic mode is pure IK. Both use qpik.run(), the one runner.

    python examples/physics_run.py --spec panda_circle --out runs/physics_example
"""

from __future__ import annotations

import argparse
from pathlib import Path

import qpik


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", default="panda_circle", help="shipped spec name or file")
    parser.add_argument("--duration", type=float, default=None, help="override [s]")
    parser.add_argument("--out", type=Path, default=Path("runs/physics_example"))
    args = parser.parse_args()

    results = {}
    for mode in ("kinematic", "physics"):
        results[mode] = qpik.run(
            args.spec, mode=mode, duration=args.duration, out=args.out / mode, progress=False
        )

    print(f"{'':28s}{'kinematic':>14s}{'physics':>14s}")
    for channel in results["kinematic"].metrics["errors"]:
        row = [results[m].metrics["errors"][channel]["max_after_settling"] for m in results]
        unit = results["kinematic"].metrics["errors"][channel]["unit"]
        print(f"max {channel + ' [' + unit + ']':24s}" + "".join(f"{v:14.3e}" for v in row))
    p99 = [results[m].metrics["tick_time"]["p99"] * 1e6 for m in results]
    print(f"{'tick time p99 [us]':28s}" + "".join(f"{v:14.1f}" for v in p99))
    print(
        f"{'acceptance':28s}"
        + "".join(f"{'PASS' if results[m].passed else 'FAIL':>14s}" for m in results)
    )
    phys = results["physics"].metrics["physics"]
    print(f"physics: {phys['decimation']} steps of {phys['timestep']} s per control tick")
    print(f"outputs in {args.out}/kinematic and {args.out}/physics")


if __name__ == "__main__":
    main()
