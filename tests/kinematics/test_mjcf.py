"""The MJCF written from a DH table: MuJoCo's kinematics equals the table's, every DH frame
is a site, the model has mass where it moves, and qpik's controller drives it."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest
from textbook_arms import TABLES, pose, random_q, set_q

import qpik
from dh_arms import dh_model as reference_model
from dh_arms import random_dh
from qpik.kinematics import DHLink, DHTable, dh_jacobian, dh_model, dh_to_mjcf


@pytest.mark.parametrize("name", sorted(TABLES))
def test_mujoco_fk_equals_dh_fk_at_1000_configurations(name: str) -> None:
    table = TABLES[name]()
    model = dh_model(table)
    data = mujoco.MjData(model)
    q = random_q(table, np.random.default_rng(3), 1000)
    frames, tool = table.frames(q), table.fk(q)
    sites = [model.site(f"frame{i}").id for i in range(table.n + 1)]
    tool_id = model.site("tool").id
    worst_p = worst_R = 0.0
    for k in range(len(q)):
        set_q(model, data, q[k])
        for i, sid in enumerate(sites):
            T = pose(data.site_xpos[sid], data.site_xmat[sid])
            worst_p = max(worst_p, float(np.abs(T[:3, 3] - frames[k, i, :3, 3]).max()))
            worst_R = max(worst_R, float(np.abs(T[:3, :3] - frames[k, i, :3, :3]).max()))
        T = pose(data.site_xpos[tool_id], data.site_xmat[tool_id])
        worst_p = max(worst_p, float(np.abs(T[:3, 3] - tool[k, :3, 3]).max()))
        worst_R = max(worst_R, float(np.abs(T[:3, :3] - tool[k, :3, :3]).max()))
    assert worst_p < 1e-12, worst_p
    assert worst_R < 1e-12, worst_R


@pytest.mark.parametrize("name", sorted(TABLES))
def test_generated_model_structure(name: str) -> None:
    table = TABLES[name]()
    model = dh_model(table)
    assert (model.nq, model.nv, model.nu) == (table.n, table.n, table.n)
    for i, link in enumerate(table.links):
        j = model.joint(link.name)
        kind = mujoco.mjtJoint.mjJNT_HINGE if link.revolute else mujoco.mjtJoint.mjJNT_SLIDE
        assert int(j.type[0]) == int(kind)
        assert bool(j.limited[0]) == link.limited
        if link.limited:
            np.testing.assert_array_equal(j.range, [link.lower, link.upper])
        body = model.body(f"link{i + 1}")
        assert body.mass[0] > 0.01
        assert (body.inertia > 0).all()
    # the body carrying joint i in the modified convention *is* DH frame i
    if table.convention.value == "modified":
        data = mujoco.MjData(model)
        q = random_q(table, np.random.default_rng(4), 1)[0]
        set_q(model, data, q)
        frames = table.frames(q)
        for i in range(1, table.n + 1):
            b = model.body(f"link{i}").id
            np.testing.assert_allclose(
                pose(data.xpos[b], data.xmat[b]), frames[i], rtol=0, atol=1e-12
            )


def test_the_controller_drives_a_generated_model() -> None:
    table = TABLES["stanford-standard"]()
    model = dh_model(table)
    q0 = random_q(table, np.random.default_rng(5), 1)[0]
    tool = mink.FrameTask("tool", "site", position_cost=1.0, orientation_cost=0.1)
    ctrl = qpik.Controller(model, tasks=[tool], q0=q0)
    target = table.fk(q0)
    target[:3, 3] += [0.02, -0.01, 0.03]
    tool.set_target(mink.SE3.from_matrix(target))
    for _ in range(200):
        res = ctrl.step(dt=0.01)
        assert res.status is qpik.Status.OK
    data = mujoco.MjData(model)
    set_q(model, data, ctrl.q)
    assert np.linalg.norm(data.site("tool").xpos - target[:3, 3]) < 1e-3
    np.testing.assert_allclose(
        table.fk(ctrl.q), pose(data.site("tool").xpos, data.site("tool").xmat), atol=1e-12
    )


def test_physics_holds_a_generated_model() -> None:
    table = TABLES["puma560-standard"]()
    model = dh_model(table, kp=2000.0, kv=200.0)
    model.opt.gravity[:] = 0.0
    data = mujoco.MjData(model)
    q = random_q(table, np.random.default_rng(6), 1)[0]
    data.qpos[:] = q
    data.ctrl[:] = q
    for _ in range(200):
        mujoco.mj_step(model, data)
    assert np.abs(data.qpos - q).max() < 1e-6


def test_xml_is_text_a_user_can_save() -> None:
    table = TABLES["puma560-modified"]()
    xml = dh_to_mjcf(table)
    assert xml.startswith('<mujoco model="puma560akb">')
    again = mujoco.MjModel.from_xml_string(xml)
    assert again.nsite == table.n + 2


def test_unlimited_joints_write_no_range() -> None:
    table = DHTable(TABLES["puma560-modified"]().links)
    model = dh_model(table)
    assert not model.jnt_limited.any()


@pytest.mark.parametrize("seed", range(8))
def test_random_tables_against_the_independent_writer_in_tests(seed: int) -> None:
    """Random DH arms (tests/dh_arms.py, standard convention, ~1 prismatic joint in 5):
    this table's FK and Jacobian equal MuJoCo's on tests/dh_arms.py's own MJCF writer (an
    independent implementation) and on ours, in both conventions."""
    rng = np.random.default_rng(seed)
    joints = random_dh(rng, int(rng.integers(3, 9)))
    table = DHTable(
        tuple(
            DHLink(
                j.a,
                j.alpha,
                j.d,
                j.theta,
                "prismatic" if j.prismatic else "revolute",
                lower=j.lower,
                upper=j.upper,
            )
            for j in joints
        )
    )
    models = [reference_model(joints), dh_model(table), dh_model(table.to_modified())]
    datas = [mujoco.MjData(m) for m in models]
    q = random_q(table, rng, 100)
    T, J = table.fk(q), dh_jacobian(table, q)
    worst = 0.0
    for k in range(len(q)):
        for m, d in zip(models, datas, strict=True):
            set_q(m, d, q[k])
            s = d.site("tool")
            Jm = np.zeros((6, m.nv))
            mujoco.mj_jacSite(m, d, Jm[:3], Jm[3:], s.id)
            worst = max(
                worst,
                float(np.abs(pose(s.xpos, s.xmat) - T[k]).max()),
                float(np.abs(Jm - J[k]).max()),
            )
    assert worst < 1e-12, worst


def test_names_are_escaped_in_the_xml() -> None:
    links = (DHLink(0.1, 0.0, 0.0, name='a"<b>&'), DHLink(0.1, 0.0, 0.0, name="j2"))
    model = dh_model(DHTable(links, name="my <arm>"))
    assert model.joint(0).name == 'a"<b>&'
    assert model.actuator(0).name == 'a"<b>&'
