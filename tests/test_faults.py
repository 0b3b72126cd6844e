"""The fault checklist F01-F46 of ``../shared/RELIABILITY.md``, one case per ID, and the
hostile-input cases F47-F60 of ``docs/reliability.md``.

Every case is a function registered with :func:`fault` and run by the single
parametrized :func:`test_fault`; test ids are ``F31-daqp-nan`` (ID, backend when the case
depends on it, variant), so a failure maps straight back to the checklist. Each case
applies its fault and calls :meth:`Harness.survived`, which asserts the invariants:

- (I1) the expected status (or the expected exception, with its message pinned);
- (I2) no NaN/Inf in any returned command (velocity, q; every array of a moving tick);
- (I3) ``controller.q`` bitwise unchanged unless the status moves the robot
  (``Status.moves``: OK, STUCK, LIMIT_VIOLATION, FALLBACK, RELAXED);
- (I4) task targets and costs unchanged by the faulty tick or the rejected setter;
- (I5) after the fault is removed, the next step equals that of a fresh controller built
  at the same configuration (no poisoned warm start or cache);
- (I6) exceptions are qpik's (or ``TypeError`` for wrong Python types): every
  ``pytest.raises`` below names a qpik class;
- (I7) one ``qpik status`` log record per status transition, one overrun warning per
  overrun episode, every other record at most once per controller.

A case that does not apply calls ``pytest.skip`` with the reason.
"""

from __future__ import annotations

import itertools
import logging
import math
import re
import time
import warnings
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import mink
import mujoco
import numpy as np
import pytest

import qpik
from conftest import BACKENDS, UNLIMITED_XML, FaultPlan, finite
from qpik import Status

DT = 0.01
HI = 2.9670597283903604  # planar_2link joint range is [-HI, HI] [rad]
VMAX = 3.0  # planar_2link velocity limits [rad/s]
ATOL = {"daqp": 1e-9, "quadprog": 1e-9, "osqp": 1e-6, "proxqp": 1e-6}
"""Agreement of two solves of the same QP from different warm starts [rad/s]."""


# ------------------------------------------------------------------------ the table


@dataclass
class Case:
    fid: str
    fn: Callable[..., None]
    variants: dict[str, bool]  # variant -> runs on every backend
    marks: tuple[Any, ...]


CASES: dict[str, Case] = {}


def fault(
    fid: str,
    *variants: str,
    per_backend: bool | tuple[str, ...] = False,
    marks: tuple[Any, ...] = (),
) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """Register a case. ``per_backend``: True (all variants run on every backend) or the
    names of the variants that do."""

    def deco(fn: Callable[..., None]) -> Callable[..., None]:
        names = variants or ("",)
        if isinstance(per_backend, bool):
            table = dict.fromkeys(names, per_backend)
        else:
            table = {v: v in per_backend for v in names}
        assert fid not in CASES, fid
        CASES[fid] = Case(fid, fn, table, marks)
        return fn

    return deco


def _params() -> Iterator[Any]:
    for fid in sorted(CASES):
        case = CASES[fid]
        for variant, each in case.variants.items():
            for backend in BACKENDS if each else [None]:
                ident = "-".join(x for x in (fid, backend, variant) if x)
                yield pytest.param(case, backend, variant, id=ident, marks=case.marks)


# ----------------------------------------------------------------------- the harness


@dataclass
class Snapshot:
    q: bytes
    targets: list[bytes]
    costs: list[bytes]


def _task_state(task: Any) -> tuple[bytes, bytes]:
    out = b""
    for attr in ("transform_target_to_world", "transform_target_to_root", "target_q", "target_com"):
        value = getattr(task, attr, None)
        if isinstance(value, mink.SE3):
            value = value.wxyz_xyz
        out += attr.encode() + (b"-" if value is None else np.asarray(value).tobytes())
    cost = np.asarray(getattr(task, "cost", 0.0)).tobytes()
    params = np.array([getattr(task, "gain", 0.0), getattr(task, "lm_damping", 0.0)]).tobytes()
    return out, cost + params


class Harness:
    """Builds controllers, steps them, and checks the invariants I1-I7."""

    def __init__(self, caplog: pytest.LogCaptureFixture, plan: FaultPlan) -> None:
        self.caplog = caplog
        caplog.set_level(logging.DEBUG, logger="qpik")
        self.plan = plan
        self._seq: dict[int, list[tuple[Status, bool] | None]] = {}
        self._args: dict[int, tuple[Any, dict[str, Any]]] = {}

    # -- building and stepping -----------------------------------------------------

    def make(self, model: Any, **kwargs: Any) -> qpik.Controller:
        kwargs.setdefault("solver", "daqp")
        ctrl = qpik.Controller(model, **kwargs)
        self._seq[id(ctrl)] = []
        self._args[id(ctrl)] = (model, kwargs)
        return ctrl

    def step(self, ctrl: qpik.Controller, dt: float | None = DT, **kw: Any) -> qpik.StepResult:
        res = ctrl.step(dt=dt, **kw)
        self._seq[id(ctrl)].append((res.status, res.overrun))
        check_outputs(res)
        return res

    def run(self, ctrl: qpik.Controller, n: int, dt: float = DT) -> list[qpik.StepResult]:
        return [self.step(ctrl, dt) for _ in range(n)]

    def reset(self, ctrl: qpik.Controller, q: Any = None) -> None:
        ctrl.reset(q)
        self._seq[id(ctrl)].append(None)

    @staticmethod
    def snapshot(ctrl: qpik.Controller) -> Snapshot:
        states = [_task_state(t) for t in (*ctrl.tasks, *ctrl.constraints)]
        return Snapshot(ctrl.q.tobytes(), [s[0] for s in states], [s[1] for s in states])

    # -- the invariants --------------------------------------------------------------

    def survived(
        self,
        ctrl: qpik.Controller,
        before: Snapshot,
        result: qpik.StepResult | None,
        expect: Status | None,
        *,
        message: str | None = None,
        heal: Callable[[], None] | None = None,
        nominal: bool = True,
    ) -> qpik.StepResult | None:
        """Assert I1-I7 for the faulty tick ``result`` (None: the fault raised) taken
        from state ``before``. Returns the nominal step of I5 (or None)."""
        # I1
        if result is not None:
            assert result.status is expect, (result.status, result.message)
            if message is not None:
                assert re.search(message, result.message), result.message
        # I2
        if result is not None:
            check_outputs(result)
        # I3
        if result is None or not result.status.moves:
            assert ctrl.q.tobytes() == before.q, "q changed on a non-moving tick"
            assert_kinematics_consistent(ctrl)
        # I4
        now = self.snapshot(ctrl)
        assert now.targets == before.targets, "a target changed"
        assert now.costs == before.costs, "a cost or parameter changed"
        # I7 (before I5, whose fresh controller logs with logging disabled)
        self.check_logs()
        # I5
        if not nominal:
            return None
        (heal or self.plan.heal)()
        if ctrl.latched:
            self.reset(ctrl)
        q = ctrl.q.copy()
        nxt = self.step(ctrl)
        model, kwargs = self._args[id(ctrl)]
        kw = dict(kwargs)
        real = self.plan.inner.removeprefix("real-")
        kw["solver"] = real if kw["solver"] == "faulty" else kw["solver"]
        kw["fallback"] = tuple(b for b in kw.get("fallback", ()) if b != "faulty")
        kw["q0"] = q
        kw.pop("strict", None)
        log = logging.getLogger("qpik")
        log.disabled = True
        try:
            ref = qpik.Controller(model, **kw).step(dt=DT)
        finally:
            log.disabled = False
        assert nxt.status.moves == ref.status.moves, (nxt.status, ref.status, nxt.message)
        atol = ATOL.get(kw["solver"], 1e-6)
        np.testing.assert_allclose(nxt.velocity, ref.velocity, rtol=0, atol=atol)
        return nxt

    def check_logs(self) -> None:
        records = [r for r in self.caplog.records if r.name == "qpik"]
        transitions = 0
        overrun_starts = 0
        for seq in self._seq.values():
            prev: tuple[Status, bool] | None = None
            last_over = False
            for item in seq:
                if item is None:
                    prev = None
                    continue
                if prev is None or item[0] is not prev[0]:
                    transitions += 1
                if item[1] and not last_over:
                    overrun_starts += 1
                last_over = item[1]
                prev = item
        counts = Counter(r.msg for r in records)
        assert counts.pop("qpik status %s%s", 0) == transitions, [r.getMessage() for r in records]
        overrun = [m for m in counts if str(m).startswith("qpik tick overrun")]
        assert sum(counts.pop(m) for m in overrun) == overrun_starts
        for msg, n in counts.items():
            assert n <= max(1, len(self._seq)), (msg, n)


def check_outputs(res: qpik.StepResult) -> None:
    """I2: the command is finite; so is every array of a moving tick."""
    assert finite(res.velocity, res.q), res
    assert math.isfinite(res.dt)
    assert res.dt > 0
    if res.status.moves:
        assert finite(*res.task_errors, *res.constraint_errors), res
        assert math.isfinite(res.progress)
    else:
        assert not res.velocity.any(), "a holding tick must command zero velocity"


def assert_kinematics_consistent(ctrl: qpik.Controller) -> None:
    """The controller's kinematics are those of its q (nothing half-committed)."""
    data = mujoco.MjData(ctrl.model)
    data.qpos[:] = ctrl.q
    mujoco.mj_kinematics(ctrl.model, data)
    cfg = ctrl.configuration
    np.testing.assert_array_equal(cfg.data.xpos, data.xpos)
    np.testing.assert_array_equal(cfg.data.xquat, data.xquat)


@pytest.fixture
def h(caplog: pytest.LogCaptureFixture, faulty: FaultPlan) -> Harness:
    return Harness(caplog, faulty)


@pytest.fixture
def guard(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Record every MuJoCo call that receives a non-finite configuration or velocity."""
    seen: list[str] = []
    for name in ("mj_kinematics", "mj_comPos", "mj_fwdPosition", "mj_forward", "mj_step"):
        real = getattr(mujoco, name)

        def wrapped(m: Any, d: Any, *a: Any, _real: Any = real, _name: str = name) -> Any:
            if not np.isfinite(d.qpos).all():
                seen.append(_name)
            return _real(m, d, *a)

        monkeypatch.setattr(mujoco, name, wrapped)
    real_int = mujoco.mj_integratePos

    def integrate(m: Any, qpos: Any, qvel: Any, dt: float) -> Any:
        if not (np.isfinite(qpos).all() and np.isfinite(qvel).all() and math.isfinite(dt)):
            seen.append("mj_integratePos")
        return real_int(m, qpos, qvel, dt)

    monkeypatch.setattr(mujoco, "mj_integratePos", integrate)
    return seen


# --------------------------------------------------------------------------- helpers


def arm(
    h: Harness,
    planar: qpik.Robot,
    backend: str = "daqp",
    *,
    q0: Any = None,
    task: type = qpik.FrameTask,
    lm: float = 1.0,
    posture: float | None = 1e-2,
    **kw: Any,
) -> tuple[qpik.Controller, list[Any]]:
    """The planar 2-link arm with an end-effector position task (target: where it is)."""
    ft = task("ee", "site", position_cost=1.0, orientation_cost=0.0, lm_damping=lm)
    tasks: list[Any] = [ft]
    if posture is not None:
        cls = qpik.PostureTask if task is qpik.FrameTask else mink.PostureTask
        tasks.append(cls(planar.model, cost=posture))
    q0 = planar.keyframe("home") if q0 is None else np.asarray(q0, dtype=float)
    ctrl = h.make(planar, tasks=tasks, solver=backend, q0=q0, **kw)
    for t in tasks:
        t.set_target_from_configuration(ctrl.configuration)
    return ctrl, tasks


def ee_at(planar: qpik.Robot, q: Any) -> np.ndarray:
    """End-effector position (3,) [m] at configuration q (any q, even out of range)."""
    cfg = mink.Configuration(planar.model, np.asarray(q, dtype=float))
    return cfg.get_transform_frame_to_world("ee", "site").translation()


def faulty_arm(
    h: Harness, planar: qpik.Robot, inner: str, **kw: Any
) -> tuple[qpik.Controller, list[Any]]:
    h.plan.inner = inner
    return arm(h, planar, "faulty", **kw)


def moving_target(ft: Any, k: int, center: np.ndarray) -> None:
    w = 2 * np.pi * 0.5 * k * DT
    ft.set_target(position=center + 0.1 * np.array([np.cos(w) - 1.0, np.sin(w), 0.0]))


class ConflictingLimit(mink.Limit):
    """Demands v0 >= 1 rad/s and v0 <= -1 rad/s at once (infeasible; excludes v = 0)."""

    def __init__(self, nv: int) -> None:
        self.nv = nv

    def compute_qp_inequalities(self, configuration: Any, dt: float) -> Any:
        G = np.zeros((2, self.nv))
        G[0, 0], G[1, 0] = -1.0, 1.0
        return mink.Constraint(G=G, h=np.array([-1.0, -1.0]) * dt)


class NanLimit(mink.Limit):
    """A limit whose bound is NaN (daqp, proxqp and quadprog would drop the row)."""

    def __init__(self, nv: int) -> None:
        self.nv = nv

    def compute_qp_inequalities(self, configuration: Any, dt: float) -> Any:
        G = np.zeros((1, self.nv))
        G[0, 0] = 1.0
        return mink.Constraint(G=G, h=np.array([np.nan]))


# ============================================================================ A. Targets


@fault("F01", "qpik-task", "mink-task", per_backend=("mink-task",))
def _f01(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """NaN in the target position."""
    if variant == "qpik-task":
        ctrl, (ft, _) = arm(h, planar)
        h.run(ctrl, 3)
        before = h.snapshot(ctrl)
        with pytest.raises(qpik.InvalidTarget, match=r"target position\[0\] = nan is not finite"):
            ft.set_target(position=[np.nan, 0.0, 0.0])
        bad = mink.SE3(wxyz_xyz=np.array([1.0, 0, 0, 0, np.nan, 0, 0]))
        with pytest.raises(qpik.InvalidTarget, match=r"wxyz_xyz\[4\] \(x\) = nan is not finite"):
            ft.set_target(bad)
        h.survived(ctrl, before, h.step(ctrl), Status.OK)
        return
    # A raw mink task accepts the NaN: the controller holds and never calls the backend.
    guard = request.getfixturevalue("guard")
    ctrl, (ft, _) = faulty_arm(h, planar, backend, task=mink.FrameTask)
    h.run(ctrl, 3)
    good = ft.transform_target_to_world.copy()
    ft.set_target(mink.SE3(wxyz_xyz=np.array([1.0, 0, 0, 0, np.nan, 0, 0])))
    before = h.snapshot(ctrl)
    calls = h.plan.instances[0].calls
    res = h.step(ctrl)
    assert h.plan.instances[0].calls == calls, "a non-finite QP reached the backend"
    assert guard == []
    h.survived(
        ctrl,
        before,
        res,
        Status.INVALID_STATE,
        message=r"non-finite entries: tasks\[0\] \(FrameTask\) error \(its target\?\)",
        heal=lambda: ft.set_target(good),
    )


@fault("F02", "position-inf", "orientation-inf", "mink-task", per_backend=("mink-task",))
def _f02(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """+-inf in the target position or orientation."""
    if variant != "mink-task":
        ctrl, (ft, _) = arm(h, planar)
        h.run(ctrl, 2)
        before = h.snapshot(ctrl)
        if variant == "position-inf":
            with pytest.raises(qpik.InvalidTarget, match=r"position\[0\] = inf is not finite"):
                ft.set_target(position=[np.inf, 0.0, 0.0])
        else:
            with pytest.raises(qpik.InvalidTarget, match=r"wxyz\[1\] = -inf is not finite"):
                ft.set_target(wxyz=[1.0, -np.inf, 0.0, 0.0])
            with pytest.raises(qpik.InvalidTarget, match=r"wxyz_xyz\[2\] \(qy\) = inf"):
                ft.set_target(np.array([1.0, 0, np.inf, 0, 0, 0, 0]))
        h.survived(ctrl, before, h.step(ctrl), Status.OK)
        return
    guard = request.getfixturevalue("guard")
    ctrl, (ft, _) = arm(h, planar, backend, task=mink.FrameTask)
    good = ft.transform_target_to_world.copy()
    ft.set_target(mink.SE3(wxyz_xyz=np.array([1.0, 0, 0, 0, 0, -np.inf, 0])))
    before = h.snapshot(ctrl)
    res = h.step(ctrl)
    assert guard == []
    h.survived(
        ctrl,
        before,
        res,
        Status.INVALID_STATE,
        message="tasks\\[0\\]",
        heal=lambda: ft.set_target(good),
    )


@fault("F03")
def _f03(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Zero-norm quaternion. (A raw mink task accepts it and its orientation error is 0;
    checking every tick would cost the hot path, so the check lives in qpik's setters.)"""
    ctrl, (ft, _) = arm(h, planar)
    before = h.snapshot(ctrl)
    with pytest.raises(qpik.InvalidTarget, match=r"quaternion norm 0\.0 < 1e-9"):
        ft.set_target(wxyz=[0.0, 0.0, 0.0, 0.0])
    with pytest.raises(qpik.InvalidTarget, match=r"quaternion norm 0\.0 < 1e-9"):
        ft.set_target(np.array([0.0, 0, 0, 0, 0.3, 0.2, 0]))
    h.survived(ctrl, before, h.step(ctrl), Status.OK)


@fault("F04", "norm-0.7", "norm-5", "small", "strict")
def _f04(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Non-unit quaternion: normalized and stored; one warning when far from unit."""
    ctrl, (ft, _) = arm(h, planar)
    if variant == "strict":
        strict = qpik.FrameTask("ee", "site", 1.0, 0.0, strict=True)
        strict.set_target_from_configuration(ctrl.configuration)
        old = strict.transform_target_to_world.wxyz_xyz.copy()
        with pytest.raises(qpik.InvalidTarget, match=r"quaternion has norm 5 \(strict"):
            strict.set_target(wxyz=[5.0, 0.0, 0.0, 0.0])
        np.testing.assert_array_equal(strict.transform_target_to_world.wxyz_xyz, old)
        return
    norm = {"norm-0.7": 0.7, "norm-5": 5.0, "small": 1.0 + 1e-4}[variant]
    axis = np.array([0.0, 0.0, 1.0]) * math.sin(0.1)
    unit = np.array([math.cos(0.1), *axis])
    ft.set_target(wxyz=norm * unit)
    ft.set_target(wxyz=norm * unit)  # the warning is given once per task
    stored = ft.transform_target_to_world.wxyz_xyz[:4]
    np.testing.assert_allclose(stored, unit, rtol=0, atol=1e-15)
    assert abs(np.linalg.norm(stored) - 1.0) < 1e-15
    warned = [r for r in h.caplog.records if "quaternion has norm" in r.getMessage()]
    assert len(warned) == (0 if variant == "small" else 1)
    before = h.snapshot(ctrl)
    h.survived(ctrl, before, h.step(ctrl), Status.OK)


@fault("F05", "ones", "reflection", "homogeneous-reflection")
def _f05(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Non-orthonormal or reflected rotation matrix."""
    ctrl, (ft, _) = arm(h, planar)
    before = h.snapshot(ctrl)
    if variant == "ones":
        with pytest.raises(
            qpik.InvalidTarget,
            match=r"not a rotation: orthonormality error max\|R\^T R - I\| = 3 .*det = 0",
        ):
            ft.set_target(rotation=np.ones((3, 3)))
    else:
        R = np.diag([1.0, 1.0, -1.0])
        M = np.eye(4)
        M[:3, :3] = R
        kwargs: dict[str, Any] = {"rotation": R} if variant == "reflection" else {}
        args = () if variant == "reflection" else (M,)
        with pytest.raises(qpik.InvalidTarget, match=r"a reflection: .* = 0 .*det = -1"):
            ft.set_target(*args, **kwargs)
    h.survived(ctrl, before, h.step(ctrl), Status.OK)


@fault("F06", "damped", "undamped", per_backend=True, marks=(pytest.mark.slow,))
def _f06(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Target 100 m outside the workspace: bounded, extends, then STUCK. (The target's
    orientation is the world's: with orientation_cost 0 it still shapes mink's SE(3)-log
    position error, and a 75 deg mismatch 100 m away steers the arm sideways.)"""
    undamped = variant == "undamped"
    ctrl, (ft,) = arm(h, planar, backend, q0=[0.3, 1.0], posture=None, lm=0.0 if undamped else 0.1)
    ft.set_target(np.array([1.0, 0.0, 0.0, 0.0, 100.0, 0.0, 0.0]))
    results = h.run(ctrl, 600)
    if undamped:
        # mink's lm_damping = 0: the stretched arm chatters at the singularity, at no more
        # than the velocity limit and inside the joint ranges (qpik's tasks default to 0.1).
        assert all(np.abs(r.velocity).max() <= VMAX + 1e-9 for r in results)
        assert all(np.abs(r.q).max() <= HI for r in results)
        assert np.abs(ctrl.q).max() < 0.05  # extended
        return
    q2 = [abs(r.q[1]) for r in results]
    assert all(np.abs(r.velocity).max() <= VMAX + 1e-9 for r in results)
    bad = [(i, a, b) for i, (a, b) in enumerate(itertools.pairwise(q2)) if a < b - 1e-12]
    assert not bad, bad[:5]
    assert q2[-1] < 0.5 * q2[0]
    first = next(i for i, r in enumerate(results) if r.status is Status.STUCK)
    assert first >= ctrl.stuck_ticks - 1
    assert all(r.status is Status.STUCK for r in results[first:])
    before = h.snapshot(ctrl)
    res = h.step(ctrl)
    h.survived(ctrl, before, res, Status.STUCK, nominal=False)


@fault("F07", per_backend=True)
def _f07(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Target teleports 1.5 m in one tick (the arm's reach is 0.9 m)."""
    ctrl, (ft, _) = arm(h, planar, backend, q0=[-1.2, 0.9], posture=1e-4)
    far = ee_at(planar, [1.2, 0.9])
    assert np.linalg.norm(far - ee_at(planar, [-1.2, 0.9])) > 1.5
    ft.set_target(position=far)
    results = h.run(ctrl, 250)
    for prev, r in itertools.pairwise(results):
        assert np.abs(r.velocity).max() <= VMAX + 1e-9
        assert np.abs(r.q - prev.q).max() <= VMAX * DT + 1e-9
    np.testing.assert_allclose(ee_at(planar, ctrl.q), far, atol=1e-3)
    before = h.snapshot(ctrl)
    h.survived(ctrl, before, h.step(ctrl), Status.OK)


@fault("F08", "name", "type-qpik", "type-mink")
def _f08(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Unknown frame name or type: FrameNotFound at construction, with suggestions."""
    if variant == "name":
        with pytest.raises(
            qpik.FrameNotFound, match=r"site 'eee' not found in the model; did you mean 'ee'\?"
        ):
            h.make(planar, tasks=[qpik.FrameTask("eee", "site", 1.0, 0.0)])
    elif variant == "type-qpik":
        with pytest.raises(qpik.FrameNotFound, match=r"frame type 'joint' not found.*'body'"):
            qpik.FrameTask("ee", "joint", 1.0, 0.0)
    else:
        with pytest.raises(qpik.FrameNotFound, match=r"frame type 'joint' not found.*'site'"):
            h.make(planar, tasks=[mink.FrameTask("ee", "joint", 1.0, 0.0)])


@fault("F09", "posture-nv", "pose-6", "com-2")
def _f09(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Wrong-shaped targets: InvalidInput (InvalidTarget) with the shape and a hint."""
    if variant == "posture-nv":
        model = request.getfixturevalue("free_body")
        task = qpik.PostureTask(model, cost=1.0)
        ctrl = h.make(model, tasks=[task])
        task.set_target_from_configuration(ctrl.configuration)
        before = h.snapshot(ctrl)
        with pytest.raises(
            qpik.InvalidInput,
            match=r"shape \(6,\), expected \(nq=7,\) \(model has a free joint: nq = nv \+ 1",
        ):
            task.set_target(np.zeros(6))
        h.survived(ctrl, before, h.step(ctrl), Status.OK)
        return
    ctrl, (ft, _) = arm(h, planar)
    before = h.snapshot(ctrl)
    if variant == "pose-6":
        with pytest.raises(qpik.InvalidTarget, match=r"shape \(6,\), expected a mink\.SE3.*twist"):
            ft.set_target(np.zeros(6))
    else:
        com = qpik.ComTask(cost=1.0)
        with pytest.raises(qpik.InvalidTarget, match=r"shape \(2,\), expected \(3,\)"):
            com.set_target([0.1, 0.2])
        assert com.target_com is None
    h.survived(ctrl, before, h.step(ctrl), Status.OK)


# ==================================================================== B. Configuration


@fault("F10", "nan", "inf")
def _f10(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Non-finite measured configuration: InvalidState before any MuJoCo call."""
    guard = request.getfixturevalue("guard")
    ctrl, _ = arm(h, planar)
    h.run(ctrl, 3)
    before = h.snapshot(ctrl)
    bad = {"nan": np.nan, "inf": np.inf}[variant]
    with pytest.raises(qpik.InvalidState, match=rf"q\[0\] = {bad} is not finite"):
        ctrl.sync([bad, 0.1])
    assert guard == []
    h.survived(ctrl, before, None, None)


@fault("F11", "short", "nv-for-nq")
def _f11(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """q of the wrong length."""
    if variant == "short":
        ctrl, _ = arm(h, planar)
        before = h.snapshot(ctrl)
        with pytest.raises(qpik.InvalidInput, match=r"q has shape \(5,\), expected \(nq=2,\)"):
            ctrl.sync(np.zeros(5))
    else:
        model = request.getfixturevalue("free_body")
        task = qpik.PostureTask(model, cost=1.0)
        ctrl = h.make(model, tasks=[task])
        task.set_target_from_configuration(ctrl.configuration)
        before = h.snapshot(ctrl)
        with pytest.raises(
            qpik.InvalidInput, match=r"expected \(nq=7,\) \(this looks like a velocity"
        ):
            ctrl.sync(np.zeros(6))
    h.survived(ctrl, before, None, None)


@fault("F12", "recover", "strict", "ball-joint", per_backend=True)
def _f12(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Start 0.3 rad outside the joint range, velocity limits active (infeasible in mink on
    every backend): LIMIT_VIOLATION, back into range at no more than the velocity limit."""
    if variant == "ball-joint":
        _f12_ball(h, backend, request)
        return
    q0 = [HI + 0.3, 0.5]
    if variant == "strict":
        ctrl, _ = arm(h, planar, backend, q0=q0, strict=True)
        before = h.snapshot(ctrl)
        with pytest.raises(
            qpik.NotWithinLimits, match=r"joint 'joint1' = 3\.267 outside \[-2\.967, 2\.967\]"
        ) as info:
            ctrl.step(dt=DT)
        assert info.value.result.status is Status.LIMIT_VIOLATION
        h._seq[id(ctrl)].append((Status.LIMIT_VIOLATION, False))
        h.survived(ctrl, before, None, None, nominal=False)  # a raising tick commits nothing
        return
    ctrl, _ = arm(h, planar, backend, q0=q0)
    results = []
    while len(results) < 100:
        results.append(h.step(ctrl))
        if results[-1].status is not Status.LIMIT_VIOLATION:
            break
    violating = results[:-1]
    assert len(violating) >= 0.3 / (VMAX * DT) - 1, "recovered faster than the velocity limit"
    q_prev = q0[0]
    for r in violating:
        assert np.abs(r.velocity).max() <= VMAX + 1e-9
        assert r.velocity[0] < 0.0  # back toward the range, never away
        assert q_prev - r.q[0] <= VMAX * DT + 1e-12
        q_prev = r.q[0]
    assert results[-1].status is Status.OK
    assert -HI - 1e-9 <= ctrl.q[0] <= HI + 1e-9  # the controller's tolerance on "inside"
    # Each tick returns at the velocity limit, or closes the position limit's share of
    # the remaining distance (gain 0.95 per tick) when that is less.
    gain = ctrl.limits[0].gain
    starts = [q0[0]] + [r.q[0] for r in violating[:-1]]
    speeds = [-r.velocity[0] for r in violating]
    for q_start, speed in zip(starts, speeds, strict=True):
        assert speed >= min(VMAX, gain * (q_start - HI) / DT) - 1e-6, (q_start, speed)
    request.node.user_properties.append(("recovery_speed_rad_s", max(speeds)))
    assert max(speeds) >= VMAX - 1e-9
    before = h.snapshot(ctrl)
    h.survived(ctrl, before, h.step(ctrl), Status.OK)


def _f12_ball(h: Harness, backend: str, request: Any) -> None:
    """A ball joint 115 deg into a 45 deg cone, its posture target out there too."""
    model = request.getfixturevalue("ball_arm")
    q0 = np.array([math.cos(1.0), 0.0, math.sin(1.0), 0.0])
    pt = qpik.PostureTask(model, cost=1.0)
    pt.set_target(q0)
    ctrl = h.make(model, tasks=[pt], solver=backend, q0=q0)
    angle = 2.0
    results = []
    while len(results) < 200:
        r = h.step(ctrl)
        results.append(r)
        assert np.abs(r.velocity).max() <= math.pi + 1e-9
        new = 2.0 * math.acos(min(1.0, abs(r.q[0])))
        assert new <= angle + 1e-12, "moved away from the cone"
        angle = new
        if r.status is not Status.LIMIT_VIOLATION:
            break
    assert results[-1].status is Status.OK, results[-1].message
    assert angle <= math.radians(45.0) + 1e-9
    # 70 deg back at pi rad/s takes at least 0.39 s.
    assert len(results) >= (2.0 - math.radians(45.0)) / (math.pi * DT)
    before = h.snapshot(ctrl)
    h.survived(ctrl, before, h.step(ctrl), Status.OK)


@fault("F13", per_backend=True)
def _f13(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Joint exactly at its limit, target beyond it: that joint stays put, the other moves,
    integrated q within range."""
    ctrl, (ft,) = arm(h, planar, backend, q0=[HI, 0.5], posture=None)
    ft.set_target(position=ee_at(planar, [HI + 0.5, 0.5]))
    q_prev = HI
    results = h.run(ctrl, 200)
    for r in results:
        # Toward the limit by no more than the room left (proxqp can leave the joint
        # ~5e-10 rad inside, and then uses that room), never beyond the range.
        assert r.velocity[0] * DT <= max(0.0, HI - q_prev) + 1e-9 * DT, r.velocity
        assert r.q[0] <= HI + 1e-9
        q_prev = r.q[0]
    assert max(abs(r.velocity[1]) for r in results) > 0.1
    before = h.snapshot(ctrl)
    res = h.step(ctrl)
    h.survived(ctrl, before, res, res.status if res.status.moves else Status.OK)


@fault("F14", "unnormalized", "zero", "ball-unnormalized")
def _f14(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Zero or unnormalized quaternion in free/ball qpos."""
    if variant == "ball-unnormalized":
        model = request.getfixturevalue("ball_arm")
        task = qpik.PostureTask(model, cost=1.0)
        ctrl = h.make(model, tasks=[task])
        task.set_target_from_configuration(ctrl.configuration)
        unit = np.array([math.cos(0.2), math.sin(0.2), 0.0, 0.0])  # 23 deg, inside the cone
        ctrl.sync(3.0 * unit)
        np.testing.assert_allclose(ctrl.q, unit, rtol=0, atol=1e-15)
        before = h.snapshot(ctrl)
        h.survived(ctrl, before, h.step(ctrl), Status.OK)
        return
    model = request.getfixturevalue("free_body")
    task = qpik.PostureTask(model, cost=1.0)
    ctrl = h.make(model, tasks=[task])
    task.set_target_from_configuration(ctrl.configuration)
    q = ctrl.q.copy()
    if variant == "unnormalized":
        q[3:7] = [2.0, 0.0, 0.0, 0.0]
        ctrl.sync(q)
        np.testing.assert_array_equal(ctrl.q[3:7], [1.0, 0.0, 0.0, 0.0])
        before = h.snapshot(ctrl)
        h.survived(ctrl, before, h.step(ctrl), Status.OK)
        return
    before = h.snapshot(ctrl)
    q[3:7] = 0.0
    with pytest.raises(qpik.InvalidState, match=r"quaternion q\[3:7\] has norm 0 < 1e-9"):
        ctrl.sync(q)
    h.survived(ctrl, before, None, None)


@fault("F15")
def _f15(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Non-finite velocity passed to integrate. qpik has no public integrate: the only
    integration is of the controller's own checked solution, and ``controller.q`` is
    read-only. The case is the backend handing the integrator an infinite velocity."""
    guard = request.getfixturevalue("guard")
    ctrl, _ = faulty_arm(h, planar, "daqp")
    with pytest.raises(ValueError, match="read-only"):
        ctrl.q[0] = np.nan
    h.run(ctrl, 2)
    h.plan.mode, h.plan.start = "inf", 2
    before = h.snapshot(ctrl)
    res = h.step(ctrl)
    assert guard == []
    h.survived(
        ctrl, before, res, Status.SOLVER_ERROR, message=r"faulty \(cold retry\): solution is not"
    )


@fault("F16", "in-backend", "in-commit", "in-backend-strict")
def _f16(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """KeyboardInterrupt inside a step: q is the old value with its kinematics, never a mix."""
    ctrl, (ft, _) = faulty_arm(h, planar, "daqp", strict=variant.endswith("strict"))
    center = ft.transform_target_to_world.translation()
    for k in range(3):
        moving_target(ft, k, center)
        h.step(ctrl)
    moving_target(ft, 3, center)
    before = h.snapshot(ctrl)
    if variant.startswith("in-backend"):
        h.plan.mode, h.plan.at = "interrupt", (3,)
        with pytest.raises(KeyboardInterrupt):
            ctrl.step(dt=DT)
    else:
        mp = request.getfixturevalue("monkeypatch")
        real = mujoco.mj_comPos
        armed = [True]

        def interrupted(m: Any, d: Any) -> None:
            real(m, d)
            if armed[0]:
                armed[0] = False
                raise KeyboardInterrupt

        mp.setattr(mujoco, "mj_comPos", interrupted)
        with pytest.raises(KeyboardInterrupt):
            ctrl.step(dt=DT)
        assert not armed[0]
    h.survived(ctrl, before, None, None)


# ============================================================================= C. Model


@fault("F17")
def _f17(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Model without joint limits: works, logs once which joints are unbounded, velocity
    limits (qpik's default pi rad/s) still apply."""
    model = mujoco.MjModel.from_xml_string(UNLIMITED_XML)
    ft = qpik.FrameTask("ee", "site", 1.0, 0.0)
    ctrl = h.make(model, tasks=[ft], q0=np.array([0.2, 0.8]))
    notes = [r.getMessage() for r in h.caplog.records if "no position range" in r.getMessage()]
    assert notes == ["2 joint(s) have no position range (velocity limits still apply): a, b"]
    ft.set_target(position=[-0.3, -0.6, 0.0])
    results = h.run(ctrl, 100)
    assert all(np.abs(r.velocity).max() <= math.pi + 1e-9 for r in results)
    assert max(np.abs(r.velocity).max() for r in results) > 0.5 * math.pi
    before = h.snapshot(ctrl)
    res = h.step(ctrl)
    h.survived(ctrl, before, res, res.status if res.status.moves else Status.OK)


@fault("F18", per_backend=True)
def _f18(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Free body, target 3.7 m away: base twist bounded by the default floating-base limit
    (1 m/s per body-frame axis, 3 rad/s), quaternion unit on every tick."""
    model = request.getfixturevalue("free_body")
    ft = qpik.FrameTask("center", "site", 1.0, 1.0)
    ctrl = h.make(model, tasks=[ft], solver=backend)
    ft.set_target(
        mink.SE3.from_rotation_and_translation(
            mink.SO3.from_rpy_radians(1.0, -0.5, 2.0), np.array([3.0, 2.0, 1.3])
        )
    )
    results = h.run(ctrl, 150)
    for r in results:
        R = ctrl.configuration.data.xmat[1].reshape(3, 3)
        assert np.abs(r.velocity[3:]).max() <= 3.0 + 1e-9
        # The limit's rows bound the body-frame linear velocity, as the previous tick saw it.
        assert np.linalg.norm(r.velocity[:3]) <= math.sqrt(3) * 1.0 + 1e-6
        assert abs(np.linalg.norm(r.q[3:7]) - 1.0) < 1e-12
        del R
    assert max(np.linalg.norm(r.velocity[:3]) for r in results) > 0.9
    before = h.snapshot(ctrl)
    res = h.step(ctrl)
    h.survived(ctrl, before, res, res.status if res.status.moves else Status.OK)


@fault("F19", "xml-nan", "inf-range")
def _f19(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """NaN (or inf) in a joint range: ModelError at construction."""
    if variant == "xml-nan":
        # MuJoCo logs its NaN warning to MUJOCO_LOG.TXT in the working directory.
        request.getfixturevalue("monkeypatch").chdir(request.getfixturevalue("tmp_path"))
        xml = UNLIMITED_XML.replace('name="a" type="hinge"', 'name="a" type="hinge" range="nan 1"')
        model = mujoco.MjModel.from_xml_string(xml)
        match = r"joint 'a' has non-finite range \[nan, "
    else:
        model = qpik.load_model("planar_2link")
        model.jnt_range[1] = [-np.inf, 1.0]
        match = r"joint 'joint2' has non-finite range \[-inf, 1\.0\]"
    with pytest.raises(qpik.ModelError, match=match):
        h.make(model, tasks=[qpik.PostureTask(model, cost=1.0)])


@fault("F20", per_backend=True, marks=(pytest.mark.slow,))
def _f20(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Ball joint limited to a 45 deg cone, target outside it and circling, 1000 ticks:
    the angle stays within the cone up to the second-order error of one tick."""
    model = request.getfixturevalue("ball_arm")
    ft = qpik.FrameTask("tip", "site", 1.0, 0.0)
    ctrl = h.make(model, tasks=[ft, qpik.PostureTask(model, cost=1e-3)], solver=backend)
    ctrl.tasks[1].set_target_from_configuration(ctrl.configuration)
    max_angle = math.radians(45.0)
    # The cone row bounds the rotation along the current axis only (first order, see
    # mink.ConfigurationLimit): a tick rotating perpendicular to it, by at most
    # b = sqrt(3) * pi * dt (the default per-axis limit of pi rad/s), reaches the angle
    # c with cos(c / 2) = cos(a / 2) cos(b / 2). That is the bound, plus solver tolerance.
    # Once beyond, the row pulls back only the limit's gain (0.95) of the excess per
    # tick while the next perpendicular step adds the same overshoot again: the excess
    # settles at overshoot / gain.
    b = math.sqrt(3.0) * math.pi * DT
    overshoot = 2.0 * math.acos(math.cos(max_angle / 2) * math.cos(b / 2)) - max_angle
    bound = max_angle + overshoot / ctrl.limits[0].gain
    worst = 0.0
    for k in range(1000):
        a = 0.3 * k * DT
        ft.set_target(position=[0.5 * math.cos(a), 0.5 * math.sin(a), 0.0])
        r = h.step(ctrl)
        assert r.status.moves, r.message
        worst = max(worst, 2.0 * math.acos(min(1.0, abs(r.q[0]))))
    request.node.user_properties.append(("ball_overshoot_rad", worst - max_angle))
    assert worst <= bound + 1e-9, (math.degrees(worst), math.degrees(bound))
    assert worst >= max_angle - 1e-3  # it does press against the cone


@fault("F21", "posture", "limit", "same-size-other-names")
def _f21(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Task or limit built from another model: ModelMismatch at construction."""
    other = qpik.load_model("planar_3link")
    if variant == "posture":
        with pytest.raises(qpik.ModelMismatch, match=r"nq=3, nv=3; the controller's model"):
            h.make(planar, tasks=[qpik.PostureTask(other, cost=1.0)])
    elif variant == "limit":
        with pytest.raises(qpik.ModelMismatch, match=r"limits\[0\] \(ConfigurationLimit\)"):
            h.make(
                planar,
                tasks=[qpik.PostureTask(planar.model, cost=1.0)],
                limits=[mink.ConfigurationLimit(other)],
            )
    else:
        same = mujoco.MjModel.from_xml_string(UNLIMITED_XML)
        with pytest.raises(
            qpik.ModelMismatch, match=r"joints \['a', 'b'\].*\['joint1', 'joint2'\]"
        ):
            h.make(
                planar,
                tasks=[qpik.PostureTask(planar.model, cost=1.0)],
                limits=[mink.ConfigurationLimit(same)],
            )


@fault("F22", "missing-file", "missing-mesh")
def _f22(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A model file that is missing or does not compile: ModelError naming it."""
    if variant == "missing-file":
        with pytest.raises(
            qpik.ModelError, match=r"model file 'no/such/robot\.xml' does not exist"
        ):
            qpik.load_model("no/such/robot.xml")
    else:
        path = request.getfixturevalue("tmp_path") / "bad.xml"
        path.write_text("<mujoco><worldbody><geom type='mesh' mesh='gone'/></worldbody></mujoco>")
        with pytest.raises(qpik.ModelError, match=r"bad\.xml: MuJoCo could not compile.*'gone'"):
            qpik.load_model(path)


@fault("F23")
def _f23(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A model with nothing to move."""
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom size='1'/></worldbody></mujoco>"
    )
    with pytest.raises(qpik.ModelError, match="no degrees of freedom: nothing to control"):
        h.make(model, tasks=[mink.DampingTask(model, cost=1.0)])


# ============================================================================ D. Timing


@fault("F24", "zero", "negative", "nan", "inf")
def _f24(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """dt <= 0, NaN or inf: InvalidInput, nothing changes."""
    ctrl, _ = arm(h, planar)
    h.run(ctrl, 2)
    before = h.snapshot(ctrl)
    dt = {"zero": 0.0, "negative": -0.01, "nan": math.nan, "inf": math.inf}[variant]
    with pytest.raises(qpik.InvalidInput, match="dt must be positive and finite"):
        ctrl.step(dt=dt)
    h.survived(ctrl, before, None, None)


@fault("F25")
def _f25(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A 2 s dt after a pause: clamped to max_dt, flagged, velocity limits hold."""
    ctrl, (ft, _) = arm(h, planar, max_dt=0.05)
    ft.set_target(position=ee_at(planar, [-1.0, 0.4]))
    q = ctrl.q.copy()
    res = h.step(ctrl, 2.0)
    assert res.overrun
    assert res.dt == 0.05
    assert ctrl.overruns == 1
    assert np.abs(res.velocity).max() <= VMAX + 1e-9
    assert np.abs(res.q - q).max() <= VMAX * 0.05 + 1e-9
    nxt = h.step(ctrl)
    assert not nxt.overrun
    assert nxt.dt == DT
    assert ctrl.overruns == 1
    before = h.snapshot(ctrl)
    h.survived(ctrl, before, h.step(ctrl), Status.OK)


@fault("F26")
def _f26(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A backend that takes twice the period on two ticks: flagged, counted, one warning,
    no catch-up burst."""
    # Ticks of a few microseconds against a 0.25 s period: only the slowed ones overrun,
    # however busy the machine.
    ctrl, (ft, _) = faulty_arm(h, planar, "daqp", period=0.25)
    center = ft.transform_target_to_world.translation()
    h.plan.mode, h.plan.at, h.plan.sleep = "slow", (3, 4), 0.5
    results = []
    for k in range(8):
        moving_target(ft, k, center)
        results.append(h.step(ctrl))
    assert [r.overrun for r in results] == [False] * 3 + [True] * 2 + [False] * 3
    assert ctrl.overruns == 2
    assert all(r.status is Status.OK for r in results)
    for prev, r in itertools.pairwise(results):
        assert np.abs(r.q - prev.q).max() <= VMAX * DT + 1e-12
    warned = [r for r in h.caplog.records if r.msg.startswith("qpik tick overrun")]
    assert len(warned) == 1
    before = h.snapshot(ctrl)
    h.survived(ctrl, before, h.step(ctrl), Status.OK)


@fault("F27", "decrease", "equal", "nan", "first-without-dt", "monotonic-clock")
def _f27(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Timestamps (``step(t=...)``) must increase: InvalidInput, nothing changes."""
    ctrl, _ = arm(h, planar)
    if variant == "first-without-dt":
        before = h.snapshot(ctrl)
        with pytest.raises(qpik.InvalidInput, match=r"first step\(t=\.\.\.\) needs dt="):
            ctrl.step(t=5.0)
        h.survived(ctrl, before, None, None)
        return
    if variant == "monotonic-clock":
        t0 = time.monotonic()
        first = h.step(ctrl, DT, t=t0)
        nxt = h.step(ctrl, None, t=t0 + 0.02)
        assert first.dt == DT
        assert nxt.dt == pytest.approx(0.02, abs=1e-12)
        return
    h.step(ctrl, DT, t=1.0)
    h.step(ctrl, None, t=1.01)
    before = h.snapshot(ctrl)
    t, match = {
        "decrease": (1.005, r"timestamps must increase: t = 1\.005 s after t = 1\.01 s"),
        "equal": (1.01, r"timestamps must increase: t = 1\.01 s after t = 1\.01 s"),
        "nan": (math.nan, r"t must be finite, got nan"),
    }[variant]
    with pytest.raises(qpik.InvalidInput, match=match):
        ctrl.step(t=t)
    h.survived(ctrl, before, None, None)
    assert h.step(ctrl, None, t=1.02).dt == pytest.approx(0.01, abs=1e-12)  # from t = 1.01


# ======================================================================= E. QP backend


@fault("F28", "unknown", "missing-package", "hidden-builtin", "hidden-fallback")
def _f28(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Backend not installed: BackendUnavailable at construction, with the installed ones
    and a pip hint."""
    tasks = [qpik.PostureTask(planar.model, cost=1.0)]
    mp = request.getfixturevalue("monkeypatch")
    if variant == "unknown":
        with pytest.raises(
            qpik.BackendUnavailable, match=r"unknown QP backend 'cvxopt'.*Installed backends: daqp"
        ):
            h.make(planar, tasks=tasks, solver="cvxopt")
    elif variant == "missing-package":
        qpik.register_backend("cvxopt", lambda n, **kw: None, module="qpik_no_such_module")
        request.addfinalizer(lambda: qpik.unregister_backend("cvxopt"))
        with pytest.raises(
            qpik.BackendUnavailable, match=r"'cvxopt' is not installed: pip install qpik_no_such"
        ):
            h.make(planar, tasks=tasks, solver="cvxopt")
    else:
        from qpik.ik.backends import registry as _backends

        real = _backends._installed
        mp.setattr(_backends, "_installed", lambda e: e.module != "osqp" and real(e))
        kw = {"solver": "osqp"} if variant == "hidden-builtin" else {"fallback": ("osqp",)}
        with pytest.raises(
            qpik.BackendUnavailable, match=r"'osqp' is not installed: pip install osqp\. Installed"
        ):
            h.make(planar, tasks=tasks, **kw)


@fault("F29", "unknown-key", "out-of-range", per_backend=True)
def _f29(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Unknown or out-of-range backend setting: BackendConfigError at construction."""
    tasks = [qpik.PostureTask(planar.model, cost=1.0)]
    if variant == "unknown-key":
        with pytest.raises(qpik.BackendConfigError, match=rf"unknown {backend} setting 'bogus'"):
            h.make(planar, tasks=tasks, solver=backend, solver_settings={"bogus": 3})
        return
    key = {"daqp": "primal_tol", "osqp": "eps_abs", "proxqp": "eps_abs"}.get(backend)
    if key is None:
        pytest.skip(f"{backend} has no numeric settings to put out of range")
    with pytest.raises(
        qpik.BackendConfigError, match=rf"{backend} setting {key}=-1 is out of range"
    ):
        h.make(planar, tasks=tasks, solver=backend, solver_settings={key: -1})


@fault("F30", "equalities-relaxed", "equalities-hold", "limit-excludes-hold", per_backend=True)
def _f30(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Infeasible QP: relaxed (RELAXED, naming the unmet constraints) or held (INFEASIBLE,
    naming the conflicting constraints or limits)."""
    if variant == "limit-excludes-hold":
        limits = [*qpik.default_limits(planar.model, velocity_limits=planar.velocity_limits)]
        ctrl, _ = arm(h, planar, backend, limits=[*limits, ConflictingLimit(2)])
        before = h.snapshot(ctrl)
        h.survived(
            ctrl,
            before,
            h.step(ctrl),
            Status.INFEASIBLE,
            message=r"limits\[2\] \(ConflictingLimit\) excludes v = 0",
            nominal=False,
        )
        return
    home = planar.keyframe("home")
    a, b = qpik.PostureTask(planar.model, cost=1.0), qpik.PostureTask(planar.model, cost=1.0)
    a.set_target(home + np.array([0.2, 0.0]))
    b.set_target(home - np.array([0.2, 0.0]))
    relax = variant == "equalities-relaxed"
    ctrl, _ = arm(h, planar, backend, constraints=[a, b], relax_constraints=relax)
    # arm() set every task's target from the configuration; restore the conflict.
    a.set_target(home + np.array([0.2, 0.0]))
    b.set_target(home - np.array([0.2, 0.0]))
    before = h.snapshot(ctrl)
    res = h.step(ctrl)
    names = ("constraints[0] (PostureTask)", "constraints[1] (PostureTask)")
    assert res.unmet_constraints == names
    if relax:
        h.survived(
            ctrl,
            before,
            res,
            Status.RELAXED,
            message=r"relaxed into objectives, unmet: constraints\[0\] \(PostureTask\) residual",
            nominal=False,
        )
        assert abs(res.velocity[0]) < 1e-3 * VMAX  # the two targets pull equally
    else:
        h.survived(
            ctrl,
            before,
            res,
            Status.INFEASIBLE,
            message=r"cannot be met together: constraints\[0\] \(PostureTask\) residual",
            nominal=False,
        )


@fault(
    "F31",
    "nan",
    "inf",
    "short",
    "none",
    "transient",
    "real-nan-input",
    per_backend=("real-nan-input",),
)
def _f31(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A backend reporting success with a NaN, infinite or wrongly sized solution."""
    if variant == "real-nan-input":
        # daqp and quadprog report success on NaN data: the data never reaches them.
        ctrl, (ft, _) = faulty_arm(h, planar, backend, task=mink.FrameTask)
        good = ft.transform_target_to_world.copy()
        ft.set_target(mink.SE3(wxyz_xyz=np.array([np.nan, 0, 0, 0, 0, 0, 0])))
        before = h.snapshot(ctrl)
        calls = h.plan.instances[0].calls
        res = h.step(ctrl)
        assert h.plan.instances[0].calls == calls
        h.survived(ctrl, before, res, Status.INVALID_STATE, heal=lambda: ft.set_target(good))
        return
    ctrl, _ = faulty_arm(h, planar, "daqp")
    h.run(ctrl, 2)
    if variant == "transient":
        # One bad answer: the retry from cold (step 1 of the fallback) succeeds.
        h.plan.mode, h.plan.at = "nan", (2,)
        before = h.snapshot(ctrl)
        res = h.step(ctrl)
        assert res.backend == "faulty"
        assert res.attempts == (("faulty", Status.SOLVER_ERROR, "faulty: solution is not finite"),)
        h.survived(ctrl, before, res, Status.FALLBACK, message="faulty: solution is not finite")
        return
    h.plan.mode, h.plan.start = variant, 2
    before = h.snapshot(ctrl)
    message = {
        "nan": r"faulty \(cold retry\): solution is not finite",
        "inf": r"faulty \(cold retry\): solution is not finite",
        "short": r"faulty \(cold retry\): solution has shape \(1,\), expected \(2,\)",
        "none": r"faulty \(cold retry\): solution has shape None, expected \(2,\)",
    }[variant]
    res = h.step(ctrl)
    assert [a[0] for a in res.attempts] == ["faulty", "faulty (cold retry)"]
    h.survived(ctrl, before, res, Status.SOLVER_ERROR, message=message)
    assert h.plan.instances[0].resets >= 2  # its warm start was dropped after each


@fault("F32", "double", "real-infeasible", per_backend=("real-infeasible",))
def _f32(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A backend reporting failure but returning an iterate (osqp: x ~ 2.1e9): x ignored."""
    if variant == "real-infeasible":
        limits = [*qpik.default_limits(planar.model, velocity_limits=planar.velocity_limits)]
        ctrl, _ = arm(h, planar, backend, limits=[*limits, ConflictingLimit(2)])
        before = h.snapshot(ctrl)
        res = h.step(ctrl)
        h.survived(ctrl, before, res, Status.INFEASIBLE, nominal=False)
        return
    ctrl, _ = faulty_arm(h, planar, "daqp")
    h.run(ctrl, 2)
    h.plan.mode, h.plan.start = "fail_with_x", 2
    before = h.snapshot(ctrl)
    # Holding still is feasible here, so a backend that finds no solution has failed.
    h.survived(
        ctrl,
        before,
        h.step(ctrl),
        Status.SOLVER_ERROR,
        message=r"no solution \(injected fail_with_x\); but holding still satisfies every",
    )


@fault(
    "F33",
    "raise-hold",
    "osqp-exception",
    "strict-chain",
    "fallback",
    "latch",
    per_backend=("fallback",),
)
def _f33(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A backend raising mid-run: SolverError wrapped, SOLVER_ERROR and hold; a fallback
    chain takes over (FALLBACK); K consecutive failures latch until reset()."""
    if variant == "fallback":
        ctrl, _ = faulty_arm(h, planar, "daqp", fallback=(backend,))
        h.run(ctrl, 3)
        h.plan.mode, h.plan.start = "raise", 3
        before = h.snapshot(ctrl)
        res = h.step(ctrl)
        assert res.backend == backend
        assert [(a[0], a[1]) for a in res.attempts] == [
            ("faulty", Status.SOLVER_ERROR),
            ("faulty (cold retry)", Status.SOLVER_ERROR),
        ]
        nxt = h.survived(
            ctrl, before, res, Status.FALLBACK, message=r"faulty raised RuntimeError: injected"
        )
        assert nxt is not None
        assert nxt.status is Status.OK
        return
    if variant == "latch":
        ctrl, _ = faulty_arm(h, planar, "daqp", latch_after=5)
        h.plan.mode, h.plan.start = "raise", 0
        results = h.run(ctrl, 4)
        assert [r.status for r in results] == [Status.SOLVER_ERROR] * 4
        assert not ctrl.latched
        fifth = h.step(ctrl)
        assert fifth.status is Status.SOLVER_ERROR
        assert ctrl.latched
        assert fifth.message.endswith("(latched after 5 consecutive failures)")
        h.plan.heal()
        before = h.snapshot(ctrl)
        held = h.step(ctrl)  # healed, but latched until reset()
        h.survived(ctrl, before, held, Status.FAULT_LATCHED, message=r"call reset\(\)")
        return
    exc = RuntimeError
    if variant == "osqp-exception":
        osqp = pytest.importorskip("osqp")
        exc = osqp.OSQPException
    ctrl, _ = faulty_arm(h, planar, "daqp", strict=variant == "strict-chain")
    h.run(ctrl, 3)
    h.plan.mode, h.plan.start, h.plan.exc = "raise", 3, exc
    before = h.snapshot(ctrl)
    if variant == "strict-chain":
        with pytest.raises(qpik.StepFailed, match=r"SOLVER_ERROR: .*injected") as info:
            ctrl.step(dt=DT)
        assert isinstance(info.value.__cause__, qpik.SolverError)
        assert isinstance(info.value.__cause__.__cause__, RuntimeError)
        assert info.value.__cause__.problem is not None  # the QP, for post-mortem
        h._seq[id(ctrl)].append((Status.SOLVER_ERROR, False))
        h.survived(ctrl, before, None, None)
        return
    name = exc.__name__
    h.survived(
        ctrl, before, h.step(ctrl), Status.SOLVER_ERROR, message=rf"faulty raised {name}: injected"
    )


@fault("F34", "violate", "garbage", "osqp-loose")
def _f34(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Inaccurate solution: post-checked against the bounds and rows; INACCURATE, hold."""
    if variant == "osqp-loose":
        if "osqp" not in BACKENDS:
            pytest.skip("osqp is not installed")
        # Without the exact refinement, which would make the loose answer exact.
        settings = {"eps_abs": 1e-1, "eps_rel": 1e-1, "polishing": False, "refine": False}
        ctrl, (ft,) = arm(h, planar, "osqp", solver_settings=settings, posture=None)
        ft.set_target(position=[2.0, 1.0, 0.0])
        seen = set()
        for _ in range(100):
            q = ctrl.q.copy()
            r = h.step(ctrl)
            if r.status.moves:
                lb, ub = r._bounds  # type: ignore[misc]
                assert np.all(r.velocity >= lb)
                assert np.all(r.velocity <= ub)
            else:
                # INACCURATE, and FAULT_LATCHED once 50 ticks in a row were.
                assert r.status in (Status.INACCURATE, Status.FAULT_LATCHED), r.message
                assert ctrl.q.tobytes() == q.tobytes()
                seen.add(r.status)
        assert Status.INACCURATE in seen  # osqp at eps 0.1 violates the limits, caught
        return
    ctrl, _ = faulty_arm(h, planar, "daqp")
    h.run(ctrl, 2)
    h.plan.mode, h.plan.start = variant, 2
    before = h.snapshot(ctrl)
    h.survived(
        ctrl,
        before,
        h.step(ctrl),
        Status.INACCURATE,
        message=r"faulty \(cold retry\): solution violates its bounds by",
    )


@fault("F35", "nan-limit-row", "nan-q-with-posture", "nan-q-bounds-only", per_backend=True)
def _f35(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """NaN in h (a limit), or in q written past sync() (which validates): caught before the
    backend (which would drop the row) and before MuJoCo; the last valid q is restored.
    With only a frame task, a NaN joint position shows up in its bounds alone: the backend
    then solves once without that bound and its answer is rejected (the controller does
    not pay a per-tick bounds check for a write its API forbids)."""
    guard = request.getfixturevalue("guard")
    h.plan.inner = backend
    if variant == "nan-limit-row":
        limits = [*qpik.default_limits(planar.model, velocity_limits=planar.velocity_limits)]
        ctrl, _ = arm(h, planar, "faulty", limits=[*limits, NanLimit(2)])
        before = h.snapshot(ctrl)
        res = h.step(ctrl)
        assert h.plan.instances[0].calls == 0
        h.survived(
            ctrl,
            before,
            res,
            Status.INVALID_STATE,
            message=r"inequality rows of the limits \(G, h\)",
            nominal=False,
        )
        return
    with_posture = variant == "nan-q-with-posture"
    ctrl, _ = arm(h, planar, "faulty", posture=1e-2 if with_posture else None)
    h.run(ctrl, 2)
    good = ctrl.q.copy()
    before = h.snapshot(ctrl)
    ctrl.configuration.data.qpos[0] = np.nan  # what the docs forbid: not through sync()
    calls = h.plan.instances[0].calls
    res = h.step(ctrl)
    if with_posture:
        assert h.plan.instances[0].calls == calls
    assert guard == []
    assert re.search(r"q\[0\] = nan \(the configuration\).*restored the last valid", res.message)
    np.testing.assert_array_equal(ctrl.q, good)
    h.survived(ctrl, before, res, Status.INVALID_STATE)


@fault("F36", "quadprog-damping-0", "default-damping", per_backend=("default-damping",))
def _f36(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Rank-deficient task Jacobian: the default damping keeps H positive definite on every
    backend; damping=0 with quadprog raises at construction."""
    three = qpik.load_robot("planar_3link")
    # 3 dofs, 2 independent rows (the z row is 0); no LM damping to make H regular.
    ft = qpik.FrameTask("ee", "site", 1.0, 0.0, lm_damping=0.0)
    ft.set_target(position=[0.5, 0.5, 0.0])
    q0 = three.keyframe("home")
    if variant == "quadprog-damping-0":
        if "quadprog" not in BACKENDS:
            pytest.skip("quadprog is not installed")
        with pytest.raises(qpik.InvalidInput, match="quadprog needs a positive-definite Hessian"):
            h.make(three, tasks=[ft], solver="quadprog", damping=0.0, q0=q0)
        return
    ctrl = h.make(three, tasks=[ft], solver=backend, q0=q0)
    results = h.run(ctrl, 100)
    assert all(r.status.moves for r in results), {r.status for r in results}
    assert all(np.abs(r.velocity).max() <= math.pi + 1e-9 for r in results)
    before = h.snapshot(ctrl)
    res = h.step(ctrl)
    # No I5 here: with H of rank 2 plus 1e-12 I, the null-space part of the minimizer is
    # not determined to better than ~0.1 rad/s in floating point, so a warm-started and a
    # fresh solve legitimately differ there (they agree in task space).
    h.survived(ctrl, before, res, res.status, nominal=False)


@fault("F37", "failure-as-status", "failure-as-exception", "no-future-warning", "pinned")
def _f37(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Backends that report failure by status or by exception both give a status; no
    backend deprecation warning escapes; installed versions satisfy pyproject's pins."""
    if variant == "pinned":
        _check_pins()
        return
    if variant == "no-future-warning":
        if "osqp" not in BACKENDS:
            pytest.skip("osqp is not installed")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            limits = [*qpik.default_limits(planar.model, velocity_limits=planar.velocity_limits)]
            ctrl, _ = arm(h, planar, "osqp", limits=[*limits, ConflictingLimit(2)])
            res = h.step(ctrl)
        assert res.status is Status.INFEASIBLE
        return
    ctrl, _ = faulty_arm(h, planar, "daqp")
    h.run(ctrl, 2)
    mode = "infeasible" if variant == "failure-as-status" else "raise"
    h.plan.mode, h.plan.start = mode, 2
    before = h.snapshot(ctrl)
    h.survived(ctrl, before, h.step(ctrl), Status.SOLVER_ERROR, message="faulty")


def _check_pins() -> None:
    import importlib.metadata as md

    import tomllib

    from conftest import REPO

    requirements = pytest.importorskip("packaging.requirements")
    deps = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    for line in deps:
        req = requirements.Requirement(line)
        if req.marker is not None and not req.marker.evaluate():
            continue
        version = md.version(req.name)
        assert req.specifier.contains(version, prereleases=True), (req.name, version, line)


# ================================================================ F. Numerics, long runs


@fault("F38", per_backend=True, marks=(pytest.mark.slow,))
def _f38(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """1000 ticks at the exact singularity (stretched arm, target 2 m along it): finite,
    no drift, STUCK within stuck_ticks, recovers when the target moves."""
    ctrl, (ft,) = arm(h, planar, backend, q0=[0.0, 0.0], posture=None)
    ft.set_target(position=[2.0, 0.0, 0.0])
    results = h.run(ctrl, 1000)
    assert np.abs(ctrl.q).max() < 1e-9
    first = next(i for i, r in enumerate(results) if r.status is Status.STUCK)
    assert first == ctrl.stuck_ticks - 1
    assert all(r.status is Status.STUCK for r in results[first:])
    ft.set_target(position=[0.3, 0.5, 0.0])
    before = h.snapshot(ctrl)
    res = h.step(ctrl)
    h.survived(ctrl, before, res, Status.OK, nominal=False)
    after = h.run(ctrl, 200)
    assert after[-1].status is Status.OK
    np.testing.assert_allclose(ee_at(planar, ctrl.q), [0.3, 0.5, 0.0], atol=1e-3)


@fault("F39", per_backend=True, marks=(pytest.mark.slow,))
def _f39(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """1000 ticks near the singularity, unreachable target, no LM damping (892 rad/s and
    wind-up in mink without limits): |v| within the limit on every tick, q in range."""
    ctrl, (ft,) = arm(h, planar, backend, q0=[0.0, 1e-3], task=mink.FrameTask, lm=0.0, posture=None)
    ft.set_target(mink.SE3.from_translation(np.array([1.5, 0.3, 0.0])))
    for r in h.run(ctrl, 1000):
        assert np.abs(r.velocity).max() <= VMAX + 1e-9
        assert np.abs(r.q).max() <= HI + 1e-9
    before = h.snapshot(ctrl)
    res = h.step(ctrl)
    h.survived(ctrl, before, res, res.status, nominal=False)


@fault("F40", per_backend=True)
def _f40(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Costs 1e12 next to 1e-3: a construction warning, and finite commands."""
    ft = qpik.FrameTask("ee", "site", 1e12, 0.0)
    pt = qpik.PostureTask(planar.model, cost=1e-3)
    ctrl = h.make(planar, tasks=[ft, pt], solver=backend, q0=planar.keyframe("home"))
    warned = [r.getMessage() for r in h.caplog.records if "task costs span" in r.getMessage()]
    assert len(warned) == 1, warned
    assert "1e+15" in warned[0], warned
    pt.set_target_from_configuration(ctrl.configuration)
    ft.set_target(position=ee_at(planar, [0.5, 1.0]))
    for r in h.run(ctrl, 50):
        assert np.abs(r.q).max() <= HI + 1e-9
        assert np.abs(r.velocity).max() <= VMAX + 1e-9
    h.check_logs()


@fault(
    "F41",
    "cost",
    "gain",
    "lm-damping",
    "mink-nan-lm-damping",
    "damping",
    "velocity-limit",
    "gain-setter",
)
def _f41(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Invalid task or limit parameters raise at construction, naming parameter and value."""
    m = planar.model
    if variant == "cost":
        for bad, text in (
            (-1.0, r"position_cost\[0\] = -1\.0 must be >= 0"),
            (math.nan, r"position_cost\[0\] = nan is not finite"),
        ):
            with pytest.raises(qpik.InvalidInput, match=text):
                qpik.FrameTask("ee", "site", bad, 1.0)
        with pytest.raises(qpik.InvalidInput, match=r"PostureTask: cost\[0\] = nan is not finite"):
            qpik.PostureTask(m, cost=math.nan)
        with pytest.raises(qpik.InvalidInput, match=r"ComTask: cost\[0\] = -2\.0 must be >= 0"):
            qpik.ComTask(cost=-2.0)
    elif variant == "gain":
        for bad in (2.0, -0.1, math.nan):
            with pytest.raises(qpik.InvalidInput, match=rf"gain must be in \[0, 1\], got {bad}"):
                qpik.FrameTask("ee", "site", 1.0, 1.0, gain=bad)
    elif variant == "lm-damping":
        for bad in (-1.0, math.nan):
            with pytest.raises(qpik.InvalidInput, match=rf"lm_damping must be finite .*{bad}"):
                qpik.FrameTask("ee", "site", 1.0, 1.0, lm_damping=bad)
    elif variant == "mink-nan-lm-damping":
        task = mink.FrameTask("ee", "site", 1.0, 1.0, lm_damping=math.nan)  # mink accepts it
        with pytest.raises(qpik.InvalidInput, match=r"lm_damping must be finite and >= 0, got nan"):
            h.make(planar, tasks=[task])
    elif variant == "damping":
        for bad in (-1.0, math.nan):
            with pytest.raises(
                qpik.InvalidInput, match=rf"damping must be finite and >= 0, got {bad}"
            ):
                h.make(planar, tasks=[qpik.PostureTask(m, 1.0)], damping=bad)
    elif variant == "velocity-limit":
        for bad in (0.0, -1.0, math.nan):
            with pytest.raises(qpik.InvalidInput, match="velocity limits must be positive"):
                h.make(
                    planar,
                    tasks=[qpik.PostureTask(m, 1.0)],
                    limits=[mink.VelocityLimit(m, {"joint1": bad})],  # mink accepts it
                )
            with pytest.raises(qpik.InvalidInput, match="velocity limit of joint 'joint1'"):
                qpik.default_limits(m, velocity_limits={"joint1": bad})
    else:
        ctrl, (ft, _) = arm(h, planar)
        before = h.snapshot(ctrl)
        with pytest.raises(qpik.InvalidInput, match=r"gain must be in \[0, 1\], got 1\.5"):
            ft.gain = 1.5
        with pytest.raises(qpik.InvalidInput, match=r"lm_damping must be finite"):
            ft.lm_damping = -3
        h.survived(ctrl, before, h.step(ctrl), Status.OK)


@fault("F42")
def _f42(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Soak, reduced (1e4 timed + 2e3 traced ticks): tests/test_soak.py runs 1e5 ticks in
    the default run and 1e6 ticks with ``-m soak``."""
    from test_soak import soak

    report = soak(10_000, traced=2_000)
    assert report.ok, report


@fault("F43", per_backend=True)
def _f43(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """The same inputs twice (fresh controllers, fresh tasks): bitwise-identical outputs."""
    runs = []
    for _ in range(2):
        ctrl, (ft, _) = arm(h, planar, backend)
        center = ft.transform_target_to_world.translation()
        out = []
        for k in range(200):
            moving_target(ft, k, center)
            r = h.step(ctrl)
            out.append((r.status, r.velocity.tobytes(), r.q.tobytes()))
        runs.append(out)
    assert runs[0] == runs[1]


# ====================================================================== G. Spec files


def _spec_loader() -> Any:
    # Part of the public API: a rename must fail these cases, not skip them.
    return qpik.loads_spec


_SPEC = """
description = "fault test"
model = "planar_2link"
keyframe = "home"

[run]
rate = 100.0
duration = 1.0

[solver]
name = "daqp"

[[tasks]]
name = "ee"
type = "position"
frame = "ee"
position_cost = 1.0

[tasks.target]
type = "static"
"""


@fault("F44", "task-key", "top-key")
def _f44(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Unknown key or typo: SpecError with the key path and a suggestion, before any tick."""
    loads = _spec_loader()
    if variant == "task-key":
        text = _SPEC.replace("position_cost = 1.0", "postion_cost = 1.0")
        match = r"x\.toml: tasks\[0\]\.postion_cost: unknown key; did you mean 'position_cost'\?"
    else:
        text = _SPEC.replace('model = "planar_2link"', 'model = "planar_2link"\nmodle = 1')
        match = r"x\.toml: modle: unknown key; did you mean 'model'\?"
    with pytest.raises(qpik.SpecError, match=match):
        loads(text, source="tasks/x.toml")


@fault("F45", "model", "frame", "backend")
def _f45(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Spec naming a missing model, frame or backend: SpecError with the available names."""
    loads = _spec_loader()
    text, match = {
        "model": (_SPEC.replace('"planar_2link"', '"g2"'), r"model.*'g2'.*planar_2link"),
        "frame": (_SPEC.replace('frame = "ee"', 'frame = "eef"'), r"tasks\[0\].*'eef'.*'ee'"),
        "backend": (_SPEC.replace('name = "daqp"', 'name = "cvxopt"'), r"solver.*'cvxopt'.*daqp"),
    }[variant]
    with pytest.raises(qpik.SpecError, match=match):
        loads(text, source="tasks/x.toml")


@fault("F46", "duration", "rate", "gain")
def _f46(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Out-of-range spec values: SpecError naming the key path."""
    loads = _spec_loader()
    text, match = {
        "duration": (_SPEC.replace("duration = 1.0", "duration = 0.0"), r"run\.duration"),
        "rate": (_SPEC.replace("rate = 100.0", "rate = 0.0"), r"run\.rate"),
        "gain": (
            _SPEC.replace("position_cost = 1.0", "position_cost = 1.0\ngain = 2.0"),
            r"tasks\[0\]\.gain",
        ),
    }[variant]
    with pytest.raises(qpik.SpecError, match=match):
        loads(text, source="tasks/x.toml")


# ============================================ G'. Hostile spec and CLI input (issue 19)
# F47-F54: cases found by a hostile user (mutated specs, CLI misuse); see
# docs/reliability.md. Each exits through SpecError/InvalidInput with one short line.


def _cli(request: Any, *argv: str) -> tuple[int, str]:
    """``qpik argv`` in-process: (exit code, stderr); asserts the one-line contract."""
    from qpik import cli

    capsys = request.getfixturevalue("capsys")
    capsys.readouterr()
    code = cli.main(list(argv))
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if code != 0:
        assert err.count("\n") == 1, err
        assert len(err) <= 301, len(err)
    return code, err


def _spec_file(request: Any, text: str, name: str = "x.toml") -> str:
    path = request.getfixturevalue("tmp_path") / name
    path.write_text(text)
    return str(path)


def _shipped_text(name: str) -> str:
    from qpik.experiment.specfile import shipped_specs

    return shipped_specs()[name].read_text()


@fault("F47", "validate", "bind")
def _f47(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A posture task with an 'offset' target and no 'joints': SpecError on the missing
    key (was a numpy broadcast ValueError (7,) (3,)); the target itself refuses a
    3-vector offset on a posture instead of broadcasting it."""
    if variant == "validate":
        text = _shipped_text("panda_circle").replace(
            "cost = 1e-2", 'cost = 1e-2\n[tasks.target]\ntype = "offset"'
        )
        code, err = _cli(request, "validate", _spec_file(request, text))
        assert code == 2
        assert re.search(r"x\.toml: tasks\[1\]\.target\.joints: missing required key", err), err
    else:
        from qpik.experiment.targets import Offset

        with pytest.raises(qpik.InvalidInput, match=r"takes 'joints'"):
            Offset(position=(0.1, 0.0, 0.0)).bind(np.zeros(2), model=planar.model)
        # A zero offset holds the posture.
        traj = Offset().bind(np.array([0.3, -0.2]), model=planar.model)
        assert np.array_equal(traj.at(5.0), [0.3, -0.2])


@fault("F48", "long-integer", "deep-nesting")
def _f48(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """TOML that makes the parser itself fail outside TOMLDecodeError (an integer literal
    of 5000 digits: ValueError; 5000 nested arrays: RecursionError): SpecError."""
    loads = _spec_loader()
    if variant == "long-integer":
        text = _SPEC.replace("duration = 1.0", "duration = " + "7" * 5000)
        match = r"^tasks/x\.toml: not valid TOML: an integer literal has too many digits"
    else:
        text = _SPEC + "\nnested = " + "[" * 5000 + "]" * 5000 + "\n"
        match = r"^tasks/x\.toml: not valid TOML: arrays or tables nested too deeply"
    with pytest.raises(qpik.SpecError, match=match) as info:
        loads(text, source="tasks/x.toml")
    assert len(str(info.value)) <= 300


@fault("F49", "spec", "override", "ticks", "recorder")
def _f49(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """An absurd duration (1e300 s, or 1e5 s, or more than MAX_TICKS ticks) is refused
    before any tick (was a numpy 'Maximum allowed dimension exceeded' in the recorder, or
    6 GB reserved up front); the recorder grows in chunks, whatever the duration."""
    from qpik.experiment.specfile.schema import DAY, MAX_TICKS

    loads = _spec_loader()
    if variant == "spec":
        with pytest.raises(qpik.SpecError, match=r"run\.duration: must be <= 86400 s"):
            loads(_SPEC.replace("duration = 1.0", "duration = 1e300"), source="tasks/x.toml")
    elif variant == "override":
        out = str(request.getfixturevalue("tmp_path") / "run")
        for value in ("1e300", "1e5"):
            code, err = _cli(request, "run", "planar_2link_reach", "--quiet", "--out", out,
                             "--duration", value)  # fmt: skip
            assert code == 2
            assert "run.duration: the override must be <= 86400 s" in err, err
    elif variant == "ticks":
        text = _SPEC.replace("rate = 100.0", "rate = 10000.0").replace(
            "duration = 1.0", f"duration = {DAY:g}"
        )
        with pytest.raises(qpik.SpecError, match=rf"at most {MAX_TICKS:,} ticks"):
            loads(text, source="tasks/x.toml")
    else:
        from qpik.experiment import loop, recorder

        exp = qpik.Experiment(loads(_SPEC, source="tasks/x.toml"))
        rec = recorder.Recorder(exp, MAX_TICKS)
        assert rec.capacity == recorder.Recorder.CHUNK
        ts = loop.run_loop(exp, 3)
        assert len(ts.t) == 3
        small = recorder.Recorder(exp, 2)
        for _ in range(5):  # more ticks than asked for still fit (growth)
            small.add(exp.tick())
        assert small.n == 5
        assert np.array_equal(small.series(exp).t, np.arange(3, 8) * exp.dt)


@fault("F50", "existing-file", "under-a-file", "empty")
def _f50(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """``--out`` naming an existing file, a path that cannot be created, or nothing:
    InvalidInput, exit 2, one line, before any tick (was FileExistsError/FileNotFoundError)."""
    tmp = request.getfixturevalue("tmp_path")
    afile = tmp / "afile"
    afile.write_text("")
    out, match = {
        "existing-file": (afile, r"run directory .*afile: exists and is not a directory"),
        "under-a-file": (afile / "sub", r"run directory .*afile/sub: cannot create it"),
        "empty": ("", r"run directory must not be empty"),
    }[variant]
    code, err = _cli(request, "run", "planar_2link_reach", "--quiet", "--duration", "0.05",
                     "--out", str(out))  # fmt: skip
    assert code == 2
    assert re.search(match, err), err
    assert afile.read_text() == ""


@fault("F51", "tiny-timestep", "substeps", "model-timestep")
def _f51(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """``[physics] timestep = 1e-300`` (about 10^300 physics steps per tick: a run that
    never ends) and any time step giving more than MAX_SUBSTEPS steps per tick are refused
    at validation, also when the time step is the model's own."""
    import dataclasses

    from qpik.experiment.specfile.schema import MAX_SUBSTEPS, PhysicsSpec

    loads = _spec_loader()
    panda = _shipped_text("panda_circle")

    def text_with(timestep: str) -> str:
        return panda.replace("[physics]\n", f"[physics]\ntimestep = {timestep}\n")

    if variant == "tiny-timestep":
        with pytest.raises(qpik.SpecError, match=r"physics\.timestep: must be >= 1e-06 s"):
            loads(text_with("1e-300"), source="tasks/x.toml")
    elif variant == "substeps":
        with pytest.raises(
            qpik.SpecError, match=rf"physics\.timestep: .* at most {MAX_SUBSTEPS:,}"
        ):
            loads(text_with("1e-6"), source="tasks/x.toml")
    else:
        from qpik.experiment import experiment as loop

        spec = loads(_shipped_text("panda_circle"), source="tasks/x.toml")
        spec = dataclasses.replace(spec, rate=1.0, physics=PhysicsSpec(timestep=None))
        scene = loop.robot_scene(qpik.load_robot("panda"))
        scene.opt.timestep = 1e-5  # the model's own: not from the spec's keys

        def tiny_scene(robot: Any) -> Any:
            return scene

        request.getfixturevalue("monkeypatch").setattr(loop, "robot_scene", tiny_scene)
        with pytest.raises(qpik.SpecError, match=r"run\.rate: .*physics steps per tick"):
            qpik.Experiment(spec, mode="physics")


@fault("F52", "spec", "override")
def _f52(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A run that ends before ``settling_time``: a spec whose own duration leaves no
    sample after settling is refused (SpecError on acceptance.settling_time); a shorter
    ``--duration`` run fails the criterion with the reason "not evaluable: no sample after
    settling" (exit 1), never ``max_error = inf``."""
    if variant == "spec":
        loads = _spec_loader()
        text = _SPEC + "\n[acceptance]\nsettling_time = 1.0\nmax_error = { ee = 1e-3 }\n"
        with pytest.raises(qpik.SpecError, match=r"acceptance\.settling_time: 1 s is after"):
            loads(text, source="tasks/x.toml")
        # The last tick is at 0.99 s: settling at it still leaves one sample.
        loads(text.replace("settling_time = 1.0", "settling_time = 0.99"), source="tasks/x.toml")
        return
    out = str(request.getfixturevalue("tmp_path") / "run")
    code, err = _cli(request, "run", "planar_2link_reach", "--quiet", "--duration", "0.05",
                     "--out", out)  # fmt: skip
    assert code == 1
    assert "max_error[ee.position]: not evaluable: no sample after settling_time = 1.2 s" in err
    assert "inf" not in err
    from qpik.experiment.report import RunResult

    result = RunResult.load(out)
    (c,) = result.failures
    assert (c.passed, c.reason.startswith("not evaluable"), math.isnan(c.value)) == (
        False,
        True,
        True,
    )


@fault("F53", "long-value", "long-key", "frame-listing")
def _f53(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Messages are capped at about 300 characters: a 100 000-character value or key is
    shown shortened, with its length; an unknown frame on the humanoid lists a few frame
    names and "... (N more)" (was all 626 characters)."""
    loads = _spec_loader()
    long = "x" * 100_000
    if variant == "long-value":
        text, match = _SPEC.replace('frame = "ee"', f'frame = "{long}"'), r"\(100000 characters\)"
    elif variant == "long-key":
        text, match = _SPEC.replace("position_cost = 1.0", f"{long} = 1"), r"unknown key"
    else:
        humanoid = _shipped_text("humanoid_reach")
        text = re.sub(r'^frame = "[^"]+"', 'frame = "no_such_frame"', humanoid, count=1, flags=re.M)
        match = r"no site, body or geom named 'no_such_frame'.*\.\.\. \(\d+ more\)\)$"
    with pytest.raises(qpik.SpecError, match=match) as info:
        loads(text, source="tasks/x.toml")
    assert len(str(info.value)) <= 300, len(str(info.value))


@fault("F54", "empty", "blank", "too-long", "nul")
def _f54(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """``qpik validate ""`` (was ": not a file"), a blank name, a name longer than the OS
    allows, a NUL byte: one line naming the problem, exit 2."""
    arg, match = {
        "empty": ("", r"empty spec path '': give a spec file or the name of a shipped spec"),
        "blank": ("  ", r"empty spec path '\s+'"),
        "too-long": ("y" * 5000, r"y…: (cannot read: File name too long|no such spec file)"),
        "nul": ("a\0b.toml", r"no such spec file|cannot read"),
    }[variant]
    code, err = _cli(request, "validate", arg)
    assert code == 2
    assert re.search(match, err), err


# ------------------------------------------------------------------- the one test
# (defined last: the table above must be complete when it is parametrized)


# --------------------------------------------------- hostile input: the Python API


@fault("F55", "str", "bytes", "object", "strings", "datetime", "complex", "bool")
def _f55(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A configuration that is not a real array (q0 or sync): InvalidInput naming q, the
    state unchanged (was numpy's ValueError, or a silent conversion: a datetime64 array
    gave q = 18261 rad, a complex one lost its imaginary part)."""
    bad = {
        "str": "ab",
        "bytes": b"ab",
        "object": np.array([0.1, "x"], dtype=object),
        "strings": ["0.1", "0.2"],
        "datetime": np.array(["2020-01-01", "2020-01-02"], dtype="datetime64[D]"),
        "complex": np.array([0.1 + 1j, 0.2]),
        "bool": np.array([True, False]),
    }[variant]
    with pytest.raises(qpik.InvalidInput, match=r"q must"):
        h.make(planar, tasks=[qpik.PostureTask(planar.model, cost=1.0)], q0=bad)
    ctrl, _ = arm(h, planar)
    before = h.snapshot(ctrl)
    with pytest.raises(qpik.InvalidInput, match=r"q must"):
        ctrl.sync(bad)
    h.survived(ctrl, before, None, None)


@fault("F56", "str", "bytes", "bool", "huge-int", "subnormal", "t-str", "t-bool")
def _f56(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A period or timestamp of the wrong kind: InvalidInput naming it, nothing committed
    (was: strings and bytes parsed, True taken as 1 s, OverflowError for 10**400, and
    dt = 5e-324 reported as a non-finite QP blaming the state)."""
    ctrl, _ = arm(h, planar)
    before = h.snapshot(ctrl)
    kwargs: dict[str, Any] = {
        "str": {"dt": "0.01"},
        "bytes": {"dt": b"0.01"},
        "bool": {"dt": True},
        "huge-int": {"dt": 10**400},
        "subnormal": {"dt": 5e-324},
        "t-str": {"t": "1.0", "dt": DT},
        "t-bool": {"t": True, "dt": DT},
    }[variant]
    name = "t" if "t" in kwargs else "dt"
    with pytest.raises(qpik.InvalidInput, match=rf"^{name} must"):
        ctrl.step(**kwargs)
    h.survived(ctrl, before, None, None)


@fault("F57", "free-1e200", "ball-1e200", "free-1e-300")
def _f57(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A quaternion of huge norm (a sensor glitch) is normalized to its direction, not
    divided by an infinite norm into [0, 0, 0, 0] (silently no rotation); one too small
    to be a rotation is INVALID_STATE as in F14."""
    if variant == "ball-1e200":
        model = request.getfixturevalue("ball_arm")
        ctrl = h.make(model, tasks=[qpik.PostureTask(model, cost=1.0)])
        q = np.array([1e200, 1e199, 0.0, 0.0])
        adr = 0
    else:
        model = request.getfixturevalue("free_body")
        ctrl = h.make(model, tasks=[qpik.PostureTask(model, cost=1.0)])
        q = ctrl.q.copy()
        adr = 3
        q[3:7] = [1e200, 0.0, 1e200, 0.0] if variant == "free-1e200" else [1e-300, 0, 0, 0]
    ctrl.tasks[0].set_target_from_configuration(ctrl.configuration)
    if variant == "free-1e-300":
        before = h.snapshot(ctrl)
        with pytest.raises(qpik.InvalidState, match=r"has norm .* < 1e-9"):
            ctrl.sync(q)
        h.survived(ctrl, before, None, None)
        return
    ctrl.sync(q)
    quat = q[adr : adr + 4] / np.linalg.norm(q[adr : adr + 4] / 1e200) / 1e200
    np.testing.assert_allclose(ctrl.q[adr : adr + 4], quat, rtol=0, atol=1e-15)
    assert abs(np.linalg.norm(ctrl.q[adr : adr + 4]) - 1.0) < 1e-15
    before = h.snapshot(ctrl)
    h.survived(ctrl, before, h.step(ctrl), Status.OK)


@fault("F58")
def _f58(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """StepResult.q is read-only: it is the configuration the controller restores after a
    corrupted state, so a caller writing into it could have it restore values outside the
    joint ranges."""
    ctrl, _ = arm(h, planar)
    res = h.step(ctrl)
    assert res.status is Status.OK
    with pytest.raises(ValueError, match="read-only"):
        res.q[0] = 100.0
    # Corrupt the configuration behind the controller's back: it restores the last good q.
    good = res.q.copy()
    ctrl.configuration.data.qpos[0] = np.nan
    bad = ctrl.step(dt=DT)
    assert bad.status is Status.INVALID_STATE
    np.testing.assert_array_equal(ctrl.q, good)


@fault("F59", "latch-bool", "stuck-bool", "latch-float", "damping-huge")
def _f59(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """Parameters of the wrong kind or magnitude at construction: InvalidInput naming
    them (was: latch_after=True taken as 1)."""
    kwargs, name = {
        "latch-bool": ({"latch_after": True}, "latch_after"),
        "stuck-bool": ({"stuck_ticks": True}, "stuck_ticks"),
        "latch-float": ({"latch_after": 2.5}, "latch_after"),
        "damping-huge": ({"damping": 1e300}, "damping"),
    }[variant]
    with pytest.raises(qpik.InvalidInput, match=rf"^{name} must"):
        h.make(planar, tasks=[qpik.PostureTask(planar.model, cost=1.0)], **kwargs)


TENDON_EQUALITY_XML = """
<mujoco>
  <worldbody>
    <body><joint name="a" axis="0 0 1"/><geom type="capsule" size="0.05" fromto="0 0 0 0.3 0 0"/>
      <body pos="0.3 0 0"><joint name="b" axis="0 0 1"/><geom size="0.1"/></body>
    </body>
  </worldbody>
  <tendon><fixed name="t"><joint joint="a" coef="1"/><joint joint="b" coef="-1"/></fixed></tendon>
  <equality><tendon tendon1="t"/></equality>
</mujoco>
"""


@fault("F60")
def _f60(h: Harness, planar: qpik.Robot, backend: str, variant: str, request: Any) -> None:
    """A mink task that cannot evaluate on the model (mink's EqualityConstraintTask on a
    tendon equality raises numpy's ValueError inside mink): a qpik InvalidInput naming the
    failure, raised from step, nothing committed."""
    model = mujoco.MjModel.from_xml_string(TENDON_EQUALITY_XML)
    posture = qpik.PostureTask(model, cost=1.0)
    try:
        task = mink.EqualityConstraintTask(model, cost=1.0)
    except Exception as err:  # a mink that refuses it at construction is fine too
        pytest.skip(f"this mink refuses the task at construction: {err!r}")
    ctrl = h.make(model, tasks=[posture, task])
    posture.set_target_from_configuration(ctrl.configuration)
    q = ctrl.q.copy()
    try:
        task.compute_error(ctrl.configuration)
        task.compute_jacobian(ctrl.configuration)
    except ValueError:
        with pytest.raises(qpik.InvalidInput, match="failed to evaluate"):
            ctrl.step(dt=DT)
        assert ctrl.q.tobytes() == q.tobytes()
    else:  # a mink that handles tendon equalities: then the tick must be sound
        check_outputs(ctrl.step(dt=DT))


@pytest.mark.parametrize(("case", "backend", "variant"), list(_params()))
def test_fault(
    case: Case,
    backend: str | None,
    variant: str,
    h: Harness,
    planar: qpik.Robot,
    request: pytest.FixtureRequest,
) -> None:
    case.fn(h, planar, backend or "daqp", variant, request)


def test_every_checklist_id_has_a_case() -> None:
    assert sorted(CASES) == [f"F{i:02d}" for i in range(1, 61)]


# ------------------------------------------- every shipped spec, with injected faults


def _shipped_specs() -> list[str]:
    try:
        from qpik.experiment.specfile import shipped_specs
    except ImportError:
        return []
    return sorted(shipped_specs())


_RUNS = [(name, "kinematic") for name in _shipped_specs()] + [("panda_circle", "physics")]


@pytest.mark.slow
@pytest.mark.parametrize(("name", "mode"), _RUNS, ids=[f"{n}-{m}" for n, m in _RUNS])
def test_shipped_spec_with_injected_faults(
    name: str, mode: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run of the spec (700 ticks) whose backend fails on 1% of its solves at random
    (raising, or returning NaN, garbage, a short vector, failure with an iterate, or
    infeasibility, in turn) completes; its metrics count every faulty tick; the robot
    never receives a non-finite or out-of-limit command."""
    from conftest import replace_backend
    from qpik.experiment import loop as runner
    from qpik.experiment.report import compute_metrics

    spec = qpik.load_spec(name)
    if mode not in {m.value for m in spec.modes}:
        pytest.skip(f"{name} does not support {mode} mode")
    plan = FaultPlan(mode="mixed", probability=0.01, seed=7)
    replace_backend(monkeypatch, spec.solver, plan)
    spec = qpik.load_spec(name)
    exp = qpik.Experiment(spec, mode=mode)
    n = 700
    faulty_ticks: list[int] = []
    commands: list[tuple[np.ndarray, np.ndarray]] = []
    step, command = exp.controller.step, exp.plant.command

    def counted_step(**kw: Any) -> qpik.StepResult:
        before = plan.injected
        res = step(**kw)
        if plan.injected > before:
            faulty_ticks.append(exp.tick_count)
        return res

    def recorded_command(q: np.ndarray, velocity: np.ndarray) -> None:
        commands.append((np.array(q), np.array(velocity)))
        command(q, velocity)

    monkeypatch.setattr(exp.controller, "step", counted_step)
    monkeypatch.setattr(exp.plant, "command", recorded_command)
    ts = runner.run_loop(exp, n)
    metrics = compute_metrics(ts, spec.criteria(exp.mode))

    assert len(commands) == n
    assert len(faulty_ticks) >= 5, "the seed injected too few faults: pick another"
    statuses = ts.statuses()
    for k in faulty_ticks:
        assert statuses[k] in (Status.FALLBACK, Status.SOLVER_ERROR), (k, statuses[k])
    counts = metrics["status_counts"]
    recovered = counts.get(Status.FALLBACK.value, 0) + counts.get(Status.SOLVER_ERROR.value, 0)
    assert recovered == len(faulty_ticks), (counts, len(faulty_ticks))
    assert metrics["non_ok_ticks"] >= len(faulty_ticks)
    assert metrics["joint_limits"]["violations"] == 0
    assert metrics["velocity_limits"]["violations"] == 0
    joints = exp.joints
    for q, v in commands:
        assert finite(q, v)
        qj = q[joints.qadr]
        assert np.all(qj >= joints.lower - 1e-9)
        assert np.all(qj <= joints.upper + 1e-9)
        assert np.all(np.abs(v[joints.vadr]) <= joints.vmax + 1e-9)
