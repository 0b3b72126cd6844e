"""solve_pose's native search (``qpik._native.PoseSearch``, ``qpik.ik.solve.pose_native``).

Every success is re-checked independently (MuJoCo's forward kinematics on a fresh
MjData, the error by mink's SE(3) arithmetic), and the native search is compared with the
Python search it replaces (``qpik.ik.solve.pose_search``, run with the native search switched off):
the same successes, iterations and restarts, the same configurations to the rounding of
the bounded steps' QP solver, the same draws from the seed's generator.
"""

from __future__ import annotations

import threading

import mink
import mujoco
import numpy as np
import pytest

import qpik
from qpik.ik.backends.registry import backend_names
from qpik.ik.solve import pose, pose_problem
from qpik.ik.solve import pose_native as _pose_native

native = pytest.importorskip("qpik._native", reason="qpik._native is not built")

ARMS = {"panda": "tcp", "ur5e": "tool"}
POS_TOL, ROT_TOL = 1e-5, 1e-4


def _python(monkeypatch: pytest.MonkeyPatch, on: bool) -> None:
    """Run the Python search (on) or the native one (off) from here on in the test."""
    monkeypatch.setattr(_pose_native, "_native", None if on else native)


def _pose(model: mujoco.MjModel, data: mujoco.MjData, kind: str, name: str) -> mink.SE3:
    if kind == "site":
        i = model.site(name).id
        R, p = data.site_xmat[i], data.site_xpos[i]
    else:
        i = model.body(name).id
        R, p = data.xmat[i], data.xpos[i]
    return mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R.reshape(3, 3)), p.copy())


def _fk(model: mujoco.MjModel, q: np.ndarray, frame: str) -> mink.SE3:
    """The site's world pose at q, from a fresh MjData (independent of solve_pose)."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    return _pose(model, data, "site", frame)


def _errors(T: mink.SE3, T_target: mink.SE3) -> tuple[float, float]:
    pos = float(np.linalg.norm(T.translation() - T_target.translation()))
    rot = float(np.linalg.norm((T.rotation().inverse() @ T_target.rotation()).log()))
    return pos, rot


def _targets(model: mujoco.MjModel, frame: str, n: int, seed: int) -> list[mink.SE3]:
    rng = np.random.default_rng(seed)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    return [_fk(model, rng.uniform(lo, hi), frame) for _ in range(n)]


def _in_limits(model: mujoco.MjModel, q: np.ndarray) -> bool:
    for j in range(model.njnt):
        if model.jnt_limited[j]:
            a = model.jnt_qposadr[j]
            lo, hi = model.jnt_range[j]
            if not lo <= q[a] <= hi:
                return False
    return True


def _entries(model: mujoco.MjModel) -> list[object]:
    """The native search entries of the model's cached problems (None: Python search)."""
    problems = pose_problem._CACHE.values(model)
    return [p.__dict__[_pose_native._ATTR] for p in problems if _pose_native._ATTR in p.__dict__]


def test_the_native_search_runs_by_default() -> None:
    model = qpik.load_model("panda")
    pose.clear_cache()
    res = qpik.solve_pose(model, {"tcp": np.array([0.4, 0.1, 0.5])})
    assert res.success
    entries = _entries(model)
    assert len(entries) == 1
    assert entries[0] is not None


@pytest.mark.parametrize("robot", sorted(ARMS))
@pytest.mark.parametrize("start", ["home", "random"])
def test_random_reachable_poses(robot: str, start: str) -> None:
    model = qpik.load_model(robot)
    frame = ARMS[robot]
    targets = _targets(model, frame, 200, seed=11)
    starts = np.random.default_rng(12)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    solved = 0
    for T in targets:
        q0 = None if start == "home" else starts.uniform(lo, hi)
        res = qpik.solve_pose(model, {frame: T}, q0=q0, seed=5)
        assert _in_limits(model, res.q)
        pos, rot = _errors(_fk(model, res.q, frame), T)
        # The reported errors are the ones MuJoCo's FK gives (to rounding).
        assert abs(pos - res.position_error) < 1e-9
        assert abs(rot - res.orientation_error) < 1e-8
        if res.success:
            solved += 1
            assert pos <= POS_TOL
            assert rot <= ROT_TOL
            assert res.message.startswith("converged after")
    assert solved >= 199  # >= 99.5%


@pytest.mark.parametrize("method", ["lm", "dls", "nr"])
@pytest.mark.parametrize("robot", sorted(ARMS))
def test_the_same_answers_as_the_python_search(
    robot: str, method: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    model = qpik.load_model(robot)
    frame = ARMS[robot]
    targets = _targets(model, frame, 40, seed=21)
    starts = np.random.default_rng(22)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    q0s = [None] * 20 + [starts.uniform(lo, hi) for _ in range(20)]
    runs: dict[bool, list[qpik.PoseResult]] = {}
    states = {}
    for python in (True, False):
        _python(monkeypatch, python)
        rng = np.random.default_rng(23)
        runs[python] = [
            qpik.solve_pose(model, {frame: T}, q0=q0, method=method, seed=rng)
            for T, q0 in zip(targets, q0s, strict=True)
        ]
        states[python] = rng.bit_generator.state
    assert states[True] == states[False]  # the same numbers drawn
    for a, b in zip(runs[True], runs[False], strict=True):
        assert a.success == b.success
        assert (a.iterations, a.restarts) == (b.iterations, b.restarts)
        # daqp (Python) and DenseQP (native) solve the bounded steps to ~1e-12: the
        # iterates agree to the tolerance's order (measured: within 1e-6 but for rare NR
        # solves that end elsewhere in the null space).
        T_a, T_b = _fk(model, a.q, frame), _fk(model, b.q, frame)
        pa, ra = _errors(T_a, T_b)
        assert pa <= 2 * POS_TOL
        assert ra <= 2 * ROT_TOL
        assert b.message.split(" after ")[0] == a.message.split(" after ")[0]


def test_steps_inside_the_limits_are_the_python_search_bit_for_bit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The UR5e's limits (+-2 pi) are rarely met: most solves never need the bounded QP,
    # and then every iterate is computed by the same MuJoCo routines in the same order.
    model = qpik.load_model("ur5e")
    targets = _targets(model, "tool", 40, seed=31)
    out = {}
    for python in (True, False):
        _python(monkeypatch, python)
        out[python] = [qpik.solve_pose(model, {"tool": T}, seed=1) for T in targets]
    same = sum(np.array_equal(a.q, b.q) for a, b in zip(out[True], out[False], strict=True))
    assert same >= 36  # measured: 40 of 40 (290 of 300 poses of another draw)


def test_a_seed_reproduces_the_solve() -> None:
    model = qpik.load_model("panda")
    targets = _targets(model, "tcp", 30, seed=41)
    first = [qpik.solve_pose(model, {"tcp": T}, seed=7) for T in targets]
    again = [qpik.solve_pose(model, {"tcp": T}, seed=7) for T in targets]
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.q, b.q)
        assert (a.iterations, a.restarts) == (b.iterations, b.restarts)
    assert sum(r.restarts for r in first) > 0  # the seed was used
    many = qpik.solve_poses(model, "tcp", targets, seed=3, progress=False)
    many_again = qpik.solve_poses(model, "tcp", targets, seed=3, progress=False)
    for a, b in zip(many, many_again, strict=True):
        np.testing.assert_array_equal(a.q, b.q)


def test_a_seed_numpy_rejects_behaves_as_before() -> None:
    # The Python search makes its generator at the first restart only: a negative seed
    # fails only when a restart is needed.
    model = qpik.load_model("panda")
    assert qpik.solve_pose(model, {"tcp": np.array([0.4, 0.1, 0.5])}, seed=-1).success
    with pytest.raises(ValueError):
        qpik.solve_pose(model, {"tcp": np.array([3.0, 0.0, 0.5])}, seed=-1, max_restarts=1)


def test_the_same_results_whatever_thread_runs_them() -> None:
    targets = _targets(qpik.load_model("panda"), "tcp", 20, seed=51)

    def solve_all(out: list[np.ndarray]) -> None:
        model = qpik.load_model("panda")  # one model per thread
        out.extend(qpik.solve_pose(model, {"tcp": T}, seed=9).q for T in targets)

    reference: list[np.ndarray] = []
    solve_all(reference)
    results: list[list[np.ndarray]] = [[], []]
    threads = [threading.Thread(target=solve_all, args=(r,)) for r in results]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in results:
        assert len(r) == len(reference)
        for a, b in zip(r, reference, strict=True):
            np.testing.assert_array_equal(a, b)


def test_floating_base_and_several_frames(monkeypatch: pytest.MonkeyPatch) -> None:
    # The humanoid: a free joint (nq != nv: mj_integratePos), both hands' full poses and a
    # foot's position (15 rows), targets from random configurations of the limited joints.
    model = qpik.load_model("humanoid")
    data = mujoco.MjData(model)
    rng = np.random.default_rng(61)
    targets = []
    for _ in range(12):
        q = model.key_qpos[0].copy()
        for j in range(model.njnt):
            if model.jnt_limited[j]:
                q[model.jnt_qposadr[j]] = rng.uniform(*model.jnt_range[j])
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        t: dict[str, object] = {
            h: _pose(model, data, "site", h) for h in ("left_hand", "right_hand")
        }
        t["left_foot"] = data.site_xpos[model.site("left_foot").id].copy()
        targets.append(t)
    out = {}
    for python in (True, False):
        _python(monkeypatch, python)
        out[python] = [qpik.solve_pose(model, t, max_restarts=5, seed=2) for t in targets]
    for t, a, b in zip(targets, out[True], out[False], strict=True):
        assert (a.success, a.iterations, a.restarts) == (b.success, b.iterations, b.restarts)
        np.testing.assert_allclose(b.q, a.q, atol=1e-9)
        assert _in_limits(model, b.q)
        if b.success:
            for name in ("left_hand", "right_hand"):
                pos, rot = _errors(_fk(model, b.q, name), t[name])  # type: ignore[arg-type]
                assert pos <= POS_TOL
                assert rot <= ROT_TOL


def test_more_rows_than_dofs(monkeypatch: pytest.MonkeyPatch) -> None:
    # Two full poses on the UR5e: 12 rows, 6 dofs (the primal step (J'J + lambda I)^-1 J'e).
    model = qpik.load_model("ur5e")
    data = mujoco.MjData(model)
    rng = np.random.default_rng(71)
    targets = []
    for _ in range(20):
        data.qpos[:] = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        mujoco.mj_kinematics(model, data)
        targets.append(
            {
                "tool": _pose(model, data, "site", "tool"),
                "wrist_3_link": _pose(model, data, "body", "wrist_3_link"),
            }
        )
    out = {}
    for python in (True, False):
        _python(monkeypatch, python)
        out[python] = [qpik.solve_pose(model, t) for t in targets]
    for a, b in zip(out[True], out[False], strict=True):
        assert (a.success, a.iterations, a.restarts) == (b.success, b.iterations, b.restarts)
        np.testing.assert_allclose(b.q, a.q, atol=1e-9)
    assert all(r.success for r in out[False])


def test_unreachable_target_and_time_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    model = qpik.load_model("panda")
    far = np.array([3.0, 0.0, 0.5])  # beyond the arm's reach
    out = {}
    for python in (True, False):
        _python(monkeypatch, python)
        out[python] = qpik.solve_pose(model, {"tcp": far}, max_restarts=4, seed=1)
    a, b = out[True], out[False]
    assert not b.success
    assert _in_limits(model, b.q)
    assert (a.iterations, a.restarts) == (b.iterations, b.restarts)
    assert b.position_error == pytest.approx(a.position_error, rel=1e-6)
    assert b.message.startswith("no convergence in 5 searches of at most 100 iterations")
    # A time limit shorter than one search stops at it (the best configuration returned).
    res = qpik.solve_pose(model, {"tcp": far}, max_restarts=1000, time_limit=1e-3)
    assert not res.success
    assert "time limit 0.001 s reached" in res.message
    assert res.restarts < 1000
    assert _in_limits(model, res.q)
    # Any finite budget is a budget (a very long one is not a clock overflow).
    near = np.array([0.4, 0.1, 0.5])
    assert qpik.solve_pose(model, {"tcp": near}, time_limit=1e300).success


def test_other_backends_run_the_python_search() -> None:
    pose.clear_cache()
    model = qpik.load_model("panda")
    target = {"tcp": np.array([0.4, 0.1, 0.5])}
    assert qpik.solve_pose(model, target, solver="native").success
    entries = _entries(model)
    assert len(entries) == 1
    assert entries[0] is not None
    installed = [str(getattr(n, "value", n)) for n in backend_names(installed=True)]
    other = next((n for n in installed if n not in ("daqp", "native")), None)
    if other is None:
        pytest.skip("no QP backend besides daqp and native is installed")
    assert qpik.solve_pose(model, target, solver=other).success
    entries = _entries(model)
    assert len(entries) == 2
    assert entries[1] is None  # the Python search, with the backend asked for


def test_native_arguments_are_checked() -> None:
    model = qpik.load_model("panda")
    data = mujoco.MjData(model)
    i64 = np.zeros(1, dtype=np.int64)
    ones = np.ones(1, dtype=np.int64)
    nv = model.nv
    lo, hi = model.jnt_range[:, 0].copy(), model.jnt_range[:, 1].copy()
    empty_i = np.zeros(0, dtype=np.int64)
    site = np.array([int(mujoco.mjtObj.mjOBJ_SITE)], dtype=np.int64)
    ps = native.PoseSearch(
        model, data, site, i64, ones, ones, True, lo, hi, empty_i, empty_i,
        np.arange(nv, dtype=np.int64), lo, hi,
    )  # fmt: skip
    assert ps.rows == 6
    with pytest.raises(ValueError, match="ids"):
        native.PoseSearch(
            model, data, site, np.array([99], dtype=np.int64), ones, ones, True, lo, hi,
            empty_i, empty_i, empty_i, np.zeros(0), np.zeros(0),
        )  # fmt: skip
    with pytest.raises(ValueError, match="lower must not exceed upper"):
        native.PoseSearch(
            model, data, site, i64, ones, ones, True, hi, lo, empty_i, empty_i, empty_i,
            np.zeros(0), np.zeros(0),
        )  # fmt: skip
    with pytest.raises(ValueError, match="method"):
        ps.configure(7, 1e-5, 1e-4, 100, 5, 1e-6, 0.1, 5, 0.5)
    with pytest.raises(ValueError, match="max_iterations"):
        ps.configure(2, 1e-5, 1e-4, 0, 5, 1e-6, 0.1, 5, 0.5)
    q = np.zeros(model.nq)
    with pytest.raises(ValueError, match="positions"):
        ps.solve(q, np.zeros((2, 3)), np.ones((1, 4)), 1.0, 0, 0, 0, 1)
    with pytest.raises(TypeError):  # arrays are taken as they are: float64 only
        ps.solve(q.astype(np.float32), np.zeros((1, 3)), np.ones((1, 4)), 1.0, 0, 0, 0, 1)
    out = ps.solve(q, np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), 1.0, 0, 0, 0, 1)
    assert out[0].shape == (model.nq,)
    assert not out[0].flags.writeable
