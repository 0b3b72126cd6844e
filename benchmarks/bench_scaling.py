"""Scaling benchmark: Controller tick time vs the number of joints, per QP backend.

Run from the repository root:

    python benchmarks/bench_scaling.py                      # writes benchmarks/RESULTS.md
    python benchmarks/bench_scaling.py --sizes 7 15 --ticks 20 --no-write   # smoke run

The robot is a generated serial chain of N revolute joints (axes cycling z, y, x; total
length 1 m; every joint limited to +-2.5 rad), N = 7, 15, 30, 60, 120. The problem is the
usual one: one ``qpik.FrameTask`` on the tip site (position and orientation, tracking a
5 cm circle), a ``qpik.PostureTask``, and qpik's default limits (joint position and
velocity limits, 3 rad/s). Each backend ticks its own controller from the same start
along the same trajectory, interleaved tick by tick; the tick time is
``Controller.step`` wall clock, median and p95 over the measured ticks (after 10 warm-up
ticks). Ratio: the backend's median over the fastest backend's median at that N.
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
import mujoco
import numpy as np

import qpik

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _results import versions, write_section  # noqa: E402

SIZES = (7, 15, 30, 60, 120)
WARMUP = 10
DT = 0.005  # [s]


def chain_mjcf(n: int) -> str:
    """MJCF of a serial chain of ``n`` hinge joints, 1 m long, with a tip site."""
    length = 1.0 / n
    axes = ("0 0 1", "0 1 0", "1 0 0")
    body = f'<site name="tip" pos="0 0 {length:.6g}"/>'
    for i in reversed(range(n)):
        pos = "0 0 0" if i == 0 else f"0 0 {length:.6g}"
        body = (
            f'<body name="b{i}" pos="{pos}">'
            f'<joint name="j{i}" axis="{axes[i % 3]}" range="-2.5 2.5"/>'
            f'<geom type="capsule" fromto="0 0 0 0 0 {length:.6g}" size="0.005" mass="0.1"/>'
            f"{body}</body>"
        )
    return (
        '<mujoco><compiler angle="radian" autolimits="true"/>'
        f"<worldbody>{body}</worldbody></mujoco>"
    )


def _start(model: mujoco.MjModel) -> np.ndarray:
    """A bent start (away from the straight singular configuration)."""
    return np.array([0.3 if i % 3 else 0.2 for i in range(model.nq)]) * (7.0 / model.nq) ** 0.5


def run_size(n: int, backends: list[str], ticks: int) -> dict[str, Any]:
    model = mujoco.MjModel.from_xml_string(chain_mjcf(n))
    q0 = _start(model)
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    mujoco.mj_kinematics(model, data)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
    p0 = data.site_xpos[sid].copy()
    R0 = mink.SO3.from_matrix(data.site_xmat[sid].reshape(3, 3))
    vel = {f"j{i}": 3.0 for i in range(n)}
    out: dict[str, Any] = {"n": n, "backends": {}}
    runs = []
    for name in backends:
        frame = qpik.FrameTask("tip", "site", position_cost=1.0, orientation_cost=0.1)
        posture = qpik.PostureTask(model, cost=1e-3)
        posture.set_target(q0)
        limits = qpik.default_limits(model, velocity_limits=vel)
        ctrl = qpik.Controller(model, tasks=[frame, posture], limits=limits, solver=name, q0=q0)
        runs.append((name, frame, ctrl, [], [0]))
    # Interleaved tick by tick, so the machine's noise hits every backend alike.
    for k in range(WARMUP + ticks):
        a = 2 * np.pi * k * DT
        target = p0 + 0.05 * np.array([np.cos(a) - 1.0, np.sin(a), 0.0])
        T = mink.SE3.from_rotation_and_translation(R0, target)
        for _, frame, ctrl, times, bad in runs:
            frame.set_target(T)
            t0 = time.perf_counter()
            res = ctrl.step(dt=DT)
            dt = time.perf_counter() - t0
            if k >= WARMUP:
                times.append(dt)
                bad[0] += res.status is not qpik.Status.OK
    for name, _, _, times, bad in runs:
        out["backends"][name] = {
            "median": statistics.median(times),
            "p95": float(np.percentile(times, 95)),
            "non_ok": bad[0],
        }
    return out


def table(rows: list[dict[str, Any]], backends: list[str]) -> str:
    head = "| N | " + " | ".join(f"{b} median [µs] (×fastest)" for b in backends)
    head += " | winner | winner p95 [µs] | non-OK ticks |"
    lines = [head, "|" + "---:|" * (len(backends) + 1) + "---|---:|---:|"]
    for r in rows:
        med = {b: r["backends"][b]["median"] for b in backends}
        best = min(med, key=lambda b: med[b])
        cells = [
            f"{med[b] * 1e6:.0f} ({med[b] / med[best]:.2f})"
            if b != best
            else f"**{med[b] * 1e6:.0f}** (1.00)"
            for b in backends
        ]
        bad = sum(r["backends"][b]["non_ok"] for b in backends)
        lines.append(
            f"| {r['n']} | " + " | ".join(cells) + f" | {best} | "
            f"{r['backends'][best]['p95'] * 1e6:.0f} | {bad} |"
        )
    # Growth: median at the largest N over the smallest, per backend.
    if len(rows) > 1:
        first, last = rows[0], rows[-1]
        growth = ", ".join(
            f"{b} {last['backends'][b]['median'] / first['backends'][b]['median']:.1f}x"
            for b in backends
        )
        lines.append("")
        lines.append(f"Growth from N = {first['n']} to N = {last['n']} (median tick): {growth}.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--ticks", type=int, default=300, help="measured ticks per run")
    parser.add_argument("--backend", action="append", default=None, help="only these backends")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    installed = [b.value for b in qpik.available_backends()]
    backends = args.backend or installed
    rows = [run_size(n, backends, args.ticks) for n in args.sizes]
    text = table(rows, backends)
    print(text)
    if not args.no_write:
        header = (
            "## Scaling: tick time vs number of joints, per backend\n\n"
            f"Command: `python benchmarks/bench_scaling.py --ticks {args.ticks}` "
            f"(N = {', '.join(map(str, args.sizes))}; {args.ticks} measured ticks per "
            "backend and size, dt = 5 ms)\n\n"
            f"Machine: 2-core shared CPU ({platform.machine()}; other work ran at the same "
            f"time); {versions('mink', 'daqp', 'osqp', 'proxsuite', 'quadprog')}\n\n"
            "A chain of N hinges, one FrameTask on the tip (circle) + PostureTask + default "
            "limits (position and velocity). Each cell: median `Controller.step` time and, "
            "in brackets, its ratio to the fastest backend at that N (bold).\n\n"
        )
        write_section("scaling", header + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
