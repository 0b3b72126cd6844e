"""Agreement with mink: the largest |v_qpik - v_mink| [rad/s] per scenario and backend.

Run from the repository root:

    python benchmarks/agreement.py            # 500 ticks per scenario
    python benchmarks/agreement.py --ticks 100

Each scenario (tests/scenarios.py: every shipped robot, and the two third-party robots of
../shared/models/menagerie when present) runs qpik's controller closed loop with moving
targets; at every tick ``mink.solve_ik`` (daqp) solves the identical problem on the same
configuration. The test suite asserts the same bounds (1e-6 rad/s for daqp and quadprog,
1e-5 for osqp and proxqp) on shorter runs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "ik"))

from test_controller import BACKENDS, SCENARIOS, _closed_loop_against_mink  # noqa: E402

from scenarios import MENAGERIE  # noqa: E402


@contextlib.contextmanager
def _quiet_stdout():
    """osqp's C code prints "Polishing not needed" on stdout; keep the table readable."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=500)
    args = parser.parse_args(argv)
    print(f"| scenario | ticks with a bound active | {' | '.join(BACKENDS)} |")
    print("|---|---:|" + "---:|" * len(BACKENDS))
    for name in SCENARIOS:
        if name.startswith("menagerie") and not MENAGERIE.is_dir():
            print(f"| {name} | skipped: {MENAGERIE} not present |")
            continue
        cells = []
        bound = 0
        for solver in BACKENDS:
            with _quiet_stdout():
                worst, bound, _ = _closed_loop_against_mink(name, solver, args.ticks)
            cells.append(f"{worst:.1e}")
        print(f"| {name} | {bound}/{args.ticks} | {' | '.join(cells)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
