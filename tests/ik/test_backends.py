"""Tests of the persistent, warm-started QP backend adapters (``qpik.ik.backends.base``).

Every installed backend is checked against an exact reference: quadprog's active-set
solution, certified by its KKT conditions (stationarity, feasibility, dual signs and
complementarity), on random strictly convex QPs, on control-loop sequences (warm and
cold), and on real mink problems (Panda arm, G1 humanoid) against ``mink.solve_ik``.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterator
from typing import Any

import mink
import numpy as np
import pytest

import qpik
from paths import MENAGERIE, require_menagerie
from qpik import BackendConfigError, BackendUnavailable, InvalidInput, SolverError
from qpik.ik.backends import registry as _backends
from qpik.ik.backends.base import (
    Backend,
    BackendName,
    BackendOutcome,
    BackendResult,
    QPData,
)
from qpik.ik.backends.qpsolvers import qpsolvers_solvers
from qpik.ik.backends.registry import (
    available_backends,
    make_backend,
    register_backend,
    unregister_backend,
)

quadprog = pytest.importorskip("quadprog", reason="quadprog is the exact reference solver")

TOL = 1e-5
"""Agreement every backend must reach with the exact solution, in the QP's units [rad/s]."""

BACKENDS = available_backends()
NO_WARM_START = {BackendName.QUADPROG, BackendName.NATIVE}
"""Backends without a warm start (dual active-set methods start from the unconstrained
minimum)."""
STATELESS = {BackendName.QUADPROG, BackendName.NATIVE}
"""Backends that solve each QP from scratch (every solve is a setup)."""

QP = dict[str, Any]


def _ids(value: object) -> str:
    return str(value.value) if isinstance(value, BackendName) else str(value)


# --------------------------------------------------------------------------------------
# Exact reference


def exact_solution(qp: QP) -> np.ndarray:
    """Solve ``qp`` with quadprog and certify the answer by its KKT conditions."""
    H, c, lb, ub = qp["H"], qp["c"], qp["lb"], qp["ub"]
    G, h, A, b = qp.get("G"), qp.get("h"), qp.get("A"), qp.get("b")
    n = c.size
    eye = np.eye(n)
    rows, rhs, meq = [], [], 0
    if A is not None:
        rows.append(A)
        rhs.append(b)
        meq = A.shape[0]
    if G is not None:
        rows.append(-G)
        rhs.append(-h)
    lo, hi = np.isfinite(lb), np.isfinite(ub)
    rows += [eye[lo], -eye[hi]]
    rhs += [lb[lo], -ub[hi]]
    C = np.vstack(rows)
    bv = np.concatenate(rhs)
    x, _, _, _, lam, _ = quadprog.solve_qp(H, -c, np.ascontiguousarray(C.T), bv, meq)
    scale = 1.0 + np.abs(c).max() + np.abs(H).max()
    slack = C @ x - bv
    assert np.abs(H @ x + c - C.T @ lam).max() <= 1e-9 * scale, "stationarity"
    assert np.abs(slack[:meq]).max(initial=0.0) <= 1e-9 * scale, "equalities"
    assert slack[meq:].min(initial=0.0) >= -1e-9 * scale, "inequalities"
    assert lam[meq:].min(initial=0.0) >= -1e-9 * scale, "dual signs"
    assert np.abs(lam[meq:] * slack[meq:]).max(initial=0.0) <= 1e-9 * scale, "complementarity"
    return np.asarray(x)


def solve(backend: Backend, qp: QP, **kwargs: Any) -> BackendResult:
    return backend.solve(
        qp["H"],
        qp["c"],
        qp["lb"],
        qp["ub"],
        qp.get("G"),
        qp.get("h"),
        qp.get("A"),
        qp.get("b"),
        **kwargs,
    )


def assert_close(result: BackendResult, x_ref: np.ndarray, tol: float = TOL) -> float:
    assert result.found, result.status
    assert result.outcome is BackendOutcome.SOLVED
    assert result.x is not None
    assert result.x.shape == x_ref.shape
    assert np.all(np.isfinite(result.x))
    err = float(np.abs(result.x - x_ref).max())
    assert err <= tol, f"max |x - exact| = {err:.2e} > {tol:.0e} ({result.status})"
    return err


# --------------------------------------------------------------------------------------
# Problem generators (also used by benchmarks/bench_backends.py)


def random_qp(rng: np.random.Generator, n: int, m: int, p: int, *, mu: float = 1e-2) -> QP:
    """A feasible strictly convex QP whose bounds and rows are likely to bind.

    ``H`` has smallest eigenvalue about ``mu`` (like the controller's damping), the
    gradient is of order 1 to 10 (velocity units), and a point strictly inside the
    bounds satisfies every row, so the QP is feasible.
    """
    M = rng.standard_normal((n, n))
    H = M @ M.T / n + mu * np.eye(n)
    c = rng.standard_normal(n) * rng.uniform(1.0, 10.0)
    lb = -rng.uniform(0.2, 2.0, n)
    ub = rng.uniform(0.2, 2.0, n)
    lb[rng.random(n) < 0.15] = -np.inf
    ub[rng.random(n) < 0.15] = np.inf
    x_in = rng.uniform(np.maximum(lb, -1.0) * 0.5, np.minimum(ub, 1.0) * 0.5)
    qp: QP = {"H": H, "c": c, "lb": lb, "ub": ub}
    if m:
        G = rng.standard_normal((m, n))
        qp["G"], qp["h"] = G, G @ x_in + rng.uniform(0.0, 0.5, m)
    if p:
        A = rng.standard_normal((p, n))
        qp["A"], qp["b"] = A, A @ x_in
    return qp


def control_loop(
    n: int, m: int, p: int, ticks: int, *, seed: int = 0, m_schedule: list[int] | None = None
) -> Iterator[QP]:
    """Slowly changing QPs, as a controller's consecutive ticks produce them."""
    rng = np.random.default_rng(seed)
    base = random_qp(rng, n, max([m, *(m_schedule or [])]), p)
    dH = rng.standard_normal((n, n)) * 0.05
    dH = dH + dH.T
    dc = rng.standard_normal(n) * 3.0
    for k in range(ticks):
        s = np.sin(0.05 * k)
        qp = dict(base)
        # Keep H positive definite: the perturbation is small next to mu + M M^T / n.
        lam_min = np.linalg.eigvalsh(base["H"])[0]
        qp["H"] = base["H"] + s * dH * min(1.0, 0.5 * lam_min / np.abs(dH).sum(axis=1).max())
        qp["c"] = base["c"] + np.cos(0.03 * k) * dc
        qp["lb"] = base["lb"] + 0.1 * s
        qp["ub"] = base["ub"] + 0.1 * s
        rows = m if m_schedule is None else m_schedule[k * len(m_schedule) // ticks]
        if rows:
            qp["G"], qp["h"] = base["G"][:rows], base["h"][:rows] + 0.1 * (s + 1.0)
        else:
            qp.pop("G", None)
            qp.pop("h", None)
        yield qp


def to_box(
    G: np.ndarray | None, h: np.ndarray | None, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Turn the rows of ``G x <= h`` that are +-identity rows into bounds (the tightest
    wins), as the controller does; return ``lb, ub`` and the remaining rows."""
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    if G is None or h is None:
        return lb, ub, None, None
    keep = np.ones(h.size, dtype=bool)
    for i in np.flatnonzero(np.count_nonzero(G, axis=1) == 1):
        j = int(np.flatnonzero(G[i])[0])
        if G[i, j] == 1.0:
            ub[j] = min(ub[j], h[i])
            keep[i] = False
        elif G[i, j] == -1.0:
            lb[j] = max(lb[j], -h[i])
            keep[i] = False
    if not keep.any():
        return lb, ub, None, None
    return lb, ub, G[keep], h[keep]


def mink_sequence(robot: str, ticks: int, *, dt: float = 0.01) -> list[QP]:
    """Velocity-unit QPs of a mink control loop whose moving targets make limits bind.

    Each QP also holds ``v_mink``, the velocity ``mink.solve_ik(..., solver="daqp")``
    returned for it, and the loop integrates that velocity.
    """
    import mink
    import mujoco

    damping = 1e-6
    if robot == "panda":
        model = mujoco.MjModel.from_xml_path(str(MENAGERIE / "panda_nohand.xml"))
        cfg = mink.Configuration(model)
        cfg.update_from_keyframe("home")
        hand = mink.FrameTask(
            "attachment_site", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3
        )
        posture = mink.PostureTask(model, cost=1e-2)
        posture.set_target_from_configuration(cfg)
        movers = [(hand, cfg.get_transform_frame_to_world("attachment_site", "site"))]
        tasks: list[Any] = [hand, posture]
        vmax = 2.0
    else:
        model = mujoco.MjModel.from_xml_path(str(MENAGERIE / "g1_29dof.xml"))
        cfg = mink.Configuration(model)
        cfg.update_from_keyframe("knees_bent")
        feet = [
            mink.FrameTask(s, "site", position_cost=10.0, orientation_cost=10.0, lm_damping=1e-3)
            for s in ("left_foot", "right_foot")
        ]
        hands = [
            mink.FrameTask(s, "site", position_cost=1.0, orientation_cost=0.1, lm_damping=1e-3)
            for s in ("left_palm", "right_palm")
        ]
        pelvis = mink.FrameTask("pelvis", "body", position_cost=0.0, orientation_cost=5.0)
        com = mink.ComTask(cost=5.0)
        posture = mink.PostureTask(model, cost=1e-2)
        for task in [*feet, pelvis, com, posture]:
            task.set_target_from_configuration(cfg)
        movers = [(t, cfg.get_transform_frame_to_world(t.frame_name, "site")) for t in hands]
        tasks = [*feet, *hands, pelvis, com, posture]
        vmax = 3.0
    hinges = [
        model.joint(j).name
        for j in range(model.njnt)
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, dict.fromkeys(hinges, vmax)),
    ]
    out = []
    for k in range(ticks):
        t = k * dt
        for i, (task, T0) in enumerate(movers):
            side = 1.0 if i == 0 else -1.0
            offset = np.array(
                [0.45 * np.sin(2.0 * t + i), side * 0.4 * np.sin(1.3 * t), 0.4 * np.sin(0.7 * t)]
            )
            task.set_target(
                mink.SE3.from_rotation_and_translation(T0.rotation(), T0.translation() + offset)
            )
        problem = mink.build_ik(cfg, tasks, dt, damping, limits)
        v = mink.solve_ik(cfg, tasks, dt, "daqp", damping, limits=limits)
        lb, ub, G, h = to_box(problem.G, problem.h, model.nv)
        qp: QP = {"H": problem.P, "c": problem.q / dt, "lb": lb / dt, "ub": ub / dt}
        if G is not None and h is not None:
            qp["G"], qp["h"] = G, h / dt
        qp["v_mink"] = v
        out.append(qp)
        cfg.integrate_inplace(v, dt)
    return out


# --------------------------------------------------------------------------------------
# Accuracy against the exact solution


def test_all_builtin_backends_installed_here() -> None:
    # CI installs every backend; a missing one would silently shrink the test matrix.
    assert set(BACKENDS) == set(BackendName)


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_random_qps_match_exact(name: BackendName) -> None:
    rng = np.random.default_rng(7)
    worst = 0.0
    for trial in range(150):
        n = int(rng.integers(2, 46))
        # Up to 15 rows, so small n gets more rows than variables (degenerate, thin
        # feasible sets: proxsuite's default eps_primal_inf calls some infeasible).
        m = 0 if trial % 3 == 0 else int(rng.integers(1, 16))
        p = 0 if trial % 2 == 0 else int(rng.integers(1, min(4, n)))
        mu = 10.0 ** rng.uniform(-3, 0)
        qp = random_qp(rng, n, m, p, mu=mu)
        x_ref = exact_solution(qp)
        result = solve(make_backend(name, n), qp)
        worst = max(worst, assert_close(result, x_ref))
        assert result.iterations >= 0
        assert result.solve_time >= 0.0
    print(f"{name.value}: max |x - exact| = {worst:.1e}")


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
@pytest.mark.parametrize(("n", "m", "p"), [(7, 0, 0), (12, 4, 1), (35, 6, 0)])
def test_control_loop_warm_equals_cold_equals_exact(
    name: BackendName, n: int, m: int, p: int
) -> None:
    warm = make_backend(name, n, warm_start=True)
    cold = make_backend(name, n, warm_start=False)
    setups = 0
    for k, qp in enumerate(control_loop(n, m, p, 120, seed=n)):
        x_ref = exact_solution(qp)
        rw, rc = solve(warm, qp), solve(cold, qp)
        assert_close(rw, x_ref)
        assert_close(rc, x_ref)
        assert rw.x is not None
        assert rc.x is not None
        assert np.abs(rw.x - rc.x).max() <= TOL
        setups += bool(rw.info["setup"])
        if k and name not in NO_WARM_START:
            assert rw.info["warm_started"]
    # The persistent adapters set up once and update afterwards.
    assert setups == (120 if name in STATELESS else 1)


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_row_count_changes_set_up_anew(name: BackendName) -> None:
    backend = make_backend(name, 10)
    schedule = [0, 3, 5, 5, 0, 2]
    previous_rows = None
    for qp in control_loop(10, 0, 1, 60, seed=3, m_schedule=schedule):
        rows = 0 if qp.get("G") is None else qp["G"].shape[0]
        result = solve(backend, qp)
        assert_close(result, exact_solution(qp))
        if name not in STATELESS:
            assert result.info["setup"] == (rows != previous_rows)
        previous_rows = rows


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_explicit_warm_start_guess(name: BackendName) -> None:
    rng = np.random.default_rng(11)
    qp = random_qp(rng, 9, 3, 1)
    x_ref = exact_solution(qp)
    backend = make_backend(name, 9)
    for guess in (x_ref, np.zeros(9), np.full(9, 100.0)):
        assert_close(solve(backend, qp, warm_start=guess), x_ref)
    with pytest.raises(InvalidInput, match=r"warm_start has shape \(3,\), expected \(9,\)"):
        solve(backend, qp, warm_start=np.zeros(3))


NOT_BITWISE_REPRODUCIBLE = {BackendName.PROXQP: 1e-12}
"""Backend quirk: proxsuite's vectorized kernels round differently with the heap
alignment of its workspace, so two instances may differ in the last bits."""


def assert_same(x: np.ndarray | None, y: np.ndarray | None, name: BackendName) -> None:
    assert x is not None
    assert y is not None
    if name in NOT_BITWISE_REPRODUCIBLE:
        assert np.abs(x - y).max() <= NOT_BITWISE_REPRODUCIBLE[name]
    else:
        assert np.array_equal(x, y)


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_deterministic_and_reset_is_fresh(name: BackendName) -> None:
    seq = list(control_loop(8, 3, 0, 40, seed=5))
    a, b = make_backend(name, 8), make_backend(name, 8)
    for qp in seq:
        assert_same(solve(a, qp).x, solve(b, qp).x, name)
    # After reset() the adapter answers as a fresh one does.
    a.reset()
    assert_same(solve(a, seq[7]).x, solve(make_backend(name, 8), seq[7]).x, name)


# --------------------------------------------------------------------------------------
# Failures


def _infeasible_qp() -> QP:
    # x0 >= 0 from the bounds, x0 <= -1 from a row.
    return {
        "H": np.eye(2),
        "c": np.array([1.0, -1.0]),
        "lb": np.array([0.0, -1.0]),
        "ub": np.array([1.0, 1.0]),
        "G": np.array([[1.0, 0.0]]),
        "h": np.array([-1.0]),
    }


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_infeasible_is_reported_and_does_not_poison_next_tick(name: BackendName) -> None:
    seq = list(control_loop(2, 1, 0, 3, seed=1))
    backend = make_backend(name, 2)
    solve(backend, seq[0])
    result = solve(backend, _infeasible_qp())
    assert not result.found
    assert result.x is None
    assert result.outcome is BackendOutcome.INFEASIBLE
    assert result.status  # the backend's own word
    # The failure reset the adapter: the next tick equals a fresh adapter's answer.
    assert_same(solve(backend, seq[1]).x, solve(make_backend(name, 2), seq[1]).x, name)


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_crossed_bounds_are_infeasible_without_calling_the_backend(name: BackendName) -> None:
    qp = {"H": np.eye(3), "c": np.zeros(3), "lb": np.array([0, 2.0, 0]), "ub": np.ones(3)}
    backend = make_backend(name, 3)
    nominal = next(control_loop(3, 0, 0, 1))
    solve(backend, nominal)
    result = solve(backend, qp)
    assert (result.found, result.outcome, result.x) == (False, BackendOutcome.INFEASIBLE, None)
    assert result.status == "lb[1] = 2 > ub[1] = 1 (qpik pre-check)"
    assert_same(solve(backend, nominal).x, solve(make_backend(name, 3), nominal).x, name)


@pytest.mark.parametrize(
    ("name", "cause"),
    [(BackendName.OSQP, "OSQPException"), (BackendName.QUADPROG, "ValueError")],
    ids=_ids,
)
def test_backend_exception_is_wrapped_with_the_problem(name: BackendName, cause: str) -> None:
    if name not in BACKENDS:
        pytest.skip(f"{name.value} is not installed")
    backend = make_backend(name, 2)
    H = -np.eye(2)  # non-convex: osqp's setup and quadprog raise
    with pytest.raises(SolverError, match=rf"^{name.value} raised {cause}") as info:
        backend.solve(H, np.ones(2), -np.ones(2), np.ones(2))
    assert type(info.value.__cause__).__name__ == cause
    problem = info.value.problem
    assert isinstance(problem, QPData)
    assert np.array_equal(problem.H, H)
    assert problem.H is not H  # a copy, safe from later mutation by the caller


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_any_exception_is_wrapped_and_interrupts_pass_through(
    name: BackendName, monkeypatch: pytest.MonkeyPatch
) -> None:
    qp = next(control_loop(4, 2, 0, 1))
    backend = make_backend(name, 4)
    reference = solve(backend, qp).x
    resets = []
    monkeypatch.setattr(backend, "reset", lambda: resets.append(1))

    def boom(*args: object) -> BackendResult:
        raise RuntimeError("tick 500")

    monkeypatch.setattr(backend, "_solve", boom)
    with pytest.raises(SolverError, match=rf"^{name.value} raised RuntimeError: tick 500$"):
        solve(backend, qp)

    def interrupt(*args: object) -> BackendResult:
        raise KeyboardInterrupt

    monkeypatch.setattr(backend, "_solve", interrupt)
    with pytest.raises(KeyboardInterrupt):
        solve(backend, qp)
    assert len(resets) == 2  # both failures reset the workspace
    monkeypatch.undo()
    backend.reset()
    assert_same(solve(backend, qp).x, reference, name)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"H": np.eye(2)}, r"H has shape \(2, 2\), expected \(3, 3\)"),
        ({"c": np.zeros(4)}, r"c has shape \(4,\), expected \(3,\)"),
        ({"ub": np.ones((3, 1))}, r"ub has shape \(3, 1\), expected \(3,\)"),
        ({"G": np.ones((2, 3))}, "G and h must be given together"),
        ({"G": np.ones((2, 2)), "h": np.ones(2)}, r"G has shape \(2, 2\), expected \(rows, 3\)"),
        ({"A": np.ones((1, 3)), "b": np.ones(2)}, r"b has shape \(2,\), expected \(1,\)"),
    ],
)
def test_shape_errors_raise_invalid_input(kwargs: dict[str, Any], message: str) -> None:
    args: dict[str, Any] = {"H": np.eye(3), "c": np.zeros(3), "lb": -np.ones(3), "ub": np.ones(3)}
    args.update(kwargs)
    with pytest.raises(InvalidInput, match=message):
        make_backend(BACKENDS[0], 3).solve(**args)


def test_empty_rows_mean_no_rows() -> None:
    qp = {"H": np.eye(2), "c": np.array([-3.0, 0.0]), "lb": -np.ones(2), "ub": np.ones(2)}
    for name in BACKENDS:
        result = make_backend(name, 2).solve(**qp, G=np.zeros((0, 2)), h=np.zeros(0))
        assert_close(result, np.array([1.0, 0.0]))


@pytest.mark.parametrize("n", [0, -1, 2.5, True, "3"])
def test_bad_variable_count(n: Any) -> None:
    with pytest.raises(InvalidInput, match="number of variables n must be a positive int"):
        make_backend(BACKENDS[0], n)


# --------------------------------------------------------------------------------------
# Settings


SETTINGS_CASES = {
    BackendName.DAQP: {
        "typo": ("primal_tl", "primal_tol"),
        "bad": [("iter_limit", 0), ("primal_tol", -1.0), ("eq_reduction", 2), ("dual_tol", "x")],
        "good": {"primal_tol": 1e-8, "iter_limit": 500},
    },
    BackendName.OSQP: {
        "typo": ("eps_abss", "eps_abs"),
        "bad": [("eps_abs", -1.0), ("alpha", 3.0), ("max_iter", 1.5), ("polishing", "yes")],
        "good": {"eps_abs": 1e-6, "eps_rel": 1e-6, "rho": 0.2},
        "managed": "warm_starting",
        # Without the refinement: from one ADMM iteration it confirms the probe's optimum.
        "probe_fails": {"max_iter": 1, "refine": False},
    },
    BackendName.PROXQP: {
        "typo": ("eps_abss", "eps_abs"),
        "bad": [("eps_abs", -1.0), ("max_iter", 0), ("mu_update_factor", 1.0), ("verbose", 2)],
        "good": {"eps_abs": 1e-10, "max_iter": 500},
        "managed": "initial_guess",
        "probe_fails": {"max_iter": 1},
    },
    BackendName.QUADPROG: {"typo": ("eps_abs", None), "bad": [], "good": {}},
    BackendName.NATIVE: {
        "typo": ("feas_tl", "feas_tol"),
        "bad": [("feas_tol", -1.0), ("feas_tol", 0.0), ("iter_limit", 0), ("iter_limit", 2.5)],
        "good": {"feas_tol": 1e-10, "iter_limit": 500},
    },
}


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_unknown_setting_lists_valid_names(name: BackendName) -> None:
    typo, suggestion = SETTINGS_CASES[name]["typo"]
    with pytest.raises(BackendConfigError, match=f"unknown {name.value} setting '{typo}'") as info:
        make_backend(name, 3, settings={typo: 1.0})
    message = str(info.value)
    assert "Valid settings: " in message
    if suggestion is None:
        assert message.endswith("Valid settings: (none)")
    else:
        assert f"did you mean '{suggestion}'?" in message
        assert suggestion in message.split("Valid settings: ")[1].split(", ")


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_out_of_range_settings_raise(name: BackendName) -> None:
    for key, value in SETTINGS_CASES[name]["bad"]:
        with pytest.raises(BackendConfigError, match=f"setting {key}={value!r} is out of range"):
            make_backend(name, 3, settings={key: value})


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_valid_settings_merge_over_defaults(name: BackendName) -> None:
    good = SETTINGS_CASES[name]["good"]
    backend = make_backend(name, 3, settings=good)
    assert dict(backend.settings) == {**type(backend).defaults, **good}
    with pytest.raises(TypeError):
        backend.settings["x"] = 1  # type: ignore[index]
    qp = random_qp(np.random.default_rng(0), 3, 1, 0)
    assert_close(solve(backend, qp), exact_solution(qp), tol=1e-3)


@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_managed_settings_and_probe_failures(name: BackendName) -> None:
    case = SETTINGS_CASES[name]
    if "managed" in case:
        with pytest.raises(BackendConfigError, match="is managed by qpik: use make_backend"):
            make_backend(name, 3, settings={case["managed"]: True})
    if "probe_fails" in case:
        with pytest.raises(BackendConfigError, match="fails a 1-variable test problem"):
            make_backend(name, 3, settings=case["probe_fails"])
    with pytest.raises(BackendConfigError, match="settings must be a mapping"):
        make_backend(name, 3, settings=[("eps_abs", 1.0)])  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------
# Registry


@pytest.fixture
def registry(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """A private copy of the backend registry, restored after the test."""
    copy = dict(_backends._REGISTRY)
    monkeypatch.setattr(_backends, "_REGISTRY", copy)
    return copy


def test_names_are_parsed_leniently() -> None:
    assert make_backend(BackendName.DAQP, 2).name is BackendName.DAQP
    assert make_backend(" DAQP ", 2).name is BackendName.DAQP
    if BackendName.PROXQP in BACKENDS:
        assert make_backend("proxsuite", 2).name is BackendName.PROXQP
    with pytest.raises(TypeError, match="backend name must be a str or BackendName"):
        make_backend(3, 2)  # type: ignore[arg-type]


@pytest.mark.parametrize(("name", "hint"), [("dapq", "; did you mean 'daqp'?"), ("cvxopt", "")])
def test_unknown_backend_lists_installed(name: str, hint: str) -> None:
    installed = ", ".join(b.value for b in BACKENDS)
    with pytest.raises(BackendUnavailable) as info:
        make_backend(name, 3)
    assert str(info.value) == f"unknown QP backend {name!r}{hint}. Installed backends: {installed}"
    assert isinstance(info.value, ImportError)


@pytest.mark.parametrize("name", list(BackendName), ids=_ids)
def test_backend_not_installed(
    name: BackendName, registry: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    entry = registry[name.value]
    # A None entry in sys.modules makes the import fail as if the package were absent.
    monkeypatch.setitem(sys.modules, entry.module, None)
    assert name not in available_backends()
    with pytest.raises(BackendUnavailable, match=re.escape(f"pip install {entry.package}")) as info:
        make_backend(name, 3)
    assert f"QP backend {name.value!r} is not installed" in str(info.value)
    assert name.value not in str(info.value).split("Installed backends: ")[1]


class _Double(Backend):
    """A test double that answers zeros."""

    name = "double"
    package = "none"

    @classmethod
    def _setting_rules(cls) -> dict[str, Any]:
        return {}

    def reset(self) -> None:
        pass

    def _solve(self, qp: QPData, warm_start: np.ndarray | None) -> BackendResult:
        return BackendResult(np.zeros(self.n), True, "zero", 0, 0.0, BackendOutcome.SOLVED, {})


def test_register_backend(registry: dict[str, Any]) -> None:
    register_backend("double", _Double)
    backend = make_backend("double", 4)
    assert isinstance(backend, _Double)
    result = backend.solve(np.eye(4), np.ones(4), -np.ones(4), np.ones(4))
    assert np.array_equal(result.x, np.zeros(4))
    with pytest.raises(BackendUnavailable, match=r"Installed backends: .*\bdouble\b"):
        make_backend("nope", 1)
    with pytest.raises(InvalidInput, match="already registered"):
        register_backend("double", _Double)
    register_backend("double", _Double, replace=True)
    for bad in ("", "Double", "proxsuite"):
        with pytest.raises(InvalidInput):
            register_backend(bad, _Double)
    with pytest.raises(InvalidInput, match="must be callable"):
        register_backend("x", 3)  # type: ignore[arg-type]
    unregister_backend("double")
    with pytest.raises(BackendUnavailable):
        make_backend("double", 4)
    with pytest.raises(InvalidInput, match="cannot be unregistered"):
        unregister_backend("daqp")
    with pytest.raises(InvalidInput, match="not registered"):
        unregister_backend("double")


# --------------------------------------------------------------------------------------
# Real mink problems


@pytest.fixture(scope="module", params=["panda", "g1"])
def mink_problems(request: pytest.FixtureRequest) -> tuple[str, list[QP]]:
    require_menagerie()
    return request.param, mink_sequence(request.param, 300)


def test_mink_sequences_bind_limits(mink_problems: tuple[str, list[QP]]) -> None:
    _, seq = mink_problems
    binding = sum(
        bool(np.any(np.isclose(qp["v_mink"], qp["ub"]) | np.isclose(qp["v_mink"], qp["lb"])))
        for qp in seq
    )
    # The comparison below is only meaningful if bounds are active on many ticks.
    assert binding >= len(seq) // 2


@pytest.mark.parametrize("warm", [True, False], ids=["warm", "cold"])
@pytest.mark.parametrize("name", BACKENDS, ids=_ids)
def test_mink_problems_match_mink_daqp(
    name: BackendName, warm: bool, mink_problems: tuple[str, list[QP]]
) -> None:
    robot, seq = mink_problems
    backend = make_backend(name, seq[0]["H"].shape[0], warm_start=warm)
    worst = max(assert_close(solve(backend, qp), qp["v_mink"]) for qp in seq)
    print(f"{robot} {name.value} warm={warm}: max |v - mink daqp| = {worst:.1e} rad/s")


# --------------------------------------------------------------------------------------
# Any qpsolvers solver, as "qpsolvers:NAME"

QPSOLVERS = qpsolvers_solvers()
QPSOLVERS_TIGHT: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-10, "eps_rel": 0.0, "polishing": True, "max_iter": 100_000},
    "proxqp": {"eps_abs": 1e-11, "eps_rel": 0.0},
}


@pytest.mark.parametrize("solver", QPSOLVERS)
def test_qpsolvers_adapter_matches_exact(solver: str) -> None:
    """The generic adapter gives the exact solution of random QPs with bounds, rows and
    equalities, through every installed qpsolvers solver."""
    # The iterative solvers' defaults in qpsolvers are loose (1e-5); settings pass through.
    settings = QPSOLVERS_TIGHT.get(solver)
    backend = make_backend(f"qpsolvers:{solver}", 12, settings=settings)
    rng = np.random.default_rng(5)
    for _ in range(20):
        qp = random_qp(rng, 12, 4, 2)
        assert_close(solve(backend, qp), exact_solution(qp))


def test_qpsolvers_adapter_in_a_controller() -> None:
    """A controller on ``qpsolvers:quadprog`` commands what it commands on quadprog."""
    robot = qpik.load_robot("panda")
    q0 = robot.keyframe("home")
    out = []
    for solver in ("quadprog", "qpsolvers:quadprog"):
        task = qpik.FrameTask("tcp", "site", 1.0, 1.0)
        ctrl = qpik.Controller(robot, tasks=[task], q0=q0, solver=solver)
        task.set_target(
            mink.SE3.from_translation(np.array([0.05, 0.0, 0.0]))
            @ ctrl.configuration.get_transform_frame_to_world("tcp", "site")
        )
        res = ctrl.step(dt=0.01)
        assert res.status is qpik.Status.OK, res.message
        out.append(res.velocity)
    assert ctrl.solver == "qpsolvers:quadprog"
    np.testing.assert_allclose(out[1], out[0], atol=1e-9)


def test_qpsolvers_unknown_solver_and_bad_setting() -> None:
    with pytest.raises(BackendUnavailable, match=r"qpsolvers has no installed solver 'dapq'"):
        make_backend("qpsolvers:dapq", 3)
    with pytest.raises(BackendConfigError, match="rejected the settings"):
        make_backend("qpsolvers:osqp", 3, settings={"no_such_setting": 1})


def test_osqp_iteration_limit_is_recognised_and_refined() -> None:
    """osqp >= 1.0 numbers its statuses anew (the iteration limit is 7, not -2): on an
    ill-conditioned tick (a random arm, cond(H) 2e6) where ADMM stops at its 20000
    iterations, the outcome is LIMIT_REACHED, and the exact refinement turns the last
    iterate into the optimum (daqp's to 1e-10)."""
    pytest.importorskip("osqp")
    from dh_arms import random_arm
    from qpik.ik.backends.base import BackendOutcome

    sc = random_arm(6101)
    ctrl = qpik.Controller(
        sc.model,
        tasks=sc.tasks,
        limits=sc.limits,
        q0=sc.q0,
        solver="daqp",
        singularity_damping=None,  # the tick found with mink's QP
    )
    for k in range(14):
        sc.move(0.01 * k)
        assert ctrl.step(dt=0.01).status is qpik.Status.OK
    sc.move(0.14)
    qp = ctrl._binding.qp
    qp.assemble(0.01, ctrl.damping)
    args = (qp.H, qp.c, qp.lb, qp.ub, qp.G, qp.h)
    n = sc.model.nv
    raw = make_backend("osqp", n, settings={"refine": False}).solve(*args)
    assert raw.outcome is BackendOutcome.LIMIT_REACHED, raw.status
    assert not raw.found
    ref = make_backend("daqp", n).solve(*args)
    fixed = make_backend("osqp", n).solve(*args)
    assert fixed.found, fixed.status
    assert fixed.info["refined"]
    np.testing.assert_allclose(fixed.x, ref.x, atol=1e-10)
