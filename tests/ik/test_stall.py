"""Stall detection (``qpik.ik.control.stall``): a converged compromise reads OK, a robot held
short of its target reads STUCK (issue 11, item 4)."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

import qpik
from dh_arms import dh_model, random_dh
from qpik import Status


def _seven_dof_jump(seed: int, **kw: object) -> tuple[list[Status], float, float]:
    """A random 7-DoF arm (not a shipped model) whose tool target jumps 20 cm at t = 0,
    with a light posture task (cost 1e-2) pulling against it: 3 s at 250 Hz. Returns the
    statuses after the first 0.5 s and the final position / rotation errors."""
    rng = np.random.default_rng(seed)
    model = dh_model(random_dh(rng, 7))
    q0 = np.zeros(model.nv)
    tool = mink.FrameTask("tool", "site", position_cost=1.0, orientation_cost=1.0, gain=0.5)
    posture = mink.PostureTask(model, cost=1e-2)
    cfg = mink.Configuration(model, q0)
    posture.set_target_from_configuration(cfg)
    T0 = cfg.get_transform_frame_to_world("tool", "site")
    p0 = T0.translation()
    step = -0.2 * p0 / np.linalg.norm(p0)  # 20 cm toward the base: inside the workspace
    tool.set_target(mink.SE3.from_rotation_and_translation(T0.rotation(), p0 + step))
    ctrl = qpik.Controller(model, tasks=[tool, posture], q0=q0, **kw)  # type: ignore[arg-type]
    statuses = [ctrl.step(dt=0.004).status for _ in range(750)]
    e = tool.compute_error(ctrl.configuration)
    return statuses[125:], float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))


@pytest.mark.parametrize("seed", [16, 17, 22])
def test_a_converged_weighted_compromise_is_not_stuck(seed: int) -> None:
    late, pos, rot = _seven_dof_jump(seed)
    assert pos < 1e-3  # converged next to the posture task, within the tolerance
    assert rot < 1e-2
    assert set(late) == {Status.OK}
    # Judged on the weighted error alone (every tolerance 0), the same run reads STUCK
    # on most ticks: the compromise keeps a weighted error above stuck_error.
    late0, _, _ = _seven_dof_jump(seed, stuck_tolerance=(0.0, 0.0))
    assert late0.count(Status.STUCK) > len(late0) // 2


def test_a_robot_held_short_by_a_joint_limit_is_stuck() -> None:
    """A planar 2-link arm whose target is reachable without its elbow limit: the elbow
    stops at its limit 10+ cm short, the robot stops moving and the tick reads STUCK."""
    model = mujoco.MjModel.from_xml_string(
        """
<mujoco>
  <worldbody>
    <body>
      <joint name="j1" type="hinge" axis="0 0 1" range="-90 90"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02"/>
      <body pos="0.5 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" range="-20 20"/>
        <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02"/>
        <site name="tip" pos="0.5 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""
    )
    tip = mink.FrameTask("tip", "site", position_cost=1.0, orientation_cost=0.0)
    # (0.5, 0.5): j2 = 90 deg reaches it, the range allows 20 deg.
    tip.set_target(mink.SE3.from_translation(np.array([0.5, 0.5, 0.0])))
    ctrl = qpik.Controller(model, tasks=[tip], stuck_ticks=20)
    statuses = [ctrl.step(dt=0.01).status for _ in range(400)]
    assert np.linalg.norm(tip.compute_error(ctrl.configuration)[:3]) > 0.1
    assert Status.STUCK in statuses[-50:]
    assert set(statuses[-50:]) == {Status.STUCK}


def test_stuck_tolerance_is_checked() -> None:
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint type='hinge'/><geom size='0.1'/>"
        "<site name='s' pos='0.2 0 0'/></body></worldbody></mujoco>"
    )
    task = qpik.FrameTask("s", "site", 1.0, 1.0)
    with pytest.raises(qpik.InvalidInput, match="stuck_tolerance"):
        qpik.Controller(model, tasks=[task], stuck_tolerance=(-1.0, 0.1))
    with pytest.raises(qpik.InvalidInput, match="stuck_tolerance"):
        qpik.Controller(model, tasks=[task], stuck_tolerance=1e-3)  # type: ignore[arg-type]
