"""Spec validation: every malformed spec is reported before any tick, on one line, with the
file, the key path and (when a close name exists) a "did you mean" hint; the CLI exits 2
without a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

import qpik
from qpik import cli
from qpik.experiment.specfile import Mode, TaskType
from qpik.experiment.targets import Circle, Waypoints

BASE = """\
description = "test spec"
model = "panda"
keyframe = "home"

[run]
rate = 250.0
duration = 0.2
mode = "kinematic"
modes = ["kinematic", "physics"]

[solver]
name = "daqp"

[[tasks]]
name = "tcp"
type = "frame"
frame = "tcp"
position_cost = 1.0
orientation_cost = 0.5

[tasks.target]
type = "circle"
radius = 0.05
period = 2.0
normal = [0.0, 0.0, 1.0]

[[tasks]]
name = "posture"
type = "posture"
cost = 1e-2

[acceptance]
settling_time = 0.0
max_error = { tcp = { position = 0.01, orientation = 0.05 } }
max_non_ok_ticks = 0
"""

# (case id, text replaced in BASE, replacement, key path in the message, message fragment)
MALFORMED = [
    (
        "typo-task-key",
        "position_cost = 1.0",
        "postion_cost = 1.0",
        "tasks[0].postion_cost",
        "unknown key; did you mean 'position_cost'?",
    ),
    ("typo-top-key", 'model = "panda"', 'modle = "panda"', "modle", "did you mean 'model'?"),
    ("missing-model", 'model = "panda"\n', "", "model", "missing required key"),
    ("rate-wrong-type", "rate = 250.0", 'rate = "fast"', "run.rate", "expected a number"),
    ("rate-zero", "rate = 250.0", "rate = 0", "run.rate", "must be >= 1 Hz"),
    ("rate-bool", "rate = 250.0", "rate = true", "run.rate", "expected a number, got a boolean"),
    ("duration-negative", "duration = 0.2", "duration = -1.0", "run.duration", "must be > 0"),
    ("duration-zero", "duration = 0.2", "duration = 0", "run.duration", "must be > 0"),
    ("duration-inf", "duration = 0.2", "duration = inf", "run.duration", "must be finite"),
    ("unknown-mode", 'mode = "kinematic"', 'mode = "kinematik"', "run.mode", "'kinematic'"),
    (
        "mode-not-allowed",
        'modes = ["kinematic", "physics"]',
        'modes = ["physics"]',
        "run.mode",
        "not one of run.modes",
    ),
    ("unknown-model", 'model = "panda"', 'model = "pandaa"', "model", "did you mean 'panda'?"),
    (
        "missing-model-file",
        'model = "panda"',
        'model = "no/such/robot.xml"',
        "model",
        "does not exist",
    ),
    ("unknown-keyframe", 'keyframe = "home"', 'keyframe = "hom"', "keyframe", "'home'"),
    ("unknown-frame", 'frame = "tcp"', 'frame = "tpc"', "tasks[0].frame", "did you mean 'tcp'?"),
    (
        "frame-wrong-kind",
        'frame = "tcp"',
        'frame = "tcp"\nframe_type = "body"',
        "tasks[0].frame",
        "it is a site",
    ),
    ("unknown-backend", 'name = "daqp"', 'name = "daqpp"', "solver.name", "did you mean 'daqp'?"),
    ("unknown-task-type", 'type = "frame"', 'type = "fram"', "tasks[0].type", "'frame'?"),
    (
        "gain-out-of-range",
        "orientation_cost = 0.5",
        "orientation_cost = 0.5\ngain = 2.0",
        "tasks[0].gain",
        "must be <= 1",
    ),
    ("negative-cost", "cost = 1e-2", "cost = -1.0", "tasks[1].cost", "must be >= 0"),
    (
        "target-wrong-shape",
        "normal = [0.0, 0.0, 1.0]",
        "normal = [0.0, 1.0]",
        "tasks[0].target.normal",
        "expected an array of 3 numbers, got 2",
    ),
    (
        "target-wrong-type",
        "normal = [0.0, 0.0, 1.0]",
        'normal = "up"',
        "tasks[0].target.normal",
        "expected an array of 3 numbers",
    ),
    ("nan-radius", "radius = 0.05", "radius = nan", "tasks[0].target.radius", "must be finite"),
    (
        "nan-in-vector",
        "normal = [0.0, 0.0, 1.0]",
        "normal = [0.0, nan, 1.0]",
        "tasks[0].target.normal[1]",
        "must be finite",
    ),
    (
        "unknown-target-type",
        'type = "circle"',
        'type = "cirlce"',
        "tasks[0].target.type",
        "did you mean 'circle'?",
    ),
    (
        "target-key-typo",
        "period = 2.0",
        "perod = 2.0",
        "tasks[0].target.perod",
        "did you mean 'period'?",
    ),
    (
        "target-not-for-task",
        "cost = 1e-2\n",
        'cost = 1e-2\ntarget = { type = "circle" }\n',
        "tasks[1].target.type",
        "does not apply to a 'posture' task",
    ),
    (
        "posture-unknown-joint",
        "cost = 1e-2\n",
        'cost = 1e-2\ntarget = { type = "offset", joints = { jiont1 = 0.5 } }\n',
        "tasks[1].target.joints.jiont1",
        "did you mean 'joint1'?",
    ),
    (
        "posture-cost-wrong-length",
        "cost = 1e-2",
        "cost = [1.0, 2.0]",
        "tasks[1].cost",
        "nv = 7",
    ),
    (
        "acceptance-unknown-task",
        "max_error = { tcp = {",
        "max_error = { tpc = {",
        "acceptance.max_error.tpc",
        "did you mean 'tcp'?",
    ),
    (
        "acceptance-needs-channels",
        "max_error = { tcp = { position = 0.01, orientation = 0.05 } }",
        "max_error = { tcp = 0.01 }",
        "acceptance.max_error.tcp",
        "2 error channels",
    ),
    (
        "acceptance-negative-count",
        "max_non_ok_ticks = 0",
        "max_non_ok_ticks = -1",
        "acceptance.max_non_ok_ticks",
        "must be >= 0",
    ),
    (
        "duplicate-task-name",
        'name = "posture"',
        'name = "tcp"',
        "tasks[1].name",
        "duplicate task name 'tcp'",
    ),
]


def _write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _assert_one_line_error(
    capsys: pytest.CaptureFixture[str], path: Path, key: str, frag: str
) -> str:
    _out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    line = lines[0]
    assert "Traceback" not in err
    assert f"{path}: {key}: " in line, line
    assert frag in line, line
    return line


def test_the_base_spec_is_valid(tmp_path: Path) -> None:
    spec = qpik.load_spec(_write(tmp_path, BASE))
    assert [t.type for t in spec.tasks] == [TaskType.FRAME, TaskType.POSTURE]
    assert spec.tasks[0].frame_type == "site"  # resolved against the model
    assert isinstance(spec.tasks[0].target, Circle)
    assert spec.modes == (Mode.KINEMATIC, Mode.PHYSICS)
    assert spec.criteria(Mode.PHYSICS).max_error == {"tcp.position": 0.01, "tcp.orientation": 0.05}


@pytest.mark.parametrize(
    ("case", "old", "new", "key", "frag"), MALFORMED, ids=[m[0] for m in MALFORMED]
)
def test_malformed_spec_is_one_line_with_key_path_and_exit_2(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    case: str,
    old: str,
    new: str,
    key: str,
    frag: str,
) -> None:
    assert old in BASE, f"case {case} does not apply to the base spec"
    path = _write(tmp_path, BASE.replace(old, new, 1))
    assert cli.main(["validate", str(path)]) == 2
    _assert_one_line_error(capsys, path, key, frag)
    # The library raises the same message as a SpecError.
    with pytest.raises(qpik.SpecError, match=key.replace("[", r"\[").replace("]", r"\]")):
        qpik.validate_spec(path)


def test_the_issue_example_message(tmp_path: Path) -> None:
    tasks = tmp_path / "tasks"
    tasks.mkdir()
    path = _write(tasks, BASE.replace("position_cost", "postion_cost"), "panda_circle.toml")
    with pytest.raises(qpik.SpecError) as err:
        qpik.load_spec(path)
    assert str(err.value) == (
        f"{path}: tasks[0].postion_cost: unknown key; did you mean 'position_cost'?"
    )


def test_not_toml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path, "this is [not toml\n = 3")
    assert cli.main(["validate", str(path)]) == 2
    _, err = capsys.readouterr()
    assert err.count("\n") == 1
    assert "Traceback" not in err
    assert f"{path}: not valid TOML" in err


def test_empty_task_list(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    head = BASE.split("[[tasks]]")[0]
    path = _write(tmp_path, "tasks = []\n" + head)  # top-level key: before any table
    assert cli.main(["validate", str(path)]) == 2
    _assert_one_line_error(capsys, path, "tasks", "at least one task is required")


def test_tasks_not_an_array(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    head = BASE.split("[[tasks]]")[0]
    path = _write(tmp_path, head + '[tasks]\ntype = "frame"\n')  # a table, not [[tasks]]
    assert cli.main(["validate", str(path)]) == 2
    _assert_one_line_error(capsys, path, "tasks", "expected an array of tables")


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "nope.toml"
    assert cli.main(["validate", str(missing)]) == 2
    _, err = capsys.readouterr()
    assert f"{missing}: no such spec file" in err
    assert err.count("\n") == 1


def test_unknown_shipped_spec_name_suggests(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["validate", "panda_circl"]) == 2
    _, err = capsys.readouterr()
    assert "did you mean 'panda_circle'?" in err


def test_solver_setting_rejected_by_the_backend(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(
        tmp_path, BASE.replace('name = "daqp"', 'name = "daqp"\nsettings = { bogus_option = 3 }')
    )
    assert cli.main(["validate", str(path)]) == 2
    _, err = capsys.readouterr()
    assert f"{path}: solver.settings: " in err
    assert "bogus_option" in err
    assert err.count("\n") == 1


def test_validate_reports_every_bad_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = _write(tmp_path, BASE, "good.toml")
    bad = _write(tmp_path, BASE.replace("rate = 250.0", "rate = -5.0"), "bad.toml")
    assert cli.main(["validate", str(good), str(bad)]) == 2
    out, err = capsys.readouterr()
    assert f"ok  {good}" in out
    assert f"{bad}: run.rate: must be >= 1 Hz" in err


def test_waypoints_and_limits_parse(tmp_path: Path) -> None:
    text = BASE.replace(
        'type = "circle"\nradius = 0.05\nperiod = 2.0\nnormal = [0.0, 0.0, 1.0]',
        'type = "waypoints"\npoints = [{ time = 0.5, position = [0.0, 0.1, 0.0] },'
        " { time = 1.0, rpy_deg = [0.0, 0.0, 30.0] }]",
    )
    text += (
        "\n[limits]\nvelocity = { scale = 0.5, joints = { joint1 = 1.0 } }\nconfiguration = false\n"
    )
    spec = qpik.load_spec(_write(tmp_path, text))
    target = spec.tasks[0].target
    assert isinstance(target, Waypoints)
    assert [w.time for w in target.points] == [0.5, 1.0]
    assert spec.limits.configuration is None
    assert spec.limits.velocity is not None
    assert spec.limits.velocity.scale == 0.5
    assert not spec.limits.default


@pytest.mark.parametrize(
    ("old", "new", "key", "frag"),
    [
        (
            "0.5, position = [0.0, 0.1, 0.0]",
            "1.5, position = [0.0, 0.1, 0.0]",
            "tasks[0].target.points[1].time",
            "must increase strictly",
        ),
        (
            "joints = { joint1 = 1.0 }",
            "joints = { joint1 = -1.0 }",
            "limits.velocity.joints.joint1",
            "must be > 0",
        ),
        (
            "configuration = false",
            "configuration = 3",
            "limits.configuration",
            "expected true, false or a table",
        ),
    ],
)
def test_waypoint_and_limit_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], old: str, new: str, key: str, frag: str
) -> None:
    text = BASE.replace(
        'type = "circle"\nradius = 0.05\nperiod = 2.0\nnormal = [0.0, 0.0, 1.0]',
        'type = "waypoints"\npoints = [{ time = 0.5, position = [0.0, 0.1, 0.0] },'
        " { time = 1.0, rpy_deg = [0.0, 0.0, 30.0] }]",
    )
    text += (
        "\n[limits]\nvelocity = { scale = 0.5, joints = { joint1 = 1.0 } }\nconfiguration = false\n"
    )
    assert old in text
    path = _write(tmp_path, text.replace(old, new))
    assert cli.main(["validate", str(path)]) == 2
    _assert_one_line_error(capsys, path, key, frag)


def test_every_shipped_spec_validates(capsys: pytest.CaptureFixture[str]) -> None:
    from qpik.experiment.specfile import shipped_specs

    names = list(shipped_specs())
    assert len(names) >= 6
    assert cli.main(["validate", *names]) == 0
    out, _ = capsys.readouterr()
    # Lines, not substrings: "humanoid_look  (" contains "ok  " too.
    assert sum(line.startswith("ok  ") for line in out.splitlines()) == len(names)
