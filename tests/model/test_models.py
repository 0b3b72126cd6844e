"""Shipped robot models and the model/robot loader.

Kinematics are checked against the manufacturers' published Denavit-Hartenberg tables,
written out literally here (not read from the MJCF), and against hand-derived poses.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import qpik
from paths import MODELS, menagerie
from qpik import InvalidInput, ModelError, Robot, load_model, load_robot, shipped_models
from qpik.cli import main as cli_main

EXPECTED_MODELS = ["humanoid", "panda", "planar_2link", "planar_3link", "ur5e"]


def warning_counts(data: mujoco.MjData) -> list[int]:
    return [int(w.number) for w in data.warning]


# ----------------------------------------------------------------------------------------
# Every shipped model


def test_shipped_models_are_listed():
    assert shipped_models() == EXPECTED_MODELS


@pytest.mark.parametrize("name", EXPECTED_MODELS)
def test_model_folder_is_complete(name):
    folder = MODELS / name
    for f in (f"{name}.xml", "scene.xml", "robot.toml", "README.md"):
        assert (folder / f).is_file(), f"{name}: missing {f}"
    scene = (folder / "scene.xml").read_text()
    assert f'<include file="{name}.xml"/>' in scene


@pytest.mark.parametrize("name", EXPECTED_MODELS)
@pytest.mark.parametrize("scene", [False, True])
def test_model_compiles_and_keyframes_are_clean(name, scene):
    model = load_model(name, scene=scene)
    assert model.nmesh == 0, "shipped models are mesh-free"
    assert model.nkey >= 1
    data = mujoco.MjData(model)
    for k in range(model.nkey):
        mujoco.mj_resetDataKeyframe(model, data, k)
        mujoco.mj_forward(model, data)
        assert warning_counts(data) == [0] * len(data.warning), (name, model.key(k).name)
        q = model.key_qpos[k]
        for j in range(model.njnt):
            if model.jnt_limited[j] and model.jnt_type[j] in (
                mujoco.mjtJoint.mjJNT_HINGE,
                mujoco.mjtJoint.mjJNT_SLIDE,
            ):
                lo, hi = model.jnt_range[j]
                v = q[model.jnt_qposadr[j]]
                assert lo <= v <= hi, (name, model.key(k).name, model.joint(j).name, v)
        ctrl = model.key_ctrl[k]
        lo, hi = model.actuator_ctrlrange.T
        assert np.all((lo <= ctrl) & (ctrl <= hi)), (name, model.key(k).name)


@pytest.mark.parametrize("name", EXPECTED_MODELS)
def test_every_joint_has_a_limited_position_actuator_and_velocity_limit(name):
    robot = load_robot(name)
    model = robot.model
    free = {fj.name for fj in robot.free_joints}
    actuated = [n for n in robot.joint_names if n not in free]
    assert sorted(robot.joint_actuators) == sorted(actuated)
    assert sorted(robot.velocity_limits) == sorted(actuated)
    assert sorted(lj.name for lj in robot.limited_joints) == sorted(actuated)
    for joint, a in robot.joint_actuators.items():
        kp = model.actuator_gainprm[a, 0]
        # position servo: force = kp * ctrl - kp * q - kv * qdot
        assert kp > 0, joint
        assert model.actuator_biasprm[a, 1] == -kp, joint
        damping = -model.actuator_biasprm[a, 2] + model.dof_damping[model.joint(joint).dofadr[0]]
        assert damping > 0, joint
        assert model.actuator_forcelimited[a], joint
        assert np.all(np.isfinite(model.actuator_forcerange[a])), joint
        assert model.actuator_ctrllimited[a], joint
    if free:
        assert robot.free_joint_velocity_limit is not None
    assert robot.default_keyframe in robot.keyframes
    assert robot.end_effectors, "every shipped model names its end effectors"


def test_keyframe_copies_and_read_only_views():
    robot = load_robot("panda")
    q = robot.keyframe("home")
    q[0] = 1.0  # a copy: the stored keyframe is unchanged
    assert robot.keyframes["home"][0] == 0.0
    with pytest.raises(ValueError, match="read-only"):
        robot.keyframes["home"][0] = 1.0
    with pytest.raises(AttributeError):
        robot.nq = 3  # type: ignore[misc]
    np.testing.assert_array_equal(robot.keyframe(), robot.keyframes["home"])
    np.testing.assert_array_equal(robot.keyframe_ctrl("home"), robot.model.key_ctrl[0])


def test_unknown_keyframe_lists_names():
    robot = load_robot("planar_2link")
    with pytest.raises(InvalidInput, match=r"no keyframe 'hom'; did you mean 'home'\?") as exc:
        robot.keyframe("hom")
    assert "'home', 'stretched'" in str(exc.value)


# ----------------------------------------------------------------------------------------
# Humanoid


def test_humanoid_stand_soles_on_floor_and_flat():
    robot = load_robot("humanoid")
    model = robot.model
    data = mujoco.MjData(model)
    data.qpos[:] = robot.keyframe("stand")
    mujoco.mj_forward(model, data)
    for foot, info in robot.feet.items():
        site = data.site(foot)
        assert abs(site.xpos[2]) < 1e-3, (foot, site.xpos)
        z_axis = site.xmat.reshape(3, 3)[:, 2]
        assert z_axis[2] > math.cos(1e-6), (foot, z_axis)
        assert info.sole_size is not None
    # the foot boxes' bottom faces are the soles
    for side in ("left", "right"):
        g = data.geom(f"{side}_foot")
        size = model.geom(f"{side}_foot").size
        bottom = g.xpos[2] - size[2]
        assert abs(bottom) < 1e-3
        assert robot.feet[f"{side}_foot"].sole_size == pytest.approx((2 * size[0], 2 * size[1]))
    # knees slightly bent
    for side in ("left", "right"):
        knee = robot.keyframe("stand")[model.joint(f"{side}_knee_joint").qposadr[0]]
        assert 0.1 < knee < 0.6
    assert robot.free_joints[0].name == "floating_base"
    assert model.body(robot.free_joints[0].body_id).name == "pelvis"
    for site in ("left_hand", "right_hand", "head", "torso", "left_foot", "right_foot"):
        assert site in robot.sites
    assert len(robot.joint_actuators) == 29


def test_humanoid_mass_and_height_like_unitree_g1():
    model = load_model("humanoid")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    mujoco.mj_forward(model, data)
    total = float(model.body_mass.sum())
    assert 31.5 <= total <= 38.5, total  # Unitree G1 spec: about 35 kg
    head_top = data.geom("head").xpos[2] + model.geom("head").size[0]
    assert 1.2 <= head_top <= 1.4, head_top  # Unitree G1 spec: about 1.32 m


def test_humanoid_stands_5s_under_position_control():
    model = load_model("humanoid", scene=True)
    data = mujoco.MjData(model)
    key = model.key("stand").id
    mujoco.mj_resetDataKeyframe(model, data, key)  # ctrl = the keyframe's ctrl
    np.testing.assert_array_equal(data.ctrl, model.key_qpos[key][7:])
    mujoco.mj_forward(model, data)
    z0 = data.qpos[2]
    worst = 0.0
    while data.time < 5.0:
        mujoco.mj_step(model, data)
        worst = max(worst, abs(data.qpos[2] - z0))
    assert worst < 0.02, worst
    pelvis_up = data.body("pelvis").xmat.reshape(3, 3)[2, 2]
    assert pelvis_up > math.cos(0.1), "the pelvis stays upright"
    assert warning_counts(data) == [0] * len(data.warning)
    for side in ("left", "right"):
        assert abs(data.site(f"{side}_foot").xpos[2]) < 2e-3


# ----------------------------------------------------------------------------------------
# Arm kinematics against the published DH tables


def rot_x(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


# Franka Emika Panda, modified (Craig) DH: rows (a [m], d [m], alpha [rad]) of joints 1..7,
# then the flange (theta = 0). Franka "Robot and interface specifications".
PANDA_MDH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
]
PANDA_FLANGE = (0.0, 0.107, 0.0)
PANDA_Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
PANDA_Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
PANDA_DQ_MAX = [2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100]
PANDA_READY = [0, -math.pi / 4, 0, -3 * math.pi / 4, 0, math.pi / 2, math.pi / 4]

# UR5e, standard DH: rows (d [m], a [m], alpha [rad]). Universal Robots, "DH parameters
# for calculations of kinematics and dynamics".
UR5E_DH = [
    (0.1625, 0.0, math.pi / 2),
    (0.0, -0.425, 0.0),
    (0.0, -0.3922, 0.0),
    (0.1333, 0.0, math.pi / 2),
    (0.0997, 0.0, -math.pi / 2),
    (0.0996, 0.0, 0.0),
]


def panda_fk(q) -> np.ndarray:
    """T_base_flange from Franka's modified DH table."""
    T = np.eye(4)
    for (a, d, alpha), theta in zip(PANDA_MDH, q, strict=True):
        T = T @ rot_x(alpha) @ trans(x=a) @ rot_z(theta) @ trans(z=d)
    a, d, alpha = PANDA_FLANGE
    return T @ rot_x(alpha) @ trans(x=a) @ trans(z=d)


def ur5e_fk(q) -> np.ndarray:
    """T_base_tool0 from UR's standard DH table."""
    T = np.eye(4)
    for (d, a, alpha), theta in zip(UR5E_DH, q, strict=True):
        T = T @ rot_z(theta) @ trans(z=d) @ trans(x=a) @ rot_x(alpha)
    return T


def site_pose(model, data, site: str) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = data.site(site).xmat.reshape(3, 3)
    T[:3, 3] = data.site(site).xpos
    return T


def test_panda_limits_match_franka_spec():
    robot = load_robot("panda")
    for i, lj in enumerate(robot.limited_joints):
        assert lj.name == f"joint{i + 1}"
        assert lj.type == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_array_equal(lj.range, [PANDA_Q_MIN[i], PANDA_Q_MAX[i]])
        assert robot.velocity_limits[lj.name] == PANDA_DQ_MAX[i]
    np.testing.assert_allclose(robot.keyframe("home"), PANDA_READY, rtol=0, atol=1e-15)


def test_panda_ready_pose_flange_matches_hand_derivation():
    robot = load_robot("panda")
    data = mujoco.MjData(robot.model)
    data.qpos[:] = robot.keyframe("home")
    mujoco.mj_forward(robot.model, data)
    # With q1 = q3 = q5 = 0 the arm lies in the x-z plane. Segment by segment (angles from
    # +z toward +x): upper arm 0.316 at q2 = -45 deg, offset 0.0825 perpendicular to it,
    # offset -0.0825 and forearm 0.384 at q2 - q4 = 90 deg (horizontal), 0.088 along +x at
    # q2 - q4 - q6 = 0, then the 0.107 flange pointing straight down:
    x = 0.384 + 0.088 - (0.316 - 0.0825) / math.sqrt(2)
    z = 0.333 + 0.0825 - 0.107 + (0.316 + 0.0825) / math.sqrt(2)
    assert (x, z) == pytest.approx((0.306890567, 0.590282052), abs=1e-9)
    np.testing.assert_allclose(data.site("flange").xpos, [x, 0.0, z], rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        site_pose(robot.model, data, "flange"), panda_fk(PANDA_READY), atol=1e-12
    )
    # flange z axis points down; the Franka Hand TCP is 0.1034 m below the flange
    np.testing.assert_allclose(data.site("flange").xmat.reshape(3, 3)[:, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(data.site("tcp").xpos, [x, 0.0, z - 0.1034], atol=1e-12)


def _random_in_range(robot: Robot, rng: np.random.Generator) -> np.ndarray:
    q = np.zeros(robot.nq)
    for lj in robot.limited_joints:
        q[lj.qposadr] = rng.uniform(*lj.range)
    return q


def test_panda_fk_equals_modified_dh_at_random_configurations():
    robot = load_robot("panda")
    model = robot.model
    data = mujoco.MjData(model)
    rng = np.random.default_rng(20240611)
    # Franka Hand: F_T_EE = TransZ(0.1034) RotZ(-pi/4)
    T_flange_tcp = trans(z=0.1034) @ rot_z(-math.pi / 4)
    worst_p = worst_R = 0.0
    for _ in range(200):
        q = _random_in_range(robot, rng)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        T_dh = panda_fk(q)
        for site, T_ref in (("flange", T_dh), ("tcp", T_dh @ T_flange_tcp)):
            T = site_pose(model, data, site)
            worst_p = max(worst_p, float(np.abs(T[:3, 3] - T_ref[:3, 3]).max()))
            worst_R = max(worst_R, float(np.abs(T[:3, :3] - T_ref[:3, :3]).max()))
    assert worst_p < 1e-9, worst_p
    assert worst_R < 1e-9, worst_R


def test_ur5e_fk_equals_standard_dh_at_random_configurations():
    robot = load_robot("ur5e")
    model = robot.model
    data = mujoco.MjData(model)
    for lj in robot.limited_joints:
        np.testing.assert_array_equal(lj.range, [-2 * math.pi, 2 * math.pi])
        assert robot.velocity_limits[lj.name] == pytest.approx(math.radians(180))
    rng = np.random.default_rng(20240612)
    worst_p = worst_R = 0.0
    for _ in range(200):
        q = _random_in_range(robot, rng)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        T = site_pose(model, data, "tool")
        T_ref = ur5e_fk(q)
        worst_p = max(worst_p, float(np.abs(T[:3, 3] - T_ref[:3, 3]).max()))
        worst_R = max(worst_R, float(np.abs(T[:3, :3] - T_ref[:3, :3]).max()))
    assert worst_p < 1e-9, worst_p
    assert worst_R < 1e-9, worst_R


def test_ur5e_zero_pose_matches_hand_derivation():
    model = load_model("ur5e")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    # At q = 0 the arm is stretched along -x: x = a2 + a3, the wrist offsets d4 + d6 point
    # along -y, and d5 points down from the shoulder height d1.
    expected = [-0.425 - 0.3922, -(0.1333 + 0.0996), 0.1625 - 0.0997]
    np.testing.assert_allclose(data.site("tool").xpos, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("name", "site"), [("panda", "tcp"), ("ur5e", "tool")])
def test_arm_home_is_not_singular(name, site):
    robot = load_robot(name)
    data = mujoco.MjData(robot.model)
    data.qpos[:] = robot.keyframe("home")
    mujoco.mj_forward(robot.model, data)
    J = np.zeros((6, robot.nv))
    mujoco.mj_jacSite(robot.model, data, J[:3], J[3:], robot.model.site(site).id)
    assert np.linalg.svd(J, compute_uv=False)[5] > 0.05


@pytest.mark.parametrize(
    ("name", "lengths"), [("planar_2link", [0.5, 0.4]), ("planar_3link", [0.4, 0.35, 0.25])]
)
def test_planar_arm_kinematics(name, lengths):
    robot = load_robot(name)
    data = mujoco.MjData(robot.model)
    rng = np.random.default_rng(7)
    for lj in robot.limited_joints:
        np.testing.assert_allclose(lj.range, np.radians([-170, 170]), rtol=0, atol=1e-15)
    for _ in range(50):
        q = _random_in_range(robot, rng)
        data.qpos[:] = q
        mujoco.mj_kinematics(robot.model, data)
        angles = np.cumsum(q)
        expected = [
            sum(np.multiply(lengths, np.cos(angles))),
            sum(np.multiply(lengths, np.sin(angles))),
            0,
        ]
        np.testing.assert_allclose(data.site("ee").xpos, expected, rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------------------
# Loader errors: each names the file (or lists the names) and prints nothing


def test_unknown_shipped_name(capfd):
    with pytest.raises(
        ModelError, match=r"unknown robot model 'pandaa'; did you mean 'panda'\?"
    ) as exc:
        load_model("pandaa")
    for name in EXPECTED_MODELS:
        assert name in str(exc.value)
    assert capfd.readouterr() == ("", "")


def test_missing_file(tmp_path, capfd):
    path = tmp_path / "nope.xml"
    with pytest.raises(ModelError, match="does not exist") as exc:
        load_model(path)
    assert str(path) in str(exc.value)
    folder = tmp_path / "folder.xml"
    folder.mkdir()
    with pytest.raises(ModelError, match="is a directory"):
        load_model(folder)
    assert capfd.readouterr() == ("", "")


@pytest.mark.parametrize(
    ("xml", "mujoco_says"),
    [
        ("<mujoco><worldbody><bodyy/></worldbody></mujoco>", "unrecognized element"),
        ("<mujoco><worldbody><body>", "XML"),
        (
            '<mujoco><worldbody><body><joint/><geom type="mesh" mesh="arm"/></body>'
            "</worldbody></mujoco>",
            "mesh 'arm' not found",
        ),
    ],
)
def test_mjcf_that_does_not_compile(tmp_path, capfd, monkeypatch, xml, mujoco_says):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "broken.xml"
    path.write_text(xml)
    with pytest.raises(ModelError, match="MuJoCo could not compile") as exc:
        load_model(str(path))
    assert str(path) in str(exc.value)
    assert mujoco_says in str(exc.value)
    assert isinstance(exc.value.__cause__, ValueError)
    with pytest.raises(ModelError):
        load_robot(path)
    assert capfd.readouterr() == ("", "")
    assert list(tmp_path.iterdir()) == [path], "no MUJOCO_LOG.TXT left behind"


def test_mujoco_compile_warning_is_a_python_warning_and_nan_range_is_rejected(
    tmp_path, capfd, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "nan.xml"
    path.write_text(
        '<mujoco><worldbody><body><joint name="j" range="nan 1" limited="true"/>'
        '<geom size=".1"/></body></worldbody></mujoco>'
    )
    with pytest.warns(RuntimeWarning, match="NaN"):
        model = load_model(path)
    with pytest.raises(ModelError, match=r"joint 'j' has non-finite range"):
        Robot.from_model(model)
    assert capfd.readouterr() == ("", "")
    assert list(tmp_path.iterdir()) == [path]


def test_nothing_to_control():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom size="1"/></worldbody></mujoco>'
    )
    with pytest.raises(ModelError, match="nothing to control"):
        Robot.from_model(model)


def test_scene_flag_needs_a_shipped_name(tmp_path):
    with pytest.raises(InvalidInput, match="scene=True"):
        load_model(tmp_path / "robot.xml", scene=True)


# ----------------------------------------------------------------------------------------
# Metadata


ARM_XML = """
<mujoco model="two">
  <worldbody>
    <body name="l1">
      <joint name="a" range="-1 1"/>
      <geom type="capsule" size="0.05" fromto="0 0 0 0.3 0 0"/>
      <body name="l2" pos="0.3 0 0">
        <joint name="b" type="slide" axis="1 0 0" range="0 0.2"/>
        <geom type="capsule" size="0.04" fromto="0 0 0 0.3 0 0"/>
        <site name="tip" pos="0.3 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator><position joint="a" kp="10"/></actuator>
  <keyframe><key name="up" qpos="0.5 0.1"/><key qpos="0 0"/></keyframe>
</mujoco>
"""


@pytest.fixture
def arm_path(tmp_path):
    path = tmp_path / "two.xml"
    path.write_text(ARM_XML)
    return path


def test_user_mjcf_without_metadata(arm_path):
    robot = load_robot(arm_path)
    assert robot.name == "two"
    assert robot.path == arm_path
    assert (robot.nq, robot.nv, robot.nu) == (2, 2, 1)
    assert robot.velocity_limits == {}
    assert robot.free_joint_velocity_limit is None
    assert robot.end_effectors == ()
    assert robot.feet == {}
    assert robot.default_keyframe is None
    assert list(robot.keyframes) == ["up", "key1"]
    assert robot.joint_actuators == {"a": 0}
    assert robot.fingerprint == (2, 2, ("a", "b"))
    assert robot.fingerprint == qpik.model_fingerprint(robot.model)
    (a, b) = robot.limited_joints
    assert (a.name, a.type, a.qposadr, a.dofadr) == ("a", mujoco.mjtJoint.mjJNT_HINGE, 0, 0)
    assert (b.name, b.type, b.qposadr, b.dofadr) == ("b", mujoco.mjtJoint.mjJNT_SLIDE, 1, 1)
    np.testing.assert_array_equal(b.range, [0, 0.2])
    assert robot.frames("site") == ("tip",) == robot.sites
    assert robot.frames(qpik.FrameKind.BODY) == ("world", "l1", "l2") == robot.bodies
    with pytest.raises(InvalidInput, match="did you mean 'site'"):
        robot.frames("sit")
    with pytest.raises(InvalidInput, match="no default keyframe"):
        robot.keyframe()


def test_user_metadata_from_dict_and_file(arm_path, tmp_path):
    meta = {
        "default_keyframe": "up",
        "velocity_limits": {"a": 2.0, "b": 0.5},
        "frames": {"end_effectors": ["tip"]},
    }
    robot = load_robot(arm_path, metadata=meta)
    assert robot.velocity_limits == {"a": 2.0, "b": 0.5}
    assert robot.end_effectors == ("tip",)
    np.testing.assert_array_equal(robot.keyframe(), [0.5, 0.1])
    toml = tmp_path / "two.toml"
    toml.write_text(
        'default_keyframe = "up"\n[velocity_limits]\na = 2.0\nb = 0.5\n'
        '[frames]\nend_effectors = ["tip"]\n'
    )
    robot2 = Robot.from_model(robot.model, metadata=toml)
    assert robot2.velocity_limits == robot.velocity_limits
    assert robot2.metadata.source == str(toml)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            'defualt_keyframe = "up"',
            r"defualt_keyframe: unknown key; did you mean 'default_keyframe'\?",
        ),
        ("[velocity_limits]\na = -1.0", r"velocity_limits\.a: expected a finite number > 0"),
        ('[velocity_limits]\na = "fast"', r"velocity_limits\.a: expected a number"),
        ("[velocity_limits]\nc = 1.0", r"velocity_limits\.c: no joint 'c' in the model"),
        (
            '[frames]\nend_effector = ["tip"]',
            r"frames\.end_effector: unknown key; did you mean 'end_effectors'\?",
        ),
        (
            '[frames]\nend_effectors = ["tap"]',
            r"frames\.end_effectors: no site 'tap' in the model; did you mean 'tip'\?",
        ),
        (
            '[frames]\nend_effectors = "tip"',
            r"frames\.end_effectors: expected a list of site names",
        ),
        ('default_keyframe = "down"', r"default_keyframe: no keyframe 'down' in the model"),
        (
            "[free_joint_velocity_limit]\nlinear = 1.0",
            r"free_joint_velocity_limit\.angular: missing required key",
        ),
        (
            "[free_joint_velocity_limit]\nlinear = 1.0\nangular = 2.0",
            "free_joint_velocity_limit: the model has no free joint",
        ),
        (
            '[frames]\nfeet = ["tip"]\n[feet.tip]\nsole_size = [0.2]',
            r"feet\.tip\.sole_size: expected \[length, width\]",
        ),
        (
            '[frames]\nfeet = ["tip"]\n[feet.tip]\nsole = [0.2, 0.1]',
            r"feet\.tip\.sole: unknown key",
        ),
        (
            "[feet.tip]\nsole_size = [0.2, 0.1]\n[frames]\nfeet = []",
            r"feet\.tip: 'tip' is not listed in frames\.feet",
        ),
        ("model = ", "cannot read robot metadata"),
    ],
)
def test_metadata_is_parsed_strictly(arm_path, tmp_path, text, message):
    toml = tmp_path / "robot.toml"
    toml.write_text(text + "\n")
    with pytest.raises(ModelError, match=message) as exc:
        load_robot(arm_path, metadata=toml)
    assert str(toml) in str(exc.value)


def test_feet_metadata(arm_path):
    robot = load_robot(arm_path, metadata={"feet": {"tip": {"sole_size": [0.2, 0.1]}}})
    assert robot.feet == {"tip": qpik.FootInfo(site="tip", sole_size=(0.2, 0.1))}
    assert robot.frame_roles["feet"] == ("tip",)


def test_shipped_metadata_files_are_strict_and_complete():
    for name in EXPECTED_MODELS:
        meta = qpik.RobotMetadata.from_file(MODELS / name / "robot.toml")
        assert meta.model == f"{name}.xml"
        assert meta.scene == "scene.xml"
        assert meta.description


# ----------------------------------------------------------------------------------------
# Third-party MJCF (MuJoCo Menagerie, mesh-free copies beside the repository)


def test_menagerie_g1(capfd):
    robot = load_robot(menagerie("g1_29dof.xml"))
    (fj,) = robot.free_joints
    assert fj.name == "floating_base_joint"
    assert robot.model.body(fj.body_id).name == "pelvis"
    assert (fj.qpos, fj.qvel) == (slice(0, 7), slice(0, 6))
    assert (robot.nq, robot.nv, robot.nu) == (36, 35, 29)
    assert len(robot.limited_joints) == 29
    for lj in robot.limited_joints:
        np.testing.assert_array_equal(lj.range, robot.model.jnt_range[lj.id])
    knee = next(lj for lj in robot.limited_joints if lj.name == "left_knee_joint")
    np.testing.assert_array_equal(knee.range, [-0.087267, 2.8798])
    for site in ("left_foot", "right_foot", "left_palm", "imu_in_torso"):
        assert site in robot.sites
    assert set(robot.keyframes) == {"home", "knees_bent"}
    assert len(robot.joint_actuators) == 29
    assert capfd.readouterr() == ("", "")


def test_menagerie_panda_agrees_with_shipped_panda():
    other = load_robot(menagerie("panda_nohand.xml"))
    assert "attachment_site" in other.sites
    assert [lj.name for lj in other.limited_joints] == [f"joint{i}" for i in range(1, 8)]
    assert len(other.joint_actuators) == 7
    ours = load_robot("panda")
    for a, b in zip(ours.limited_joints, other.limited_joints, strict=True):
        np.testing.assert_array_equal(a.range, b.range)
    d_ours, d_other = mujoco.MjData(ours.model), mujoco.MjData(other.model)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = _random_in_range(ours, rng)
        d_ours.qpos[:] = d_other.qpos[:] = q
        mujoco.mj_kinematics(ours.model, d_ours)
        mujoco.mj_kinematics(other.model, d_other)
        np.testing.assert_allclose(
            d_ours.site("flange").xpos, d_other.site("attachment_site").xpos, atol=1e-9
        )


# ----------------------------------------------------------------------------------------
# CLI


def test_cli_models_lists_every_model(capsys):
    assert cli_main(["models"]) == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line for line in out.splitlines() if line.strip()}
    for name in EXPECTED_MODELS:
        robot = load_robot(name)
        assert name in lines, out
        cells = lines[name].split()
        assert cells[1:4] == [str(robot.nq), str(robot.nv), str(robot.nu)]
        for site in robot.end_effectors:
            assert site in lines[name]
    assert "left_foot, right_foot" in lines["humanoid"]
    assert "stand*" in lines["humanoid"]
