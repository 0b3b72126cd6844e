"""The one comparison harness every peer comparison in ``benchmarks/`` uses.

What is inside the timer, exactly: for one sample of one side, the harness reads
``time.perf_counter_ns()``, calls that side's stage callables in their declared order on
the sample's prepared input (``for fn in side.calls: fn(x)``), and reads
``time.perf_counter_ns()`` again. Nothing else: the input is prepared before the first
read by the side's ``prepare`` (precomputed values, in the library's own types: numpy
4x4 for placo, ``pin.SE3`` for pink, ``mink.SE3`` for mink and qpik), and the result is
checked after the second read by its ``after`` (success, tracking error, limits). Every
side of a comparison goes through this same code, so the clock and the loop around the
calls are the same for all of them. Measured on the development machine: an empty
sample (one no-op call) reads about 0.1 µs, and each further call group adds about
0.03 µs (placo's and mink's ticks are two groups, qpik's one: at most 0.5% of placo's
5 µs Panda tick, against placo).

Same stages: each side declares the stages its calls cover, as ``(stage names, callable)``
pairs (one library call may cover several stages: qpik's ``Controller.step`` is solve +
integrate + kinematics, placo's ``solve(True)`` is solve + integrate). A
:class:`Comparison` refuses sides whose stage names differ, and records, per side, the
stage names its timed calls actually ran (``Comparison.ran``), which
``tests/test_benchmarks.py`` checks.

Blocks: ``repeats`` passes over the samples; each pass is cut into blocks of ``block``
consecutive samples, and in each block every side runs the whole block, one side at a
time, in an order rotated from block to block (side ``b mod n`` first). Before the first
pass, every side runs ``warmup`` untimed samples (their own inputs, outside the measured
ones). Figures (:class:`Pair`): each side's median over all its samples; per block, the
ratio of the two sides' block medians (paired: the same samples at nearly the same time),
whose median is reported; the ratio of the overall medians; and the spread across
repeats (min-max over passes of the ratio of that pass's medians).

Seeds: :func:`seed_all` seeds numpy's legacy global generator, Python's ``random``, the C
library's ``rand`` (``srand``) and returns a ``numpy.random.Generator`` for the
benchmark's own draws. The Robotics Toolbox's C++ ``ik_LM`` has no seed argument: its
random initial guesses and restarts come from Eigen's ``VectorX::Random``, i.e. the C
library's ``std::rand``, which only ``srand`` seeds (``benchmarks/bench_ik.py`` calls
:func:`seed_c_rand` before each solve, outside the timer, so that each pose's restarts
are the same in every repeat).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import random
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

Call = tuple[tuple[str, ...], Callable[[Any], Any]]


_LIBC: Any = None


def seed_c_rand(seed: int) -> None:
    """``srand(seed)``: the C library's generator (``std::rand``, Eigen's ``Random``)."""
    global _LIBC
    if _LIBC is None:
        _LIBC = ctypes.CDLL(ctypes.util.find_library("c"))
    _LIBC.srand(ctypes.c_uint(seed % 2**32))


def seed_all(seed: int) -> np.random.Generator:
    """Seed every generator a benchmark's libraries draw from; a Generator for its own."""
    random.seed(seed)
    np.random.seed(seed)  # legacy global: anything using np.random.*
    seed_c_rand(seed)  # std::rand: the Robotics Toolbox's C++ restarts
    return np.random.default_rng(seed)


@dataclass
class Side:
    """One library in a comparison.

    Attributes:
        name: Label in the tables.
        calls: ``(stage names, callable)`` in order; each callable takes the prepared input.
        prepare: Untimed, before the timer: sample index -> the input of the calls.
        after: Untimed, after the timer: ``(sample index, input, value of the last call)``.
    """

    name: str
    calls: Sequence[Call]
    prepare: Callable[[int], Any] = lambda i: i
    after: Callable[[int, Any, Any], None] = lambda i, x, out: None

    @property
    def stages(self) -> tuple[str, ...]:
        return tuple(s for names, _ in self.calls for s in names)


@dataclass
class Pair:
    """Paired figures of side ``a`` against side ``b`` (ratios are a / b)."""

    a: str
    b: str
    median_of_block_ratios: float
    ratio_of_medians: float
    block_ratio_range: tuple[float, float]
    repeat_ratio_range: tuple[float, float]


@dataclass
class Comparison:
    """Sides that run the same stages, timed by one clock (see the module docstring)."""

    sides: Sequence[Side]
    times: dict[str, list[int]] = field(default_factory=dict)  # [ns], per side
    block_medians: dict[str, list[float]] = field(default_factory=dict)
    repeat_medians: dict[str, list[float]] = field(default_factory=dict)
    ran: dict[str, list[str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = [s.name for s in self.sides]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate side names: {names}")
        stages = {s.name: s.stages for s in self.sides}
        if len(set(stages.values())) != 1:
            raise ValueError(f"the sides time different stages: {stages}")
        for s in self.sides:
            self.times[s.name] = []
            self.block_medians[s.name] = []
            self.repeat_medians[s.name] = []
            self.ran[s.name] = []

    @property
    def stages(self) -> tuple[str, ...]:
        return self.sides[0].stages

    def _sample(self, side: Side, fns: list[Callable[[Any], Any]], i: int) -> int:
        x = side.prepare(i)
        clock = time.perf_counter_ns
        out = None
        t0 = clock()
        for fn in fns:
            out = fn(x)
        t1 = clock()
        side.after(i, x, out)
        return t1 - t0

    def _trace(self, side: Side, i: int) -> None:
        """One untimed sample that records the stage names the calls ran."""
        x = side.prepare(i)
        out = None
        for names, fn in side.calls:
            out = fn(x)
            self.ran[side.name].extend(names)
        side.after(i, x, out)

    def run(
        self,
        samples: Sequence[int],
        *,
        block: int,
        repeats: int = 1,
        warmup: Sequence[int] = (),
    ) -> Comparison:
        """Time every side on ``samples`` (indices passed to ``prepare``); see the module
        docstring for the blocks, their order and the warm-up (here: ``warmup`` indices,
        the first of which also records ``ran``)."""
        if block < 1 or repeats < 1 or not samples:
            raise ValueError("block and repeats must be >= 1 and samples not empty")
        fns = {s.name: [fn for _, fn in s.calls] for s in self.sides}
        for s in self.sides:
            ws = list(warmup)
            if ws:
                self._trace(s, ws[0])
            for i in ws[1:]:
                self._sample(s, fns[s.name], i)
        n = len(self.sides)
        b = 0
        for _ in range(repeats):
            rep: dict[str, list[int]] = {s.name: [] for s in self.sides}
            for start in range(0, len(samples), block):
                chunk = samples[start : start + block]
                order = [self.sides[(b + k) % n] for k in range(n)]
                for s in order:
                    ts = [self._sample(s, fns[s.name], i) for i in chunk]
                    rep[s.name] += ts
                    self.block_medians[s.name].append(statistics.median(ts))
                b += 1
            for name, ts in rep.items():
                self.times[name] += ts
                self.repeat_medians[name].append(statistics.median(ts))
        if not warmup:
            for s in self.sides:  # ran is recorded even without a warm-up
                self.ran[s.name] = list(s.stages)
        return self

    def median(self, name: str) -> float:
        """Median time of side ``name`` over all its samples [s]."""
        return statistics.median(self.times[name]) * 1e-9

    def percentile(self, name: str, p: float) -> float:
        return float(np.percentile(self.times[name], p)) * 1e-9

    def pair(self, a: str, b: str) -> Pair:
        block = [x / y for x, y in zip(self.block_medians[a], self.block_medians[b], strict=True)]
        rep = [x / y for x, y in zip(self.repeat_medians[a], self.repeat_medians[b], strict=True)]
        return Pair(
            a=a,
            b=b,
            median_of_block_ratios=statistics.median(block),
            ratio_of_medians=self.median(a) / self.median(b),
            block_ratio_range=(min(block), max(block)),
            repeat_ratio_range=(min(rep), max(rep)),
        )


def fmt_pair(p: Pair) -> str:
    """``**r** (blocks lo-hi; repeats lo-hi)`` for a table cell."""
    lo, hi = p.block_ratio_range
    rlo, rhi = p.repeat_ratio_range
    return (
        f"**{p.median_of_block_ratios:.3f}** (ratio of medians {p.ratio_of_medians:.3f}; "
        f"blocks {lo:.2f}-{hi:.2f}; repeats {rlo:.3f}-{rhi:.3f})"
    )
