"""Shared test fixtures: the ``FaultyBackend`` test double and small models.

``FaultyBackend`` wraps a real backend and, on chosen calls, misbehaves the way real
backends do (raise, return NaN or garbage, report failure with an iterate, return a
wrongly sized solution, take too long, or be interrupted). It is registered in qpik's
backend registry under ``"faulty"`` by the :func:`faulty` fixture only, and removed after
the test.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import pytest
from hypothesis import settings

import qpik
from paths import REPO
from qpik.ik.backends.base import Backend, BackendOutcome, BackendResult, QPData
from qpik.ik.backends.registry import backend_names

# The property tests of the default run draw the same examples on every machine, so a
# red CI names a change, not a lucky draw; `QPIK_HYPOTHESIS=explore pytest ...` draws new
# ones (the spec fuzzer's fuzz level always does). Seeds found so become fixed cases.
settings.register_profile("default-run", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(
    "explore" if os.environ.get("QPIK_HYPOTHESIS") == "explore" else "default-run"
)

BACKENDS = [b.value for b in qpik.available_backends()]
"""The installed built-in backends (every backend-dependent case runs on each)."""

MODES = (
    "ok",  # pass the inner backend's answer through
    "raise",  # raise ``exc`` (a foreign exception type) inside the backend
    "interrupt",  # raise KeyboardInterrupt inside the backend
    "nan",  # report success with an all-NaN solution
    "inf",  # report success with an infinite entry
    "garbage",  # report success with a huge finite solution (violates the bounds)
    "violate",  # report success with the real solution pushed 1e-3 past its upper bound
    "short",  # report success with a solution of length n - 1
    "none",  # report success with x = None
    "fail_with_x",  # report failure but carry an iterate of 2.1e9 (like osqp)
    "infeasible",  # report primal infeasibility, no iterate
    "slow",  # sleep ``sleep`` seconds, then answer correctly
    "mixed",  # cycle through MIXED, one per injected fault
)
MIXED = ("raise", "nan", "garbage", "short", "fail_with_x", "infeasible")


@dataclass
class FaultPlan:
    """When and how a :class:`FaultyBackend` misbehaves.

    Attributes:
        mode: One of :data:`MODES`.
        at: Call indices (0-based, counted per backend instance) that misbehave.
        start: Every call from this index on misbehaves (None: not used).
        probability: Each call misbehaves with this probability (seeded).
        seed: Seed of the per-instance random generator.
        sleep: Delay of the ``slow`` mode [s].
        exc: Exception type raised by the ``raise`` mode.
        inner: Name of the real backend that does the solving.
    """

    mode: str = "ok"
    at: Sequence[int] = ()
    start: int | None = None
    probability: float = 0.0
    seed: int = 0
    sleep: float = 0.0
    exc: type[BaseException] = RuntimeError
    inner: str = "daqp"
    instances: list[FaultyBackend] = field(default_factory=list)

    def heal(self) -> None:
        """Stop injecting faults (already built backends pass answers through)."""
        self.mode = "ok"
        self.at = ()
        self.start = None
        self.probability = 0.0

    @property
    def injected(self) -> int:
        """Faults injected so far by every instance built from this plan."""
        return sum(b.injected for b in self.instances)


class FaultyBackend(Backend):
    """A backend that delegates to a real one and misbehaves according to a plan."""

    name = "faulty"
    package = "qpik-tests"

    def __init__(
        self,
        n: int,
        *,
        plan: FaultPlan,
        settings: Any = None,
        warm_start: bool = True,
    ) -> None:
        self.plan = plan
        self.inner = qpik.make_backend(plan.inner, n, settings=settings, warm_start=warm_start)
        self.calls = 0
        self.injected = 0
        self.resets = 0
        self._rng = np.random.default_rng(plan.seed + len(plan.instances))
        super().__init__(n, settings=None, warm_start=warm_start)
        plan.instances.append(self)

    @classmethod
    def _setting_rules(cls) -> dict[str, Any]:
        return {}

    def _probe_settings(self) -> None:
        pass  # the inner backend probed its settings already

    def reset(self) -> None:
        self.resets += 1
        if hasattr(self, "inner"):
            self.inner.reset()

    def _fires(self, k: int) -> bool:
        plan = self.plan
        if plan.mode == "ok":
            return False
        fire = k in plan.at or (plan.start is not None and k >= plan.start)
        if plan.probability > 0.0:
            # Draw on every call so the fault pattern does not depend on other triggers.
            fire = bool(self._rng.random() < plan.probability) or fire
        return fire

    def _solve(self, qp: QPData, warm_start: Any) -> BackendResult:
        k = self.calls
        self.calls += 1
        if not self._fires(k):
            return self.inner.solve(*qp, warm_start=warm_start)
        self.injected += 1
        mode = self.plan.mode
        if mode == "mixed":
            mode = MIXED[(self.injected - 1) % len(MIXED)]
        n = self.n
        if mode == "raise":
            raise self.plan.exc("injected backend failure")
        if mode == "interrupt":
            raise KeyboardInterrupt
        if mode == "slow":
            time.sleep(self.plan.sleep)
            return self.inner.solve(*qp, warm_start=warm_start)
        if mode == "violate":
            res = self.inner.solve(*qp, warm_start=warm_start)
            x = np.array(res.x, dtype=float)
            x[0] = (qp.ub[0] if np.isfinite(qp.ub[0]) else x[0]) + 1e-3
            return BackendResult(x, True, "injected violate", 1, 1e-6, BackendOutcome.SOLVED)
        if mode == "infeasible":
            return BackendResult(
                None, False, "injected infeasible", 3, 1e-6, BackendOutcome.INFEASIBLE
            )
        x: Any
        found = True
        if mode == "nan":
            x = np.full(n, np.nan)
        elif mode == "inf":
            x = np.zeros(n)
            x[0] = np.inf
        elif mode == "garbage":
            x = np.full(n, 1e9)
        elif mode == "short":
            x = np.zeros(n - 1)
        elif mode == "none":
            x = None
        elif mode == "fail_with_x":
            x = np.full(n, 2.1e9)
            found = False
        else:
            raise ValueError(f"unknown FaultyBackend mode {mode!r}")
        outcome = BackendOutcome.SOLVED if found else BackendOutcome.FAILED
        return BackendResult(x, found, f"injected {mode}", 1, 1e-6, outcome)


@pytest.fixture(autouse=True)
def _registry_restored() -> Iterator[None]:
    """Remove the backends a test added to qpik's global registry (``qpsolvers:NAME``
    entries are registered on first use), so no test sees another's: the registered names
    appear in error messages and listings, which would depend on the order of the tests."""
    before = set(backend_names())
    yield
    for name in set(backend_names()) - before:
        qpik.unregister_backend(name)


@pytest.fixture
def faulty(monkeypatch: pytest.MonkeyPatch) -> Iterator[FaultPlan]:
    """Register backend ``"faulty"`` for this test; yields its (mutable) plan."""
    plan = FaultPlan()

    def factory(n: int, *, settings: Any = None, warm_start: bool = True) -> FaultyBackend:
        return FaultyBackend(n, plan=plan, settings=settings, warm_start=warm_start)

    qpik.register_backend("faulty", factory)
    try:
        yield plan
    finally:
        qpik.unregister_backend("faulty")


def replace_backend(monkeypatch: pytest.MonkeyPatch, name: str, plan: FaultPlan) -> None:
    """Make the built-in backend ``name`` a FaultyBackend around the real one (for code
    that only accepts built-in names, such as spec files), for this test only."""
    from qpik.ik.backends import registry as _backends

    real = _backends._REGISTRY[name]
    plan.inner = f"real-{name}"
    monkeypatch.setitem(_backends._REGISTRY, plan.inner, real)

    def factory(n: int, *, settings: Any = None, warm_start: bool = True) -> FaultyBackend:
        return FaultyBackend(n, plan=plan, settings=settings, warm_start=warm_start)

    monkeypatch.setitem(
        _backends._REGISTRY, name, _backends._Entry(factory, real.module, real.package)
    )


# ------------------------------------------------------------------------------- models

FREE_BODY_XML = """
<mujoco model="free_body">
  <worldbody>
    <body name="box" pos="0 0 0.5">
      <freejoint name="root"/>
      <geom type="box" size="0.1 0.1 0.1" mass="1"/>
      <site name="center"/>
    </body>
  </worldbody>
</mujoco>
"""

BALL_XML = """
<mujoco model="ball_arm">
  <compiler angle="degree"/>
  <worldbody>
    <body name="link" pos="0 0 0">
      <joint name="ball" type="ball" range="0 45"/>
      <geom type="capsule" fromto="0 0 0 0 0 0.5" size="0.02" mass="1"/>
      <site name="tip" pos="0 0 0.5"/>
    </body>
  </worldbody>
</mujoco>
"""

UNLIMITED_XML = """
<mujoco model="unlimited_2link">
  <worldbody>
    <body name="l1">
      <joint name="a" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" mass="1"/>
      <body name="l2" pos="0.5 0 0">
        <joint name="b" type="hinge" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.02" mass="1"/>
        <site name="ee" pos="0.4 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="session")
def planar() -> qpik.Robot:
    """The shipped 2-link planar arm (joint ranges +-2.967 rad, velocity limits 3 rad/s)."""
    return qpik.load_robot("planar_2link")


@pytest.fixture(scope="session")
def free_body() -> mujoco.MjModel:
    """A single free-floating box (nq = 7, nv = 6)."""
    return mujoco.MjModel.from_xml_string(FREE_BODY_XML)


@pytest.fixture(scope="session")
def ball_arm() -> mujoco.MjModel:
    """A single link on a ball joint limited to a 45 deg cone."""
    return mujoco.MjModel.from_xml_string(BALL_XML)


def finite(*arrays: Any) -> bool:
    """True when every array is entirely finite."""
    return all(np.isfinite(np.asarray(a, dtype=float)).all() for a in arrays)


__all__ = [
    "BACKENDS",
    "FREE_BODY_XML",
    "MIXED",
    "MODES",
    "REPO",
    "UNLIMITED_XML",
    "FaultPlan",
    "FaultyBackend",
    "finite",
    "replace_backend",
]
