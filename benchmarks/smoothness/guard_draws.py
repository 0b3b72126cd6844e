"""The smoothness guard's draws, many more than the test suite runs (issue 27,
``docs/smoothness.md`` mechanism 4).

Run from the repository root:

    python benchmarks/smoothness/guard_draws.py                  # qpik's defaults
    python benchmarks/smoothness/guard_draws.py --frame-lm 0.1 --com-lm 0   # main's before

Draws the scenarios of ``tests/ik/test_smoothness.py`` from a fixed seed (random DH arms
with a frame target 0.3-4 m out of reach and a posture beyond the joints' ranges or not;
the shipped humanoid and the Menagerie G1 with a CoM target beyond the support polygon and
hand or elbow targets up to 1 m away) and prints, per family, how many draws reverse a
joint's command on more than 3 consecutive ticks and the longest such run. ``--frame-lm``
and ``--com-lm`` set the tasks' ``lm_damping`` instead of qpik's default.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "ik"))

import test_smoothness as guard  # noqa: E402

from paths import MENAGERIE  # noqa: E402


def _arms(n: int, frame_lm: float | None) -> list[int]:
    rng = np.random.default_rng(123)
    out = []
    for _ in range(n):
        seed = int(rng.integers(0, 2**31 - 1))
        reach = float(rng.uniform(0.3, 4.0))
        posture = [1e-3, 1e-2, 1.0][int(rng.integers(3))]
        into_limits = bool(rng.integers(2))
        out.append(guard._arm_run(seed, reach, posture, into_limits, lm_damping=frame_lm))
    return out


def _humanoids(n: int, g1: bool, frame_lm: float | None, com_lm: float | None) -> list[int]:
    spec = guard._HUMANOID_SPEC
    if com_lm is not None:
        spec = spec.replace(
            "cost = [10.0, 10.0, 1.0]\n", f"cost = [10.0, 10.0, 1.0]\nlm_damping = {com_lm}\n"
        )
    if frame_lm is not None:
        spec = spec.replace(
            "position_cost = 1.0\n", f"position_cost = 1.0\nlm_damping = {frame_lm}\n"
        )
    saved, guard._HUMANOID_SPEC = guard._HUMANOID_SPEC, spec
    rng = np.random.default_rng(0)
    out = []
    try:
        for _ in range(n):
            while True:
                com = (float(rng.uniform(-0.4, 0.4)), float(rng.uniform(-0.4, 0.4)))
                if abs(com[0]) > 0.15 or abs(com[1]) > 0.2:  # beyond the polygon
                    break

            def offset() -> tuple[float, float, float]:
                return (
                    float(rng.uniform(-1, 1)),
                    float(rng.uniform(-1, 1)),
                    float(rng.uniform(-0.5, 1)),
                )

            draw = {
                "com": com,
                "left": offset(),
                "right": offset(),
                "posture": [1e-2, 1e-1][int(rng.integers(2))],
            }
            tmp = Path(tempfile.mkdtemp())
            if g1:
                model = (MENAGERIE / "g1_29dof.xml").as_posix()
                arms = ("left_elbow_link", "right_elbow_link")
                out.append(guard._humanoid_run(tmp, model, "knees_bent", arms, draw))
            else:
                out.append(guard._humanoid_run(tmp, "humanoid", "stand", guard_hands, draw))
    finally:
        guard._HUMANOID_SPEC = saved
    return out


guard_hands = ("left_hand", "right_hand")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", type=int, default=300)
    parser.add_argument("--humanoids", type=int, default=100)
    parser.add_argument("--g1", type=int, default=30)
    parser.add_argument("--frame-lm", type=float, default=None)
    parser.add_argument("--com-lm", type=float, default=None)
    a = parser.parse_args()
    families = [("random arms", lambda: _arms(a.arms, a.frame_lm))]
    families.append(("humanoid", lambda: _humanoids(a.humanoids, False, a.frame_lm, a.com_lm)))
    if (MENAGERIE / "g1_29dof.xml").is_file():
        families.append(("Menagerie G1", lambda: _humanoids(a.g1, True, a.frame_lm, a.com_lm)))
    for name, draw in families:
        runs = draw()
        bad = sum(r > guard.MAX_ALTERNATING_TICKS for r in runs)
        longest = max(runs, default=0)
        print(f"{name}: {bad} of {len(runs)} draws alternate > 3 ticks (longest {longest})")


if __name__ == "__main__":
    main()
