"""Acceleration limit benchmark (issue 14): the two acceleration specs with and without
their ``[limits] acceleration``, and the tick's cost with the limit.

Run from the repository root:

    python benchmarks/bench_acceleration.py             # full runs, writes benchmarks/RESULTS.md
    python benchmarks/bench_acceleration.py --ticks 50 --tick-rounds 1 --no-write   # smoke run

Part 1 runs ``tasks/panda_jump.toml`` and ``tasks/panda_near_limit.toml`` in both modes
through qpik's one loop (``run_loop``), once as shipped (the acceleration limit on, from
the Panda's metadata: Franka's ddq max, 7.5 to 20 rad/s^2) and once with the limit removed
(``dataclasses.replace`` of the spec's limits, everything else equal). Figures come from
the same ``compute_metrics`` as ``qpik run``: peak command acceleration ``|dv/dt|`` over
joints and ticks (the first tick from rest included), peak jerk, the measured peak
acceleration (physics: from the simulated joint velocities), the largest number of
velocity sign changes per second of one joint (chatter), the RMS TCP position error, the
joint-limit violations and the non-OK ticks.

Part 2 times ``Controller.step`` on the Panda (frame, posture and damping tasks, a moving
target) in three variants, interleaved in rounds: the default limits (the one native
call), the default limits plus a command-bound limit that bounds nothing (the general
path the acceleration limit needs, without its arithmetic), and the default limits plus
``AccelerationLimit``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import mink
import numpy as np

import qpik
from qpik.experiment.experiment import Experiment
from qpik.experiment.loop import run_loop
from qpik.experiment.report.metrics import compute_metrics
from qpik.experiment.specfile import load_spec

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _results import versions, write_section  # noqa: E402

SPECS = ("panda_jump", "panda_near_limit")
NOTES = (
    "Peak command acceleration is the largest over joints and ticks, the first tick from "
    "rest included; with the limit each joint stays within its own bound (7.5 to 20 rad/s², "
    "0 violations). The RMS TCP error of `panda_jump` is dominated by the 20 cm steps "
    "themselves (the limited arm takes longer to cover them). Measured acceleration "
    "(physics) is the simulated joints' own, servo dynamics included. Without the limit, "
    "`panda_near_limit` in physics overshoots joint ranges on 74 ticks (status "
    "LIMIT_VIOLATION); with it, braking stops each joint at its limit.",
)


def run_one(name: str, mode: str, *, limit: bool, ticks: int | None) -> dict[str, Any]:
    """Metrics of spec ``name`` in ``mode``, with or without its acceleration limit."""
    spec = load_spec(name)
    if not limit:
        spec = dataclasses.replace(spec, limits=dataclasses.replace(spec.limits, acceleration=None))
    exp = Experiment(spec, mode=mode)
    n = exp.n_ticks() if ticks is None else min(ticks, exp.n_ticks())
    ts = run_loop(exp, n)
    return compute_metrics(ts, exp.spec.criteria(exp.mode))


class _NoBound(mink.Limit):
    """A command-bound limit that bounds nothing: forces the general path."""

    def __init__(self, nv: int) -> None:
        self._inf = np.full(nv, np.inf)

    def command_bounds(self, v_prev: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        return -self._inf, self._inf

    def compute_qp_inequalities(self, configuration: Any, dt: float) -> Any:
        return mink.Constraint()


def tick_times(ticks: int, rounds: int) -> dict[str, float]:
    """Median ``step`` time [s] of each variant."""
    robot = qpik.load_robot("panda")
    model = robot.model
    q0 = model.key("home").qpos.copy()
    variants = {
        "default limits (one native call)": [],
        "default + a bound-nothing command limit (general path)": [_NoBound(model.nv)],
        "default + AccelerationLimit": [qpik.AccelerationLimit(robot)],
    }
    ctrls = {}
    for label, extra in variants.items():
        tcp = qpik.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.5, gain=0.05)
        posture = qpik.PostureTask(model, cost=1e-2)
        posture.set_target(q0)
        limits = [
            *qpik.default_limits(model, velocity_limits=dict(robot.velocity_limits)),
            *extra,
        ]
        c = qpik.Controller(
            robot, tasks=[tcp, posture, qpik.DampingTask(model, 0.1)], limits=limits, q0=q0
        )
        ctrls[label] = (c, tcp, c.configuration.get_transform_frame_to_world("tcp", "site"))
    samples: dict[str, list[float]] = {k: [] for k in variants}
    dt = 0.004
    for _ in range(rounds):
        for label, (c, tcp, T0) in ctrls.items():
            c.reset(q0)
            for k in range(ticks):
                a = 2 * np.pi * k * dt / 2.0
                T = mink.SE3.from_translation(0.05 * np.array([np.cos(a) - 1, np.sin(a), 0]))
                tcp.set_target(T @ T0)
                t0 = time.perf_counter()
                c.step(dt=dt)
                samples[label].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in samples.items()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ticks", type=int, default=None, help="ticks per spec run (default: all)")
    p.add_argument("--tick-count", type=int, default=1000, help="ticks per timing round")
    p.add_argument("--tick-rounds", type=int, default=5, help="timing rounds")
    p.add_argument("--no-write", action="store_true", help="do not write RESULTS.md")
    args = p.parse_args(argv)

    rows = [
        "| spec | mode | acceleration limit | peak command accel [rad/s²] | peak jerk "
        "[rad/s³] | measured peak accel [rad/s²] | chatter [sign changes/s] | RMS TCP "
        "error [mm] | joint-limit violations | non-OK ticks |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in SPECS:
        for mode in ("kinematic", "physics"):
            for limit in (True, False):
                m = run_one(name, mode, limit=limit, ticks=args.ticks)
                sm = m["smoothness"]["command"]
                meas = m["smoothness"]["measured"]
                rms = m["errors"]["tcp.position"]["rms"] * 1e3
                rows.append(
                    f"| {name} | {mode} | {'on' if limit else 'off'} | "
                    f"{sm['max_peak_acceleration']:.1f} ({sm['max_peak_acceleration_joint']}) | "
                    f"{sm['max_peak_jerk']:.3g} | "
                    f"{'-' if meas is None else format(meas['max_peak_acceleration'], '.1f')} | "
                    f"{sm['max_sign_changes_per_s']:.2f} | {rms:.1f} | "
                    f"{m['joint_limits']['violations']} | {m['non_ok_ticks']} |"
                )
    times = tick_times(args.tick_count, args.tick_rounds)
    base = times["default limits (one native call)"]
    general = times["default + a bound-nothing command limit (general path)"]
    trows = ["| variant | median tick [µs] | vs one call | vs general path |", "|---|---|---|---|"]
    for label, t in times.items():
        trows.append(f"| {label} | {t * 1e6:.1f} | {t / base:.2f}x | {t / general:.2f}x |")
    text = "\n".join(
        [
            "## Acceleration limit (issue 14)",
            "",
            f"{versions()}. Command: `python benchmarks/bench_acceleration.py` "
            "(the specs in both modes with and without `[limits] acceleration`, then "
            f"{args.tick_rounds} x {args.tick_count} timed ticks per variant).",
            "",
            *rows,
            "",
            *NOTES,
            "",
            *trows,
        ]
    )
    print(text)
    if not args.no_write:
        write_section("acceleration", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
