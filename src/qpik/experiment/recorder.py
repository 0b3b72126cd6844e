"""The recorder that turns an experiment's ticks into a run's
:class:`~qpik.experiment.report.TimeSeries`.
"""

from __future__ import annotations

import numpy as np

from .._status import Status
from .experiment import Experiment, TickRecord
from .report import (
    TimeSeries,
)
from .sim.probe import BalanceSample

_STATUS_CODE = {s: i for i, s in enumerate(Status)}


class Recorder:
    """Per-tick arrays, allocated in chunks: memory follows the ticks actually run, not the
    requested duration (a run asked for a day of ticks and interrupted after a second holds
    a second of samples). Growth doubles the capacity, so it is amortized O(1) per tick
    and happens at most about 12 times in a 10^7-tick run."""

    CHUNK = 4096
    """Ticks allocated up front (at most)."""

    _FIELDS = (
        "t",
        "q",
        "velocity",
        "qvel",
        "errors",
        "status",
        "solve_time",
        "tick_time",
        "sigma_min",
        "iterations",
        "level_residuals",
    )

    def __init__(self, exp: Experiment, n: int) -> None:
        m = exp.model
        self.n = 0
        self.limit = n
        c = min(n, self.CHUNK)
        self.t = np.zeros(c)
        self.q = np.zeros((c, m.nq))
        self.velocity = np.zeros((c, m.nv))
        self.qvel = np.zeros((c, m.nv))
        self.errors = np.zeros((c, len(exp.channels)))
        self.status = np.zeros(c, dtype=np.int8)
        self.solve_time = np.zeros(c)
        self.tick_time = np.zeros(c)
        self.sigma_min = np.full(c, np.nan)
        self.iterations = np.zeros(c, dtype=np.int32)
        self.level_residuals = np.full((c, exp.n_levels), np.nan)
        self.balance: list[BalanceSample] = []

    @property
    def capacity(self) -> int:
        """Ticks the arrays hold now."""
        return len(self.t)

    def _grow(self) -> None:
        new = min(max(2 * self.capacity, 1), max(self.limit, self.n + 1))
        for name in self._FIELDS:
            old = getattr(self, name)
            fill = np.nan if name in ("sigma_min", "level_residuals") else 0
            grown = np.full((new, *old.shape[1:]), fill, dtype=old.dtype)
            grown[: self.n] = old[: self.n]
            setattr(self, name, grown)

    def add(self, rec: TickRecord) -> None:
        if self.n == self.capacity:
            self._grow()
        i = self.n
        r = rec.result
        self.t[i] = rec.t
        self.q[i] = rec.q
        self.velocity[i] = r.velocity
        self.qvel[i] = r.velocity if rec.qvel is None else rec.qvel
        self.errors[i] = rec.errors
        self.status[i] = _STATUS_CODE[r.status]
        self.solve_time[i] = r.solve_time
        self.tick_time[i] = r.tick_time
        sigma = getattr(r, "sigma_min", None)
        self.sigma_min[i] = np.nan if sigma is None else sigma
        self.iterations[i] = getattr(r, "iterations", 0) or 0
        if self.level_residuals.shape[1] > 1:  # held ticks of several levels: NaN
            levels = r.level_residuals
            if len(levels) == self.level_residuals.shape[1]:
                self.level_residuals[i] = levels
        if rec.balance is not None:
            self.balance.append(rec.balance)
        self.n += 1

    def series(self, exp: Experiment) -> TimeSeries:
        n = self.n
        return TimeSeries(
            t=self.t[:n],
            q=self.q[:n],
            velocity=self.velocity[:n],
            qvel=self.qvel[:n],
            errors=self.errors[:n],
            error_names=tuple(exp.channels),
            status=self.status[:n],
            solve_time=self.solve_time[:n],
            tick_time=self.tick_time[:n],
            sigma_min=self.sigma_min[:n],
            iterations=self.iterations[:n],
            joints=exp.joints,
            level_residuals=self.level_residuals[:n] if exp.n_levels > 1 else None,
            channel_levels=exp.channel_levels if exp.n_levels > 1 else (),
            balance=None if exp.probe is None else exp.probe.series(self.balance[:n]),
        )
