"""The runner: one loop for both modes, closed-loop physics, and outputs that agree with
each other."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

import qpik
from paths import REPO as ROOT
from qpik.experiment.loop import run_loop
from qpik.experiment.report import PLOTS, STATUS_NAMES, TimeSeries
from qpik.experiment.sim.plant import KinematicPlant, PhysicsPlant
from qpik.experiment.specfile import Mode


def _png(path: Path) -> bool:
    return (
        path.is_file()
        and path.stat().st_size > 1000
        and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    )


def test_physics_controller_follows_the_measured_state() -> None:
    """Perturb the simulated arm between two ticks: the next tick starts from the
    perturbed configuration, and its command pushes back."""
    exp = qpik.Experiment("panda_circle", mode="physics")
    assert isinstance(exp.plant, PhysicsPlant)
    for _ in range(25):
        exp.tick()
    data = exp.plant.data
    kick = 0.05  # [rad] on joint4
    j4 = exp.model.joint("joint4").qposadr[0]
    data.qpos[j4] += kick
    mujoco.mj_forward(exp.plant.model, data)
    perturbed = exp.plant.measure()
    rec = exp.tick()
    np.testing.assert_array_equal(rec.q, perturbed)
    # The controller integrated its command from the measured (perturbed) state...
    q_expected = perturbed.copy()
    mujoco.mj_integratePos(exp.model, q_expected, rec.result.velocity, exp.dt)
    np.testing.assert_allclose(rec.result.q, q_expected, atol=1e-12)
    np.testing.assert_allclose(exp.controller.q, rec.result.q, atol=0)
    # ...sees the error the kick caused, and drives joint4 back.
    assert rec.errors[0] > 5e-3  # [m] tcp position error after the kick
    assert rec.result.velocity[exp.model.joint("joint4").dofadr[0]] < -0.5


def test_kinematic_plant_has_no_dynamics() -> None:
    exp = qpik.Experiment("panda_circle", mode="kinematic")
    assert isinstance(exp.plant, KinematicPlant)
    rec = exp.tick()
    np.testing.assert_array_equal(exp.controller.q, rec.result.q)
    rec2 = exp.tick()
    np.testing.assert_array_equal(rec2.q, rec.result.q)  # measurement = own integration
    assert rec2.qvel is None


def test_physics_closed_loop_tracks_the_circle(tmp_path: Path) -> None:
    spec = qpik.load_spec("panda_circle")
    result = qpik.run(spec, mode="physics", out=tmp_path, progress=False)
    tol = spec.criteria(Mode.PHYSICS).max_error
    errors = result.metrics["errors"]
    assert errors["tcp.position"]["max_after_settling"] <= tol["tcp.position"]
    assert errors["tcp.orientation"]["max_after_settling"] <= tol["tcp.orientation"]
    assert result.passed, result.failures
    # The robot really moved along the circle (10 cm radius): not a trivially held pose.
    ts = result.timeseries
    assert np.ptp(ts.q, axis=0).max() > 0.1
    # The simulation ran a whole number of physics steps per tick at the model's time step.
    phys = result.metrics["physics"]
    assert phys["decimation"] * phys["timestep"] == pytest.approx(result.metrics["dt"])


def test_decimation_follows_the_rates(tmp_path: Path) -> None:
    spec = qpik.load_spec("planar_2link_reach")  # 100 Hz control, 2 ms physics
    exp = qpik.Experiment(spec, mode="physics")
    assert isinstance(exp.plant, PhysicsPlant)
    assert exp.plant.decimation == 5
    run_loop(exp, 20)
    assert exp.plant.data.time == pytest.approx(20 * 5 * 0.002)


def test_mode_not_allowed_by_the_spec(tmp_path: Path) -> None:
    with pytest.raises(qpik.SpecError, match=r"run.modes: this spec does not support 'physics'"):
        qpik.run("humanoid_look", mode="physics", out=tmp_path, progress=False)


def test_unknown_solver_override(tmp_path: Path) -> None:
    with pytest.raises(qpik.SpecError, match="did you mean 'osqp'"):
        qpik.run("planar_2link_reach", solver="osqpp", out=tmp_path, progress=False)


@pytest.mark.parametrize("solver", ["osqp", "proxqp", "quadprog"])
def test_solver_override(tmp_path: Path, solver: str) -> None:
    result = qpik.run("planar_2link_reach", solver=solver, out=tmp_path, progress=False)
    assert result.metrics["solver"] == solver
    assert result.passed, result.failures


def test_outputs_agree_with_each_other(tmp_path: Path) -> None:
    result = qpik.run("panda_waypoints", out=tmp_path, progress=False, duration=2.0)
    _check_consistency(tmp_path, result)


def _check_consistency(out: Path, result: qpik.RunResult) -> None:
    """metrics.json, timeseries.npz and the plots describe the same run."""
    for name in ("metrics.json", "timeseries.npz", "spec.toml"):
        assert (out / name).is_file(), name
    for name in PLOTS:
        assert _png(out / f"{name}.png"), name
    metrics = json.loads((out / "metrics.json").read_text())
    ts = TimeSeries.load(out / "timeseries.npz")
    loaded = qpik.RunResult.load(out)
    assert loaded.metrics == metrics
    n = len(ts)
    assert metrics["ticks"] == n == round(metrics["duration"] / metrics["dt"])
    np.testing.assert_allclose(ts.t, np.arange(n) * metrics["dt"], atol=1e-9)
    assert ts.q.shape[0] == ts.velocity.shape[0] == ts.errors.shape[0] == n
    assert list(ts.error_names) == list(metrics["errors"])
    settle = ts.t >= metrics["settling_time"] - 1e-12
    for c, name in enumerate(ts.error_names):
        e = ts.errors[:, c]
        m = metrics["errors"][name]
        assert m["max"] == pytest.approx(e.max())
        assert m["final"] == pytest.approx(e[-1])
        assert m["rms"] == pytest.approx(np.sqrt(np.mean(e**2)))
        assert m["max_after_settling"] == pytest.approx(e[settle].max())
    assert metrics["tick_time"]["median"] == pytest.approx(np.median(ts.tick_time))
    assert metrics["tick_time"]["p99"] == pytest.approx(np.percentile(ts.tick_time, 99))
    assert metrics["tick_time"]["max"] == pytest.approx(ts.tick_time.max())
    assert sum(metrics["status_counts"].values()) == n
    codes, counts = np.unique(ts.status, return_counts=True)
    assert {STATUS_NAMES[c]: int(k) for c, k in zip(codes, counts, strict=True)} == metrics[
        "status_counts"
    ]
    # Joint-limit margin from the recorded configurations and the recorded joint ranges.
    j = ts.joints
    q = ts.q[:, j.qadr]
    margin = np.minimum(q - j.lower, j.upper - q)
    assert metrics["joint_limits"]["min_margin"] == pytest.approx(margin.min())
    assert metrics["joint_limits"]["violations"] == int((margin < -1e-8).sum())
    ratio = np.abs(ts.velocity[:, j.vadr]) / j.vmax
    assert metrics["velocity_limits"]["max_ratio"] == pytest.approx(ratio.max())
    assert metrics["sigma_min"]["min"] == pytest.approx(np.nanmin(ts.sigma_min))
    crit = {c["name"]: c for c in metrics["acceptance"]["criteria"]}
    for c in crit.values():
        # A "lower" criterion (min_support_margin, pelvis_height[min]) is value >= limit.
        v = c["value"]
        within = v is not None and (v >= c["limit"] if c.get("lower") else v <= c["limit"])
        assert c["passed"] == within
    assert metrics["acceptance"]["passed"] == all(c["passed"] for c in crit.values())
    assert result.passed == metrics["acceptance"]["passed"]


def test_failing_acceptance_is_reported(tmp_path: Path) -> None:
    spec_text = (ROOT / "tasks" / "planar_2link_reach.toml").read_text()
    strict = spec_text.replace("max_error = { ee = 1e-3 }", "max_error = { ee = 1e-9 }").replace(
        "settling_time = 1.2", "settling_time = 0.0"
    )
    path = tmp_path / "strict.toml"
    path.write_text(strict)
    result = qpik.run(path, out=tmp_path / "run", progress=False)
    assert not result.passed
    names = [c.name for c in result.failures]
    assert names == ["max_error[ee.position]"]


def test_progress_bar_and_summary_on_stderr(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    qpik.run("planar_2link_reach", out=tmp_path, progress=True, duration=1.5)
    _, err = capsys.readouterr()
    assert "150/150" in err
    assert "ticks" in err
    assert "acceptance" in err
    assert "PASS" in err


@pytest.mark.slow
def test_long_humanoid_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """60 s of simulated time on the humanoid: progress bar, and consistent outputs."""
    n = round(60.0 * qpik.load_spec("humanoid_reach").rate)
    result = qpik.run("humanoid_reach", out=tmp_path, duration=60.0, progress=True)
    _, err = capsys.readouterr()
    assert f"{n}/{n} ticks" in err
    assert result.metrics["ticks"] == n
    # Its wall time is reported (how fast it runs is for benchmarks/bench_closed_loop.py).
    assert result.metrics["wall_time"] > 0
    _check_consistency(tmp_path, result)
    assert result.passed, result.failures


def test_video(tmp_path: Path) -> None:
    """An MP4 is rendered offscreen (in a fresh process, so MUJOCO_GL is chosen before
    mujoco is imported)."""
    pytest.importorskip("imageio")
    pytest.importorskip("imageio_ffmpeg")
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from qpik.cli import main; sys.exit(main())",
            "run",
            "planar_2link_reach",
            "--duration",
            "1.5",
            "--out",
            str(out),
            "--video",
            "--quiet",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    if "offscreen rendering is unavailable" in proc.stderr:
        pytest.skip(f"no offscreen OpenGL here: {proc.stderr.strip()}")
    assert proc.returncode == 0, proc.stderr
    video = out / "video.mp4"
    assert video.is_file()
    assert video.stat().st_size > 1000
    assert b"ftyp" in video.read_bytes()[:64]
    assert json.loads((out / "metrics.json").read_text())["video"] == "video.mp4"


ALL_TASK_TYPES = """\
model = "panda"
keyframe = "home"
[run]
rate = 100.0
duration = 1.0
[[tasks]]
name = "rel"
type = "relative_frame"
frame = "tcp"
root = "link0"
position_cost = 1.0
orientation_cost = 0.1
[tasks.target]
type = "offset"
position = [0.0, 0.05, 0.0]
duration = 0.5
[[tasks]]
name = "look"
type = "look_at"
frame = "tcp"
axis = [0.0, 0.0, 1.0]
cost = 0.1
target = { type = "static", position = [0.5, 0.0, 0.0] }
[[tasks]]
name = "align"
type = "axis_align"
frame = "link7"
axis = [0.0, 0.0, 1.0]
cost = 0.01
[[tasks]]
type = "damping"
cost = 1e-3
[[tasks]]
type = "kinetic_energy"
cost = 1e-4
[[tasks]]
name = "freeze"
type = "dof_freezing"
joints = ["joint7"]
[[tasks]]
type = "posture"
cost = 1e-3
target = { type = "keyframe", keyframe = "home", duration = 0.5 }
[acceptance]
max_error = { rel = { position = 0.01, orientation = 0.5 }, look = 1.0, align = 1.0 }
"""


def test_every_task_type_builds_and_runs(tmp_path: Path) -> None:
    path = tmp_path / "all.toml"
    path.write_text(ALL_TASK_TYPES)
    result = qpik.run(path, out=tmp_path / "run", progress=False)
    ts = result.timeseries
    assert all(s.moves for s in ts.statuses())
    assert np.ptp(ts.q[:, 6]) == 0.0  # joint7 frozen by the dof_freezing constraint
    look = ts.error("look.angle")
    assert look[-1] < 0.7 * look[0]  # the tool turns toward the look-at point
    assert set(ts.error_names) == {
        "rel.position",
        "rel.orientation",
        "look.angle",
        "align.angle",
        "posture.joints",
    }


def test_com_shift_on_the_humanoid(tmp_path: Path) -> None:
    text = """\
model = "humanoid"
keyframe = "stand"
[run]
rate = 100.0
duration = 1.5
[[tasks]]
name = "left_foot"
type = "frame"
frame = "left_foot"
position_cost = 10.0
orientation_cost = 10.0
[[tasks]]
name = "right_foot"
type = "frame"
frame = "right_foot"
position_cost = 10.0
orientation_cost = 10.0
[[tasks]]
name = "com"
type = "com"
cost = 10.0
gain = 0.5
target = { type = "com_shift", offset = [0.0, 0.04, -0.03], duration = 1.0 }
[[tasks]]
type = "posture"
cost = 1e-2
[acceptance]
final_error = { com = 1e-3, left_foot = { position = 1e-3, orientation = 1e-2 } }
"""
    path = tmp_path / "shift.toml"
    path.write_text(text)
    result = qpik.run(path, out=tmp_path / "run", progress=False)
    assert result.passed, result.failures
    robot = qpik.load_robot("humanoid")

    def com(q: np.ndarray) -> np.ndarray:
        data = mujoco.MjData(robot.model)
        data.qpos[:] = q
        mujoco.mj_kinematics(robot.model, data)
        mujoco.mj_comPos(robot.model, data)
        return np.array(data.subtree_com[1])

    com0, com1 = com(result.timeseries.q[0]), com(result.timeseries.q[-1])
    np.testing.assert_allclose(com1 - com0, [0.0, 0.04, -0.03], atol=2e-3)
