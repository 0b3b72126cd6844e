"""Batch throughput: qpik.BatchController and qpik.solve_poses on the native pool, 1 worker
against every core, against a Python loop of separate controllers / solves.

Run from the repository root:

    python benchmarks/bench_batch.py            # full run, writes benchmarks/RESULTS.md
    python benchmarks/bench_batch.py --quick    # short run, prints only
    python benchmarks/bench_batch.py --poses-only              # the pose solves, prints
    python benchmarks/bench_batch.py --sizes 1 3 --poses 20 --rounds 1   # smoke run

Controllers: the shipped Panda and humanoid of tests/batch_scenarios.py (the tasks and
limits of bench_tick's scenarios; member i tracks its own phase of the moving targets),
N = 1, 16, 256, 1024. Three ways of ticking N robots run side by side in one process,
each on its own state along the same trajectory: ``batch.step(dt)`` with ``workers=1``,
the same batch with ``workers`` = every core (the two alternate in one BatchController:
same state, same answers), and a Python loop of N separate ``Controller.step`` calls.
**Inside the timer**: one ``batch.step(dt)`` call, or the whole loop of N
``Controller.step`` calls; the targets are set before it (``BatchController.set_targets``
for the batch, ``FrameTask.set_target`` per controller for the loop; their cost is
reported apart, as the "targets" column: ``set_targets`` alone, on targets computed
before it). A round times the three once each, in rotating
order; the figures are medians over rounds, the speedup the median of per-round ratios
(paired). ``cpu/wall`` is the process's CPU time over wall time while the batch with all
workers ran (about the number of cores when they are free; less when other processes
share them: then the speedup measures the scheduler, not the pool). Two figures that do
not depend on how much of the machine the process got: ``cpu W / cpu 1``, the CPU time
per controller with all workers over that with one (the work the pool adds: 1.00 is
none), and the ``GIL share``, the fraction of a one-worker ``batch.step`` spent reading
the members' inputs (``TickBatch.times``: the part that holds the GIL, always on the
caller's thread). The caller reads while the pool's threads run the ticks of the members
already read, so the reads bound the speedup only past 1/W of the work: ``bound`` =
min(W, 1 / share), the speedup W free cores could give at most.

Poses: 10^4 reachable Panda end-effector poses (forward kinematics of random
configurations; full pose targets), ``qpik.solve_poses(model, frame, targets,
workers=...)`` with 1 worker and every core, against a Python loop of ``solve_pose``
calls (each seeded with its SeedSequence child, so all three give the same results).
**Inside the timer**: the one ``solve_poses`` call (targets' checks, the native solves,
the results built), or the whole loop. The serial share is the part of a one-worker
call outside the native solves (1 - the sum of the results' own times over the call's):
it does not overlap the solves, so its bound is Amdahl's, 1 / (share + (1 - share) / W).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import mink
import mujoco
import numpy as np

import qpik

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))
from _results import versions, write_section  # noqa: E402

import batch_scenarios as bs  # noqa: E402

DT = 0.01


def _cores() -> int:
    from qpik._native import hardware_threads

    return int(hardware_threads())


def _controllers(m: bs.Members, n: int, rounds: int, workers: int) -> dict[str, float]:
    batch = qpik.BatchController(m.robot, n, tasks=m.tasks, limits=m.limits, q0=m.q0)
    loop = [m.controller(i) for i in range(n)]
    t = 0.0
    m.move_batch(batch, t)
    m.move(loop, t)
    batch.step(DT)  # the first statuses (logged through Python)
    for c in loop:
        c.step(dt=DT)
    times: dict[str, list[float]] = {
        k: [] for k in ("w1", "wall", "loop", "targets", "cpu", "cpu1", "cpu2", "reads")
    }

    def one_batch(w: int) -> None:
        nonlocal t
        t += DT
        targets = m.targets(n, t)
        a = time.perf_counter()
        for k, task in enumerate(m.moving):
            batch.set_targets(task, targets[k])
        b = time.perf_counter()
        batch.workers = w
        c0, w0 = time.process_time(), time.perf_counter()
        batch.step(DT)
        wall = time.perf_counter() - w0
        cpu = time.process_time() - c0
        times["w1" if w == 1 else "wall"].append(wall / n)
        times["cpu1" if w == 1 else "cpu2"].append(cpu / n)
        if w == 1:
            times["reads"].append(batch._batch.times[2] / wall)  # the share holding the GIL
        else:
            times["cpu"].append(cpu / wall)
        times["targets"].append((b - a) / n)

    def one_loop() -> None:
        m.move(loop, t)
        w0 = time.perf_counter()
        for c in loop:
            c.step(dt=DT)
        times["loop"].append((time.perf_counter() - w0) / n)

    runs: list[Callable[[], None]] = [lambda: one_batch(1), lambda: one_batch(workers), one_loop]
    for r in range(rounds):
        for k in range(3):
            runs[(r + k) % 3]()
    serial = statistics.median(times["reads"])
    return {
        **{k: statistics.median(v) for k, v in times.items()},
        "speedup": _paired(times["w1"], times["wall"]),
        "vs_loop": _paired(times["loop"], times["w1"]),
        "overhead": _paired(times["cpu2"], times["cpu1"]),
        "serial": serial,
        "bound": min(float(workers), 1.0 / serial),
    }


def _pose_targets(n: int) -> tuple[mujoco.MjModel, str, list[mink.SE3]]:
    robot = qpik.load_robot("panda")
    model, site = robot.model, robot.end_effectors[0]
    rng = np.random.default_rng(0)
    d = mujoco.MjData(model)
    sid = model.site(site).id
    out = []
    for _ in range(n):
        d.qpos[:] = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        mujoco.mj_kinematics(model, d)
        R = mink.SO3.from_matrix(d.site_xmat[sid].reshape(3, 3))
        out.append(mink.SE3.from_rotation_and_translation(R, d.site_xpos[sid].copy()))
    return model, site, out


def _poses(n: int, rounds: int, workers: int) -> dict[str, float]:
    model, site, targets = _pose_targets(n)
    streams = np.random.SeedSequence(0).spawn(n)
    qpik.solve_poses(model, site, targets[:64], workers=workers, progress=False)  # warm
    times: dict[str, list[float]] = {k: [] for k in ("w1", "wall", "loop", "cpu", "serial")}
    check: dict[str, list[qpik.PoseResult]] = {}

    def pool(w: int) -> None:
        c0, w0 = time.process_time(), time.perf_counter()
        res = qpik.solve_poses(model, site, targets, seed=0, workers=w, progress=False)
        wall = time.perf_counter() - w0
        times["w1" if w == 1 else "wall"].append(wall / n)
        if w != 1:
            times["cpu"].append((time.process_time() - c0) / wall)
        else:  # outside the native solves (each result's own time): the serial part
            times["serial"].append(1.0 - sum(r.time for r in res) / wall)
        check[str(w)] = res

    def loop() -> None:
        w0 = time.perf_counter()
        res = [
            qpik.solve_pose(model, {site: x}, seed=np.random.default_rng(streams[i]))
            for i, x in enumerate(targets)
        ]
        times["loop"].append((time.perf_counter() - w0) / n)
        check["loop"] = res

    runs: list[Callable[[], None]] = [lambda: pool(1), lambda: pool(workers), loop]
    for r in range(rounds):
        for k in range(3):
            runs[(r + k) % 3]()
    same = all(
        np.array_equal(a.q, b.q) and np.array_equal(a.q, c.q)
        for a, b, c in zip(check["1"], check[str(workers)], check["loop"], strict=True)
    )
    assert same, "solve_poses' answers differ between worker counts or from the loop"
    ok = sum(r.success for r in check["1"]) / n
    serial = statistics.median(times["serial"])
    return {
        **{k: statistics.median(v) for k, v in times.items()},
        "speedup": _paired(times["w1"], times["wall"]),
        "vs_loop": _paired(times["loop"], times["w1"]),
        "success": ok,
        "bound": 1.0 / (serial + (1.0 - serial) / workers),
    }


def _paired(a: list[float], b: list[float]) -> float:
    """The median of the per-round ratios a / b."""
    return statistics.median(x / y for x, y in zip(a, b, strict=True))


def _us(x: float) -> str:
    return f"{x * 1e6:.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short run, print only")
    ap.add_argument("--no-write", action="store_true", help="do not write RESULTS.md")
    ap.add_argument("--poses-only", action="store_true", help="only the pose solves (prints)")
    ap.add_argument("--sizes", type=int, nargs="+", help="batch sizes (default 1 16 256 1024)")
    ap.add_argument("--poses", type=int, help="pose solves (default 10000)")
    ap.add_argument("--rounds", type=int, help="rounds per size (default by size)")
    args = ap.parse_args(argv)
    workers = _cores()
    load_start = os.getloadavg()[0]
    sizes = args.sizes or ((1, 16, 256) if args.quick else (1, 16, 256, 1024))
    n_poses = args.poses or (1000 if args.quick else 10_000)
    rows = []
    head = (
        "| robot | N | 1 worker [µs/ctrl] | "
        f"{workers} workers [µs/ctrl] | speedup | cpu/wall | cpu {workers} / cpu 1 | "
        "GIL share | bound | loop of Controller.step [µs/ctrl] | loop / 1 worker | "
        "set_targets [µs/ctrl] |"
    )
    rows.append(head)
    rows.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for make in () if args.poses_only else (bs.panda, bs.humanoid):
        m = make()
        for n in sizes:
            rounds = args.rounds or (5 if args.quick else max(5, min(60, 4096 // n)))
            f = _controllers(m, n, rounds, workers)
            row = (
                f"| {m.name} | {n} | {_us(f['w1'])} | {_us(f['wall'])} | "
                f"{f['speedup']:.2f}x | {f['cpu']:.2f} | {f['overhead']:.2f} | "
                f"{f['serial']:.3f} | {f['bound']:.2f}x | {_us(f['loop'])} | "
                f"{f['vs_loop']:.2f}x | {_us(f['targets'])} |"
            )
            print(row, flush=True)
            rows.append(row)
    p = _poses(n_poses, args.rounds or 3, workers)
    pose_rows = [
        f"| poses | 1 worker [µs/pose] | {workers} workers [µs/pose] | speedup | cpu/wall | "
        "serial share | Amdahl bound | loop of solve_pose [µs/pose] | loop / 1 worker | "
        "success |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        f"| {n_poses} | {_us(p['w1'])} | {_us(p['wall'])} | {p['speedup']:.2f}x | "
        f"{p['cpu']:.2f} | {p['serial']:.3f} | {p['bound']:.2f}x | {_us(p['loop'])} | "
        f"{p['vs_loop']:.2f}x | {p['success']:.3f} |",
    ]
    print("\n".join(pose_rows))
    load = f"load average {load_start:.1f} at the start, {os.getloadavg()[0]:.1f} at the end"
    print(load)
    if args.quick or args.no_write or args.poses_only or args.sizes or args.poses:
        return 0
    text = "\n".join(
        [
            "## Batches on the native pool (`benchmarks/bench_batch.py`, issue 32)",
            "",
            f"{versions()}; {workers} hardware threads, {load}. Per controller tick or per pose; "
            "what is inside the timer: see the script's docstring. Medians over rounds; "
            "speedup and loop / 1 worker: medians of per-round ratios (paired).",
            "",
            *rows,
            "",
            *pose_rows,
        ]
    )
    write_section("bench_batch", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
