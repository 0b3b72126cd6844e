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
  ``mink.solve_ik`` (daqp, damping 1e-12) with mink's configuration and velocity limits,
  integrated with ``Configuration.integrate_inplace``, as mink's humanoid examples do;
  once with the feet at cost 10 and once at cost 1 (the hands' cost).

Foot drift: the largest distance [m] and rotation angle [rad] of either foot's site from
its start pose over the run. Tick: the wall time of one controller step (qpik's
``StepResult.tick_time``; mink: ``solve_ik`` plus the integration), median over the run.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import mink
import numpy as np

from qpik.experiment.experiment import Experiment
from qpik.experiment.specfile import load_spec, loads_spec, resolve_spec_path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _results import versions, write_section  # noqa: E402

FEET = ("left_foot", "right_foot")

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


def run_qpik_lockstep(
    variants: dict[str, dict[str, bool]], *, ticks: int | None
) -> dict[str, dict[str, Any]]:
    """The qpik variants' runs advanced in lockstep, one tick of each in turn, so that
    the machine's load at any moment falls on all of them alike (the tick times are
    paired)."""
    exps = {}
    for name, kw in variants.items():
        spec = loads_spec(_spec_text(**kw), source="humanoid_reach")
        exps[name] = Experiment(spec)
    n = min(e.n_ticks() for e in exps.values())
    n = n if ticks is None else min(ticks, n)
    out: dict[str, dict[str, Any]] = {}
    state = {}
    for name, exp in exps.items():
        cfg = exp.controller.configuration
        state[name] = (cfg, {f: cfg.get_transform_frame_to_world(f, "site") for f in FEET})
        out[name] = {"pos": 0.0, "rot": 0.0, "times": [], "non_ok": 0, "n": n}
    for _ in range(n):
        for name, exp in exps.items():
            rec = exp.tick()
            o = out[name]
            o["times"].append(rec.result.tick_time)
            o["non_ok"] += rec.result.status.name != "OK"
            cfg, start = state[name]
            p, r = _drift(cfg, start)
            o["pos"], o["rot"] = max(o["pos"], p), max(o["rot"], r)
    for o in out.values():
        o["tick"] = statistics.median(o.pop("times"))
    return out


def run_mink(*, ticks: int | None, foot_cost: float = 10.0) -> dict[str, Any]:
    text = _spec_text(contacts=False, support=False, foot_cost=foot_cost)
    spec = loads_spec(text, source="humanoid_reach")
    exp = Experiment(spec)  # for its tasks and their trajectories only
    model = exp.model
    cfg = mink.Configuration(model, exp.q0)
    tasks = exp.tasks
    vel = dict(exp.vmax)
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, vel)]
    start = {f: cfg.get_transform_frame_to_world(f, "site") for f in FEET}
    n = exp.n_ticks() if ticks is None else min(ticks, exp.n_ticks())
    dt = exp.dt
    bindings = exp._bindings  # the spec's targets, set on the same task objects
    pos = rot = 0.0
    times = []
    for k in range(n):
        for b in bindings:
            b.update(k * dt, first=k == 0)
        t0 = time.perf_counter()
        v = mink.solve_ik(cfg, tasks, dt, "daqp", damping=1e-12, limits=limits)
        cfg.integrate_inplace(v, dt)
        times.append(time.perf_counter() - t0)
        p, r = _drift(cfg, start)
        pos, rot = max(pos, p), max(rot, r)
    return {"pos": pos, "rot": rot, "tick": statistics.median(times), "non_ok": 0, "n": n}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=None, help="ticks per run (default: all)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved runs per variant")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    load_spec("humanoid_reach")  # the shipped spec is valid
    n = args.ticks
    qpik_variants = {
        "qpik contacts + support polygon": {"contacts": True, "support": True},
        "qpik contacts": {"contacts": True, "support": False},
        "qpik weighted feet": {"contacts": False, "support": False},
    }
    mink_variants: list[tuple[str, Any]] = [
        ("mink weighted feet", lambda: run_mink(ticks=n)),
        (
            "mink weighted feet, cost 1 (as the hands)",
            lambda: run_mink(ticks=n, foot_cost=1.0),
        ),
    ]
    # The qpik variants tick in lockstep (paired tick times); rounds repeat that and the
    # mink runs, and each variant's tick is the median over its rounds' medians.
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in qpik_variants}
    runs.update({name: [] for name, _ in mink_variants})
    for _ in range(max(1, args.rounds)):
        for name, res in run_qpik_lockstep(qpik_variants, ticks=n).items():
            runs[name].append(res)
        for name, run in mink_variants:
            runs[name].append(run())
    rows = [
        (name, {**rs[0], "tick": statistics.median(r["tick"] for r in rs)})
        for name, rs in runs.items()
    ]
    weighted = rows[2][1]["tick"]
    lines = [
        "| variant | ticks | max foot drift [m] | max foot rotation [rad] | non-OK ticks "
        "| tick median [µs] | tick / qpik weighted tick |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in rows:
        lines.append(
            f"| {name} | {r['n']} | {r['pos']:.2e} | {r['rot']:.2e} | {r['non_ok']} "
            f"| {r['tick'] * 1e6:.0f} | {r['tick'] / weighted:.2f} |"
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
            f"Command: `{cmd}` ({args.rounds} rounds of 4 s at 200 Hz; in each round the "
            "three qpik variants tick in lockstep, one tick of each in turn, so their tick "
            "times are paired; tick: the median of the rounds' medians)\n\n"
            f"Machine: 2-core shared CPU ({platform.machine()}, load from other work "
            f"varies); {versions('mink', 'daqp')}\n\n"
            "Foot drift: the largest distance and rotation of either foot site from its start "
            "pose over the run. qpik weighted feet: cost 10 [cost]/[m] and [cost]/[rad], gain "
            "0.5; mink: the same tasks and targets through `mink.solve_ik` (daqp) with "
            "mink's configuration and velocity limits. Contacts are exact constraints (equality "
            "rows) and the support polygon inequality rows, both written by the tick kernel: "
            "every qpik variant runs in the one native call.\n\n"
        )
        write_section("contacts", header + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
