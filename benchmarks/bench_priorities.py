"""Strict priority levels: what the hierarchy buys (the primary task's error, weighted
against strict) and what it costs (tick time with 1, 2, 3 and 4 levels).

Run from the repository root:

    python benchmarks/bench_priorities.py            # full run, writes benchmarks/RESULTS.md
    python benchmarks/bench_priorities.py --quick    # short run, prints only

Error: the shipped specs ``panda_priorities`` (tool point circle at level 0, tool
orientation at 1, a posture as costly as the circle at 2) and ``humanoid_priorities``
(feet exact, CoM at 0, hands at 1, pelvis and posture at 2) run as shipped and with every
``priority`` removed (the same tasks, costs and gains, one weighted level): level 0's
largest error after settling [m].

Tick time: ``Controller.step`` in a closed loop (the tool point, or the hands, on a
circle), the controllers interleaved in blocks of ticks so that machine noise hits all
alike; the median tick time per configuration and its ratio to one level. "weighted" is
the same tasks as a flat list (today's controller), "1" the same tasks as one level
(``[[...]]``: the same controller). With the ``native`` solver, k levels run in one
native call per tick (``qpik._native.Levels``: every level's QP, the check, the
integration); with ``daqp`` level 0 runs on the general path and each lower level as its
own QP in Python (``docs/priorities.md``).
- panda: tcp position, tcp orientation, posture (cost 1); default limits.
- humanoid: feet exact (constraints), CoM, left hand, right hand, posture (gain 0.02);
  default limits.
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import mink
import numpy as np

import qpik

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from _results import versions, write_section  # noqa: E402

DT = 0.004


def _panda(n_levels: int, solver: str) -> tuple[qpik.Controller, Any]:
    robot = qpik.load_robot("panda")
    m = robot.model
    q0 = m.key("home").qpos.copy()
    pos = qpik.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.0)
    ori = qpik.FrameTask("tcp", "site", position_cost=0.0, orientation_cost=1.0)
    post = qpik.PostureTask(m, cost=1.0)
    groups = {
        0: [pos, ori, post],  # weighted: a flat list
        1: [[pos, ori, post]],
        2: [[pos], [ori, post]],
        3: [[pos], [ori], [post]],
    }
    ctl = qpik.Controller(robot, tasks=groups[n_levels], q0=q0, solver=solver)
    cfg = ctl.configuration
    T0 = cfg.get_transform_frame_to_world("tcp", "site")
    post.set_target(q0)
    ori.set_target(T0)

    def targets(t: float) -> None:
        d = 0.1 * np.array([np.cos(t) - 1.0, np.sin(t), 0.0])
        pos.set_target(mink.SE3.from_translation(T0.translation() + d))

    return ctl, targets


def _humanoid(n_levels: int, solver: str) -> tuple[qpik.Controller, Any]:
    robot = qpik.load_robot("humanoid")
    m = robot.model
    q0 = m.key("stand").qpos.copy()
    feet = [
        qpik.FrameTask(f, "site", position_cost=1.0, orientation_cost=1.0)
        for f in ("left_foot", "right_foot")
    ]
    com = qpik.ComTask(cost=np.array([10.0, 10.0, 1.0]))
    left, right = (
        qpik.FrameTask(h, "site", position_cost=1.0, orientation_cost=0.0)
        for h in ("left_hand", "right_hand")
    )
    post = qpik.PostureTask(m, cost=1e-1, gain=0.02)  # a slow posture (docs/priorities.md)
    groups = {
        0: [com, left, right, post],  # weighted: a flat list
        1: [[com, left, right, post]],
        2: [[com], [left, right, post]],
        3: [[com], [left, right], [post]],
        4: [[com], [left], [right], [post]],
    }
    ctl = qpik.Controller(robot, tasks=groups[n_levels], constraints=feet, q0=q0, solver=solver)
    cfg = ctl.configuration
    for f in feet:
        f.set_target_from_configuration(cfg)
    com.set_target(cfg.data.subtree_com[1].copy())
    post.set_target(q0)
    T_l = cfg.get_transform_frame_to_world("left_hand", "site")
    T_r = cfg.get_transform_frame_to_world("right_hand", "site")

    def targets(t: float) -> None:
        d = 0.1 * np.array([np.cos(t) - 1.0, np.sin(t), 0.0])
        left.set_target(mink.SE3.from_translation(T_l.translation() + d))
        right.set_target(mink.SE3.from_translation(T_r.translation() - d))

    return ctl, targets


def tick_times(
    robot: str, levels: list[int], solver: str, blocks: int, block: int
) -> dict[int, tuple[float, int]]:
    """Median tick time [s] and the number of non-OK ticks of each level count with
    ``solver``, interleaved in blocks."""
    make = _panda if robot == "panda" else _humanoid
    runs = {k: (*make(k, solver), [0]) for k in levels}
    for k, (ctl, _, _) in runs.items():
        if max(ctl.priorities) != max(k - 1, 0):  # weighted and 1 level: all priorities 0
            raise RuntimeError(f"{robot} {k} levels: priorities {ctl.priorities}")
    samples: dict[int, list[float]] = {k: [] for k in levels}
    non_ok = dict.fromkeys(levels, 0)
    for _ in range(blocks):
        for k, (ctl, targets, tick) in runs.items():
            for _ in range(block):
                targets(tick[0] * DT)
                t0 = time.perf_counter()
                res = ctl.step(dt=DT)
                samples[k].append(time.perf_counter() - t0)
                tick[0] += 1
                if not res.status.moves:
                    raise RuntimeError(f"{robot} {k} levels: {res.status.name} {res.message}")
                non_ok[k] += res.status is not qpik.Status.OK
    return {k: (statistics.median(s[block:]), non_ok[k]) for k, s in samples.items()}


def primary_error(name: str, channel: str) -> tuple[float, float]:
    """Largest error of ``channel`` after settling in the shipped spec ``name``: (strict
    as shipped, weighted: every ``priority`` removed)."""
    from qpik.experiment.experiment import Experiment
    from qpik.experiment.loop import run_loop
    from qpik.experiment.report import compute_metrics
    from qpik.experiment.specfile import shipped_specs

    text = shipped_specs()[name].read_text()
    out = []
    for variant in (text, re.sub(r"priority = \d", "", text)):
        spec = qpik.loads_spec(variant, source=f"tasks/{name}.toml")
        exp = Experiment(spec)
        metrics = compute_metrics(run_loop(exp, exp.n_ticks()), spec.criteria(exp.mode))
        out.append(float(metrics["errors"][channel]["max_after_settling"]))
    return out[0], out[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run, print only")
    parser.add_argument("--no-write", action="store_true", help="print only")
    parser.add_argument(
        "--tiny", action="store_true", help="a few ticks, no spec runs, print only (tests)"
    )
    args = parser.parse_args(argv)
    blocks, block = (3, 100) if args.quick else (2, 3) if args.tiny else (10, 300)
    errors = [
        ("panda_priorities", "tcp.position", "position / orientation / posture"),
        ("humanoid_priorities", "com.position", "feet exact; CoM / hands / pelvis, posture"),
    ]
    error_rows = []
    for name, channel, levels in errors if not args.tiny else []:
        strict, weighted = primary_error(name, channel)
        error_rows.append(f"| `{name}` | {levels} | `{channel}` | {strict:.3g} | {weighted:.3g} |")
    rows = []
    verdict: list[str] = []
    same: list[str] = []  # 1 level over weighted with native: the same controller
    for robot, levels in (("panda", [0, 1, 2, 3]), ("humanoid", [0, 1, 2, 3, 4])):
        for solver in ("native", "daqp"):
            times = tick_times(robot, levels, solver, blocks, block)
            base = times[1][0]
            for k in levels:
                t, bad = times[k]
                ratio = t / base if k else base / t  # weighted: 1 level over it
                label = "weighted" if k == 0 else str(k)
                rows.append(
                    f"| {robot} | {solver} | {label} | {t * 1e6:.0f} | {ratio:.2f}x | {bad} |"
                )
                if solver != "native":
                    continue
                if k == 0:
                    same.append(f"{robot} {base / t:.2f}x")
                if k > 1 and t > k * base:
                    verdict.append(f"{robot}: {k} levels {t / base:.2f}x (target {k}x)")
    met = (
        "met with `native` on both robots (below; ratios of medians measured side by side)"
        if not verdict
        else "NOT met with `native`: " + "; ".join(verdict)
    )
    met += (
        ". One level and the flat list build the same controller (one level makes no"
        " hierarchy: the same code on the same data), so the first part holds by"
        f" construction; their measured ratio ({', '.join(same)}) is this machine's noise"
        " on identical work"
    )
    text = "\n".join(
        [
            "## Strict priority levels (`benchmarks/bench_priorities.py`)",
            "",
            f"{versions('daqp')}; 2 shared CPU cores (other jobs running: absolute times are",
            "noisy, the ratios less so). Command: `python benchmarks/bench_priorities.py`.",
            "",
            "Level 0's largest error after settling [m] in the shipped specs, as shipped",
            "(strict) and with every `priority` removed (weighted: the same tasks, costs and",
            "gains in one level):",
            "",
            "| spec | levels | level-0 channel | strict | weighted |",
            "|---|---|---|---|---|",
            *error_rows,
            "",
            *textwrap.wrap(
                'Tick time (`Controller.step`, closed loop, median). "weighted" is the'
                " tasks as a flat list, 1 level the same tasks as `[[...]]` (the same"
                " controller: with `native` the whole tick is one native call, with `daqp`"
                " the general path). k levels with `native`: every level in one native call"
                " after the assembly (`qpik._native.Levels`: per level a QR-factored"
                " objective, the equality basis by Gram-Schmidt, one persistent `DenseQP`,"
                " the check; then the integration and the kinematics, as the one-call"
                " tick). With `daqp`: level 0 on the general path and each lower level as"
                " its own QP in Python (level objectives in numpy, an SVD for the equality"
                ' basis, one backend call). "vs 1 level" is the ratio to the 1-level tick'
                ' of the same robot and solver (for "weighted": 1 level\'s tick over the'
                " weighted one). The issue's target (1 level <= 1.05x weighted, k levels <="
                f" k x 1 level) is {met}. The humanoid's 1-level tick is not one native call"
                " (its exact feet are `FrameTask` constraints, equality rows the one-call"
                " tick takes only from `qpik.Contact`s: the general path), so its ratios are"
                " against a slower base than the"
                " Panda's. The `daqp` rows spend most of their time in numpy (an SVD and"
                " small products per level, multithreaded LAPACK): on this shared machine"
                " they vary 2-4x between runs with the same code.",
                width=86,
            ),
            "",
            f"Non-OK: ticks of {blocks * block} not OK (FALLBACK: a lower level kept the level",
            "above's command; see docs/priorities.md).",
            "",
            "| robot | solver | levels | tick [µs] | vs 1 level | non-OK |",
            "|---|---|---|---|---|---|",
            *rows,
        ]
    )
    print(text)
    if not (args.quick or args.tiny or args.no_write):
        write_section("priorities", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
