"""What a new user sees first (issue 30): ``qpik models [NAME]``, ``qpik ik``'s output and
its out-of-reach answer, ``qpik run --no-plots``, ``--video`` without imageio, and the
``qpik workspace`` wording."""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from paths import MODELS
from qpik import cli
from qpik.kinematics._reach import reach_bound
from qpik.model.robot import load_robot, shipped_models

WIDTH = 100


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# ----------------------------------------------------------------------------------------
# qpik models [NAME]


def test_models_fits_100_columns_and_points_to_the_detail(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, _ = _run(["models"], capsys)
    assert code == 0
    assert max(len(line) for line in out.splitlines()) <= WIDTH, out
    for name in shipped_models():
        robot = load_robot(name)
        assert f"{name}: {robot.metadata.description}" in out.replace("\n    ", " ")
    assert "qpik models NAME" in out


@pytest.mark.parametrize("name", shipped_models())
def test_models_name_lists_frames_joints_with_limits_and_keyframes(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = _run(["models", name], capsys)
    assert code == 0
    assert max(len(line) for line in out.splitlines()) <= WIDTH, out
    robot = load_robot(name)
    model = robot.model
    flat = re.sub(r"\n    ", " ", out)
    assert f"sites ({model.nsite}): " + ", ".join(robot.sites) in flat
    assert f"bodies ({model.nbody}): " + ", ".join(robot.bodies) in flat
    keys = [f"{k}*" if k == robot.default_keyframe else k for k in robot.keyframes]
    assert f"keyframes ({model.nkey}): " + ", ".join(keys) in flat
    rows = {line.split()[0]: line for line in out.splitlines() if line.strip()}
    for joint in robot.limited_joints:
        lo, hi = joint.range
        row = rows[joint.name]
        assert f"{lo:.4g} .. {hi:.4g}" in row, row
        if joint.name in robot.velocity_limits:
            assert f"{robot.velocity_limits[joint.name]:g} " in row, row
    for role, sites in robot.frame_roles.items():
        assert f"{role.replace('_', ' ')}: {', '.join(sites)}" in out


def test_models_name_takes_an_mjcf_path_and_names_unknown_models(
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = MODELS / "planar_2link" / "planar_2link.xml"
    code, out, _ = _run(["models", str(path)], capsys)
    assert code == 0
    assert "joint1" in out
    assert "ee" in out
    code, _, err = _run(["models", "pandaa"], capsys)
    assert code == 2
    assert "panda" in err


# ----------------------------------------------------------------------------------------
# qpik ik


def _joint_rows(out: str) -> dict[str, list[float]]:
    lines = out.split("q:\n", 1)[1].splitlines()
    rows = {}
    for line in lines:
        name, *rest = line.split()
        rows[name] = [float(x) for x in rest if re.fullmatch(r"-?\d+\.\d+", x)]
    return rows


def test_ik_prints_each_joint_by_name_and_its_q_reaches_the_pose(
    capsys: pytest.CaptureFixture[str],
) -> None:
    target = np.array([0.5, 0.1, 0.4])
    code, out, _ = _run(["ik", "panda", "--frame", "tcp", "--pose", "0.5,0.1,0.4"], capsys)
    assert code == 0, out
    robot = load_robot("panda")
    rows = _joint_rows(out)
    assert list(rows) == list(robot.joint_names)
    assert all(re.search(rf"^  {n}\s+-?\d+\.\d+ rad$", out, re.M) for n in rows), out
    # The printed q, put into MuJoCo, places the frame on the target.
    data = mujoco.MjData(robot.model)
    data.qpos[:] = [v for values in rows.values() for v in values]
    mujoco.mj_kinematics(robot.model, data)
    assert np.linalg.norm(data.site("tcp").xpos - target) < 1e-5


def test_ik_free_joint_prints_its_seven_entries(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["ik", "humanoid", "--frame", "left_hand", "--pose", "0.25,0.2,0.9"]
    code, out, _ = _run([*argv, "--time-limit", "0.5"], capsys)
    assert code in (0, 1)
    robot = load_robot("humanoid")
    rows = _joint_rows(out)
    assert list(rows) == list(robot.joint_names)
    assert len(rows[robot.free_joints[0].name]) == 7


@pytest.mark.parametrize(
    ("model", "frame", "links"),
    [("planar_2link", "ee", (0.5, 0.4)), ("planar_3link", "ee", (0.4, 0.35, 0.25))],
)
def test_reach_bound_of_a_planar_arm_is_the_sum_of_its_links(
    model: str, frame: str, links: tuple[float, ...]
) -> None:
    bound = reach_bound(load_robot(model).model, frame)
    assert bound is not None
    assert bound.radius == pytest.approx(sum(links), abs=1e-12)
    np.testing.assert_allclose(bound.base, 0.0, atol=1e-12)


@pytest.mark.parametrize(("model", "frame"), [("panda", "tcp"), ("ur5e", "tool")])
def test_reach_bound_holds_at_random_configurations(model: str, frame: str) -> None:
    """No configuration, within the limits or not, puts the frame beyond the bound."""
    m = load_robot(model).model
    bound = reach_bound(m, frame)
    assert bound is not None
    data = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    farthest = 0.0
    for _ in range(2000):
        data.qpos[:] = rng.uniform(-math.pi, math.pi, m.nq)
        mujoco.mj_kinematics(m, data)
        farthest = max(farthest, float(np.linalg.norm(data.site(frame).xpos - bound.base)))
    assert farthest <= bound.radius
    assert farthest > 0.6 * bound.radius  # an upper bound, not a vacuous one


def test_reach_bound_is_none_for_a_floating_base() -> None:
    assert reach_bound(load_robot("humanoid").model, "left_hand") is None


def test_ik_says_an_unreachable_target_is_out_of_reach(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, err = _run(["ik", "planar_2link", "--frame", "ee", "--pose", "0.95,0,0"], capsys)
    assert code == 1
    assert out == ""
    assert "out of reach" in err
    assert "0.95 m from the base" in err
    assert "at most 0.9 m" in err
    code, out, err = _run(["ik", "panda", "--frame", "tcp", "--pose", "2,0,0.5"], capsys)
    assert code == 1
    assert "out of reach" in err
    # On the rim: searched, and reached.
    code, out, err = _run(["ik", "planar_2link", "--frame", "ee", "--pose", "0,0.9,0"], capsys)
    assert code == 0, err
    assert "success: True" in out


# ----------------------------------------------------------------------------------------
# qpik run --no-plots, --video without imageio


def test_run_no_plots_writes_no_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    argv = ["run", "planar_2link_reach", "--duration", "1.5", "--no-plots", "--quiet"]
    code, _, err = _run([*argv, "--out", str(out)], capsys)
    assert code == 0, err
    assert (out / "metrics.json").is_file()
    assert (out / "timeseries.npz").is_file()
    assert list(out.glob("*.png")) == []


def test_video_without_imageio_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    for module in ("imageio", "imageio.v2", "imageio_ffmpeg"):
        monkeypatch.setitem(sys.modules, module, None)  # import raises ImportError
    out = tmp_path / "run"
    code, stdout, err = _run(
        ["run", "planar_2link_reach", "--video", "--out", str(out), "--quiet"], capsys
    )
    assert code == 2
    assert "pip install 'qpik[video]'" in err  # the hint literally, extra included
    assert "nothing was run" in err
    assert not out.exists()
    assert stdout == ""


# ----------------------------------------------------------------------------------------
# qpik workspace


def test_workspace_help_states_the_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["workspace", "--help"])
    out = re.sub(r"\s+", " ", capsys.readouterr().out)
    assert "joint samples (default 100000)" in out
    assert "random seed (default 0)" in out


def test_workspace_explains_raw_and_coverage(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["workspace", "planar_2link", "--samples", "2000", "--quiet", "--no-plots"]
    code, out, _ = _run([*argv, "--out", str(tmp_path)], capsys)
    assert code == 0
    assert max(len(line) for line in out.splitlines()[:-1]) <= WIDTH, out
    assert "occupied voxels counted whole" in out
    assert "2 M(h) - M(2h)" in out
    assert "orientation bins" in out
