"""Soak: 10^6 humanoid ticks with contacts released and restored every second.

Run from the repository root:

    python benchmarks/bench_soak.py                  # 10^6 ticks, writes benchmarks/RESULTS.md
    python benchmarks/bench_soak.py --ticks 20000 --no-write   # a short look

The shipped ``humanoid_reach`` spec (feet as exact ``qpik.Contact``s, a CoM task, the
support polygon, hands moving, posture) at its 200 Hz, in kinematic mode, ticked through
``Experiment.tick`` (targets, controller, plant, balance probe: the loop every run uses).
The controller runs the one-call native path; every second (200 ticks) the left foot's
contact is released for half a second, then restored where the foot is (the controller
rebuilds its assembly at each switch, 2 switches per second).

Inside the timer: one ``Experiment.tick()`` (``time.perf_counter_ns`` around it). What is
reported: the resident set size (``/proc/self/statm``) at the start, after the first
window, at the end and at most, then after glibc's ``malloc_trim(0)`` (heap pages glibc
keeps after ``free`` are given back: what is left is memory in use, Python's and the
native code's); the live Python objects (``gc.get_objects()``) at the start, after the
first window and at the end; ``tracemalloc``'s traced memory over the last ``--traced``
ticks; the tick
time's median, p99 and p99.9 of the first and the last 10^5 ticks (the ratio shows whether
a tick's cost grows over the run); the statuses; the largest command. A benchmark, not a
test: nothing is asserted here (tests/test_soak.py holds the memory contract).
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import gc
import os
import sys
import time
import tracemalloc
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from _results import versions, write_section  # noqa: E402

import qpik  # noqa: E402
from qpik.experiment.experiment import Experiment  # noqa: E402

RATE = 200
"""Ticks per second of ``humanoid_reach``: the contact switches every RATE ticks."""


def _rss() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _trimmed_rss() -> int | None:
    """The resident set after glibc's ``malloc_trim(0)`` (freed heap pages given back to
    the system), or None without glibc: what is left is memory still in use."""
    name = ctypes.util.find_library("c")
    try:
        trim = ctypes.CDLL(name).malloc_trim if name else None
    except (OSError, AttributeError):
        trim = None
    if trim is None:
        return None
    trim(0)
    return _rss()


def _stats(ns: np.ndarray) -> tuple[float, float, float]:
    us = ns * 1e-3
    return (
        float(np.median(us)),
        float(np.percentile(us, 99)),
        float(np.percentile(us, 99.9)),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=1_000_000)
    parser.add_argument("--window", type=int, default=100_000, help="first/last ticks compared")
    parser.add_argument("--traced", type=int, default=20_000, help="ticks under tracemalloc")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    n, window = args.ticks, min(args.window, args.ticks // 2)
    exp = Experiment(qpik.load_spec("humanoid_reach"))
    assert exp.controller.one_call, "the soak is of the one-call path"
    contacts = [t for t in exp.tasks if isinstance(t, qpik.Contact)]
    left = contacts[0]
    # Written through now: an untouched array's pages would join the resident set one by
    # one as the ticks fill it in (8 MB for 10^6 ticks, the run's own growth otherwise).
    times = np.ones(n, dtype=np.int64)
    statuses: Counter[str] = Counter()
    vmax = 0.0
    switches = 0
    for _ in range(200):  # warm up (first-use costs outside the sample)
        exp.tick()
    gc.collect()
    rss0 = rss_max = _rss()
    objects0 = len(gc.get_objects())
    rss_first = objects_first = 0
    trimmed_first: int | None = None
    started = time.perf_counter()
    for k in range(n):
        phase = k % RATE
        if phase == 0 and k:
            left.active = False
            switches += 1
        elif phase == RATE // 2 and not left.active:
            left.active = True  # re-anchored where the foot is
            switches += 1
        t0 = time.perf_counter_ns()
        rec = exp.tick()
        times[k] = time.perf_counter_ns() - t0
        statuses[rec.result.status.name] += 1
        vmax = max(vmax, float(np.abs(rec.result.velocity).max()))
        if k % 50_000 == 0:
            rss_max = max(rss_max, _rss())
        if k == window - 1:  # the end of the first window
            rss_first, objects_first = _rss(), len(gc.get_objects())
            trimmed_first = _trimmed_rss()
    wall = time.perf_counter() - started
    rss1 = _rss()
    rss_max = max(rss_max, rss1)
    gc.collect()
    objects1 = len(gc.get_objects())
    trimmed = _trimmed_rss()
    tracemalloc.start()
    for k in range(args.traced):
        if k % RATE == 0:
            left.active = not left.active
        exp.tick()
        if k == args.traced // 10:
            gc.collect()  # cyclic garbage (an assembly rebuilt at a switch) is not retained
            traced0 = tracemalloc.get_traced_memory()[0]
    gc.collect()
    traced1 = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    first, last = _stats(times[:window]), _stats(times[-window:])
    lines = [
        f"{n:,} ticks of humanoid_reach at {RATE} Hz ({n / RATE:,.0f} s simulated) in "
        f"{wall:,.0f} s wall; {switches:,} contact switches (left foot released for 0.5 s "
        "every second); one `Experiment.tick()` inside the timer.",
        "",
        "| | median [µs] | p99 [µs] | p99.9 [µs] |",
        "|---|---:|---:|---:|",
        f"| first {window:,} ticks | {first[0]:.1f} | {first[1]:.1f} | {first[2]:.1f} |",
        f"| last {window:,} ticks | {last[0]:.1f} | {last[1]:.1f} | {last[2]:.1f} |",
        f"| last / first | {last[0] / first[0]:.2f} | {last[1] / first[1]:.2f} | "
        f"{last[2] / first[2]:.2f} |",
        "",
        f"Resident set: {rss0 / 2**20:.1f} MiB at the start, {rss1 / 2**20:.1f} MiB at the end, "
        f"{rss_max / 2**20:.1f} MiB at most (growth {(rss1 - rss0) / 2**10:+.0f} kiB; "
        f"{(rss1 - rss_first) / 2**10:+.0f} kiB from the end of the first {window:,} ticks "
        f"to the end)"
        + (
            ""
            if trimmed is None
            else f", {trimmed / 2**20:.1f} MiB after `malloc_trim(0)` at the end "
            f"({(trimmed - rss0) / 2**10:+.0f} kiB from the start)"
        )
        + (
            ""
            if trimmed is None or trimmed_first is None
            else f"; after `malloc_trim(0)` {trimmed_first / 2**20:.1f} MiB at the end of the "
            f"first {window:,} ticks and {trimmed / 2**20:.1f} MiB at the end "
            f"({(trimmed - trimmed_first) / 2**10:+.0f} kiB)"
        )
        + f". Live Python objects (`gc.get_objects()`): {objects0:,} at the start, "
        f"{objects_first:,} after the first {window:,} ticks, {objects1:,} at the end. "
        f"Traced Python/numpy memory over the last {args.traced - args.traced // 10:,} traced "
        f"ticks: {(traced1 - traced0) / 2**10:+.1f} kiB. Statuses: "
        + ", ".join(f"{k} {v:,}" for k, v in sorted(statuses.items()))
        + f"; largest command {vmax:.3g} rad/s.",
    ]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        header = (
            "## Soak: 10^6 humanoid ticks, contacts switching\n\n"
            f"`python benchmarks/bench_soak.py` ({versions()}; {os.cpu_count()} cores).\n\n"
        )
        write_section("soak", header + text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
