"""A multi-task humanoid experiment from a spec: vary one setting, compare the runs.

Starts from the shipped humanoid_reach spec (feet planted, CoM over the feet, both hands
moving, posture) and runs it with several radii of the right hand's circle, reporting how
the hands, the feet and the CoM track and what a tick costs.

    python examples/humanoid_experiment.py --radii 0.04 0.08 0.12 --out runs/humanoid_sweep
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import qpik


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--radii", type=float, nargs="+", default=[0.04, 0.08, 0.12])
    parser.add_argument("--duration", type=float, default=None, help="override [s]")
    parser.add_argument("--out", type=Path, default=Path("runs/humanoid_sweep"))
    args = parser.parse_args()

    spec = qpik.load_spec("humanoid_reach")
    print(f"{spec.name}: {spec.description}")
    print(
        f"{'radius [m]':>10s} {'right hand':>11s} {'left hand':>10s} {'feet':>9s} "
        f"{'CoM':>8s} {'tick p99':>9s}  accepted"
    )
    for radius in args.radii:
        tasks = tuple(
            dataclasses.replace(t, target=dataclasses.replace(t.target, radius=radius))
            if t.name == "right_hand"
            else t
            for t in spec.tasks
        )
        variant = dataclasses.replace(spec, tasks=tasks)
        result = qpik.run(
            variant, duration=args.duration, out=args.out / f"r{radius:g}", progress=False
        )
        e = result.metrics["errors"]
        feet = max(e["left_foot.position"]["max"], e["right_foot.position"]["max"])
        print(
            f"{radius:10.3f} {e['right_hand.position']['max_after_settling'] * 1e3:8.2f} mm"
            f" {e['left_hand.position']['max_after_settling'] * 1e3:7.2f} mm"
            f" {feet * 1e3:6.3f} mm {e['com.position']['max'] * 1e3:5.2f} mm"
            f" {result.metrics['tick_time']['p99'] * 1e6:6.0f} us  {result.passed}"
        )


if __name__ == "__main__":
    main()
