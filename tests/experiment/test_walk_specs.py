"""Walking specs (``[walk]``): the shipped walks meet issue 28's kinematic bar, and
impossible walks are one-line spec errors before any tick."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qpik
from qpik.experiment.loop import validate
from qpik.experiment.specfile import shipped_specs

WALKS = ("humanoid_walk", "humanoid_turn", "humanoid_side_step")


@pytest.fixture(scope="module", params=WALKS)
def walk_run(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Any:
    out = tmp_path_factory.mktemp(request.param)
    return request.param, qpik.run(request.param, out=out, progress=False)


def test_shipped_walk_meets_the_issue_s_bar(walk_run: Any) -> None:
    name, result = walk_run
    assert result.passed, [c.describe() for c in result.failures]
    walk = result.metrics["walk"]
    steps = walk["steps"]
    assert len(steps) == 11  # 10 steps and the closing one, all landed within the run
    assert [s["side"] for s in steps] == (["left", "right"] * 6)[:11]
    for s in steps:
        assert s["placement_error"] <= 1e-3, s  # every foot within 1 mm of its plan
        assert s["touch_down"] > s["lift_off"]
    assert walk["stance_drift_max"] <= 1e-4  # held feet drift at most 0.1 mm
    assert walk["planned_zmp_margin_min"] >= 0.01  # planned ZMP 1 cm inside, every tick
    assert result.metrics["smoothness"]["command"]["max_sign_changes_per_s"] <= 5.0
    assert result.metrics["non_ok_ticks"] == 0
    # The same per-tick check from the time series: contact drift channels while held.
    ts = result.timeseries
    for foot in ("left_foot", "right_foot"):
        assert ts.errors[:, ts.error_names.index(f"{foot}.position")].max() <= 1e-4
    # metrics.json on disk holds the table, and the top view was drawn.
    on_disk = json.loads((result.out / "metrics.json").read_text())
    assert on_disk["walk"]["steps"] == json.loads(json.dumps(steps))
    assert (result.out / "walk_top_view.png").stat().st_size > 10_000
    if name == "humanoid_walk":
        assert walk["progress"] >= 1.4  # the pelvis at least 1.4 m forward
    if name == "humanoid_turn":
        assert walk["heading"]["planned_deg"] == pytest.approx(90.0)
        assert walk["heading"]["error_deg"] <= 2.0
    if name == "humanoid_side_step":
        final = steps[-1]["achieved"]
        assert final[1] == pytest.approx(0.1185 + 0.5, abs=2e-3)  # 10 x 5 cm to the left


def test_the_walk_s_swing_tasks_are_added_and_bounded_by_the_plan() -> None:
    spec = qpik.load_spec("humanoid_walk")
    names = [t.name for t in spec.tasks]
    assert names[-2:] == ["left_foot_swing", "right_foot_swing"]
    assert spec.walk is not None
    assert spec.walk.swing == ("left_foot_swing", "right_foot_swing")
    assert spec.walk.pelvis == ("pelvis", "torso")
    assert spec.walk.com == "com"


def _walk_spec(tmp_path: Path, **changes: Any) -> Path:
    text = shipped_specs()["humanoid_walk"].read_text()
    for key, value in changes.items():
        if key == "duration":
            text = re.sub(r"^duration = .*$", f"duration = {value}", text, flags=re.M)
        elif key == "mode":
            text = text.replace('modes = ["kinematic"]', 'modes = ["kinematic", "physics"]')
        else:
            line = f"{key} = {value}"
            pattern = rf"^{key} = .*$"
            text, n = re.subn(pattern, line, text, count=1, flags=re.M)
            if n == 0:
                text = text.replace("[walk]\n", f"[walk]\n{line}\n")
    path = tmp_path / "walk.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("changes", "key", "message"),
    [
        ({"feet": '["left_foot", "com"]'}, "walk.feet[1]", "'com' is a 'com' task, not a contact"),
        ({"feet": '["left_foot", "nope"]'}, "walk.feet[1]", "'nope' is no task, not a contact"),
        ({"step_length": 0.45}, "walk.step_length", "beyond the reach of"),
        ({"lateral": -0.2}, "walk.lateral", "step 1 (right foot) lands 0.4620 m"),
        ({"single_support": 0.603}, "walk.single_support", "not a whole number of ticks"),
        ({"double_support": 0.0}, "walk.double_support", "must be > 0 s"),
        ({"duration": 12.0}, "run.duration", "shorter than the walk (13 s"),
        ({"steps": 0}, "walk.steps", "must be >= 1"),
        ({"com_height": 0.9}, "walk.com_height", "is not between"),
        ({"stride": 1}, "walk.stride", "unknown key"),
    ],
)
def test_impossible_walks_are_spec_errors(
    tmp_path: Path, changes: dict[str, Any], key: str, message: str
) -> None:
    path = _walk_spec(tmp_path, **changes)
    with pytest.raises(qpik.SpecError) as info:
        validate(path)
    text = str(info.value)
    assert f": {key}: " in text, text
    assert message in text, text
    assert "\n" not in text


def test_a_walk_spec_builds_in_physics_mode(tmp_path: Path) -> None:
    # Physics walking: tests/experiment/test_walk_physics.py.
    path = _walk_spec(tmp_path, mode="physics")
    exp = qpik.Experiment(path, mode="physics")
    assert exp.walk is not None
    assert exp.walk.stabilizer is not None


def test_the_walk_driver_switches_contacts_on_the_schedule() -> None:
    exp = qpik.Experiment("humanoid_walk")
    walk = exp.walk
    assert walk is not None
    contacts = {b.spec.name: b.task for b in exp.bindings if b.spec.name in walk.walk.feet}
    first = next(p for p in walk.schedule.phases if p.kind == "single")
    for _ in range(first.start + 1):
        exp.tick()
    # Tick first.start released the left foot (the first to move), the right one holds.
    assert not contacts["left_foot"].active
    assert contacts["right_foot"].active
    for _ in range(first.end - first.start):
        exp.tick()
    assert contacts["left_foot"].active  # landed: held again, anchored where it landed
    anchor = contacts["left_foot"].anchor
    assert anchor is not None
    planned = np.array([*walk.plan.steps[0].position, walk.ground])
    assert np.linalg.norm(anchor.translation() - planned) <= 1e-3
    assert math.isclose(walk.com_height, 0.64)
