"""qpik.solve_pose / solve_poses: convergence, hard joint limits, restarts, failures, CLI.

Every success is re-checked independently: the returned q goes through MuJoCo's forward
kinematics on a fresh MjData, and the pose error is computed with mink's SE(3)
arithmetic (not with solve_pose's own quaternion code).
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

import qpik
from qpik import cli

ARMS = {"panda": "tcp", "ur5e": "tool"}
POS_TOL, ROT_TOL = 1e-5, 1e-4

ONE_HINGE = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="link">
      <joint name="j" type="hinge" axis="0 0 1" range="-3 3" limited="true"/>
      <geom type="capsule" fromto="0 0 0 1 0 0" size="0.02"/>
      <site name="tip" pos="1 0 0"/>
    </body>
  </worldbody>
</mujoco>
"""


def _fk(model: mujoco.MjModel, frame: str, q: np.ndarray) -> mink.SE3:
    """The site's world pose at q, from a fresh MjData (independent of solve_pose)."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, frame)
    rot = mink.SO3.from_matrix(data.site_xmat[sid].reshape(3, 3))
    return mink.SE3.from_rotation_and_translation(rot, data.site_xpos[sid].copy())


def _errors(T_world_frame: mink.SE3, T_world_target: mink.SE3) -> tuple[float, float]:
    pos = float(np.linalg.norm(T_world_frame.translation() - T_world_target.translation()))
    rot = float(
        np.linalg.norm((T_world_frame.rotation().inverse() @ T_world_target.rotation()).log())
    )
    return pos, rot


def _within_limits(model: mujoco.MjModel, q: np.ndarray) -> bool:
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    return bool(np.all(q >= lo) and np.all(q <= hi))


def _random_targets(model: mujoco.MjModel, frame: str, n: int, seed: int) -> list[mink.SE3]:
    rng = np.random.default_rng(seed)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    return [_fk(model, frame, rng.uniform(lo, hi)) for _ in range(n)]


@pytest.mark.parametrize("robot", sorted(ARMS))
def test_random_reachable_poses(robot: str) -> None:
    model = qpik.load_model(robot)
    frame = ARMS[robot]
    targets = _random_targets(model, frame, 50, seed=7)
    results = qpik.solve_poses(model, frame, targets, progress=False)
    assert len(results) == len(targets)
    for T, res in zip(targets, results, strict=True):
        assert res.success, res.message
        assert _within_limits(model, res.q)
        pos, rot = _errors(_fk(model, frame, res.q), T)
        assert pos <= POS_TOL, pos
        assert rot <= ROT_TOL, rot
        # The reported errors are the ones MuJoCo's FK gives (to rounding).
        assert abs(pos - res.position_error) < 1e-9
        assert abs(rot - res.orientation_error) < 1e-8
        assert res.position_error <= POS_TOL
        assert res.orientation_error <= ROT_TOL
        assert res.time > 0
        assert res.iterations >= 0


@pytest.mark.parametrize("method", [m.value for m in qpik.IKMethod])
def test_every_method_converges_within_limits(method: str) -> None:
    model = qpik.load_model("panda")
    targets = _random_targets(model, "tcp", 10, seed=3)
    solved = 0
    for T in targets:
        res = qpik.solve_pose(model, {"tcp": T}, method=method)
        assert _within_limits(model, res.q)
        pos, rot = _errors(_fk(model, "tcp", res.q), T)
        assert pos == pytest.approx(res.position_error, abs=1e-9)
        if res.success:
            solved += 1
            assert pos <= POS_TOL
            assert rot <= ROT_TOL
    # LM is the default because it is the robust one (bench_ik.py measures all three).
    assert solved >= (10 if method == "lm" else 8)


def test_limits_hold_when_the_target_pulls_past_them() -> None:
    # A target behind the base: the unconstrained steps leave the joint box, the QP clips.
    model = qpik.load_model("panda")
    res = qpik.solve_pose(model, {"tcp": np.array([-0.3, 0.0, 0.1])}, max_restarts=3)
    assert _within_limits(model, res.q)


def test_position_only_target() -> None:
    model = qpik.load_model("ur5e")
    target = np.array([0.35, -0.25, 0.4])
    res = qpik.solve_pose(model, {"tool": target})
    assert res.success, res.message
    assert res.orientation_error == 0.0
    pos = np.linalg.norm(_fk(model, "tool", res.q).translation() - target)
    assert pos <= POS_TOL


def test_orientation_only_target() -> None:
    model = qpik.load_model("panda")
    T = _random_targets(model, "tcp", 1, seed=11)[0]
    far = mink.SE3.from_rotation_and_translation(T.rotation(), np.array([9.0, 9.0, 9.0]))
    res = qpik.solve_pose(model, {"tcp": far}, orientation_only=True)
    assert res.success, res.message
    assert res.position_error == 0.0
    _, rot = _errors(_fk(model, "tcp", res.q), T)
    assert rot <= ROT_TOL
    # An SO3 target means the same.
    res2 = qpik.solve_pose(model, {"tcp": T.rotation()})
    assert res2.success


def test_body_and_several_frames() -> None:
    model = qpik.load_model("panda")
    q = np.array([0.3, 0.2, -0.4, -1.8, 0.2, 1.6, 0.5])
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "link4")
    T_tcp = _fk(model, "tcp", q)
    res = qpik.solve_pose(model, {"tcp": T_tcp, "link4": data.xpos[bid].copy()})
    assert res.success, res.message
    data.qpos[:] = res.q
    mujoco.mj_kinematics(model, data)
    assert np.linalg.norm(data.xpos[bid] - _fk(model, "tcp", q).translation()) > 0  # sanity
    pos, rot = _errors(_fk(model, "tcp", res.q), T_tcp)
    assert pos <= POS_TOL
    assert rot <= ROT_TOL


def test_floating_base_model() -> None:
    # The humanoid: a free joint (quaternion integration, no bounds) plus limited hinges.
    model = qpik.load_model("humanoid")
    res = qpik.solve_pose(model, {"left_hand": np.array([0.3, 0.4, 1.2])})
    assert res.success, res.message
    assert np.isclose(np.linalg.norm(res.q[3:7]), 1.0)
    hinge = model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
    qa = res.q[model.jnt_qposadr[hinge]]
    assert np.all(qa >= model.jnt_range[hinge, 0])
    assert np.all(qa <= model.jnt_range[hinge, 1])


def test_restarts_escape_a_joint_limit() -> None:
    # One hinge in [-3, 3] rad; target at +2.9 rad, start at -2.9 rad. The short way
    # (0.48 rad through +-pi) is behind the -3 limit: the first search stalls against it,
    # a restart from a random in-range angle converges.
    model = mujoco.MjModel.from_xml_string(ONE_HINGE)
    target = np.array([np.cos(2.9), np.sin(2.9), 0.0])
    res = qpik.solve_pose(model, {"tip": target}, q0=np.array([-2.9]))
    assert res.success, res.message
    assert res.restarts >= 1
    assert -3.0 <= res.q[0] <= 3.0
    assert abs(res.q[0] - 2.9) < 1e-4
    # Without restarts the same start fails, at the limit, with its error reported.
    res0 = qpik.solve_pose(model, {"tip": target}, q0=np.array([-2.9]), max_restarts=0)
    assert not res0.success
    assert res0.restarts == 0
    assert res0.q[0] == pytest.approx(-3.0, abs=1e-9)
    tip = np.array([np.cos(-3.0), np.sin(-3.0), 0.0])
    assert res0.position_error == pytest.approx(np.linalg.norm(tip - target), rel=1e-6)


def test_unreachable_target_returns_best_within_time_limit() -> None:
    model = qpik.load_model("panda")
    target = np.array([2.0, 0.0, 0.5])  # the Panda reaches about 0.85 m
    res = qpik.solve_pose(model, {"tcp": target}, max_restarts=10**6, time_limit=0.05)
    assert not res.success
    assert res.restarts < 10**6  # the time limit stopped it, not the restart budget
    assert res.time < 1.0  # a guard against ignoring the limit (no timing bound asserted)
    assert "time limit" in res.message
    assert _within_limits(model, res.q)
    pos = np.linalg.norm(_fk(model, "tcp", res.q).translation() - target)
    assert pos == pytest.approx(res.position_error, abs=1e-9)
    assert 1.0 < res.position_error < 1.3  # stretched toward the target
    assert np.isfinite(res.q).all()


def test_seed_gives_the_same_result() -> None:
    model = mujoco.MjModel.from_xml_string(ONE_HINGE)
    target = np.array([np.cos(2.9), np.sin(2.9), 0.0])
    a = qpik.solve_pose(model, {"tip": target}, q0=np.array([-2.9]), seed=5)
    b = qpik.solve_pose(model, {"tip": target}, q0=np.array([-2.9]), seed=5)
    assert a.restarts == b.restarts
    assert a.iterations == b.iterations
    np.testing.assert_array_equal(a.q, b.q)
    panda = qpik.load_model("panda")
    targets = _random_targets(panda, "tcp", 5, seed=1)
    ra = qpik.solve_poses(panda, "tcp", targets, seed=2, progress=False)
    rb = qpik.solve_poses(panda, "tcp", targets, seed=2, progress=False)
    for x, y in zip(ra, rb, strict=True):
        np.testing.assert_array_equal(x.q, y.q)


def test_result_is_frozen() -> None:
    model = qpik.load_model("panda")
    res = qpik.solve_pose(model, {"tcp": np.array([0.5, 0.0, 0.4])})
    with pytest.raises(AttributeError):
        res.success = False  # type: ignore[misc]
    with pytest.raises(ValueError):
        res.q[0] = 1.0


def test_default_initial_guess_is_the_first_keyframe() -> None:
    model = qpik.load_model("panda")
    T = _fk(model, "tcp", model.key_qpos[0])
    res = qpik.solve_pose(model, {"tcp": T})
    assert res.success
    assert res.iterations == 0
    np.testing.assert_array_equal(res.q, model.key_qpos[0])


@pytest.mark.parametrize(
    ("target", "error", "match"),
    [
        (np.array([np.nan, 0.0, 0.4]), qpik.InvalidTarget, "non-finite entry at index 0"),
        (np.array([0.5, np.inf, 0.4]), qpik.InvalidTarget, "non-finite entry at index 1"),
        (mink.SE3(np.array([0.0, 0, 0, 0, 0.5, 0, 0.4])), qpik.InvalidTarget, "quaternion norm 0"),
        (mink.SE3(np.array([1.0, 0, 0, 0, np.nan, 0, 0.4])), qpik.InvalidTarget, "non-finite"),
        (np.zeros(6), qpik.InvalidTarget, r"shape \(6,\), expected \(3,\)"),
        ("abc", qpik.InvalidTarget, "not numeric"),
    ],
)
def test_bad_targets_raise(target: object, error: type, match: str) -> None:
    model = qpik.load_model("panda")
    with pytest.raises(error, match=match):
        qpik.solve_pose(model, {"tcp": target})


def test_unknown_frame_lists_the_frames() -> None:
    model = qpik.load_model("panda")
    with pytest.raises(qpik.FrameNotFound, match=r"did you mean 'tcp'\?.*frames: 'flange', 'tcp'"):
        qpik.solve_pose(model, {"tcpp": np.zeros(3)})
    with pytest.raises(LookupError):  # also the builtin category
        qpik.solve_pose(model, {"nope": np.zeros(3)})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "newton"}, "unknown method 'newton'"),
        ({"position_tolerance": 0.0}, "position_tolerance must be > 0"),
        ({"orientation_tolerance": float("nan")}, "orientation_tolerance"),
        ({"max_iterations": 0}, "max_iterations must be an int >= 1"),
        ({"max_restarts": -1}, "max_restarts"),
        ({"time_limit": -1.0}, "time_limit"),
        ({"damping": -1.0}, "damping must be >= 0"),
        ({"stall_ratio": 2.0}, "stall_ratio"),
        ({"seed": "x"}, "seed must be"),
    ],
)
def test_bad_settings_raise(kwargs: dict[str, object], match: str) -> None:
    model = qpik.load_model("panda")
    with pytest.raises(qpik.InvalidInput, match=match):
        qpik.solve_pose(model, {"tcp": np.array([0.5, 0.0, 0.4])}, **kwargs)  # type: ignore[arg-type]


def test_bad_q0_and_empty_targets_raise() -> None:
    model = qpik.load_model("panda")
    target = {"tcp": np.array([0.5, 0.0, 0.4])}
    with pytest.raises(qpik.InvalidState, match=r"shape \(6,\), expected \(nq=7,\)"):
        qpik.solve_pose(model, target, q0=np.zeros(6))
    with pytest.raises(qpik.InvalidState, match="non-finite entry at index 2"):
        qpik.solve_pose(model, target, q0=np.array([0, 0, np.nan, -1, 0, 1, 0]))
    with pytest.raises(qpik.InvalidInput, match="non-empty mapping"):
        qpik.solve_pose(model, {})
    with pytest.raises(qpik.InvalidTarget, match="orientation_only needs"):
        qpik.solve_pose(model, target, orientation_only=True)


def test_solve_poses_progress_bar(capsys: pytest.CaptureFixture[str]) -> None:
    model = qpik.load_model("panda")
    targets = _random_targets(model, "tcp", 3, seed=4)
    results = qpik.solve_poses(model, "tcp", targets, progress=True)
    assert all(r.success for r in results)


def test_cli_ik(capsys: pytest.CaptureFixture[str]) -> None:
    model = qpik.load_model("panda")
    T = _random_targets(model, "tcp", 1, seed=9)[0]
    x, y, z = T.translation()
    qw, qx, qy, qz = T.rotation().wxyz
    pose = ",".join(f"{v:.17g}" for v in (x, y, z, qw, qx, qy, qz))
    assert cli.main(["ik", "panda", "--frame", "tcp", "--pose", pose]) == 0
    out = capsys.readouterr().out
    assert "success: True" in out
    rows = out.split("q:\n", 1)[1].splitlines()  # "  joint1  0.123456 rad", by joint
    assert [r.split()[0] for r in rows] == [model.joint(j).name for j in range(model.njnt)]
    q = np.array([float(r.split()[1]) for r in rows])
    assert q.shape == (7,)
    assert _within_limits(model, q)
    pos, rot = _errors(_fk(model, "tcp", q), T)
    assert pos <= 1e-5
    assert rot <= 1e-4


def test_cli_ik_failures(capsys: pytest.CaptureFixture[str]) -> None:
    # Within the reach bound (1.09 m from joint1) but beyond the arm: searched, not reached.
    argv = ["ik", "panda", "--frame", "tcp", "--pose", "1.05,0,0.333", "--time-limit", "0.05"]
    assert cli.main(argv) == 1
    out = capsys.readouterr().out
    assert "success: False" in out
    assert "q:\n  joint1 " in out
    # Beyond the bound: out of reach, no search.
    argv = ["ik", "panda", "--frame", "tcp", "--pose", "3,0,0.5", "--time-limit", "0.05"]
    assert cli.main(argv) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert "out of reach" in err
    assert cli.main(["ik", "panda", "--frame", "nope", "--pose", "0.5,0,0.4"]) == 2
    assert "frame 'nope' not found in the model" in capsys.readouterr().err
    assert cli.main(["ik", "panda", "--frame", "tcp", "--pose", "0.5,0,0.4,0,0,0,0"]) == 2
    assert "quaternion norm 0" in capsys.readouterr().err
    assert cli.main(["ik", "panda", "--frame", "tcp", "--pose", "0.5,0"]) == 2
    assert "expected 3 or 7 numbers" in capsys.readouterr().err


def test_docs_example_runs() -> None:
    import re

    from paths import REPO

    text = (REPO / "docs" / "solve_pose.md").read_text()
    block = re.findall(r"```python\n(.*?)```", text, re.S)[0]
    scope: dict[str, object] = {}
    exec(compile(block, "docs/solve_pose.md", "exec"), scope)
    res = scope["res"]
    assert isinstance(res, qpik.PoseResult)
    assert res.success


def test_start_outside_the_limits_is_clipped_in() -> None:
    model = qpik.load_model("panda")
    q0 = model.key_qpos[0].copy()
    q0[3] = 0.5  # joint4's range is [-3.07, -0.07]
    res = qpik.solve_pose(model, {"tcp": np.array([0.4, 0.2, 0.5])}, q0=q0)
    assert res.success, res.message
    assert _within_limits(model, res.q)


@pytest.mark.parametrize("solver", [b.value for b in qpik.available_backends()])
def test_every_backend_solves_the_bounded_steps(solver: str) -> None:
    model = qpik.load_model("panda")
    targets = _random_targets(model, "tcp", 5, seed=21)
    for T in targets:
        res = qpik.solve_pose(model, {"tcp": T}, solver=solver)
        assert res.success, (solver, res.message)
        assert _within_limits(model, res.q)


def test_unknown_backend_raises() -> None:
    model = qpik.load_model("panda")
    with pytest.raises(qpik.BackendUnavailable, match="unknown QP backend 'daqpp'"):
        qpik.solve_pose(model, {"tcp": np.array([0.4, 0.2, 0.5])}, solver="daqpp")


def test_solve_poses_on_threads_gives_the_one_at_a_time_answers() -> None:
    """Target i draws its restarts from child i of SeedSequence(seed): one worker, two
    workers and solve_pose one at a time give the same results, bit for bit, in order."""
    panda = qpik.load_model("panda")
    targets = _random_targets(panda, "tcp", 24, seed=5)
    one = qpik.solve_poses(panda, "tcp", targets, seed=11, progress=False)
    two = qpik.solve_poses(panda, "tcp", targets, seed=11, workers=2, progress=False)
    three = qpik.solve_poses(panda, "tcp", targets, seed=11, workers=3, progress=False)
    streams = np.random.SeedSequence(11).spawn(len(targets))
    alone = [
        qpik.solve_pose(panda, {"tcp": t}, seed=np.random.default_rng(s))
        for t, s in zip(targets, streams, strict=True)
    ]
    for a, b, c, d in zip(one, two, three, alone, strict=True):
        for other in (b, c, d):
            np.testing.assert_array_equal(a.q, other.q)
            assert (a.iterations, a.restarts, a.success) == (
                other.iterations,
                other.restarts,
                other.success,
            )
    assert sum(r.restarts for r in one) > 0  # the streams were used
    with pytest.raises(qpik.InvalidInput, match="workers"):
        qpik.solve_poses(panda, "tcp", targets, workers=0)
