"""Physics mode on any MuJoCo robot: actuators classified from the model and driven by
kind (servo -> position, velocity servo -> velocity, motor -> the plant's joint-space
PD), floors and scenes, and verdicts that mean what they say (sanity checks of every
physics run; "no criteria" instead of PASS).

The real models: the shipped Panda with its position servos replaced by motors (MjSpec
edits of models/panda/panda.xml), and the Menagerie G1 (../shared, skipped when absent),
whose position servos are replaced by motors the same way (its torque limits, the joints'
``actuatorfrcrange``, become the motors' ``ctrlrange``).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

import qpik
from paths import MODELS, REPO, menagerie
from qpik.experiment.sim.actuators import (
    ActuatorKind,
    UnsupportedActuators,
    classify_actuators,
)
from qpik.experiment.sim.pd import joint_inertia, pd_gains
from qpik.experiment.sim.plant import PhysicsPlant
from qpik.experiment.sim.scene import FLOOR_NAME, has_ground, lowest_point


def to_motors(src: Path, dst: Path) -> Path:
    """``src`` with every actuator made a torque motor (``<motor>``: gain 1, no bias), its
    ``ctrlrange`` the joint's torque limit (``actuatorfrcrange``, else the actuator's
    ``forcerange``), written to ``dst``."""
    spec = mujoco.MjSpec.from_file(str(src))
    model = spec.compile()
    for act in spec.actuators:
        j = model.joint(act.target).id
        if model.jnt_actfrclimited[j]:
            lo, hi = model.jnt_actfrcrange[j]
        else:
            a = model.actuator(act.name).id
            lo, hi = model.actuator_forcerange[a]
        act.set_to_motor()
        act.inheritrange = 0
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [float(lo), float(hi)]
    dst.write_text(spec.to_xml())
    return dst


def _mjcf(body: str, actuators: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(
        f"""<mujoco><worldbody><body name="b">{body}</body></worldbody>
        <actuator>{actuators}</actuator></mujoco>"""
    )


_ARM = """<joint name="j" type="hinge" axis="0 1 0"/><geom type="capsule" size="0.02"
    fromto="0 0 0 0.3 0 0" mass="1"/><site name="s" pos="0.3 0 0"/>
    <body name="c" pos="0.3 0 0"><joint name="k" type="hinge" axis="0 1 0"/>
    <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.5"/></body>"""


# ---------------------------------------------------------------------------------------
# Classification and gains (fast)
# ---------------------------------------------------------------------------------------


def test_actuators_are_classified_from_gain_and_bias() -> None:
    m = _mjcf(
        _ARM,
        '<position joint="j" kp="50" kv="5"/><velocity joint="k" kv="3"/>',
    )
    kinds = [a.kind for a in classify_actuators(m)]
    assert kinds == [ActuatorKind.POSITION, ActuatorKind.VELOCITY]
    m = _mjcf(
        _ARM,
        '<motor joint="j" gear="2" ctrlrange="-5 5"/>'
        '<general joint="k" gainprm="30" biastype="affine" biasprm="0 -30 -2"/>',
    )
    acts = classify_actuators(m)
    assert [a.kind for a in acts] == [ActuatorKind.MOTOR, ActuatorKind.POSITION]
    assert acts[0].gear == 2.0
    assert acts[0].ctrlrange == (-5.0, 5.0)
    assert acts[1].gain == 30.0
    assert acts[1].damping == 2.0


@pytest.mark.parametrize(
    ("actuator", "why"),
    [
        (
            '<general name="mix" joint="j" gainprm="10" biastype="affine" biasprm="0 -3 0"/>',
            "mixed gain and bias",
        ),
        ('<motor name="sitemotor" site="s" gear="1 0 0 0 0 0"/>', "site transmission"),
        ('<general name="int" joint="j" dyntype="integrator" gainprm="1"/>', "integrator dynamics"),
    ],
)
def test_undrivable_actuators_are_named(actuator: str, why: str) -> None:
    m = _mjcf(_ARM, actuator)
    with pytest.raises(UnsupportedActuators, match=why) as err:
        classify_actuators(m)
    assert "'" + actuator.split('name="')[1].split('"')[0] + "'" in str(err.value)


def test_tendon_actuator_is_named() -> None:
    m = mujoco.MjModel.from_xml_string(
        f"""<mujoco><worldbody><body name="b">{_ARM}</body></worldbody>
        <tendon><fixed name="t"><joint joint="j" coef="1"/><joint joint="k" coef="1"/></fixed>
        </tendon><actuator><motor name="tm" tendon="t"/></actuator></mujoco>"""
    )
    with pytest.raises(UnsupportedActuators, match="'tm' \\(tendon transmission\\)"):
        classify_actuators(m)


def test_default_gains_follow_the_joint_inertia() -> None:
    """kp = M_ii w^2 and kd = 2 zeta M_ii w with M_ii the diagonal of MuJoCo's mass
    matrix at the start; a spec's table overrides one joint, its kp alone sets kd."""
    m = _mjcf(_ARM, '<motor joint="j"/><motor joint="k"/>')
    d = mujoco.MjData(m)
    motors = classify_actuators(m)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_forward(m, d)
    mujoco.mj_fullM(m, d, M)
    g = pd_gains(m, d, motors, bandwidth=20.0, damping_ratio=0.7)
    np.testing.assert_allclose(g.inertia, np.diag(M))
    np.testing.assert_allclose(g.kp, np.diag(M) * 400.0)
    np.testing.assert_allclose(g.kd, 2 * 0.7 * np.diag(M) * 20.0)
    np.testing.assert_allclose(joint_inertia(m, d), np.diag(M))
    g = pd_gains(m, d, motors, kp={"k": 7.0}, bandwidth=20.0, damping_ratio=1.0)
    assert g.kp[1] == 7.0
    assert g.kd[1] == pytest.approx(2 * np.sqrt(7.0 * M[1, 1]))
    assert g.from_spec == ("k",)
    with pytest.raises(qpik.QpikError, match="no motor-driven joint named 'x'"):
        pd_gains(m, d, motors, kp={"x": 1.0})


def test_motor_pd_holds_a_pendulum_against_gravity() -> None:
    """A motor-driven two-link arm commanded to hold a horizontal pose: the plant's PD
    with the gravity feedforward holds it (the torque is what statics asks: m g l)."""
    xml = f"""<mujoco><option timestep="0.002" integrator="implicitfast"/><worldbody>
        <body name="b">{_ARM}</body></worldbody>
        <actuator><motor joint="j" ctrlrange="-20 20"/><motor joint="k" ctrlrange="-20 20"/>
        </actuator></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    plant = PhysicsPlant(m, mujoco.MjModel.from_xml_string(xml), np.zeros(2), dt=0.004)
    for _ in range(500):
        plant.command(np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(plant.measure(), 0.0, atol=1e-3)
    # Statics of the shoulder: rod 1 kg at 0.15 m, rod 0.5 kg at 0.4 m.
    assert plant.data.actuator_force[0] == pytest.approx(-9.81 * (0.15 + 0.5 * 0.4), rel=0.02)
    assert plant.warnings() == {"bad_qpos": 0, "bad_qvel": 0, "bad_qacc": 0, "bad_ctrl": 0}


# ---------------------------------------------------------------------------------------
# Specs on real models
# ---------------------------------------------------------------------------------------


def _panda_motors(tmp: Path) -> Path:
    for f in ("panda.xml", "scene.xml", "robot.toml"):
        shutil.copy(MODELS / "panda" / f, tmp / f)
    return to_motors(tmp / "panda.xml", tmp / "panda.xml")


def _circle_spec(tmp: Path, model: str) -> Path:
    text = (REPO / "tasks" / "panda_circle.toml").read_text()
    text = text.replace('model = "panda"', f'model = "{model}"')
    path = tmp / "panda_circle_motors.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_motor_driven_panda_tracks_the_circle(tmp_path: Path) -> None:
    """The shipped Panda with motors instead of its position servos tracks panda_circle
    in physics within 5 mm (the plant's PD with the model-derived default gains)."""
    model = _panda_motors(tmp_path)
    robot_model = mujoco.MjModel.from_xml_path(str(model))
    assert {a.kind for a in classify_actuators(robot_model)} == {ActuatorKind.MOTOR}
    result = qpik.run(
        _circle_spec(tmp_path, model.name), out=tmp_path / "run", mode="physics", progress=False
    )
    m = result.metrics
    assert m["physics"]["actuators"] == {"position": 0, "velocity": 0, "motor": 7}
    assert set(m["physics"]["pd_gains"]["joints"]) == {f"joint{i}" for i in range(1, 8)}
    err = m["errors"]["tcp.position"]["max_after_settling"]
    print(f"\nPanda motors, panda_circle physics: tcp max error after settling {err * 1e3:.2f} mm")
    assert err <= 5e-3, err
    assert m["sanity"]["instability_warnings"]["total"] == 0
    assert result.verdict == "pass"


def test_floor_less_humanoid_is_refused(tmp_path: Path) -> None:
    """A floating-base robot with nothing to stand on: exit 2 before the run, one line
    naming both keys."""
    g1 = menagerie("g1_29dof.xml")
    spec = _g1_spec(tmp_path, g1, floor=False, duration=5.0)
    proc = subprocess.run(
        [sys.executable, "-m", "qpik", "run", str(spec), "--quiet", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert "floor = true" in lines[0]
    assert "scene" in lines[0]
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_floor_is_added_under_the_lowest_geom() -> None:
    g1 = menagerie("g1_29dof.xml")
    robot = qpik.load_robot(g1)
    from qpik.experiment.sim.scene import with_floor

    q0 = robot.model.key("home").qpos
    scene, z = with_floor(g1, robot.model, q0, [("left_foot", "site"), ("right_foot", "site")])
    assert not has_ground(robot.model)
    assert has_ground(scene)
    d = mujoco.MjData(scene)
    d.qpos[:] = q0
    mujoco.mj_forward(scene, d)
    floor = scene.geom(FLOOR_NAME).id
    # The foot boxes rest on the plane: the lowest foot point is the floor's height, and
    # MuJoCo finds their contacts with it (penetration at most a hair).
    feet = [scene.geom(f"{s}_foot_box_collision").id for s in ("left", "right")]
    assert lowest_point(scene, d, feet) == pytest.approx(z, abs=1e-9)
    touching = {int(c.geom2) if c.geom1 == floor else int(c.geom1) for c in d.contact[: d.ncon]}
    assert set(feet) <= touching


def _figures(label: str, m: dict, z: np.ndarray) -> str:
    left, right = (
        m["errors"][f"{h}.position"]["max_after_settling"] for h in ("left_hand", "right_hand")
    )
    return (
        f"\n{label}: hands max after settling {left * 1e3:.1f} / {right * 1e3:.1f} mm, foot slip "
        f"{m['balance']['foot_slip']['max'] * 1e3:.2f} mm, pelvis from start "
        f"{np.abs(z - z[0]).max() * 1e3:.1f} mm, non-OK ticks {m['non_ok_ticks']}/{m['ticks']}, "
        f"instability warnings {m['sanity']['instability_warnings']['total']}"
    )


def _qpik_run(spec: Path, out: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "qpik", "run", str(spec), "--out", str(out), *args],
        capture_output=True,
        text=True,
        check=False,
    )


@pytest.mark.slow
def test_g1_with_motors_stands_and_reaches(tmp_path: Path) -> None:
    """The Menagerie G1 (29 motors, no floor of its own) with floor = true: stands 10 s in
    physics, hands within 2 cm of their targets after settling, feet slip at most 5 mm,
    pelvis within 2 cm of its start height, no instability, every tick OK."""
    g1 = menagerie("g1_29dof.xml")
    spec = _g1_spec(tmp_path, g1, floor=True, duration=10.0)
    result = qpik.run(spec, out=tmp_path / "run", progress=False)
    m = result.metrics
    assert m["physics"]["actuators"]["motor"] == 29
    assert m["physics"]["floor"] is True
    gains = m["physics"]["pd_gains"]["joints"]
    assert len(gains) == 29
    assert all(g["kp"] > 0 and g["kd"] > 0 for g in gains.values())
    assert m["end_time"] == pytest.approx(10.0, abs=0.01)
    for hand in ("left_hand", "right_hand"):
        assert m["errors"][f"{hand}.position"]["max_after_settling"] <= 0.02
    assert m["balance"]["foot_slip"]["max"] <= 5e-3
    z = result.timeseries.q[:, 2]
    print(_figures("G1 motors, 10 s", m, z))
    assert np.abs(z - z[0]).max() <= 0.02
    assert m["sanity"]["instability_warnings"]["total"] == 0
    assert m["non_ok_ticks"] == 0
    assert result.verdict == "pass"


@pytest.mark.slow
def test_g1_with_its_position_servos_stands_and_reaches(tmp_path: Path) -> None:
    """The servo path on the same robot: the G1's own position servos (kp 75 / 20), with
    the contact-supported gravity compensation, pass the same reach."""
    g1 = menagerie("g1_29dof.xml")
    spec = _g1_spec(
        tmp_path, g1, floor=True, duration=10.0, motors=False, kp="gravity_compensation = true"
    )
    result = qpik.run(spec, out=tmp_path / "run", progress=False)
    m = result.metrics
    assert m["physics"]["actuators"] == {"position": 29, "velocity": 0, "motor": 0}
    assert m["physics"]["pd_gains"] is None
    for hand in ("left_hand", "right_hand"):
        assert m["errors"][f"{hand}.position"]["max_after_settling"] <= 0.02
    z = result.timeseries.q[:, 2]
    print(_figures("G1 servos, 10 s", m, z))
    assert np.abs(z - z[0]).max() <= 0.02
    assert result.verdict == "pass"


@pytest.mark.physics
def test_g1_with_motors_stands_a_minute(tmp_path: Path) -> None:
    """No slow drift: the motor-driven G1 holds the reach for 60 s (feet slip at most
    5 mm, pelvis within 2 cm of its start height, every tick OK)."""
    g1 = menagerie("g1_29dof.xml")
    spec = _g1_spec(tmp_path, g1, floor=True, duration=60.0)
    result = qpik.run(spec, out=tmp_path / "run", progress=False)
    m = result.metrics
    assert m["balance"]["foot_slip"]["max"] <= 5e-3
    z = result.timeseries.q[:, 2]
    print(_figures("G1 motors, 60 s", m, z))
    assert np.abs(z - z[0]).max() <= 0.02
    assert m["non_ok_ticks"] == 0
    assert result.verdict == "pass"


@pytest.mark.slow
def test_falling_humanoid_fails_with_the_reason(tmp_path: Path) -> None:
    """The same G1 with PD gains too weak to carry it and no gravity compensation falls:
    qpik run exits 1 with one line that says so."""
    g1 = menagerie("g1_29dof.xml")
    spec = _g1_spec(
        tmp_path,
        g1,
        floor=True,
        duration=4.0,
        kp="kp = 2.0\nkd = 0.2\ngravity_compensation = false",
        settling=0.5,
    )
    proc = _qpik_run(spec, tmp_path / "o", "--quiet")
    assert proc.returncode == 1, proc.stderr
    # Above it the controller's status log (its faults as the robot falls).
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("qpik run: acceptance failed: min_base_height_ratio: the robot fell")
    m = qpik.RunResult.load(tmp_path / "o").metrics
    assert m["acceptance"]["verdict"] == "fail"
    assert m["sanity"]["base"]["min_height_ratio"] < 0.5


def test_criteria_free_spec_never_prints_pass(tmp_path: Path) -> None:
    """A kinematic run of a spec with no [acceptance]: the summary and metrics say
    "no criteria", never PASS, and qpik run exits 0."""
    text = (REPO / "tasks" / "planar_2link_reach.toml").read_text()
    text = text[: text.index("[acceptance")] if "[acceptance" in text else text
    spec = tmp_path / "free.toml"
    spec.write_text(text)
    proc = _qpik_run(spec, tmp_path / "o", "--mode", "kinematic", "--duration", "0.5")
    assert proc.returncode == 0, proc.stderr
    assert "PASS" not in proc.stdout + proc.stderr
    assert "no criteria" in proc.stdout + proc.stderr  # the summary table
    m = qpik.RunResult.load(tmp_path / "o").metrics
    assert m["acceptance"] == {"passed": True, "verdict": "no criteria", "criteria": []}


def _g1_spec(
    tmp: Path,
    g1: Path,
    *,
    floor: bool,
    duration: float,
    motors: bool = True,
    kp: str = "",
    extra: str = "",
    settling: float = 3.5,
) -> Path:
    model = to_motors(g1, tmp / "g1_motors.xml") if motors else g1
    spec = tmp / "g1_reach.toml"
    spec.write_text(
        G1_REACH.format(
            model=model.as_posix(),
            duration=duration,
            floor="floor = true" if floor else "",
            kp=kp.replace("\\n", "\n"),
            extra=extra,
            settling=settling,
        )
    )
    return spec


G1_REACH = """
description = "G1 (29 DoF, motors): feet as contacts, CoM over them, two hands reaching"
model = "{model}"
keyframe = "home"

[run]
rate = 250.0       # [Hz]: 2 physics steps of 2 ms per tick
duration = {duration}
mode = "physics"

# Gains per tick are low: in closed loop a gain g closes g / dt of the measured error per
# second (12.5 /s at 0.05), which must stay below the joints' PD bandwidth (30 rad/s).
[[tasks]]
name = "left_foot"
type = "contact"
frame = "left_foot"
sole = [0.18, 0.06]
gain = 0.02

[[tasks]]
name = "right_foot"
type = "contact"
frame = "right_foot"
sole = [0.18, 0.06]
gain = 0.02

[limits]
support_polygon = {{ margin = 0.02 }}

[[tasks]]
name = "com"
type = "com"
cost = [10.0, 10.0, 1.0]
gain = 0.05

[[tasks]]
name = "pelvis"
type = "orientation"
frame = "pelvis"
orientation_cost = 1.0
lm_damping = 1e-3
gain = 0.05

[[tasks]]
name = "left_hand"
type = "position"
frame = "left_palm"
position_cost = 1.0
lm_damping = 1e-3
gain = 0.05

[tasks.target]
type = "waypoints"
points = [
  {{ time = 1.5, position = [0.15, 0.00, 0.10] }},
  {{ time = 3.0, position = [0.12, -0.04, 0.20] }},
]

[[tasks]]
name = "right_hand"
type = "position"
frame = "right_palm"
position_cost = 1.0
lm_damping = 1e-3
gain = 0.05

[tasks.target]
type = "circle"
radius = 0.03
period = 4.0
normal = [1.0, 0.0, 0.0]
ramp = 0.5

[[tasks]]
name = "posture"
type = "posture"
cost = 1e-2
gain = 0.05

[tasks.target]
type = "keyframe"
keyframe = "home"

[physics]
timestep = 0.002
{floor}
{kp}

[acceptance]
settling_time = {settling}
max_error.left_hand = 2e-2
max_error.right_hand = 2e-2
max_foot_slip = 5e-3
{extra}
"""


# ---------------------------------------------------------------------------------------
# Spec keys
# ---------------------------------------------------------------------------------------


def test_scene_key_is_relative_to_the_spec(tmp_path: Path) -> None:
    model = _panda_motors(tmp_path)
    (tmp_path / "my_scene.xml").write_text(
        f"""<mujoco><include file="{model.name}"/><worldbody>
        <geom name="my_floor" type="plane" size="0 0 0.05"/></worldbody></mujoco>"""
    )
    spec = _circle_spec(tmp_path, model.name)
    spec.write_text(spec.read_text().replace("[physics]\n", '[physics]\nscene = "my_scene.xml"\n'))
    exp = qpik.Experiment(spec, mode="physics")
    assert isinstance(exp.plant, PhysicsPlant)
    assert exp.plant.model.geom("my_floor").id >= 0


def test_pd_gain_keys(tmp_path: Path) -> None:
    """kp as a number and kd as a per-joint table reach the plant; a table naming a joint
    no motor drives is a spec error on physics.kp."""
    model = _panda_motors(tmp_path)
    spec = _circle_spec(tmp_path, model.name)
    base = spec.read_text()
    spec.write_text(base.replace("[physics]\n", "[physics]\nkp = 300.0\nkd = { joint2 = 9.0 }\n"))
    exp = qpik.Experiment(spec, mode="physics")
    assert isinstance(exp.plant, PhysicsPlant)
    gains = exp.plant.gains
    assert gains is not None
    np.testing.assert_allclose(gains.kp, 300.0)
    assert gains.kd[1] == 9.0
    assert gains.kd[0] == pytest.approx(2 * np.sqrt(300.0 * gains.inertia[0]))
    spec.write_text(base.replace("[physics]\n", "[physics]\nkp = { joint9 = 1.0 }\n"))
    with pytest.raises(qpik.SpecError, match=r"physics\.kp: no motor-driven joint named 'joint9'"):
        qpik.Experiment(spec, mode="physics")
    spec.write_text(base.replace("[physics]\n", '[physics]\nfloor = true\nscene = "x.xml"\n'))
    with pytest.raises(qpik.SpecError, match=r"physics\.floor: give either scene"):
        qpik.load_spec(spec, check_model=False)


def test_sanity_defaults_and_their_keys() -> None:
    from qpik.experiment.specfile import Mode
    from qpik.experiment.specfile.schema import SANITY_DEFAULTS, Criteria, with_sanity_defaults

    c = with_sanity_defaults(Criteria())
    assert {k: getattr(c, k) for k in SANITY_DEFAULTS} == {
        "max_instability_warnings": 0,
        "max_nonfinite_ticks": 0,
        "min_base_height_ratio": 0.5,
        "max_base_tilt": 60.0,
        "max_non_ok_fraction": 0.05,
    }
    spec = qpik.loads_spec(
        (REPO / "tasks" / "panda_circle.toml").read_text()
        + "\n[acceptance.kinematic]\nmax_base_tilt = 90.0\nmax_non_ok_fraction = 0.2\n",
        check_model=False,
    )
    tuned = with_sanity_defaults(spec.criteria(Mode.KINEMATIC))
    assert tuned.max_base_tilt == 90.0
    assert tuned.max_non_ok_fraction == 0.2
    assert tuned.min_base_height_ratio == 0.5
