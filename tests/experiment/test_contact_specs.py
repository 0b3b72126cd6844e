"""Contacts and the support polygon in specs (issue 10): keys, errors, the release
schedule, and the humanoid specs on the real Unitree G1 (beside the repository)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import qpik
from paths import REPO, menagerie
from qpik.experiment.experiment import Experiment
from qpik.experiment.specfile import Mode, TaskType
from qpik.ik.problem.support import SupportPolygonLimit

BASE = """\
model = "humanoid"
keyframe = "stand"

[run]
duration = 0.1

[[tasks]]
name = "left_foot"
type = "contact"
frame = "{frame}"
{contact}

[[tasks]]
type = "posture"
cost = 1e-2
{limits}
"""


def _spec(*, frame: str = "left_foot", contact: str = "sole = [0.18, 0.07]", limits: str = ""):
    return qpik.loads_spec(BASE.format(frame=frame, contact=contact, limits=limits))


def test_contact_keys_parse() -> None:
    spec = _spec(
        contact="sole = [0.18, 0.07]\nrelease = [[0.5, 1.0], [2.0, 3.0]]",
        limits="[limits]\nsupport_polygon = { margin = 0.02 }",
    )
    task = spec.tasks[0]
    assert task.type is TaskType.CONTACT
    assert task.constraint  # exact by default
    assert task.sole == (0.18, 0.07)
    assert task.release == ((0.5, 1.0), (2.0, 3.0))
    assert task.released_at(0.7)
    assert not task.released_at(1.0)
    assert task.released_at(2.5)
    assert spec.limits.support_polygon is not None
    assert spec.limits.support_polygon.margin == 0.02
    point = _spec(contact="point = true").tasks[0]
    assert point.point
    assert point.sole is None


@pytest.mark.parametrize(
    ("contact", "limits", "match"),
    [
        ("constraint = false", "", "is an exact constraint"),
        ("point = true\nsole = [0.1, 0.1]", "", "has no sole"),
        ("sole = [-0.1, 0.07]", "", r"tasks\[0\]\.sole\[0\]"),
        ("sole = [0.18]", "", "array of 2 numbers"),
        ("release = [[1.0, 0.5]]", "", "must end after it starts"),
        ("release = [0.5, 1.0]", "", r"release\[0\]"),
        ("", "[limits]\nsupport_polygon = { margin = -0.01 }", "margin"),
        ("", "[limits]\nsupport_polygon = { margins = 0.01 }", "margins"),
    ],
)
def test_contact_spec_errors(contact: str, limits: str, match: str) -> None:
    with pytest.raises(qpik.SpecError, match=match):
        _spec(contact=contact, limits=limits)


def test_errors_against_the_model() -> None:
    with pytest.raises(qpik.SpecError, match="left_foot"):  # lists the names it has
        Experiment(_spec(frame="left_fot"))
    with pytest.raises(qpik.SpecError, match="half its smallest side"):
        Experiment(_spec(limits="[limits]\nsupport_polygon = { margin = 0.05 }"))
    text = BASE.format(frame="left_foot", contact="", limits="")
    text = text.replace('type = "contact"', 'type = "frame"')
    text += "[limits]\nsupport_polygon = { margin = 0.01 }\n"
    with pytest.raises(qpik.SpecError, match="at least one contact"):
        Experiment(qpik.loads_spec(text))


def test_release_schedule_switches_the_contact() -> None:
    exp = Experiment(_spec(contact="sole = [0.18, 0.07]\nrelease = [[0.02, 0.05]]"))
    contact = exp.tasks[0]
    assert isinstance(contact, qpik.Contact)
    seen, expected = [], []
    for k in range(exp.n_ticks()):
        exp.tick()
        seen.append(contact.active)
        expected.append(not 0.02 <= k * exp.dt < 0.05)
    assert seen == expected
    assert not all(seen)
    assert seen[-1]


G1_FRAMES = {
    "pelvis": "imu_in_pelvis",
    "torso": "imu_in_torso",
    "left_hand": "left_palm",
    "right_hand": "right_palm",
    "head": "imu_in_torso",  # the G1 has no head frame; its torso IMU looks forward too
}


def _on_g1(name: str, g1: Path) -> qpik.Spec:
    text = (REPO / "tasks" / f"{name}.toml").read_text()
    text = text.replace('model = "humanoid"', f'model = "{g1}"')
    text = text.replace('keyframe = "stand"', 'keyframe = "knees_bent"')
    for ours, theirs in G1_FRAMES.items():
        text = text.replace(f'frame = "{ours}"', f'frame = "{theirs}"')
    return qpik.loads_spec(text, source=f"{name}_g1")


@pytest.mark.parametrize(
    "name", ["humanoid_reach", "humanoid_squat", "humanoid_single_leg", "humanoid_look"]
)
def test_humanoid_specs_on_the_unitree_g1(name: str) -> None:
    g1 = menagerie("g1_29dof.xml")
    exp = Experiment(_on_g1(name, g1))
    support = next(lim for lim in exp.controller.limits if isinstance(lim, SupportPolygonLimit))
    cfg = exp.controller.configuration
    contacts = [i for i, c in enumerate(exp.channels) if c.split(".")[0].endswith("_foot")]
    drift = np.zeros(len(contacts))
    worst_margin = np.inf
    for _ in range(exp.n_ticks()):
        rec = exp.tick()
        assert rec.result.status is qpik.Status.OK, rec.result.message
        drift = np.maximum(drift, rec.errors[contacts])
        worst_margin = min(worst_margin, support.support_margin(cfg) - support.margin)
    assert np.all(drift <= 1e-4), dict(zip([exp.channels[i] for i in contacts], drift, strict=True))
    assert worst_margin >= 0.0


STAND = """\
model = "humanoid"
keyframe = "stand"

[run]
rate = 250.0
duration = 2.0
mode = "physics"
modes = ["kinematic", "physics"]

[[tasks]]
name = "left_foot"
type = "contact"
frame = "left_foot"
sole = [0.18, 0.07]

[[tasks]]
name = "right_foot"
type = "contact"
frame = "right_foot"
sole = [0.18, 0.07]

[[tasks]]
name = "com"
type = "com"
cost = [10.0, 10.0, 1.0]
gain = 0.5

[[tasks]]
name = "posture"
type = "posture"
cost = 1e-2

[tasks.target]
type = "keyframe"
keyframe = "stand"

[limits]
support_polygon = { margin = 0.02 }
"""


def test_humanoid_stands_in_physics_on_contacts() -> None:
    """Standing still in simulated physics (floor contact, joints on their position
    servos, the controller synced to the measured floating base every tick), without
    gravity compensation: the posture task holds the servos' references."""
    import mujoco

    exp = Experiment(qpik.loads_spec(STAND), mode="physics")
    sim_m, sim_d = exp.plant.model, exp.plant.data
    pelvis = mujoco.mj_name2id(sim_m, mujoco.mjtObj.mjOBJ_SITE, "pelvis")
    feet = [
        mujoco.mj_name2id(sim_m, mujoco.mjtObj.mjOBJ_SITE, f) for f in ("left_foot", "right_foot")
    ]
    feet0 = [sim_d.site_xpos[f].copy() for f in feet]
    z0 = float(sim_d.site_xpos[pelvis][2])
    for _ in range(exp.n_ticks()):
        rec = exp.tick()
        assert rec.result.status is qpik.Status.OK, rec.result.message
        assert abs(float(sim_d.site_xpos[pelvis][2]) - z0) < 5e-3
        slip = max(
            np.linalg.norm((sim_d.site_xpos[f] - p0)[:2]) for f, p0 in zip(feet, feet0, strict=True)
        )
        assert slip < 5e-3


@pytest.mark.slow
@pytest.mark.parametrize("name", ["humanoid_squat", "humanoid_reach"])
def test_humanoid_specs_balance_in_physics(name: str, tmp_path: Path) -> None:
    """Squat and reach in physics for 10 s (the spec's motion, then standing): floor
    contact, joints on their position servos with velocity feedforward, the controller
    synced to the measured state (floating base included) every tick, gravity
    compensated with the feet as supports. The pelvis stays in the spec's band, the feet
    slide at most 5 mm, every tick is OK, and the physics acceptance holds."""
    result = qpik.run(
        name, mode="physics", duration=10.0, out=tmp_path, progress=False, plots=False
    )
    m = result.metrics
    assert result.passed, [c.describe() for c in result.failures]
    assert m["status_counts"] == {"ok": 2000}
    b = m["balance"]
    lo, hi = result.spec.criteria(Mode.PHYSICS).pelvis_height
    assert lo <= b["pelvis_height"]["min"] <= b["pelvis_height"]["max"] <= hi
    assert b["foot_slip"]["max"] <= 5e-3
    assert b["support_margin"]["min"] >= 0.0
    assert b["unsupported_ticks"] == 0
    # The balance figures are in the saved series too (pelvis height per tick).
    series = qpik.RunResult.load(tmp_path).timeseries.balance
    assert series is not None
    assert np.all((series.base_height >= lo) & (series.base_height <= hi))


def _stand(duration: float, *, com_target: str = "", release: str = "") -> qpik.Spec:
    """The STAND spec, kinematic, with a CoM target and contact release schedules."""
    text = STAND.replace("duration = 2.0", f"duration = {duration}").replace(
        'mode = "physics"', 'mode = "kinematic"'
    )
    text = text.replace("gain = 0.5\n", f"gain = 0.5\n{com_target}\n", 1)
    if release:
        text = text.replace("sole = [0.18, 0.07]\n", f"sole = [0.18, 0.07]\n{release}\n")
    return qpik.loads_spec(text, source="stand")


def test_com_target_outside_the_polygon_is_cut_and_reported(tmp_path: Path) -> None:
    """A CoM target 30 cm to the side, which no polygon of the two soles contains: the
    limit holds (the CoM stays 2 cm inside on every tick, no held tick), and the run's
    metrics and summary say the target was cut, and from when."""
    target = (
        '[tasks.target]\ntype = "waypoints"\npoints = [{ time = 0.3, position = [0.0, 0.3, 0.0] }]'
    )
    result = qpik.run(_stand(0.8, com_target=target), out=tmp_path, progress=False, plots=False)
    b = result.metrics["balance"]
    assert b["com_target_cut_ticks"] > 0
    assert 0.0 < b["first_com_target_cut_time"] < 0.3
    assert b["support_margin"]["min"] >= b["support_margin"]["required"] - 1e-4
    assert all(s.moves for s in result.timeseries.statuses())
    assert b["unsupported_ticks"] == 0
    rows = _summary_text(result)
    assert "CoM target cut by the support polygon" in rows


def test_releasing_the_last_contact_is_allowed_and_reported(tmp_path: Path) -> None:
    """Both contacts released (a standing robot with no support left): allowed, every
    tick still commands, the support limit has no rows (``supported`` False), and the
    run's metrics and summary count the unsupported ticks from the release."""
    spec = _stand(0.3, release="release = [[0.1, 0.2]]")
    exp = Experiment(spec)
    support = next(lim for lim in exp.controller.limits if isinstance(lim, SupportPolygonLimit))
    flags = []
    for _ in range(exp.n_ticks()):
        rec = exp.tick()
        assert rec.result.status.moves, rec.result.message
        flags.append(support.supported)
        # The tick says so (its status stays a moving one: allowed).
        assert ("unsupported" in rec.result.message) == (not support.supported)
    assert not all(flags)
    assert flags[-1]
    result = qpik.run(spec, out=tmp_path, progress=False, plots=False)
    b = result.metrics["balance"]
    assert b["unsupported_ticks"] == 25  # 0.1 s to 0.2 s at 250 Hz
    assert b["first_unsupported_time"] == pytest.approx(0.1)
    assert b["support_margin"]["min"] > 0.0  # over the supported ticks only
    assert "unsupported (no active contact polygon)" in _summary_text(result)


def _summary_text(result: qpik.RunResult) -> str:
    import io

    from rich.console import Console

    from qpik.experiment.report import summary_table

    console = Console(width=200, record=True, file=io.StringIO())
    console.print(summary_table(result))
    return console.export_text()


@pytest.mark.parametrize(
    ("acceptance", "match"),
    [
        ("pelvis_height = [0.8, 0.5]", r"acceptance\.pelvis_height: expected \[low, high\]"),
        ("pelvis_height = [0.5]", "array of 2 numbers"),
        ("max_foot_slp = 1e-3", "did you mean 'max_foot_slip'"),
        ("max_foot_slip = -1e-3", r"acceptance\.max_foot_slip"),
        ("min_support_margin = 20.0", r"acceptance\.min_support_margin"),
    ],
)
def test_balance_criteria_errors(acceptance: str, match: str) -> None:
    with pytest.raises(qpik.SpecError, match=match):
        qpik.loads_spec(STAND + f"\n[acceptance]\n{acceptance}\n")


def test_balance_criteria_without_contacts_fail_with_a_reason(tmp_path: Path) -> None:
    text = BASE.format(frame="left_foot", contact="", limits="").replace(
        'type = "contact"', 'type = "frame"'
    )
    spec = qpik.loads_spec(
        text + "\n[acceptance]\nmax_foot_slip = 1e-3\npelvis_height = [0.5, 1]\n"
    )
    result = qpik.run(spec, out=tmp_path, progress=False, plots=False)
    assert "balance" not in result.metrics
    reasons = {c.name: c.reason for c in result.failures}
    assert set(reasons) == {"max_foot_slip", "pelvis_height[min]", "pelvis_height[max]"}
    assert all("no contacts" in r for r in reasons.values())
