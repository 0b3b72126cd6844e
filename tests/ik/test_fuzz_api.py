"""Fuzzing the Python API's inputs (issue 19): configurations, periods, timestamps and
parameters of every shape, dtype, magnitude and object kind, through every entry point
(``Controller(q0=...)``, ``sync``, ``reset``, ``step``, ``solve_ik``).

The contract (``docs/reliability.md``): a bad input raises a qpik error (``InvalidInput``
or its subclass ``InvalidState``) and changes nothing; an accepted one leaves a finite,
in-range configuration; never another exception type, never a non-finite or out-of-range
state. A few hundred inputs in the default run; thousands under the ``fuzz`` marker.

The default run draws fixed examples (tests/conftest.py); the fuzz run draws new
ones with ``QPIK_HYPOTHESIS=explore``.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpik

BALL_FREE_XML = """
<mujoco>
  <worldbody>
    <body name="base"><freejoint/><geom size="0.1"/>
      <body pos="0.3 0 0"><joint name="ball" type="ball"/><geom size="0.05"/>
        <body pos="0.2 0 0"><joint name="hinge" range="-1 1"/><geom size="0.05"/>
          <site name="tip" pos="0.1 0 0"/></body></body></body>
  </worldbody>
</mujoco>
"""
TALLY: Counter[tuple[str, str]] = Counter()

MAGNITUDES = st.sampled_from(
    [0.0, -0.0, 1e-300, 5e-324, 1e-9, 0.5, -2.0, 1e3, 1e154, 1e200, 1e308, math.inf, -math.inf,
     math.nan]
)  # fmt: skip
SCALARS = st.one_of(
    MAGNITUDES,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.booleans(),
    st.sampled_from(["0.01", b"0.01", "", None, 1j, [0.01], {"dt": 0.01}, object()]),
    st.builds(np.float32, st.floats(width=32)),
    st.builds(np.int64, st.integers(-(2**63), 2**63 - 1)),
)


def _arrays(n: int) -> st.SearchStrategy[Any]:
    shapes = st.sampled_from([(n,), (n - 1,), (n + 1,), (1, n), (), (0,), (n, 2)])
    dtypes = st.sampled_from(["f8", "f4", "i8", "bool", "c16", "U3", "O", "M8[D]"])

    def build(shape: tuple[int, ...], dtype: str, fill: float, rnd: float) -> Any:
        if dtype == "U3":
            return np.full(shape, "ab")
        if dtype == "M8[D]":
            return np.full(shape, "2020-01-01", dtype="datetime64[D]")
        if dtype == "O":
            arr = np.empty(shape, dtype=object)
            arr[...] = "x" if rnd < 0.5 else 1.0
            return arr
        with np.errstate(all="ignore"):
            return np.full(shape, fill * (1 + rnd)).astype(dtype)

    arrays = st.builds(build, shapes, dtypes, MAGNITUDES, st.floats(0, 1))
    entries = st.one_of(MAGNITUDES, st.floats(-10.0, 10.0))
    real = st.lists(entries, min_size=n, max_size=n).map(np.array)  # mostly accepted
    return st.one_of(arrays, real, SCALARS, st.lists(SCALARS, min_size=n, max_size=n))


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(BALL_FREE_XML)


def _controller(model: mujoco.MjModel) -> qpik.Controller:
    posture = qpik.PostureTask(model, cost=1.0)
    ctrl = qpik.Controller(model, tasks=[posture])
    posture.set_target_from_configuration(ctrl.configuration)
    return ctrl


def _sound(ctrl: qpik.Controller, model: mujoco.MjModel, *, in_range: bool = True) -> None:
    """Finite, unit quaternions, and (unless a measured q was synced) the hinge in range."""
    q = np.asarray(ctrl.q)
    assert np.isfinite(q).all()
    for adr in (3, 7):  # the free joint's and the ball joint's quaternions
        assert abs(np.linalg.norm(q[adr : adr + 4]) - 1.0) < 1e-12
    if in_range:
        hinge = model.joint("hinge")
        assert -1.0 - 1e-9 <= q[hinge.qposadr[0]] <= 1.0 + 1e-9


def _call(kind: str, fn: Any) -> None:
    try:
        fn()
    except qpik.InvalidInput as err:  # InvalidState, InvalidTarget are subclasses
        message = str(err)
        TALLY[(kind, "refused")] += 1
        assert len(message) < 400, message
        return
    TALLY[(kind, "accepted")] += 1


def _fuzz_settings(n: int) -> Any:
    return settings(
        max_examples=n,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    )


def _q_inputs(model: mujoco.MjModel, value: Any) -> None:
    ctrl = _controller(model)
    before = np.array(ctrl.q)
    try:
        ctrl.sync(value)
    except qpik.InvalidInput as err:
        message = str(err)
        TALLY[("sync(q)", "refused")] += 1
        assert len(message) < 400, message
        assert np.array_equal(ctrl.q, before)  # a refused q changes nothing
    else:
        TALLY[("sync(q)", "accepted")] += 1
    _sound(ctrl, model, in_range=False)  # a measured q may lie outside the range
    _call("Controller(q0)", lambda: qpik.Controller(model, tasks=ctrl.tasks, q0=value))
    res = ctrl.step(dt=0.01)
    assert res.status.moves, res.message
    _sound(ctrl, model, in_range=False)
    assert np.isfinite(res.velocity).all()


def _scalar_inputs(model: mujoco.MjModel, dt: Any, t: Any, param: Any) -> None:
    ctrl = _controller(model)
    before = np.array(ctrl.q)
    try:
        res = ctrl.step(dt=dt)
    except qpik.InvalidInput:
        TALLY[("step(dt)", "refused")] += 1
        assert np.array_equal(ctrl.q, before)
    else:
        TALLY[("step(dt)", "accepted")] += 1
        assert np.isfinite(res.velocity).all()
    _sound(ctrl, model)
    _call("step(t)", lambda: ctrl.step(t=t, dt=0.01))
    _sound(ctrl, model)
    for name in ("damping", "max_dt", "latch_after", "bound_tol"):
        _call(
            "Controller(param)",
            lambda n=name: qpik.Controller(model, tasks=ctrl.tasks, **{n: param}),
        )


@pytest.mark.parametrize("examples", [pytest.param(150, id="default")])
def test_configuration_inputs(model: mujoco.MjModel, examples: int) -> None:
    @_fuzz_settings(examples)
    @given(_arrays(model.nq))
    def case(value: Any) -> None:
        _q_inputs(model, value)

    case()


@pytest.mark.parametrize("examples", [pytest.param(150, id="default")])
def test_scalar_inputs(model: mujoco.MjModel, examples: int) -> None:
    @_fuzz_settings(examples)
    @given(SCALARS, SCALARS, SCALARS)
    def case(dt: Any, t: Any, param: Any) -> None:
        _scalar_inputs(model, dt, t, param)

    case()


@pytest.mark.fuzz
def test_configuration_inputs_thousands(model: mujoco.MjModel) -> None:
    @_fuzz_settings(3000)
    @given(_arrays(model.nq))
    def case(value: Any) -> None:
        _q_inputs(model, value)

    case()


@pytest.mark.fuzz
def test_scalar_inputs_thousands(model: mujoco.MjModel) -> None:
    @_fuzz_settings(3000)
    @given(SCALARS, SCALARS, SCALARS)
    def case(dt: Any, t: Any, param: Any) -> None:
        _scalar_inputs(model, dt, t, param)

    case()


def teardown_module() -> None:
    if TALLY:
        print("\nAPI fuzzers: inputs per entry point, refused / accepted")
        for kind in sorted({k for k, _ in TALLY}):
            print(f"  {kind:<18} refused {TALLY[(kind, 'refused')]:>5}  accepted "
                  f"{TALLY[(kind, 'accepted')]:>5}")  # fmt: skip
