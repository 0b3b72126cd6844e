"""F42 soak: a long nominal closed loop keeps memory, tick time and the log flat.

The default run ticks 10^5 times (about 10 s on one core) on the planar 2-link arm. The
10^6-tick soak (planar arm and Panda) is marked ``soak`` and excluded by default
(``addopts`` in pyproject.toml); run it with::

    PYTHONPATH=src python -m pytest tests/test_soak.py -m soak -s

Memory: the resident set over the timed run, then ``tracemalloc`` (every Python and numpy
allocation) over 10^4 further ticks. Tick time is the controller's own
``StepResult.tick_time`` (the harness is not timed); the p99 of the second half of the run
is compared with the first half's. The log must stay silent after the first tick.
"""

from __future__ import annotations

import gc
import logging
import math
import os
import time
import tracemalloc
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import pytest

import qpik

WARMUP = 2_000
TRACED = 10_000
"""Ticks run under ``tracemalloc`` after the timed run (tracing slows a tick ~7x, so the
timing is measured untraced)."""
TRACED_BOUND = 16 * 1024
"""Largest growth of traced memory over the traced ticks [bytes] (a leak of one Python
float per tick would be 240 kB)."""
RSS_BOUND = 2 * 1024 * 1024
"""Largest growth of the resident set over the timed run [bytes]."""
BLOCKS = 20
P99_RATIO = 1.5
P99_SLACK = 25e-6
"""The run is cut into ``BLOCKS`` blocks; the median of the second half's block p99 tick
times may exceed the first half's by this factor plus this [s]. A per-tick cost that
grows fails it; a burst of load from other processes (a few blocks) does not."""


class _Count(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


def _rss() -> int:
    """Resident set size [bytes], from /proc (Linux). Without it the soak cannot measure
    memory: it says so (a skip with the reason) rather than reading 0 and passing."""
    try:
        with open("/proc/self/statm") as f:
            rss = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError) as err:
        pytest.skip(f"no resident-set size on this system ({err}): the soak needs /proc")
    assert rss > 0, "resident set size read as 0"
    return rss


@dataclass
class SoakReport:
    n: int
    wall: float
    rss_growth: int
    traced: int
    traced_growth: int
    p50: float
    p99_halves: tuple[float, float]
    p99_blocks: list[float]
    statuses: Counter[str]
    log_records: list[str] = field(default_factory=list)
    max_velocity: float = 0.0
    in_limits: bool = True

    @property
    def p99_ok(self) -> bool:
        first, second = self.p99_halves
        return second <= P99_RATIO * first + P99_SLACK

    @property
    def memory_ok(self) -> bool:
        return (
            self.traced_growth <= TRACED_BOUND * max(1, self.traced // TRACED)
            and self.rss_growth <= RSS_BOUND
        )

    @property
    def ok(self) -> bool:
        return (
            self.memory_ok
            and self.p99_ok
            and self.log_records == []
            and set(self.statuses) == {"OK"}
            and self.in_limits
        )

    def summary(self) -> str:
        a, b = self.p99_halves
        return (
            f"{self.n} ticks in {self.wall:.1f} s; RSS growth {self.rss_growth / 1024:.0f} kB; "
            f"traced growth over {self.traced} more ticks {self.traced_growth} B; tick p50 "
            f"{self.p50 * 1e6:.1f} us, median block p99 {a * 1e6:.1f} us (first half) / "
            f"{b * 1e6:.1f} us (second half), worst block p99 "
            f"{max(self.p99_blocks) * 1e6:.1f} us; statuses {dict(self.statuses)}; "
            "log records after warm-up "
            f"{self.log_records}; max |v| {self.max_velocity:.3f} rad/s"
        )


def soak(n: int, *, robot: str = "planar_2link", traced: int = TRACED) -> SoakReport:
    """Run ``n`` timed nominal ticks, then ``traced`` traced ones, of a shipped arm
    tracking a moving target (0.1 m circle at 0.5 Hz, 200 Hz control)."""
    rob = qpik.load_robot(robot)
    model = rob.model
    site = rob.end_effectors[0]
    planar = robot.startswith("planar")
    ft = qpik.FrameTask(site, "site", 1.0, 0.0 if planar else 1.0, lm_damping=1.0)
    pt = qpik.PostureTask(model, cost=1e-2)
    q0 = rob.keyframe(rob.default_keyframe or "home")
    ctrl = qpik.Controller(rob, tasks=[ft, pt], q0=q0)
    ft.set_target_from_configuration(ctrl.configuration)
    pt.set_target_from_configuration(ctrl.configuration)
    center = ft.transform_target_to_world.translation()
    dt = 0.005
    vmax = np.array([rob.velocity_limits[model.joint(j).name] for j in range(model.njnt)])
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    w = 2 * math.pi * 0.5
    offset = np.zeros(3)
    tick = np.zeros(n)
    statuses: Counter[str] = Counter()
    handler = _Count()
    log = logging.getLogger("qpik")
    log.addHandler(handler)
    old_level = log.level
    log.setLevel(logging.DEBUG)
    state = {"max_v": 0.0, "in_limits": True}

    def one(k: int) -> float:
        a = w * k * dt
        offset[0] = 0.1 * (math.cos(a) - 1.0)
        offset[1] = 0.1 * math.sin(a)
        ft.set_target(position=center + offset)
        res = ctrl.step(dt=dt)
        statuses[res.status.name] += 1
        if (k & 255) == 0:
            # Spot checks, sparse enough to leave the timing alone.
            q, v = res.q, res.velocity
            state["max_v"] = max(state["max_v"], float(np.abs(v).max()))
            ok = bool(np.all((q >= lo - 1e-9) & (q <= hi + 1e-9)) and np.all(np.abs(v) <= vmax))
            state["in_limits"] = state["in_limits"] and ok
        return res.tick_time

    try:
        for k in range(WARMUP):
            one(k)
        handler.records.clear()  # the first (OK, debug) record is the only expected one
        gc.collect()
        rss0 = _rss()
        t0 = time.perf_counter()
        for k in range(n):
            tick[k] = one(WARMUP + k)
        wall = time.perf_counter() - t0
        gc.collect()
        rss_growth = _rss() - rss0
        tracemalloc.start()
        try:
            for k in range(100):  # let first-call caches settle under tracing
                one(WARMUP + n + k)
            gc.collect()
            mem0 = tracemalloc.get_traced_memory()[0]
            for k in range(traced):
                one(WARMUP + n + 100 + k)
            gc.collect()
            traced_growth = tracemalloc.get_traced_memory()[0] - mem0
        finally:
            tracemalloc.stop()
    finally:
        log.removeHandler(handler)
        log.setLevel(old_level)
    blocks = [float(np.percentile(b, 99)) for b in np.array_split(tick, BLOCKS)]
    half = BLOCKS // 2
    return SoakReport(
        n=n,
        wall=wall,
        rss_growth=rss_growth,
        traced=traced,
        traced_growth=traced_growth,
        p50=float(np.median(tick)),
        p99_halves=(float(np.median(blocks[:half])), float(np.median(blocks[half:]))),
        p99_blocks=blocks,
        statuses=statuses,
        log_records=[r.getMessage() for r in handler.records],
        max_velocity=state["max_v"],
        in_limits=state["in_limits"],
    )


@pytest.mark.slow
def test_soak_1e5(record_property: pytest.RecordProperty) -> None:
    report = soak(100_000)
    print(report.summary())
    record_property("soak", report.summary())
    assert report.memory_ok, report.summary()
    assert report.p99_ok, report.summary()
    assert report.log_records == [], report.summary()
    assert set(report.statuses) == {"OK"}, report.summary()
    assert report.in_limits, report.summary()


@pytest.mark.soak
@pytest.mark.parametrize("robot", ["planar_2link", "panda"])
def test_soak_1e6(robot: str) -> None:
    report = soak(1_000_000, robot=robot)
    print(report.summary())
    assert report.ok, report.summary()
