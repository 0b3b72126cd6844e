"""Singularity traversal: the shipped ``*_singularity`` specs with and without qpik's
singularity-robust damping, side by side.

Run from the repository root:

    python benchmarks/bench_singularity.py            # writes benchmarks/RESULTS.md
    python benchmarks/bench_singularity.py --no-write # prints only

Each spec (``tasks/panda_singularity.toml``, ``tasks/ur5e_singularity.toml``) drives the
tool out past the stretched-arm boundary (an unreachable target for 1.5 s) and back, then
turns it toward the wrist singularity. Both runs go through qpik's one loop
(``qpik.experiment.loop.run_loop``) on the spec as shipped and with
``singularity_damping = None``. Reported per run:

- sign changes per second: the largest over the joints of the number of ticks where the
  commanded velocity changes sign (entries below 1e-3 rad/s count as zero), per second of
  run: tick-to-tick reversal (chatter) shows as tens per second;
- peak acceleration of the command, max over joints of ``|v_k - v_{k-1}| / dt`` [rad/s^2];
- the largest ``|v| / v_max`` and the velocity-limit violations (the box holds either way);
- the tool's position error at the end of the out-of-reach phase (t = 3 s) and at the end;
- the median tick time.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from _results import versions, write_section  # noqa: E402

from qpik.experiment.experiment import Experiment  # noqa: E402
from qpik.experiment.loop import run_loop  # noqa: E402
from qpik.experiment.specfile.reader import load_spec  # noqa: E402

SPECS = ("panda_singularity", "ur5e_singularity")


def _run(name: str, damping: bool, duration: float | None) -> dict:
    spec = load_spec(ROOT / "tasks" / f"{name}.toml")
    if not damping:
        spec = dataclasses.replace(spec, singularity_damping=None)
    if duration is not None:
        spec = dataclasses.replace(spec, duration=duration)
    exp = Experiment(spec)
    ser = run_loop(exp, exp.n_ticks())
    v, dt = ser.velocity, spec.dt
    sign = np.sign(np.where(np.abs(v) > 1e-3, v, 0.0))
    flips = (np.diff(sign, axis=0) != 0).sum(axis=0) / max(spec.duration, dt)
    acc = np.abs(np.diff(v, axis=0)).max(initial=0.0) / dt
    vj = np.abs(v[:, exp.joints.vadr])
    vmax = np.asarray(exp.joints.vmax)
    channel = next(c for c in ser.error_names if c.endswith(".position"))
    pos = np.abs(ser.error(channel))
    at3 = float(pos[min(len(pos) - 1, np.searchsorted(ser.t, 3.0))])
    return {
        "spec": name,
        "damping": spec.singularity_damping,
        "flips": float(flips.max()),
        "acc": float(acc),
        "ratio": float((vj / vmax).max()),
        "violations": int((vj > vmax * (1 + 1e-6)).sum()),
        "err3": at3,
        "final": float(pos[-1]),
        "tick": statistics.median(ser.tick_time),
        "sigma": float(np.nanmin(ser.sigma_min)),
    }


def _table(rows: list[dict]) -> str:
    lines = [
        "| spec | singularity damping (lambda_max, epsilon) | sign changes per s (max joint) "
        "| peak command acceleration [rad/s^2] | max abs(v)/v_max | velocity-limit violations "
        "| tool position error at 3 s / at the end [m] | smallest sigma_min | median tick [us] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        d = r["damping"]
        label = "off" if d is None else f"{d[0]:g}, {d[1]:g}"
        lines.append(
            f"| {r['spec']} | {label} | **{r['flips']:.1f}** | {r['acc']:.0f} | "
            f"{r['ratio']:.3f} | {r['violations']} | {r['err3']:.4f} / {r['final']:.2e} | "
            f"{r['sigma']:.1e} | {r['tick'] * 1e6:.1f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=None, help="override [s]")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    rows = [_run(name, d, args.duration) for name in SPECS for d in (True, False)]
    table = _table(rows)
    print(table)
    if not args.no_write and args.duration is None:
        write_section(
            "singularity",
            "## Singularity traversal: singularity-robust damping on and off\n\n"
            "Command: `python benchmarks/bench_singularity.py` (the shipped specs "
            "`tasks/panda_singularity.toml` and `tasks/ur5e_singularity.toml`, each run "
            "with the spec's damping and with `singularity_damping = None`; 2-core shared "
            f"CPU; {versions()})\n\n"
            "Sign changes per second: tick-to-tick reversal of the commanded velocity (see "
            "the script's docstring). The tool's error at 3 s is the out-of-reach phase's "
            "(the target is unreachable there: the same with and without).\n\n" + table + "\n",
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
