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
target) in three variants: the default limits (the one native call), the default limits
plus a command-bound limit that bounds nothing (the general path the acceleration limit
needs, without its arithmetic), and the default limits plus ``AccelerationLimit``; on the
harness (``benchmarks/_harness.py``: one external clock around the step, the target set
before the timer, blocks of one variant at a time in rotating order, repeats, paired
ratios), for two motions: a slow circle in which the limit never binds (the earlier
measurement: it showed the cost of carrying the limit, not of enforcing it) and a fast
circle in which it binds on many ticks (their number is reported).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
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
from _harness import Comparison, Side  # noqa: E402
from _results import versions, write_section  # noqa: E402

SPECS = ("panda_jump", "panda_near_limit")
TIMING_NOTE = (
    "Tick cost: the slow circle is the earlier measurement's motion, in which the limit never "
    "binds (it shows the cost of carrying the limit); in the fast circle the command meets "
    "the bound on the ticks counted in the last column (binding: some joint's "
    "|v - v_prev| / dt within 1e-6 of its bound; for the variants without the limit, at "
    "or beyond it), so the limit is enforced there. Peak: the largest ratio of a joint's "
    "command acceleration to its bound over the run, the first tick from rest included."
)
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


MOTIONS = {
    # name: (radius [m], period [s], tcp gain)
    "slow circle (5 cm, 2 s, gain 0.05)": (0.05, 2.0, 0.05),
    "fast circle (10 cm, 0.4 s, gain 1)": (0.10, 0.4, 1.0),
}
VARIANTS = (
    "default limits (one native call)",
    "default + a bound-nothing command limit (general path)",
    "default + AccelerationLimit",
)


def tick_times(ticks: int, rounds: int, *, block: int = 250) -> dict[str, dict[str, Any]]:
    """Per motion and variant: the harness's Comparison and the ticks whose command meets
    the acceleration bound (binding: some joint's ``|v - v_prev| / dt`` within 1e-6
    relative of its bound, or beyond it for the variants without the limit)."""
    robot = qpik.load_robot("panda")
    model = robot.model
    q0 = model.key("home").qpos.copy()
    amax = qpik.AccelerationLimit(robot).max_acceleration
    dt = 0.004
    extras: dict[str, Callable[[], list[Any]]] = {
        VARIANTS[0]: lambda: [],
        VARIANTS[1]: lambda: [_NoBound(model.nv)],
        VARIANTS[2]: lambda: [qpik.AccelerationLimit(robot)],
    }
    out: dict[str, dict[str, Any]] = {}
    for motion, (radius, period, gain) in MOTIONS.items():
        binding = dict.fromkeys(VARIANTS, 0)
        peak = dict.fromkeys(VARIANTS, 0.0)

        def side(
            label: str,
            radius: float = radius,
            period: float = period,
            gain: float = gain,
            binding: dict[str, int] = binding,
            peak: dict[str, float] = peak,
        ) -> Side:
            tcp = qpik.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.5, gain=gain)
            posture = qpik.PostureTask(model, cost=1e-2)
            posture.set_target(q0)
            limits = [
                *qpik.default_limits(model, velocity_limits=dict(robot.velocity_limits)),
                *extras[label](),
            ]
            c = qpik.Controller(
                robot, tasks=[tcp, posture, qpik.DampingTask(model, 0.1)], limits=limits, q0=q0
            )
            T0 = c.configuration.get_transform_frame_to_world("tcp", "site")
            targets = []
            for k in range(ticks):
                a = 2 * np.pi * k * dt / period
                off = radius * np.array([np.cos(a) - 1, np.sin(a), 0])
                targets.append(mink.SE3.from_translation(off) @ T0)
            state: dict[str, Any] = {"k": 0, "v": np.zeros(model.nv), "measuring": False}

            def prepare(i: int) -> None:
                if i == 0:  # each pass (repeat) replays the run from rest
                    c.reset(q0)
                    state["k"], state["v"] = 0, np.zeros(model.nv)
                    state["measuring"] = True  # the warm-up ticks (before) are not counted
                tcp.set_target(targets[state["k"]])

            def step(_: Any) -> Any:
                return c.step(dt=dt)

            def after(i: int, x: Any, res: Any) -> None:
                v = np.asarray(res.velocity, dtype=float)
                acc = np.abs(v - state["v"]) / dt
                if state["measuring"]:
                    if state["k"] > 0:  # the first tick from rest: in the peak only
                        binding[label] += bool(np.any(acc >= amax * (1 - 1e-6)))
                    peak[label] = max(peak[label], float(np.max(acc / amax)))
                state["v"] = v.copy()
                state["k"] += 1

            return Side(label, [(("solve", "integrate", "kinematics"), step)], prepare, after)

        comp = Comparison([side(v) for v in VARIANTS]).run(
            range(ticks),
            block=min(block, ticks),
            repeats=rounds,
            warmup=range(1, min(20, ticks) + 1),
        )
        out[motion] = {"comp": comp, "binding": binding, "peak": peak, "ticks": ticks * rounds}
    return out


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
    timed = tick_times(args.tick_count, args.tick_rounds)
    trows = [
        "| motion | variant | median tick [µs] | vs one call (paired) | vs general path "
        "(paired) | ticks at the acceleration bound (or beyond) | peak max_j a_j / a_max_j |",
        "|---|---|---|---|---|---|---|",
    ]
    for motion, rec in timed.items():
        comp = rec["comp"]
        for label in VARIANTS:
            one = comp.pair(label, VARIANTS[0]).median_of_block_ratios
            gen = comp.pair(label, VARIANTS[1]).median_of_block_ratios
            trows.append(
                f"| {motion} | {label} | {comp.median(label) * 1e6:.1f} | {one:.2f}x | "
                f"{gen:.2f}x | {rec['binding'][label]} of {rec['ticks']} | "
                f"{rec['peak'][label]:.2f} |"
            )
    text = "\n".join(
        [
            "## Acceleration limit (issue 14)",
            "",
            f"{versions()}. Command: `python benchmarks/bench_acceleration.py` "
            "(the specs in both modes with and without `[limits] acceleration`, then "
            f"{args.tick_rounds} repeats of {args.tick_count} timed ticks per variant and "
            "motion, in blocks of one variant at a time, order rotated, one external "
            "`perf_counter_ns` pair around `Controller.step`, the target set before the "
            "timer: `benchmarks/_harness.py`).",
            "",
            *rows,
            "",
            *NOTES,
            "",
            TIMING_NOTE,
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
