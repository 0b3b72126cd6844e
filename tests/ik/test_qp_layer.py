"""The QP layer's structure: the workspace's one layout, two-sided inequality rows and
their one-sided form, priority levels sharing one workspace, and limits that bound the
command from the previous one."""

from __future__ import annotations

from typing import Any

import mink
import numpy as np
import pytest

import qpik
from qpik.ik.problem.problem import Problem
from qpik.ik.qp import kernels as K
from qpik.ik.qp import workspace as wsp
from qpik.ik.qp.assembler import Assembler
from qpik.ik.qp.rows import RangeRows, one_sided
from scenarios import all_scenarios

SCENARIOS = all_scenarios()


def test_workspace_regions_tile_the_buffer() -> None:
    """Every region has its own place: the offsets, in the workspace's order, tile the
    float buffer without overlap, and the kernels compiled the same slots."""
    w = wsp.Workspace(
        nv=5,
        k=9,
        task_rows=9,
        n_fixed_rows=6,
        n_frames=1,
        com_row=6,
        posture_mode=wsp.POSTURE_PLAIN,
        frame_ids=np.zeros(1, dtype=np.intp),
        qpos_adr=np.arange(5),
        free_bodies=np.ones(1, dtype=np.intp),
        free_dof0=np.zeros(1, dtype=np.intp),
    )
    views = [
        w.W, w.r, w.upper, w.lower, w.frame_errors, w.com_error, w.posture_error, w.frame_srd,
        w.H, w.c, w.diag_add, w.c_add, w.posture_coef, w.posture_mask, w.posture_d2, w.posture_c,
        w.pos_hi, w.pos_lo, w.pos_gain, w.vel_max, w.frame_targets, w.frame_cost,
        w.frame_gain_lm, w.com_inputs, w.frame_jac, w.G_fixed,
    ]  # fmt: skip
    spans = sorted(
        (v.__array_interface__["data"][0] - w.ws.__array_interface__["data"][0]) // 8 for v in views
    )
    sizes = {
        (v.__array_interface__["data"][0] - w.ws.__array_interface__["data"][0]) // 8: v.size
        for v in views
    }
    end = 0
    for start in spans:
        assert start == end, (start, end)
        end = start + sizes[start]
    assert end == w.ws.size
    assert tuple(K._compiled_slots()) == wsp.SLOTS


def test_telemetry_reads_the_assembled_rows() -> None:
    """A snapshot's W, r, bounds and errors are the assembler's at the time it was taken."""
    sc = SCENARIOS["humanoid"]()
    cfg = mink.Configuration(sc.model, sc.q0)
    qp = Assembler(Problem(cfg, sc.tasks, sc.limits))
    sc.move(0.3)
    qp.assemble(0.01, 1e-12)
    tel = qp.telemetry
    snap = tel.snapshot()
    np.testing.assert_array_equal(tel.task_jacobian(snap), qp.W[: qp.task_rows])
    np.testing.assert_array_equal(tel.task_residual(snap), qp.r[: qp.task_rows])
    np.testing.assert_array_equal(tel.upper_bounds(snap), qp.ub)
    np.testing.assert_array_equal(tel.lower_bounds(snap), qp.lb)
    for spec, task in zip(qp.error_spec(), sc.tasks, strict=True):
        err = snap[spec] if isinstance(spec, slice) else spec
        np.testing.assert_allclose(err, task.compute_error(cfg), rtol=0, atol=1e-12)
    qp.assemble(0.02, 1e-12)  # a later assembly does not change the snapshot
    assert not np.array_equal(tel.task_residual(snap), qp.r[: qp.task_rows])


def test_two_sided_rows_become_one_sided() -> None:
    """``l <= C v <= u`` becomes ``[C; -C] v <= [u; -l]``; a side bounding nothing is
    left out, mink's one-sided rows pass unchanged."""
    rng = np.random.default_rng(0)
    C = rng.normal(size=(3, 4))
    lo, up = np.array([-1.0, -2.0, -np.inf]), np.array([1.0, np.inf, 3.0])
    G, h = one_sided([RangeRows(C, lo, up)])
    np.testing.assert_array_equal(G, np.vstack([C, -C]))
    np.testing.assert_array_equal(h, np.concatenate([up, -lo]))
    v = rng.normal(size=4)
    inside = bool(((C @ v <= up) & (C @ v >= lo)).all())
    assert inside == bool((G @ v <= h).all())
    G1, h1 = one_sided([RangeRows.upper_only(C, up)])
    np.testing.assert_array_equal(G1, C)
    np.testing.assert_array_equal(h1, up)
    G2, h2 = one_sided([RangeRows(C, lo, np.full(3, np.inf))])
    np.testing.assert_array_equal(G2, -C)
    np.testing.assert_array_equal(h2, -lo)
    assert one_sided([RangeRows(C, np.full(3, -np.inf), np.full(3, np.inf))]) is None
    G3, h3 = one_sided([RangeRows.symmetric(C[:1], np.ones(1)), RangeRows.upper_only(C, up)])
    np.testing.assert_array_equal(G3, np.vstack([C[:1], -C[:1], C]))
    np.testing.assert_array_equal(h3, np.concatenate([[1.0, 1.0], up]))


class _OneSidedLimit(mink.Limit):
    """A general limit (rows, not a box): ``v[0] <= 0.05 / dt``."""

    def __init__(self, nv: int) -> None:
        self.nv = nv

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Any:
        G = np.zeros((1, self.nv))
        G[0, 0] = 1.0
        return mink.Constraint(G=G, h=np.array([0.05]))


def test_general_limit_rows_follow_the_floating_base_rows() -> None:
    """With a general limit, G stacks the floating base's fixed rows and the limit's own
    rows (divided by dt), in that order."""
    sc = SCENARIOS["humanoid"]()
    cfg = mink.Configuration(sc.model, sc.q0)
    limits = [*sc.limits, _OneSidedLimit(sc.model.nv)]
    qp = Assembler(Problem(cfg, sc.tasks, limits))
    qp.assemble(0.01, 1e-12)
    assert qp.G is not None
    assert qp.h is not None
    assert qp.G.shape == (7, sc.model.nv)
    np.testing.assert_array_equal(qp.G[:6], qp.workspace.G_fixed)
    assert qp.G[6, 0] == 1.0
    assert qp.h[6] == pytest.approx(5.0)


@pytest.mark.parametrize("name", ["humanoid", "panda"])
def test_priority_levels_sum_to_the_single_level_objective(name: str) -> None:
    """The tasks split over two levels (sharing one workspace): the levels' objectives
    sum to the assembled one (less the whole-diagonal regularization), which is the same
    with or without levels."""
    sc = SCENARIOS[name]()
    cfg = mink.Configuration(sc.model, sc.q0)
    n = len(sc.tasks)
    prio = [i % 2 for i in range(n)]
    two = Assembler(Problem(cfg, sc.tasks, sc.limits, priorities=prio))
    one = Assembler(Problem(cfg, sc.tasks, sc.limits))
    sc.move(0.4)
    two.assemble(0.01, 1e-6)
    one.assemble(0.01, 1e-6)
    np.testing.assert_array_equal(two.H, one.H)
    np.testing.assert_array_equal(two.c, one.c)
    assert two.n_levels == 2
    assert one.n_levels == 1
    H0, c0 = two.level_objective(0)
    H1, c1 = two.level_objective(1)
    H_all, _c_all = one.level_objective(0)
    reg = np.eye(sc.model.nv) * one.regularization
    scale = max(1.0, float(np.abs(one.H).max()))
    np.testing.assert_allclose(H0 + H1 + reg, one.H, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(c0 + c1, one.c, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(H_all + reg, one.H, rtol=0, atol=1e-12 * scale)
    assert not np.allclose(H0, H1)
    with pytest.raises(qpik.InvalidInput, match="priorities"):
        Assembler(Problem(cfg, sc.tasks, sc.limits, priorities=[0]))


class _AccelerationLimit(mink.Limit):
    """A limit on the command's change: ``|v - v_prev| <= a dt`` (through the
    previous-command hook, :class:`qpik.ik.problem.limits.CommandBoundLimit`)."""

    def __init__(self, a: float) -> None:
        self.a = a
        self.seen: list[np.ndarray] = []

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Any:
        raise AssertionError("a command-bound limit is not assembled as rows")

    def command_bounds(self, v_prev: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        self.seen.append(v_prev.copy())
        return v_prev - self.a * dt, v_prev + self.a * dt


def test_previous_command_bounds_the_next() -> None:
    """A limit reading ``v_prev`` narrows the velocity box each tick: every command stays
    within ``a dt`` of the previous one (zero at the start), and the box is the
    intersection of the limits'."""
    sc = SCENARIOS["panda"]()
    accel = _AccelerationLimit(2.0)
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=[*sc.limits, accel], q0=sc.q0)
    plain = Assembler(Problem(mink.Configuration(sc.model, sc.q0), sc.tasks, sc.limits))
    assert ctrl._binding.qp.uses_previous_command
    assert not plain.uses_previous_command
    dt = 0.01
    v_prev = np.zeros(sc.model.nv)
    for k in range(30):
        sc.move(0.05 * k)
        plain._configuration.update(np.array(ctrl.q))
        plain.assemble(dt, 1e-12)
        res = ctrl.step(dt=dt)
        assert res.status is qpik.Status.OK, res.message
        np.testing.assert_array_equal(accel.seen[-1], v_prev)
        np.testing.assert_array_equal(ctrl._binding.qp.ub, np.minimum(plain.ub, v_prev + 2.0 * dt))
        np.testing.assert_array_equal(ctrl._binding.qp.lb, np.maximum(plain.lb, v_prev - 2.0 * dt))
        assert np.abs(res.velocity - v_prev).max() <= 2.0 * dt + 1e-9
        v_prev = res.velocity.copy()
    assert np.abs(v_prev).max() > 0.05  # it did move
