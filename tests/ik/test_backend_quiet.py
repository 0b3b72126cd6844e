"""Backends are quiet: nothing on stdout or stderr and no third-party warning during ``step``.

osqp >= 1.0 prints "Polishing not needed - no active set detected at optimal point" at
every solve whose optimum has no active constraint, even with ``verbose=False``
(osqp/osqp#785); the Panda holding its pose is such a problem at every tick.
"""

from __future__ import annotations

import warnings

import mink
import numpy as np
import pytest

import qpik
from conftest import BACKENDS

SOLVERS = [*BACKENDS, "qpsolvers:osqp", "qpsolvers:quadprog"]
SETTINGS = {
    # qpsolvers passes osqp's own defaults (eps 1e-3, no polishing): too loose for the
    # solution check, and without polishing there is no polish notice to test for.
    "qpsolvers:osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True},
}


def _holding_controller(solver: str) -> tuple[qpik.Controller, mink.FrameTask]:
    robot = qpik.load_robot("panda")
    tcp = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=1.0)
    posture = mink.PostureTask(robot.model, cost=1e-2)
    ctrl = qpik.Controller(
        robot,
        tasks=[tcp, posture],
        q0=robot.keyframe("home"),
        solver=solver,
        solver_settings=SETTINGS.get(solver),
    )
    tcp.set_target_from_configuration(ctrl.configuration)
    posture.set_target_from_configuration(ctrl.configuration)
    return ctrl, tcp


@pytest.mark.parametrize("solver", SOLVERS)
def test_step_writes_nothing_and_warns_nothing(
    solver: str, capfd: pytest.CaptureFixture[str]
) -> None:
    ctrl, tcp = _holding_controller(solver)
    capfd.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for k in range(50):
            if k == 25:  # then a small move: a problem with a nonzero command
                T = tcp.transform_target_to_world
                tcp.set_target(mink.SE3.from_translation(np.array([0.0, 0.02, 0.0])) @ T)
            res = ctrl.step(dt=0.01)
            assert res.status is qpik.Status.OK, res.message
    out, err = capfd.readouterr()
    assert (out, err) == ("", "")
    assert [str(w.message) for w in caught] == []


def test_osqp_verbose_still_prints(capfd: pytest.CaptureFixture[str]) -> None:
    """Only the unguarded notice is dropped: osqp's own verbose output is the user's call."""
    robot = qpik.load_robot("panda")
    posture = mink.PostureTask(robot.model, cost=1e-2)
    ctrl = qpik.Controller(
        robot,
        tasks=[posture],
        q0=robot.keyframe("home"),
        solver="osqp",
        solver_settings={"verbose": True},
    )
    posture.set_target_from_configuration(ctrl.configuration)
    capfd.readouterr()
    ctrl.step(dt=0.01)
    out, _ = capfd.readouterr()
    assert "OSQP" in out
