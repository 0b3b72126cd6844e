"""Types of qpik's compiled extension (C++ in src/native/, built by scikit-build-core)."""

import enum
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

_F = NDArray[np.float64]
_I = NDArray[np.int64]

MUJOCO_VERSION: str
"""The MuJoCo version the extension was built for (and checked against at import)."""
mujoco_library: str
"""Path of the libmujoco the extension is bound to (the mujoco package's)."""

def kinematics(model: object, data: object, kinds: _I, ids: _I, jac: _F) -> None: ...

class QPStatus(enum.IntEnum):
    SOLVED = 0
    INFEASIBLE = 1
    ITERATION_LIMIT = 2
    NON_FINITE = 3
    NOT_CONVEX = 4
    DEGENERATE = 5

class DenseQP:
    feas_tol: float
    iter_limit: int
    def __init__(self, n: int, m: int = 0, p: int = 0) -> None: ...
    @property
    def n(self) -> int: ...
    @property
    def iterations(self) -> int: ...
    @property
    def active(self) -> int: ...
    def reserve(self, m: int, p: int) -> None: ...
    def solve(self, H: _F, c: _F, lb: _F, ub: _F, G: _F, h: _F, A: _F, b: _F, x: _F) -> int: ...

def status_name(status: int) -> str: ...
def frame_rows(
    xmat: _F,
    xpos: _F,
    ids: _I,
    targets: _F,
    jac: _F,
    cost: _F,
    gain_lm: _F,
    scale: float,
    W: _F,
    r: _F,
    E: _F,
) -> float: ...
def se3_ops(xmat: _F, xpos: _F, target: _F, pose: _F, err: _F, jl: _F) -> None: ...
def se3_log(T: _F, out: _F) -> None: ...
def se3_jlog(T: _F, out: _F) -> None: ...
def se3_inverse_multiply(a: _F, b: _F, out: _F) -> None: ...
def mat_to_quat(R: _F, out: _F) -> None: ...
def so3_ljacinv(omega: _F, out: _F) -> None: ...
def se3_q_matrix(c: _F, out: _F) -> None: ...

# The tick's kernels (src/native/kernels.hpp, tick.cpp); see qpik/ik/qp/kernels.py.
def compiled_slots() -> tuple[int, ...]: ...
def bind_pose_target(se3: type, make: Callable[[_F], object], tol: float) -> None: ...
def set_pose_target(task: object, value: object) -> bool: ...
def assemble(
    ws: _F,
    iw: _I,
    lay: _I,
    xmat: _F,
    xpos: _F,
    qpos: _F,
    q_target: _F,
    body_xmat: _F,
    subtree_com: _F,
    scale: float,
    mu_extra: float,
    post_lm: float,
) -> tuple[float, float, float]: ...
def check_solution(
    x: _F, lb: _F, ub: _F, out: _F, G: _F, h: _F
) -> tuple[float, float, float, float]: ...
def scale_rows(W: _F, r: _F, e: _F, cost: _F, g: float) -> float: ...
def posture_diag(e: _F, mask: _F, d2: _F, coef: _F, c_add: _F) -> float: ...
def posture_diag_plain(q: _F, target: _F, e: _F, d2: _F, coef: _F, c_add: _F) -> float: ...
def box_bounds(
    q: _F, qadr: _I, hi: _F, lo: _F, pgain: _F, vmax: _F, scale: float, ub: _F, lb: _F
) -> float: ...
def bound_deviation(x: _F, lb: _F, ub: _F, out: _F) -> float: ...
def free_rows(xmat: _F, bodies: _I, dof0: _I, G: _F) -> None: ...
def row_excess(G: _F, h: _F, x: _F) -> float: ...

class Tick:
    def __init__(self, model: object, data: object, kind: int, ids: _I, com: bool) -> None: ...
    def jacobians(self, ws: _F, iw: _I, lay: _I) -> None: ...
    def assemble(
        self,
        ws: _F,
        iw: _I,
        lay: _I,
        xmat: _F,
        xpos: _F,
        qpos: _F,
        q_target: _F,
        body_xmat: _F,
        subtree_com: _F,
        scale: float,
        mu_extra: float,
        post_lm: float,
    ) -> tuple[float, float, float]: ...
    @property
    def timing(self) -> bool: ...
    @timing.setter
    def timing(self, on: bool) -> None: ...
    def stage_times(self) -> dict[str, tuple[float, int]]: ...
    def reset_stage_times(self) -> None: ...

class Outcome(enum.IntEnum):
    """What a native step (Tick.step) or priority run (Levels.run) did (src/native/tick.hpp)."""

    COMMITTED = 0
    NOT_FINITE = 1
    NOT_SOLVED = 2
    CHECK_FAILED = 3
    NONFINITE_STEP = 4

class PoseSearch:
    """solve_pose's search in one call (src/native/pose.cpp; qpik/ik/solve/pose_native.py)."""

    def __init__(
        self,
        model: object,
        data: object,
        kinds: _I,
        ids: _I,
        has_p: _I,
        has_r: _I,
        simple: bool,
        lower: _F,
        upper: _F,
        dof: _I,
        adr: _I,
        sample_adr: _I,
        sample_lo: _F,
        sample_hi: _F,
    ) -> None: ...
    @property
    def rows(self) -> int: ...
    def configure(
        self,
        method: int,
        position_tolerance: float,
        orientation_tolerance: float,
        max_iterations: int,
        max_restarts: int,
        damping: float,
        lm_gain: float,
        stall_window: int,
        stall_ratio: float,
    ) -> None: ...
    def solve(
        self,
        q_init: _F,
        positions: _F,
        quats: _F,
        time_limit: float,
        state_hi: int,
        state_lo: int,
        inc_hi: int,
        inc_lo: int,
    ) -> tuple[_F, bool, int, int, int, float, float, bool, int, int, int]: ...

def solve_many(
    searches: list[PoseSearch],
    q_init: _F,
    positions: _F,
    quats: _F,
    time_limit: float,
    words: NDArray[np.uint64],
    q_out: _F,
    out: _F,
) -> None:
    """PoseSearch.solve for many items on the batch pool (src/native/pose.cpp)."""

def hardware_threads() -> int:
    """The machine's hardware threads (at least 1)."""

class TickBatch:
    """One tick of many controllers' Ticks on the batch pool (src/native/batch.cpp)."""

    def __init__(self, ticks: list[Tick]) -> None: ...
    @property
    def size(self) -> int: ...
    @property
    def record_width(self) -> int: ...
    @property
    def times(self) -> tuple[float, float, float]: ...
    def bind(
        self, mask: _I, records: _F, out: _F, damping: _F, tol2: _F, bound_tol: _F
    ) -> None: ...
    def bind_lazy(
        self,
        steady: _I,
        stuck_v2: _F,
        stuck_e2: _F,
        q_last: _F,
        figures: _F,
        stale: _I,
        q_offset: int,
    ) -> None: ...
    def run(self, dt: float, workers: int) -> int: ...
