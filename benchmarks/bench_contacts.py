"""Feet as contacts vs feet as weighted frame tasks: foot drift and tick time (issue 10).

Run from the repository root:

    python benchmarks/bench_contacts.py             # full runs, writes benchmarks/RESULTS.md
    python benchmarks/bench_contacts.py --ticks 50 --no-write   # smoke run

The spec is the shipped ``humanoid_reach`` (left hand reaches forward and up, right hand
circles, CoM over the feet, pelvis upright, light posture; 4 s at 200 Hz). Variants:

- ``qpik contacts + support polygon``: the spec as shipped (feet as ``qpik.Contact``
  exact constraints, ``[limits] support_polygon = { margin = 0.02 }``);
- ``qpik contacts``: the same without the support polygon limit;
- ``qpik weighted feet``: the feet as weighted frame tasks (cost 10 on position and
  orientation, gain 0.5, as the spec was before contacts), no support polygon;
- ``mink weighted feet``: the weighted variant's tasks and targets solved by
  ``mink.solve_ik`` (daqp, damping 1e-12) with the same limit objects qpik's controller of
  that spec has (``ConfigurationLimit``, ``VelocityLimit`` and the free joint's
  ``FreeJointVelocityLimit``, 1 m/s, 3 rad/s), integrated with
  ``Configuration.integrate_inplace``, as mink's humanoid examples do; once with the feet
  at cost 10 and once at cost 1 (the hands' cost).

Foot drift: the largest distance [m] and rotation angle [rad] of either foot's site from
its start pose over the run.

Tick (``benchmarks/_harness.py``): one ``time.perf_counter_ns`` pair around the same
stages for every variant, solve + integrate + kinematics: qpik ``Controller.step``, mink
``solve_ik`` + ``integrate_inplace``; the spec's targets of the tick are set before the
timer (``TaskBinding.update``, the same code for both). Blocks of 100 ticks, one variant
at a time, order rotated per block; each round (``--rounds``) replays the run from the
start; ratios paired per block. Before, qpik's time was its self-reported
``StepResult.tick_time`` (a clock that stops before the result is built) against an
external timer for mink, mink ran unpaired and without the free-joint limit qpik has.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path
from typing import Any

import mink
import numpy as np

from qpik.experiment.experiment import Experiment
from qpik.experiment.specfile import load_spec, loads_spec, resolve_spec_path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _harness import Comparison, Side, fmt_pair, seed_all  # noqa: E402
from _results import versions, write_section  # noqa: E402

FEET = ("left_foot", "right_foot")
TICK = ("solve", "integrate", "kinematics")
QPIK_SUPPORT = "qpik contacts + support polygon"
QPIK_WEIGHTED = "qpik weighted feet"
MINK_WEIGHTED = "mink weighted feet"

_WEIGHTED_FOOT = """[[tasks]]
name = "{name}"
type = "frame"
frame = "{name}"
position_cost = 10.0
orientation_cost = 10.0
lm_damping = 1e-3
gain = 0.5
"""


def _spec_text(*, contacts: bool, support: bool, foot_cost: float = 10.0) -> str:
    text = resolve_spec_path("humanoid_reach").read_text()
    if not support:
        text = text.replace("support_polygon = { margin = 0.02 }", "")
    if not contacts:
        for name in FEET:
            block = f'[[tasks]]\nname = "{name}"\ntype = "contact"\nframe = "{name}"\nsole = '
            start = text.index(block)
            end = text.index("[[tasks]]", start + 1)
            foot = _WEIGHTED_FOOT.format(name=name).replace("10.0", f"{foot_cost}")
            text = text[:start] + foot + "\n" + text[end:]
        # The spec's acceptance bounds contact drift; the weighted feet drift more.
        text = text.replace("orientation = 1e-4 }", "orientation = 1e-2 }")
    return text


def _drift(cfg: mink.Configuration, start: dict[str, mink.SE3]) -> tuple[float, float]:
    pos = rot = 0.0
    for name, T0 in start.items():
        T = cfg.get_transform_frame_to_world(name, "site")
        pos = max(pos, float(np.linalg.norm(T.translation() - T0.translation())))
        rot = max(rot, float(np.linalg.norm(T0.rotation().inverse().multiply(T.rotation()).log())))
    return pos, rot


class _Loop:
    """One variant's closed loop: an Experiment for its tasks and their trajectories; the
    tick is qpik's ``Controller.step`` or mink's ``solve_ik`` + ``integrate_inplace``."""

    def __init__(self, name: str, spec_text: str, *, mink_tick: bool) -> None:
        self.name = name
        self.exp = exp = Experiment(loads_spec(spec_text, source="humanoid_reach"))
        self.dt = exp.dt
        self.n = exp.n_ticks()
        self.k = 0
        self.mink = mink_tick
        if mink_tick:
            self.cfg = mink.Configuration(exp.model, exp.q0)
            # The same limit objects qpik's controller of this spec has (configuration,
            # velocity and the free joint's), none of qpik's own.
            self.limits = [
                lim
                for lim in exp.controller.limits
                if isinstance(
                    lim,
                    (mink.ConfigurationLimit, mink.VelocityLimit, mink.FreeJointVelocityLimit),
                )
            ]
        else:
            self.cfg = exp.controller.configuration
        self.start = {f: self.cfg.get_transform_frame_to_world(f, "site") for f in FEET}
        self.pos = self.rot = 0.0
        self.non_ok = 0

    def reset(self) -> None:
        q0 = self.exp.q0
        if self.mink:
            self.cfg.update(q0)
        else:
            self.exp.controller.reset(q0)
        self.k = 0

    def prepare(self, i: int) -> None:
        """Untimed: the targets of this tick (a pass starts from the start, i = 0)."""
        if i == 0:
            self.reset()
        first = self.k == 0
        for b in self.exp.bindings:
            b.update(self.k * self.dt, first=first)

    def after(self, i: int, x: Any, out: Any) -> None:
        if out is not None:
            self.non_ok += out.status.name != "OK"
        p, r = _drift(self.cfg, self.start)
        self.pos, self.rot = max(self.pos, p), max(self.rot, r)
        self.k += 1

    def side(self) -> Side:
        if not self.mink:
            step, dt = self.exp.controller.step, self.dt

            def tick(_: Any) -> Any:
                return step(dt=dt)

            return Side(self.name, [(TICK, tick)], self.prepare, self.after)
        cfg, tasks, limits, dt = self.cfg, self.exp.tasks, self.limits, self.dt
        state: dict[str, Any] = {}

        def solve(_: Any) -> None:
            state["v"] = mink.solve_ik(cfg, tasks, dt, "daqp", damping=1e-12, limits=limits)

        def integrate(_: Any) -> None:
            cfg.integrate_inplace(state["v"], dt)

        return Side(
            self.name,
            [(("solve",), solve), (("integrate", "kinematics"), integrate)],
            self.prepare,
            self.after,
        )


def compare(*, ticks: int | None, rounds: int, block: int) -> tuple[list[_Loop], Comparison]:
    """The five variants' closed loops, timed on the harness (see the module docstring)."""
    seed_all(0)
    loops = [
        _Loop(QPIK_SUPPORT, _spec_text(contacts=True, support=True), mink_tick=False),
        _Loop("qpik contacts", _spec_text(contacts=True, support=False), mink_tick=False),
        _Loop(QPIK_WEIGHTED, _spec_text(contacts=False, support=False), mink_tick=False),
        _Loop(MINK_WEIGHTED, _spec_text(contacts=False, support=False), mink_tick=True),
        _Loop(
            "mink weighted feet, cost 1 (as the hands)",
            _spec_text(contacts=False, support=False, foot_cost=1.0),
            mink_tick=True,
        ),
    ]
    n = loops[0].n if ticks is None else min(ticks, loops[0].n)
    comp = Comparison([lp.side() for lp in loops]).run(
        range(n),
        block=min(block, n),
        repeats=max(1, rounds),
        warmup=range(1, min(20, n) + 1),
    )
    return loops, comp


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=None, help="ticks per run (default: all)")
    parser.add_argument("--rounds", type=int, default=3, help="runs per variant (repeats)")
    parser.add_argument("--block", type=int, default=100, help="ticks per block")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    load_spec("humanoid_reach")  # the shipped spec is valid
    loops, comp = compare(ticks=args.ticks, rounds=args.rounds, block=args.block)
    n = len(comp.times[loops[0].name]) // max(1, args.rounds)
    lines = [
        "| variant | ticks | max foot drift [m] | max foot rotation [rad] | non-OK ticks "
        "| tick median [µs] | tick / qpik weighted tick (paired) "
        "| this / mink weighted feet (paired median of block ratios; ratio of medians; "
        "ranges) |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for lp in loops:
        w = comp.pair(lp.name, QPIK_WEIGHTED).median_of_block_ratios
        m = "-" if lp.name == MINK_WEIGHTED else fmt_pair(comp.pair(lp.name, MINK_WEIGHTED))
        lines.append(
            f"| {lp.name} | {n} | {lp.pos:.2e} | {lp.rot:.2e} | {lp.non_ok} "
            f"| {comp.median(lp.name) * 1e6:.0f} | {w:.2f} | {m} |"
        )
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        cmd = (
            "python benchmarks/bench_contacts.py"
            + (f" --ticks {args.ticks}" if args.ticks else "")
            + (f" --rounds {args.rounds}" if args.rounds != 3 else "")
        )
        header = (
            "## Contacts vs weighted feet (humanoid_reach)\n\n"
            f"Command: `{cmd}` ({args.rounds} rounds of the 4 s run at 200 Hz, blocks of "
            f"{min(args.block, n)} ticks, one variant per block, order rotated per block; "
            "`benchmarks/_harness.py`: one external `perf_counter_ns` pair around solve + "
            "integrate + kinematics for every variant, targets set before the timer; "
            "ratios paired per block; non-OK ticks over every tick run)\n\n"
            f"Machine: 2-core shared CPU ({platform.machine()}, load from other work "
            f"varies); {versions('mink', 'daqp')}\n\n"
            "Foot drift: the largest distance and rotation of either foot site from its start "
            "pose over the run. qpik weighted feet: cost 10 [cost]/[m] and [cost]/[rad], gain "
            "0.5; mink: the same tasks and targets through `mink.solve_ik` (daqp) with "
            "the same configuration, velocity and free-joint limits as qpik. Contacts are "
            "exact constraints (equality rows) and the support polygon inequality rows, "
            "both written by the tick kernel: every qpik variant runs in the one native call.\n\n"
        )
        write_section("contacts", header + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
