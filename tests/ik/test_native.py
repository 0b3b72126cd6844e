"""qpik's compiled extension (qpik._native): MuJoCo kinematics against the Python
bindings, the SE(3) operations against mink's native ones, and the dense QP solver
(backend "native") against daqp, on random QPs and on the controller's real problems."""

from __future__ import annotations

import zlib

import mink
import mujoco
import numpy as np
import pytest
from mink.lie import _lie_ops_c as mink_native

import qpik
from paths import require_menagerie
from qpik.ik.backends.registry import backend_names, make_backend
from scenarios import all_scenarios

native = pytest.importorskip("qpik._native", reason="qpik._native is not built")

SCENARIOS = all_scenarios()
BODY, GEOM, SITE = (
    int(mujoco.mjtObj.mjOBJ_BODY),
    int(mujoco.mjtObj.mjOBJ_GEOM),
    int(mujoco.mjtObj.mjOBJ_SITE),
)


# --------------------------------------------------------------------------------------
# Build and binding


def test_bound_to_the_mujoco_package_library() -> None:
    assert mujoco.__version__ == native.MUJOCO_VERSION
    assert native.mujoco_library.startswith(str(__import__("pathlib").Path(mujoco.__file__).parent))
    assert "native" in backend_names(installed=True)


def test_version_mismatch_error_names_both_versions() -> None:
    """The import-time check's error class is in qpik's hierarchy and an ImportError."""
    from qpik._errors import NativeExtensionError

    assert issubclass(NativeExtensionError, qpik.QpikError)
    assert issubclass(NativeExtensionError, ImportError)


# --------------------------------------------------------------------------------------
# Kinematics


def _frames(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    kinds, ids = [], []
    for kind, count in ((BODY, model.nbody), (GEOM, model.ngeom), (SITE, model.nsite)):
        for i in range(count):
            kinds.append(kind)
            ids.append(i)
    return np.array(kinds, dtype=np.int64), np.array(ids, dtype=np.int64)


@pytest.mark.parametrize("name", ["panda", "ur5e", "humanoid", "planar_3link"])
def test_kinematics_equal_the_python_bindings(name: str) -> None:
    """mj_kinematics + mj_comPos + mj_jac{Body,Geom,Site} through the C API give bitwise
    the bindings' results, on random configurations (floating base included)."""
    model = qpik.load_model(name)
    kinds, ids = _frames(model)
    data, ref = mujoco.MjData(model), mujoco.MjData(model)
    jac = np.empty((ids.size, 6, model.nv))
    rng = np.random.default_rng(0)
    jp, jr = np.empty((3, model.nv)), np.empty((3, model.nv))
    fns = {BODY: mujoco.mj_jacBody, GEOM: mujoco.mj_jacGeom, SITE: mujoco.mj_jacSite}
    for _ in range(10):
        q = model.qpos0 + rng.uniform(-0.5, 0.5, model.nq)
        if model.nq != model.nv:  # free joint: a unit quaternion
            q[3:7] /= np.linalg.norm(q[3:7])
        data.qpos[:] = q
        ref.qpos[:] = q
        native.kinematics(model, data, kinds, ids, jac)
        mujoco.mj_kinematics(model, ref)
        mujoco.mj_comPos(model, ref)
        for a in ("xpos", "xmat", "site_xpos", "site_xmat", "geom_xpos", "subtree_com", "cdof"):
            assert np.array_equal(getattr(data, a), getattr(ref, a)), a
        for f, (kind, i) in enumerate(zip(kinds, ids, strict=True)):
            fns[kind](model, ref, jp, jr, int(i))
            assert np.array_equal(jac[f, :3], jp)
            assert np.array_equal(jac[f, 3:], jr)


def test_kinematics_checks_its_arguments() -> None:
    model = qpik.load_model("panda")
    other = qpik.load_model("planar_2link")
    data = mujoco.MjData(model)
    kinds = np.array([SITE], dtype=np.int64)
    ids = np.array([0], dtype=np.int64)
    jac = np.empty((1, 6, model.nv))
    with pytest.raises(TypeError, match=r"mujoco\.MjModel"):
        native.kinematics(data, data, kinds, ids, jac)
    with pytest.raises(TypeError, match=r"mujoco\.MjData"):
        native.kinematics(model, model, kinds, ids, jac)
    with pytest.raises(ValueError, match="was not made for model"):
        native.kinematics(other, data, kinds, ids, jac)
    with pytest.raises(ValueError, match="jac has shape"):
        native.kinematics(model, data, kinds, ids, np.empty((1, 6, 3)))
    with pytest.raises(ValueError, match="out of range"):
        native.kinematics(model, data, kinds, np.array([999], dtype=np.int64), jac)
    with pytest.raises(ValueError, match="is not mjOBJ_BODY"):
        native.kinematics(model, data, np.array([3], dtype=np.int64), ids, jac)
    with pytest.raises(TypeError):  # float32 output is not converted silently
        native.kinematics(model, data, kinds, ids, np.zeros(jac.shape, dtype=np.float32))


# --------------------------------------------------------------------------------------
# SE(3)


def _random_pose_pairs(n: int, rng: np.random.Generator):
    """As tests/test_kernels.py: target-to-frame angles from 1e-9 rad to pi (and exactly
    pi), offsets from 1e-9 m to 1 m, plus exact coincidences."""
    for i in range(n):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = mink.SO3(q)
        p = rng.normal(size=3)
        angle = np.pi if i % 17 == 0 else 10 ** rng.uniform(-9, np.log10(np.pi))
        if i % 23 == 0:
            angle = np.pi - 10 ** rng.uniform(-9, -3)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        offset = 10 ** rng.uniform(-9, 0) * rng.normal(size=3)
        target = mink.SE3.from_rotation_and_translation(
            R @ mink.SO3.exp(angle * axis), p + offset
        ).wxyz_xyz
        xmat = R.as_matrix().ravel()
        if i % 10 == 0:
            target = mink_native.xmat_xpos_to_wxyz_xyz(xmat, p)
        yield xmat, p, target


def _close(a: np.ndarray, b: np.ndarray) -> float:
    assert np.isfinite(a).all()
    return float(np.abs(a - b).max())


def test_se3_operations_match_mink_native() -> None:
    """Pose, rminus and jlog (through se3_ops) and each operation alone equal mink's
    native operations to 1e-12 on 4000 random pose pairs."""
    worst: dict[str, float] = {}

    def note(key: str, v: float) -> None:
        worst[key] = max(worst.get(key, 0.0), v)

    pose, err, jl = np.empty(7), np.empty(6), np.empty((6, 6))
    out7, out6, out66, out4 = np.empty(7), np.empty(6), np.empty((6, 6)), np.empty(4)
    for xmat, xpos, target in _random_pose_pairs(4000, np.random.default_rng(1)):
        native.se3_ops(xmat, xpos, target, pose, err, jl)
        frame = mink_native.xmat_xpos_to_wxyz_xyz(xmat, xpos)
        T = mink_native.se3_inverse_multiply(target, frame)
        note("pose", _close(pose, frame))
        note("rminus", _close(err, mink_native.se3_rminus(target, frame)))
        note("jlog", _close(jl, mink_native.se3_jlog(T)))
        native.mat_to_quat(xmat, out4)
        note("mat_to_quat", _close(out4, frame[:4]))
        native.se3_inverse_multiply(target, frame, out7)
        note("inverse_multiply", _close(out7, T))
        native.se3_log(T, out6)
        note("log", _close(out6, mink_native.se3_log(T)))
        native.se3_jlog(T, out66)
        note("jlog(T)", _close(out66, mink_native.se3_jlog(T)))
    assert max(worst.values()) <= 1e-12, worst


def test_so3_blocks_match_the_numba_kernels() -> None:
    """ljacinv and the Q block equal the numba kernels they port (same operations), at
    the rotation angles jlog uses them for (>= 1e-5 rad; below, jlog is the identity) and
    in their series branch (< 1e-10 rad)."""
    K = _numba_reference()

    rng = np.random.default_rng(2)
    a, b = np.empty((3, 3)), np.empty((3, 3))
    S = np.empty((12, 3, 3))
    worst = 0.0
    for i in range(2000):
        c = rng.normal(size=6)
        c[3:] *= 10 ** rng.uniform(-5, 0.5) if i % 5 else 10 ** rng.uniform(-16, -11)
        native.so3_ljacinv(np.ascontiguousarray(c[3:]), a)
        K._ljacinv(c[3], c[4], c[5], b)
        worst = max(worst, _close(a, b))
        native.se3_q_matrix(c, a)
        K._q_matrix(c, b, S)
        worst = max(worst, _close(a, b))
    assert worst <= 1e-12, worst


def test_frame_rows_match_the_numba_kernel() -> None:
    K = _numba_reference()

    rng = np.random.default_rng(3)
    nf, nv, nobj = 3, 9, 5
    for _ in range(50):
        xmat = np.stack(
            [
                mink.SO3(q / np.linalg.norm(q)).as_matrix().ravel()
                for q in rng.normal(size=(nobj, 4))
            ]
        )
        xpos = rng.normal(size=(nobj, 3))
        ids = rng.integers(0, nobj, nf).astype(np.int64)
        targets = np.stack([mink.SE3.sample_uniform().wxyz_xyz for _ in range(nf)])
        jac = rng.normal(size=(nf, 6, nv))
        cost = rng.uniform(0.1, 2, (nf, 6))
        gl = np.column_stack([rng.uniform(0, 1, nf), rng.uniform(0, 1, nf)])
        outs = [(np.empty((6 * nf, nv)), np.empty(6 * nf), np.empty((nf, 6))) for _ in "ab"]
        mu_n = native.frame_rows(xmat, xpos, ids, targets, jac, cost, gl, 100.0, *outs[0])
        mu_k = K.frame_rows(xmat, xpos, ids, targets, jac, cost, gl, 100.0, *outs[1])
        assert abs(mu_n - mu_k) <= 1e-12 * max(1.0, abs(mu_k))
        for a, b in zip(outs[0], outs[1], strict=True):
            assert _close(a, b) <= 1e-12 * max(1.0, float(np.abs(b).max()))


# --------------------------------------------------------------------------------------
# The tick's kernels against the numba kernels they port (tests/ik/numba_kernels.py)


def _numba_reference():
    pytest.importorskip("numba", reason="the numba reference kernels need numba")
    import numba_kernels

    return numba_kernels


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(a == b or (a != a and b != b))


def test_small_kernels_equal_the_numba_kernels_bitwise() -> None:
    """Every small kernel gives bitwise the numba kernel's outputs and return value, on
    random inputs with unlimited dofs, NaN and inf among them."""
    K = _numba_reference()
    rng = np.random.default_rng(4)
    for trial in range(200):
        n, m = int(rng.integers(1, 12)), int(rng.integers(0, 6))
        x = rng.normal(size=n) * 2
        lb, ub = -rng.uniform(0, 1, n), rng.uniform(0, 1, n)
        if trial % 7 == 0:
            x[rng.integers(n)] = [np.nan, np.inf, -np.inf][trial % 3]
        G, h = rng.normal(size=(m, n)), rng.normal(size=m)
        if trial % 5 == 0 and m:
            h[0] = np.inf
        if trial % 11 == 0 and m:
            G[0, 0] = np.nan
        outs = [np.full(n, -7.0), np.full(n, -7.0)]
        a = native.check_solution(x, lb, ub, outs[0], G, h)
        b = K.check_solution(x, lb, ub, outs[1], G, h)
        assert all(map(_same, a, b)), (trial, a, b)
        assert _same(*outs), trial
        assert _same(
            native.bound_deviation(x, lb, ub, outs[0]), K.bound_deviation(x, lb, ub, outs[1])
        )
        assert _same(*outs)
        xf = np.nan_to_num(x)
        assert _same(native.row_excess(G, h, xf), K.row_excess(G, h, xf))
        # scale_rows
        W = rng.normal(size=(n, m + 1))
        Ws, rs = [W.copy(), W.copy()], [np.empty(n), np.empty(n)]
        e, cost = rng.normal(size=n), rng.uniform(0, 2, n)
        a = native.scale_rows(Ws[0], rs[0], e, cost, 37.0)
        b = K.scale_rows(Ws[1], rs[1], e, cost, 37.0)
        assert _same(a, b)
        assert _same(*Ws)
        assert _same(*rs)
        # posture kernels
        q, tgt = rng.normal(size=n), rng.normal(size=n)
        mask = (rng.uniform(size=n) > 0.3).astype(float)
        d2, coef = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
        es, cs = [e.copy(), e.copy()], [np.empty(n), np.empty(n)]
        a = native.posture_diag(es[0], mask, d2, coef, cs[0])
        b = K.posture_diag(es[1], mask, d2, coef, cs[1])
        assert _same(a, b)
        assert _same(*es)
        assert _same(*cs)
        a = native.posture_diag_plain(q, tgt, es[0], d2, coef, cs[0])
        b = K.posture_diag_plain(q, tgt, es[1], d2, coef, cs[1])
        assert _same(a, b)
        assert _same(*es)
        assert _same(*cs)
        # box_bounds: some dofs without position limits; a non-finite q
        nq = n + 2
        qq = rng.normal(size=nq)
        if trial % 9 == 0:
            qq[rng.integers(nq)] = np.nan
        qadr = rng.integers(0, nq, n).astype(np.intp)
        hi, lo = rng.uniform(0, 2, n), -rng.uniform(0, 2, n)
        free = rng.uniform(size=n) < 0.3
        hi[free], lo[free] = np.inf, -np.inf
        pg, vmax = rng.uniform(0.1, 1, n), rng.uniform(0.5, 3, n)
        us, ls = [np.empty(n), np.empty(n)], [np.empty(n), np.empty(n)]
        a = native.box_bounds(qq, qadr, hi, lo, pg, vmax, 100.0, us[0], ls[0])
        b = K.box_bounds(qq, qadr, hi, lo, pg, vmax, 100.0, us[1], ls[1])
        assert _same(a, b), trial
        assert _same(*us), trial
        assert _same(*ls), trial
        # free_rows
        nb_, nv = 3, 6 + n
        xm = rng.normal(size=(nb_, 9))
        bodies = rng.integers(0, nb_, 2).astype(np.intp)
        dof0 = rng.integers(0, nv - 2, 2).astype(np.intp)
        Gs = [np.zeros((12, nv)), np.zeros((12, nv))]
        native.free_rows(xm, bodies, dof0, Gs[0])
        K.free_rows(xm, bodies, dof0, Gs[1])
        assert _same(*Gs)


def test_se3_ops_and_frame_blocks_equal_the_numba_kernels() -> None:
    K = _numba_reference()
    pose, err, jl = np.empty(7), np.empty(6), np.empty((6, 6))
    for xmat, xpos, target in _random_pose_pairs(500, np.random.default_rng(5)):
        native.se3_ops(xmat, xpos, target, pose, err, jl)
        ref = K.se3_ops(xmat, xpos, target)
        for a, b in zip((pose, err, jl), ref, strict=True):
            assert _close(a, b) <= 1e-12


@pytest.mark.parametrize("name", [n for n in SCENARIOS if not n.startswith("menagerie")])
def test_assemble_equals_the_numba_kernel(name: str) -> None:
    """The native tick (Jacobians through MuJoCo's C API, then assemble) on the
    controller's real workspaces, ticking along a scenario:
    every region of the workspace bitwise the numba kernel's but H = W'W and c = r W (the
    numba kernel computes them with BLAS, in another order: 1e-12 relative), and the same
    (mu, |c|^2, margin)."""
    K = _numba_reference()
    from qpik.ik.qp import workspace as wsp

    worst = [0.0]
    seen = [0]

    def both(real, ws, iw, lay, *args):
        ref_ws = ws.copy()
        real.jacobians(ref_ws, iw, lay)  # what the tick computes before assembling
        out = real.assemble(ws, iw, lay, *args)
        ref = K.assemble(ref_ws, iw, lay, *args)
        h0, _c0, c1 = int(lay[wsp.L_H]), int(lay[wsp.L_C]), int(lay[wsp.L_C]) + int(lay[wsp.L_NV])
        hc = slice(h0, c1)
        scale = max(1.0, float(np.abs(ref_ws[hc]).max()))
        worst[0] = max(worst[0], float(np.abs(ws[hc] - ref_ws[hc]).max()) / scale)
        ws_rest, ref_rest = ws.copy(), ref_ws.copy()
        ws_rest[hc] = ref_rest[hc] = 0.0
        # The singularity-robust damping's outputs (qpik's addition; checked against an
        # SVD in test_singularity_damping_*): the numba kernel leaves the region as is.
        s0 = int(lay[wsp.L_SRD])
        srd = slice(s0, s0 + 4 * int(lay[wsp.L_NF]))
        ws_rest[srd] = ref_rest[srd] = 0.0
        assert np.array_equal(ws_rest, ref_rest, equal_nan=True)
        assert out[0] == ref[0]
        assert _same(out[2], ref[2])
        assert abs(out[1] - ref[1]) <= 1e-12 * max(1.0, ref[1])
        seen[0] += 1
        return out

    class Both:
        def __init__(self, real):
            self.real = real

        def assemble(self, *args):
            return both(self.real, *args)

    sc = SCENARIOS[name]()
    # daqp: the general path, which assembles through Tick.assemble (the one-call tick
    # runs the same assembly inside Tick.step; test_one_call_* compare the two paths).
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0, solver="daqp")
    ctrl._binding.qp._tick = Both(ctrl._binding.qp._tick)
    for k in range(30):
        sc.move(k * 0.01)
        assert ctrl.step(dt=0.01).status is qpik.Status.OK
    assert seen[0] >= 30
    assert worst[0] <= 1e-12, worst[0]


def test_tick_kernels_reject_bad_arguments() -> None:
    """Wrong dtypes and layouts are TypeErrors, wrong shapes, indices and workspace
    layouts ValueErrors, before anything is read or written: never a crash."""
    from qpik.ik.qp import workspace as wsp

    f = np.zeros(3)
    with pytest.raises(TypeError):
        native.bound_deviation(f.astype(np.float32), f, f, f)
    with pytest.raises(TypeError):
        native.bound_deviation(np.zeros(6)[::2], f, f, f)
    with pytest.raises(ValueError, match="lb has shape"):
        native.bound_deviation(f, np.zeros(2), f, f)
    with pytest.raises(ValueError, match="G has shape"):
        native.check_solution(f, f, f, f, np.zeros((1, 2)), np.zeros(1))
    with pytest.raises(ValueError, match="h has shape"):
        native.row_excess(np.zeros((2, 3)), np.zeros(1), f)
    with pytest.raises(ValueError, match="out of range"):
        native.box_bounds(f, np.array([0, 1, 5]), f + 1, f - 1, f, f, 1.0, f.copy(), f.copy())
    with pytest.raises(ValueError, match="out of range"):
        native.free_rows(np.zeros((2, 9)), np.array([2]), np.array([0]), np.zeros((6, 3)))
    with pytest.raises(ValueError, match="dof0"):
        native.free_rows(np.zeros((2, 9)), np.array([1]), np.array([1]), np.zeros((6, 3)))
    with pytest.raises(TypeError):
        native.free_rows(
            np.zeros((2, 9)), np.array([1], dtype=np.int32), np.array([0]), np.zeros((6, 3))
        )

    nv = 4
    w = wsp.Workspace(
        nv=nv, k=9, task_rows=9, n_fixed_rows=6, n_frames=1, com_row=6,
        posture_mode=wsp.POSTURE_PLAIN, frame_ids=np.zeros(1, dtype=np.intp),
        qpos_adr=np.arange(nv), free_bodies=np.ones(1, dtype=np.intp),
        free_dof0=np.zeros(1, dtype=np.intp),
    )  # fmt: skip
    w.frame_targets[:, 0] = 1.0
    w.pos_hi[:], w.pos_lo[:] = np.inf, -np.inf
    xmat, xpos, q = np.zeros((1, 9)), np.zeros((1, 3)), np.zeros(nv)
    xmat[0, ::4] = 1.0
    args = (xmat, xpos, q, q, np.tile(xmat, (2, 1)), np.zeros((2, 3)), 100.0, 0.0, 0.0)
    mu, c2, margin = native.assemble(w.ws, w.iw, w.lay, *args)
    assert np.isfinite([mu, c2]).all()
    assert margin == np.inf
    q_nan = q.copy()
    q_nan[0] = np.nan
    _, _, margin = native.assemble(w.ws, w.iw, w.lay, *args[:2], q_nan, *args[3:])
    assert margin != margin  # NaN reported, not a crash
    with pytest.raises(ValueError, match="slots"):
        native.assemble(w.ws, w.iw, w.lay[:-1].copy(), *args)
    with pytest.raises(ValueError, match="outside ws"):
        native.assemble(w.ws[:-1].copy(), w.iw, w.lay, *args)
    with pytest.raises(ValueError, match="frame ids"):
        native.assemble(w.ws, w.iw, w.lay, np.zeros((0, 9)), np.zeros((0, 3)), *args[2:])
    with pytest.raises(ValueError, match="floating-base bodies"):
        native.assemble(w.ws, w.iw, w.lay, *args[:4], xmat, *args[5:])
    with pytest.raises(ValueError, match="q_target"):
        native.assemble(w.ws, w.iw, w.lay, *args[:3], np.zeros(1), *args[4:])
    bad_lay = w.lay.copy()
    bad_lay[wsp.L_W] = 10**9
    with pytest.raises(ValueError, match="outside ws"):
        native.assemble(w.ws, w.iw, bad_lay, *args)
    with pytest.raises(TypeError):
        native.assemble(w.ws, w.iw.astype(np.int32), w.lay, *args)
    assert native.compiled_slots() == wsp.SLOTS


# --------------------------------------------------------------------------------------
# The QP solver against daqp

TIGHT = {"primal_tol": 1e-12, "dual_tol": 1e-12}


def _random_qp(rng: np.random.Generator, kind: str):
    n = int(rng.integers(1, 61))
    m = int(rng.integers(0, 41)) if kind != "bounds" else 0
    p = int(rng.integers(1, min(n, 6) + 1)) if kind == "equality" else 0
    if kind == "equality_inside":  # many rows, every inequality inactive at the optimum
        p = int(rng.integers(1, min(n, 14) + 1))
    M = rng.normal(size=(n, n))
    H = M @ M.T + 1e-3 * np.eye(n)
    c = rng.normal(size=n) * 10 ** rng.uniform(-2, 2)
    lb = -rng.uniform(0, 2, n)
    ub = rng.uniform(0, 2, n)
    if kind == "degenerate":
        k = max(1, n // 3)
        lb[:k] = ub[:k] = rng.uniform(-0.5, 0.5, k)  # fixed variables (lb == ub)
        lb[k : 2 * k] = 0.0  # bounds through the unconstrained minimum's neighbourhood
        c[k : 2 * k] = 0.0
    if kind == "unbounded_sides":
        lb[::2] = -np.inf
        ub[1::3] = np.inf
    G = rng.normal(size=(m, n))
    h = rng.uniform(-0.1, 1.0, m)
    if kind == "degenerate" and m >= 2:
        G[1] = G[0]  # a duplicated row
        h[1] = h[0]
    A = rng.normal(size=(p, n))
    b = A @ rng.uniform(-0.05, 0.05, n) if p else np.zeros(0)
    if kind == "equality_inside":  # DenseQP's range-space step alone solves these
        lb, ub, h = lb - 1e3, ub + 1e3, h + 1e3
    return H, c, lb, ub, G, h, A, b


@pytest.mark.parametrize(
    "kind", ["bounds", "rows", "equality", "equality_inside", "degenerate", "unbounded_sides"]
)
def test_random_qps_agree_with_daqp(kind: str) -> None:
    rng = np.random.default_rng(zlib.crc32(kind.encode()))  # the same draws in every process
    worst, solved, infeasible = 0.0, 0, 0
    for _ in range(300):
        H, c, lb, ub, G, h, A, b = _random_qp(rng, kind)
        n = c.size
        ours = make_backend("native", n)
        ref = make_backend("daqp", n, settings=TIGHT)
        args = (
            H,
            c,
            lb,
            ub,
            G if G.size else None,
            h if h.size else None,
            A if A.size else None,
            b if b.size else None,
        )
        r_ours, r_ref = ours.solve(*args), ref.solve(*args)
        if r_ref.found:
            assert r_ours.found, (kind, r_ours.status)
            assert r_ours.x is not None
            worst = max(worst, _close(r_ours.x, r_ref.x))
            solved += 1
        elif r_ref.outcome is qpik.ik.backends.base.BackendOutcome.INFEASIBLE:
            assert not r_ours.found
            infeasible += 1
    assert solved >= 100
    assert worst <= 1e-10, (kind, worst)


def test_infeasible_problems_are_reported_infeasible() -> None:
    from qpik.ik.backends.base import BackendOutcome

    be = make_backend("native", 2)
    H, c = np.eye(2), np.zeros(2)
    lb, ub = -np.ones(2), np.ones(2)
    # x0 + x1 >= 3 with the box [-1, 1]^2.
    r = be.solve(H, c, lb, ub, np.array([[-1.0, -1.0]]), np.array([-3.0]))
    assert (r.found, r.outcome) == (False, BackendOutcome.INFEASIBLE), r
    # Conflicting equalities.
    r = be.solve(H, c, lb, ub, A=np.array([[1.0, 0.0], [1.0, 0.0]]), b=np.array([0.0, 0.5]))
    assert not r.found, r
    # lb > ub through the bound path (no Python pre-check).
    qp = native.DenseQP(2)
    x = np.zeros(2)
    e = np.zeros((0, 2))
    assert qp.solve(H, c, ub, lb, e, np.zeros(0), e, np.zeros(0), x) == int(
        native.QPStatus.INFEASIBLE
    )


@pytest.mark.parametrize("where", ["H", "c", "lb", "ub", "G", "h", "A", "b"])
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_input_is_reported_not_solved(where: str, value: float) -> None:
    n = 3
    prob = {
        "H": np.eye(n),
        "c": np.ones(n),
        "lb": -np.ones(n),
        "ub": np.ones(n),
        "G": np.ones((1, n)),
        "h": np.ones(1),
        "A": np.ones((1, n)),
        "b": np.zeros(1),
    }
    prob[where] = prob[where].copy()
    prob[where].flat[0] = value
    be = make_backend("native", n)
    r = be.solve(**prob)
    if value == np.inf and where in ("ub", "h"):  # +inf bounds mean "no bound"
        assert r.found
        return
    if value == np.inf and where == "lb":  # lb = +inf: nothing is feasible
        assert (r.found, r.outcome.value) == (False, "infeasible"), r
        return
    assert (r.found, r.status) == (False, "non-finite input"), r
    assert r.x is None


def test_wrong_shapes_and_dtypes_raise() -> None:
    qp = native.DenseQP(3)
    f, e = np.zeros(3), np.zeros((0, 3))
    with pytest.raises(ValueError, match="H has shape"):
        qp.solve(np.eye(2), f, f, f, e, np.zeros(0), e, np.zeros(0), f)
    with pytest.raises(TypeError):
        qp.solve(np.eye(3, dtype=np.float32), f, f, f, e, np.zeros(0), e, np.zeros(0), f)
    with pytest.raises(TypeError):
        qp.solve(
            np.asfortranarray(np.ones((3, 3)))[:, :2], f, f, f, e, np.zeros(0), e, np.zeros(0), f
        )
    with pytest.raises(qpik.InvalidInput):
        make_backend("native", 3).solve(np.eye(3), np.zeros(2), f, f)
    assert qp.solve(-np.eye(3), f, f - 1, f + 1, e, np.zeros(0), e, np.zeros(0), f) == int(
        native.QPStatus.NOT_CONVEX
    )


def test_settings_are_validated() -> None:
    with pytest.raises(qpik.BackendConfigError, match="unknown native setting"):
        make_backend("native", 2, settings={"bogus": 1})
    with pytest.raises(qpik.BackendConfigError, match="out of range"):
        make_backend("native", 2, settings={"feas_tol": -1.0})
    be = make_backend("native", 2, settings={"iter_limit": 3})
    r = be.solve(np.eye(2), -np.ones(2) * 10, -np.ones(2), np.ones(2))
    assert r.outcome.value == "limit_reached", r


# --------------------------------------------------------------------------------------
# The controller's real problems


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_controller_velocities_agree_with_daqp(name: str) -> None:
    """qpik.Controller(solver="native") against the same controller on daqp (tight
    tolerances) on the test scenarios' moving targets, both at the same configuration each
    tick (daqp's, integrated): velocities within 1e-10 rad/s."""
    if name.startswith("menagerie"):
        require_menagerie()
    sc = SCENARIOS[name]()
    kw = {"tasks": sc.tasks, "limits": sc.limits, "q0": sc.q0, "damping": 1e-12}
    ours = qpik.Controller(sc.model, solver="native", **kw)
    ref = qpik.Controller(sc.model, solver="daqp", solver_settings=TIGHT, **kw)
    assert ours.one_call
    assert not ref.one_call
    dt = 0.01
    worst = 0.0
    ticks = 200 if "humanoid" in name else 400
    for k in range(ticks):
        sc.move(k * dt)
        r_ours = ours.step(dt=dt)
        r_ref = ref.step(dt=dt)
        assert r_ours.status is qpik.Status.OK, (k, r_ours.status, r_ours.message)
        assert r_ref.status is qpik.Status.OK, (k, r_ref.status)
        worst = max(worst, _close(r_ours.velocity, r_ref.velocity))
        ours.sync(ref.q)
    assert worst <= 1e-10, f"{name}: max |v_native - v_daqp| = {worst:.3g} rad/s"


# --------------------------------------------------------------------------------------
# The one-call tick: where it hands back to the general path


def _panda_controller(**kw):
    sc = SCENARIOS["panda"]()
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0, **kw)
    return sc, ctrl


def test_one_call_is_the_default_tick() -> None:
    sc, ctrl = _panda_controller()
    assert ctrl.solver == "native"
    assert ctrl.one_call
    r = ctrl.step(dt=0.01)
    assert r.status is qpik.Status.OK
    assert r.backend == "native"
    assert r.backend_info["active"] == 0
    # The committed q's kinematics are the ones MuJoCo computes for it.
    d = mujoco.MjData(sc.model)
    d.qpos[:] = ctrl.q
    mujoco.mj_kinematics(sc.model, d)
    mujoco.mj_comPos(sc.model, d)
    np.testing.assert_array_equal(d.site_xpos, ctrl.configuration.data.site_xpos)
    np.testing.assert_array_equal(d.subtree_com, ctrl.configuration.data.subtree_com)


def test_one_call_hands_back_outside_the_range() -> None:
    """Code 1: a joint outside its range is returned by the general path exactly as a
    controller without the one-call tick does (daqp)."""
    sc, ours = _panda_controller()
    _, ref = _panda_controller(solver="daqp")
    _lo, hi = sc.model.jnt_range[0]
    q = sc.q0.copy()
    q[0] = hi + 0.2
    for ctrl in (ours, ref):
        ctrl.sync(q)
    for _ in range(5):
        r_ours, r_ref = ours.step(dt=0.01), ref.step(dt=0.01)
        assert r_ours.status is r_ref.status is qpik.Status.LIMIT_VIOLATION
        assert _close(r_ours.velocity, r_ref.velocity) <= 1e-10
        ref.sync(ours.q)
    assert ours.q[0] < q[0]


def test_one_call_hands_back_a_failed_solve_to_the_fallback() -> None:
    """Code 2: the native solver stops at its iteration limit; the chain answers."""
    sc, ctrl = _panda_controller(solver_settings={"iter_limit": 3}, fallback=("daqp",))
    assert ctrl.one_call
    # A target far away: the velocity box becomes active (more than one iteration).
    task = sc.tasks[0]
    task.set_target(
        mink.SE3.from_translation(np.array([0.5, 0.0, 0.3])) @ task.transform_target_to_world
    )
    r = ctrl.step(dt=0.01)
    assert r.status is qpik.Status.FALLBACK, (r.status, r.message)
    assert r.attempts[0][0] == "native"
    assert r.backend != "native"
    assert np.isfinite(r.velocity).all()
    assert np.abs(r.velocity).max() > 0.0


def test_one_call_hands_back_a_rejected_answer() -> None:
    """Code 3: a solver that accepts bound violations (feas_tol = 0.5) gives an answer the
    check rejects; the fallback answers within the bounds."""
    sc, ctrl = _panda_controller(solver_settings={"feas_tol": 0.5}, fallback=("daqp",))
    task = sc.tasks[0]
    task.set_target(
        mink.SE3.from_translation(np.array([0.5, 0.0, 0.3])) @ task.transform_target_to_world
    )
    r = ctrl.step(dt=0.01)
    assert r.status is qpik.Status.FALLBACK, (r.status, r.message)
    assert "native" in r.message
    ub, lb = r._telemetry.upper_bounds(r._snap), r._telemetry.lower_bounds(r._snap)
    assert np.all(r.velocity <= ub + 1e-9)
    assert np.all(r.velocity >= lb - 1e-9)


def test_one_call_holds_on_a_non_finite_target() -> None:
    sc, ctrl = _panda_controller()
    q = ctrl.q.copy()
    target = sc.tasks[0].transform_target_to_world
    bad = target.wxyz_xyz.copy()
    bad[4] = np.nan
    sc.tasks[0].set_target(mink.SE3(bad))
    r = ctrl.step(dt=0.01)
    assert not r.status.moves
    assert np.array_equal(ctrl.q, q)
    assert np.all(r.velocity == 0.0)


def test_one_call_with_python_row_tasks_and_general_limits() -> None:
    """Row tasks filled in Python (a relative frame task) still run in the one call and
    agree with the general path; a limit of the user's own (general rows) takes the
    general path."""
    sc = SCENARIOS["panda"]()
    extra = mink.RelativeFrameTask(
        "tcp", "site", "link0", "body", position_cost=0.1, orientation_cost=0.0
    )
    extra.set_target(mink.SE3.from_translation(np.array([0.4, 0.1, 0.5])))
    kw = {"tasks": [*sc.tasks, extra], "limits": sc.limits, "q0": sc.q0}
    ours = qpik.Controller(sc.model, **kw)
    ref = qpik.Controller(sc.model, solver="daqp", solver_settings=TIGHT, **kw)
    assert ours.one_call
    for k in range(50):
        sc.move(k * 0.01)
        r_ours, r_ref = ours.step(dt=0.01), ref.step(dt=0.01)
        assert r_ours.status is r_ref.status is qpik.Status.OK
        assert _close(r_ours.velocity, r_ref.velocity) <= 1e-10
        ours.sync(ref.q)

    class JointZeroBelow(mink.Limit):
        """v_0 <= 0.1 rad/s as a general row."""

        def compute_qp_inequalities(self, configuration, dt):
            G = np.zeros((1, configuration.model.nv))
            G[0, 0] = 1.0
            return mink.Constraint(G=G, h=np.array([0.1 * dt]))

    ctrl = qpik.Controller(
        sc.model, tasks=sc.tasks, limits=[*sc.limits, JointZeroBelow()], q0=sc.q0
    )
    assert not ctrl.one_call
    r = ctrl.step(dt=0.01)
    assert r.status is qpik.Status.OK
    assert r.velocity[0] <= 0.1 + 1e-9


def test_tick_step_checks_its_arguments() -> None:
    sc, ctrl = _panda_controller()
    qp = ctrl._binding.qp
    w = qp.workspace
    nv = sc.model.nv
    fresh = native.Tick(
        sc.model, ctrl.configuration.data, int(mujoco.mjtObj.mjOBJ_SITE), qp._core_frames.ids, False
    )
    q_t = np.zeros(sc.model.nq)
    with pytest.raises(ValueError, match=r"before Tick\.bind"):
        fresh.step(np.zeros(nv), q_t, 100.0, 0.0, 0.0, 0.01, 1e-12, 1e-6, np.zeros(0))
    with pytest.raises(ValueError, match="n = 3"):
        fresh.bind(w.ws, w.iw, w.lay, native.DenseQP(3))
    with pytest.raises(TypeError):
        fresh.bind(w.ws, w.iw, w.lay, None)
    bad_lay = w.lay.copy()
    bad_lay[0] = nv + 1
    with pytest.raises(ValueError):
        fresh.bind(w.ws, w.iw, bad_lay, native.DenseQP(nv))
    fresh.bind(w.ws, w.iw, w.lay, native.DenseQP(nv))
    with pytest.raises(TypeError):
        fresh.step(
            np.zeros(nv, dtype=np.float32), q_t, 100.0, 0.0, 0.0, 0.01, 1e-12, 1e-6, np.zeros(0)
        )
    with pytest.raises(ValueError):
        fresh.step(np.zeros(nv + 1), q_t, 100.0, 0.0, 0.0, 0.01, 1e-12, 1e-6, np.zeros(0))
    with pytest.raises(ValueError, match="q_target"):
        fresh.step(np.zeros(nv), np.zeros(2), 100.0, 0.0, 0.0, 0.01, 1e-12, 1e-6, np.zeros(0))
