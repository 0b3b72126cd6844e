"""The compiled kernels against mink: SE(3) operations (the assembled QP is tested in
test_assembler.py)."""

from __future__ import annotations

import mink
import numpy as np
from mink.lie import _lie_ops_c as native

from qpik.ik.qp import kernels as K


def _random_pose_pairs(n: int, rng: np.random.Generator):
    """(xmat (9,), xpos (3,), target wxyz_xyz (7,)) with target-to-frame angles from 1e-9
    rad to pi and offsets from 1e-9 m to 1 m, plus exact coincidences."""
    for i in range(n):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = mink.SO3(q)
        p = rng.normal(size=3)
        angle = 10 ** rng.uniform(-9, np.log10(np.pi))
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        offset = 10 ** rng.uniform(-9, 0) * rng.normal(size=3)
        target = mink.SE3.from_rotation_and_translation(
            R @ mink.SO3.exp(angle * axis), p + offset
        ).wxyz_xyz
        xmat = R.as_matrix().ravel()
        if i % 10 == 0:  # the frame at its target
            target = native.xmat_xpos_to_wxyz_xyz(xmat, p)
        yield xmat, p, target


def test_se3_operations_match_mink_native() -> None:
    """Frame pose, error (rminus) and jlog equal mink's native operations, including the
    orientation-error range (1e-5 to 1e-3 rad) where the SE(3) Jacobian is sensitive to
    how the angle is computed."""
    worst = np.zeros(3)
    for xmat, xpos, target in _random_pose_pairs(3000, np.random.default_rng(1)):
        pose, err, jl = K.se3_ops(xmat, xpos, target)
        frame = native.xmat_xpos_to_wxyz_xyz(xmat, xpos)
        ref = (
            frame,
            native.se3_rminus(target, frame),
            native.se3_jlog(native.se3_inverse_multiply(target, frame)),
        )
        for i, (a, b) in enumerate(zip((pose, err, jl), ref, strict=True)):
            worst[i] = max(worst[i], float(np.abs(a - b).max()))
    assert (worst <= 1e-12).all(), worst


def test_without_the_extension_qpik_imports_and_a_controller_says_how_to_build() -> None:
    """No JIT fallback: without qpik._native, ``import qpik`` works and building a
    Controller raises one NativeExtensionError naming docs/native.md."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['qpik._native'] = None\n"
        "import qpik\n"
        "from qpik._errors import NativeExtensionError\n"
        "r = qpik.load_robot('panda')\n"
        "try:\n"
        "    qpik.Controller(r.model, tasks=[qpik.FrameTask('tcp', 'site', 1, 1)])\n"
        "except NativeExtensionError as e:\n"
        "    print('ERR', e)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    ).stdout
    assert out.startswith("ERR "), out
    assert "docs/native.md" in out
    assert "qpik._native" in out
