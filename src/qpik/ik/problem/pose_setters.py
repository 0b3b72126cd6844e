"""Fast validated frame targets: the common cases of a frame task's target setters checked
on Python floats, without numpy temporaries.

Each function here returns the validated target as a fresh ``mink.SE3`` (a private copy, as
``mink.FrameTask.set_target`` keeps), or None when its input is not the plain case (not a
float64 array of the expected shape, a non-finite entry, a quaternion off unit norm by more
than ``QUAT_UNIT_TOL``, a matrix that is not a rotation or whose last row is not
``[0, 0, 0, 1]``): the task's full check then decides, with its messages, its warning and
its strict mode (:mod:`qpik.ik.problem.tasks`). The stored targets are the full check's
bit for bit (the quaternion divided by its norm computed as ``np.linalg.norm`` does,
``sqrt(q . q)``); the acceptance tests are the full check's with a margin (a value within
0.1% of a tolerance goes to the full check).
"""

from __future__ import annotations

import importlib
import math
from typing import Any

import mink
import mujoco
import numpy as np

__all__ = ["fast_matrix", "fast_pose", "fast_position", "make_se3", "native_set_pose"]

QUAT_UNIT_TOL = 1e-3
"""A quaternion whose norm differs from 1 by more than this goes to the full check."""
ROTATION_TOL = 1e-6
"""Largest ``max |R^T R - I|`` accepted for a rotation matrix."""
HOMOGENEOUS_TOL = 1e-9
"""Largest deviation of a homogeneous matrix's last row from ``[0, 0, 0, 1]``."""

_MARGIN = 0.999  # near a tolerance the full check decides
_F64 = np.dtype(np.float64)
_ndarray = np.ndarray
_new = object.__new__
_setattr = object.__setattr__
_isfinite = math.isfinite
_sqrt = math.sqrt
_array = np.array


def make_se3(wxyz_xyz: tuple[float, ...] | list[float]) -> mink.SE3:
    """A ``mink.SE3`` of these 7 checked values (its own float64 array)."""
    T = _new(mink.SE3)
    _setattr(T, "wxyz_xyz", _array(wxyz_xyz, dtype=_F64))
    return T


def _own(a: np.ndarray) -> mink.SE3:
    """A ``mink.SE3`` owning the checked array ``a`` (7,) (the native setter's maker)."""
    T = _new(mink.SE3)
    _setattr(T, "wxyz_xyz", a)
    return T


def _bind_native() -> Any:
    try:  # as qpik/ik/qp/kernels.py imports it
        _native = importlib.import_module("qpik._native")
    except ImportError:  # not built (or for another MuJoCo): the Python setters
        return None
    if not hasattr(_native, "set_pose_target"):  # a stale build
        return None
    _native.bind_pose_target(mink.SE3, _own, QUAT_UNIT_TOL * _MARGIN)
    return _native.set_pose_target


native_set_pose: Any = _bind_native()
"""``set_pose_target(task, value) -> bool`` of the native extension (or None without it):
:func:`fast_pose`'s case checked and stored in one call, the task's target array written
in place when no one else can see it (``src/native/targets.cpp``)."""


def fast_pose(value: Any) -> mink.SE3 | None:
    """``value`` (a ``mink.SE3``) as a validated private copy, or None (see the module)."""
    if type(value) is not mink.SE3:
        return None
    w = value.wxyz_xyz
    if type(w) is not _ndarray or w.dtype is not _F64 or w.shape != (7,):
        return None
    q4 = w[:4]
    s = q4.dot(q4)  # np.linalg.norm's rounding: the full check's stored value exactly
    qw, qx, qy, qz, x, y, z = w.tolist()
    if not _isfinite(s + (x + y + z) * 0.0):  # inf * 0 and NaN propagate: NaN
        return None
    n = _sqrt(s)
    if not abs(n - 1.0) <= QUAT_UNIT_TOL * _MARGIN:
        return None
    a = w.copy()  # cheaper than a new array from floats
    if n != 1.0:
        a[0], a[1], a[2], a[3] = qw / n, qx / n, qy / n, qz / n
    T = _new(mink.SE3)
    _setattr(T, "wxyz_xyz", a)
    return T


def fast_position(current: mink.SE3 | None, position: Any) -> mink.SE3 | None:
    """The target at ``position`` (a float64 array (3,) [m]) with the orientation of
    ``current`` (identity if None), or None (see the module)."""
    if type(position) is not _ndarray or position.dtype is not _F64 or position.shape != (3,):
        return None
    x, y, z = position.tolist()
    if not _isfinite((x + y + z) * 0.0):
        return None
    if current is None:
        return make_se3((1.0, 0.0, 0.0, 0.0, x, y, z))
    w = current.wxyz_xyz
    if type(w) is not _ndarray or w.shape != (7,):
        return None
    q4 = w[:4]
    s = q4.dot(q4)
    qw, qx, qy, qz = q4.tolist()
    n = _sqrt(s) if _isfinite(s) else math.nan
    if not abs(n - 1.0) <= QUAT_UNIT_TOL * _MARGIN:
        return None
    return make_se3((qw / n, qx / n, qy / n, qz / n, x, y, z))


def fast_matrix(T: Any) -> mink.SE3 | None:
    """The target of a homogeneous matrix ``T`` (float64 (4, 4): a rotation and a
    translation [m]), or None (see the module)."""
    if type(T) is not _ndarray or T.dtype is not _F64 or T.shape != (4, 4):
        return None
    m = T.ravel().tolist()
    if not _isfinite(sum(m) * 0.0):
        return None
    r00, r01, r02, x, r10, r11, r12, y, r20, r21, r22, z, a, b, c, d = m
    tol = HOMOGENEOUS_TOL
    if not (abs(a) <= tol and abs(b) <= tol and abs(c) <= tol and abs(d - 1.0) <= tol):
        return None
    err = max(
        abs(r00 * r00 + r10 * r10 + r20 * r20 - 1.0),
        abs(r01 * r01 + r11 * r11 + r21 * r21 - 1.0),
        abs(r02 * r02 + r12 * r12 + r22 * r22 - 1.0),
        abs(r00 * r01 + r10 * r11 + r20 * r21),
        abs(r00 * r02 + r10 * r12 + r20 * r22),
        abs(r01 * r02 + r11 * r12 + r21 * r22),
    )
    det = (
        r00 * (r11 * r22 - r12 * r21)
        - r01 * (r10 * r22 - r12 * r20)
        + r02 * (r10 * r21 - r11 * r20)
    )
    if not (err <= ROTATION_TOL * _MARGIN and det > 0.0):
        return None
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, _array((r00, r01, r02, r10, r11, r12, r20, r21, r22)))
    n = _sqrt(quat.dot(quat))
    qw, qx, qy, qz = quat.tolist()
    if not abs(n - 1.0) <= QUAT_UNIT_TOL * _MARGIN:
        return None
    return make_se3((qw / n, qx / n, qy / n, qz / n, x, y, z))
