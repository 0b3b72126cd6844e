"""The shipped panda and ur5e MJCF agree with their DH tables (models/*/dh.toml).

Which MuJoCo frame is which DH frame (models/panda/README.md, models/ur5e/README.md):
- panda (modified DH): body ``link<i>`` is DH frame i (i = 1..7), ``link0`` frame 0 (the
  world), site ``flange`` the table's tool (frame 7 moved 0.107 m along z).
- ur5e (standard DH): body i+1 carries joint i+1 and is DH frame i turned by q_{i+1} about
  z, so DH frame i = body_{i+1} pose · RotZ(-q_{i+1}) (i = 0..5); site ``tool`` is frame 6.
No base or tool offset is needed for either.
"""

from __future__ import annotations

import mujoco
import numpy as np
from textbook_arms import pose, random_q, set_q

import qpik
from paths import MODELS
from qpik.kinematics import dh_model, load_dh_table, rot_z

UR5E_BODIES = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)


def _worst(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max())


def test_shipped_panda_agrees_with_its_dh_table() -> None:
    table = load_dh_table(MODELS / "panda" / "dh.toml")
    robot = qpik.load_robot("panda")
    model, data = robot.model, mujoco.MjData(robot.model)
    assert table.joint_names == robot.joint_names
    for lj, link in zip(robot.limited_joints, table.links, strict=True):
        assert (link.lower, link.upper) == tuple(lj.range)
    q = random_q(table, np.random.default_rng(7), 500)
    frames, tool = table.frames(q), table.fk(q)
    worst = 0.0
    for k in range(len(q)):
        set_q(model, data, q[k])
        for i in range(table.n + 1):
            b = model.body(f"link{i}").id
            worst = max(worst, _worst(pose(data.xpos[b], data.xmat[b]), frames[k, i]))
        s = model.site("flange").id
        worst = max(worst, _worst(pose(data.site_xpos[s], data.site_xmat[s]), tool[k]))
    assert worst < 1e-12, worst


def test_shipped_ur5e_agrees_with_its_dh_table() -> None:
    table = load_dh_table(MODELS / "ur5e" / "dh.toml")
    robot = qpik.load_robot("ur5e")
    model, data = robot.model, mujoco.MjData(robot.model)
    assert table.joint_names == robot.joint_names
    q = random_q(table, np.random.default_rng(8), 500)
    frames, tool = table.frames(q), table.fk(q)
    worst = 0.0
    for k in range(len(q)):
        set_q(model, data, q[k])
        for i, name in enumerate(UR5E_BODIES):
            b = model.body(name).id
            T = pose(data.xpos[b], data.xmat[b]) @ rot_z(-q[k, i])
            worst = max(worst, _worst(T, frames[k, i]))
        s = model.site("tool").id
        worst = max(worst, _worst(pose(data.site_xpos[s], data.site_xmat[s]), frames[k, 6]))
        worst = max(worst, _worst(frames[k, 6], tool[k]))
    assert worst < 1e-12, worst


def test_generated_models_of_the_shipped_tables_match_the_shipped_models() -> None:
    for name, site, ref_site in (("panda", "tool", "flange"), ("ur5e", "tool", "tool")):
        table = load_dh_table(MODELS / name / "dh.toml")
        generated, shipped = dh_model(table), qpik.load_model(name)
        dg, ds = mujoco.MjData(generated), mujoco.MjData(shipped)
        for q in random_q(table, np.random.default_rng(9), 100):
            set_q(generated, dg, q)
            set_q(shipped, ds, q)
            a, b = dg.site(site), ds.site(ref_site)
            assert _worst(pose(a.xpos, a.xmat), pose(b.xpos, b.xmat)) < 1e-12
