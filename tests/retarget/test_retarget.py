"""Retargeting a procedurally generated walk (BVH, Y up, centimetres, both CMU namings) onto
the shipped humanoid and Menagerie's G1, checked from the saved joint trajectory with
MuJoCo's forward kinematics (not from the solver's own bookkeeping): stance feet neither
skate nor sink, swing feet stay above the floor, joint limits hold, commands are smooth.
Plus the map's and the command line's one-line errors."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from walk_bvh import write_walk_bvh

import qpik
from paths import MODELS, menagerie
from qpik.retarget import load_mapping, loads_mapping
from qpik.retarget._metrics import sign_changes

SKATING = 0.01  # [m/s] stance-foot speed bound (issue 29)
PENETRATION = 0.005  # [m]
SIGN_CHANGES = 5.0  # [1/s]


def _robot_and_map(robot: str, naming: str):
    if robot == "humanoid":
        return "humanoid", MODELS / "humanoid" / f"retarget_cmu_{naming}.toml"
    return str(menagerie("g1_29dof.xml")), MODELS / "g1_29dof" / f"retarget_cmu_{naming}.toml"


@pytest.fixture(scope="module")
def walks(tmp_path_factory):
    folder = tmp_path_factory.mktemp("walks")
    return {n: write_walk_bvh(folder / f"walk_{n}.bvh", naming=n) for n in ("upleg", "hipknee")}


_RESULTS: dict = {}


def _result(walks, robot: str, naming: str):
    key = (robot, naming)
    if key not in _RESULTS:
        model, mp = _robot_and_map(robot, naming)
        _RESULTS[key] = qpik.retarget(walks[naming], model, mp)
    return _RESULTS[key]


def _replay(result):
    """Foot sole corners (T, n_feet, 4, 3) and foot frames (T, n_feet, 3) [m] recomputed
    from ``qpos`` with MuJoCo."""
    model = result.model
    data = mujoco.MjData(model)
    mp = None
    sole = (0.18, 0.07)
    hl, hw = sole[0] / 2, sole[1] / 2
    local = np.array([[hl, hw, 0], [-hl, hw, 0], [-hl, -hw, 0], [hl, -hw, 0.0]])
    ids = [model.site(f).id for f in result.feet]
    corners, centres = [], []
    for q in result.qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        c, p = [], []
        for i in ids:
            R = data.site_xmat[i].reshape(3, 3)
            c.append(local @ R.T + data.site_xpos[i])
            p.append(data.site_xpos[i].copy())
        corners.append(c)
        centres.append(p)
    del mp
    return np.array(corners), np.array(centres)


CASES = [("humanoid", "upleg"), ("humanoid", "hipknee"), ("g1", "upleg"), ("g1", "hipknee")]


@pytest.mark.slow
@pytest.mark.parametrize(("robot", "naming"), CASES)
def test_walk_retargets_without_skating_sinking_or_limit_violations(walks, robot, naming):
    r = _result(walks, robot, naming)
    assert r.qpos.shape == (480, r.model.nq)
    assert np.isfinite(r.qpos).all()
    assert set(r.statuses) == {"OK"}
    corners, feet = _replay(r)
    # the source has stance: each foot planted about 60 % of the time
    assert 0.5 < r.stance.mean() < 0.7
    # stance feet: horizontal speed between consecutive stance frames
    both = r.stance[1:] & r.stance[:-1]
    speed = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=2) * r.fps
    assert speed[both].max() < SKATING, speed[both].max()
    # no sole corner below the floor, stance or swing
    assert corners[..., 2].min() >= -PENETRATION
    # stance soles are on the floor (not hovering)
    assert np.abs(feet[..., 2][r.stance]).max() < 1e-3
    # joint position limits and velocity limits at the motion's frame rate
    m = r.model
    for j in range(m.njnt):
        if m.jnt_limited[j] and m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            q = r.qpos[:, m.jnt_qposadr[j]]
            lo, hi = m.jnt_range[j]
            assert lo - 1e-6 <= q.min(), m.joint(j).name
            assert q.max() <= hi + 1e-6, m.joint(j).name
    dq = np.diff(r.qpos[:, 7:], axis=0) * r.fps  # hinges: qpos rate is the joint speed
    assert (np.abs(dq) <= r.vmax[6:] * (1 + 1e-6) + 1e-9).all()
    # the metrics agree with this replay
    assert r.metrics["joint_limit_violations"]["count"] == 0
    assert r.metrics["stance_skating"]["max"] == pytest.approx(speed[both].max(), abs=1e-9)
    # the feet and the pelvis follow their scaled keypoints closely (the knees and elbows
    # less: the robot's limb proportions differ; every figure is in metrics.json)
    kp = r.metrics["keypoints"]
    assert kp["left_foot"]["rms"] < 0.01, kp
    assert kp["right_foot"]["rms"] < 0.01, kp
    assert kp["pelvis"]["rms"] < 0.02, kp["pelvis"]


@pytest.mark.slow
@pytest.mark.parametrize(("robot", "naming"), CASES)
def test_walk_commands_change_sign_at_most_5_times_per_second(walks, robot, naming):
    r = _result(walks, robot, naming)
    hinge = r.velocity[:, 6:]
    rate = sign_changes(hinge) / (r.qpos.shape[0] / r.fps)
    assert rate.max() <= SIGN_CHANGES, rate.max()


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["humanoid", "g1"])
def test_stance_ankles_come_over_the_human_ankles(walks, robot):
    """The robots' soles sit 3.5-4 cm ahead of their ankles: the foot targets carry that
    offset, so that in stance the robot's ankle (not its sole centre) is over the scaled
    human ankle (without it the trailing leg nears full extension at each lift-off, and
    the stance knee's command reverses: docs/retarget.md)."""
    r = _result(walks, robot, "upleg")
    model = r.model
    data = mujoco.MjData(model)
    gap = []
    for side, joint in (("left", "LeftFoot"), ("right", "RightFoot")):
        i = r.feet.index(f"{side}_foot")
        k = r.human_names.index(joint)
        ankle = int(model.site_bodyid[model.site(f"{side}_foot").id])
        for t in np.flatnonzero(r.stance[:, i]):
            data.qpos[:] = r.qpos[t]
            mujoco.mj_kinematics(model, data)
            gap.append(np.linalg.norm(data.xpos[ankle][:2] - r.skeleton[t, k, :2]))
    assert max(gap) < 0.006, max(gap)  # the sole's offset is 0.035-0.04 m


def test_both_namings_give_the_same_trajectory(walks):
    a = _result(walks, "humanoid", "upleg")
    b = _result(walks, "humanoid", "hipknee")
    np.testing.assert_allclose(a.qpos, b.qpos, atol=1e-9)


def test_scale_auto_is_the_leg_length_ratio(walks):
    r = _result(walks, "humanoid", "upleg")
    # human: Hips -> hip (9, -8, 0) cm, thigh 42, shank 42, ankle 8 cm above the rest
    # pose's lowest point (the toe's End Site)
    human = np.hypot(9, 8) + 42 + 42 + 8
    model = r.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    x = [
        data.body(b).xpos
        for b in ("pelvis", "left_hip_pitch_link", "left_knee_link", "left_ankle_roll_link")
    ]
    robot = (
        sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(x))
        + x[-1][2]
        - data.site("left_foot").xpos[2]
    )
    assert r.scale == pytest.approx(robot / (human / 100), rel=1e-9)


def test_shipped_maps_load():
    for path in sorted(MODELS.glob("*/retarget_*.toml")):
        mp = load_mapping(path)
        assert mp.feet == ("left_foot", "right_foot")
    assert load_mapping("cmu_upleg", robot="humanoid").source.endswith("retarget_cmu_upleg.toml")


MAP = (MODELS / "humanoid" / "retarget_cmu_upleg.toml").read_text()

BAD_MAPS = {
    "unknown-key": (
        MAP.replace("position_cost = 5.0", "postion_cost = 5.0"),
        "did you mean 'position_cost'",
    ),
    "negative-cost": (MAP.replace("position_cost = 5.0", "position_cost = -5.0"), "must be >= 0"),
    "no-feet": (
        MAP.replace('frames = ["left_foot", "right_foot"]', 'frames = ["left_toe"]'),
        "has no [frames.left_toe]",
    ),
    "bad-toml": (MAP + "\n[[[", "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD_MAPS))
def test_malformed_map_is_one_line_error(case):
    text, words = BAD_MAPS[case]
    with pytest.raises(qpik.MotionError) as info:
        loads_mapping(text, source="m.toml")
    assert "\n" not in str(info.value)
    assert words in str(info.value)
    assert "m.toml" in str(info.value)


def test_map_naming_joints_the_motion_lacks(walks):
    with pytest.raises(qpik.MotionError) as info:
        qpik.retarget(walks["upleg"], "humanoid", MODELS / "humanoid" / "retarget_cmu_hipknee.toml")
    msg = str(info.value)
    assert "\n" not in msg
    assert "unknown joint" in msg
    assert "frames." in msg


def _cli(*args: str):
    return subprocess.run(
        [sys.executable, "-m", "qpik", *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.slow
def test_cli_writes_the_motion_and_its_metrics(walks, tmp_path):
    out = tmp_path / "out"
    p = _cli(
        "retarget",
        str(walks["upleg"]),
        "--robot",
        "humanoid",
        "--map",
        "cmu_upleg",
        "--out",
        str(out),
        "--quiet",
    )
    assert p.returncode == 0, p.stderr
    with np.load(out / "motion.npz") as z:
        assert z["qpos"].shape == (480, 36)
        assert float(z["fps"]) == pytest.approx(120.0, rel=1e-4)
        assert list(z["qpos_names"][:7]) == [
            f"floating_base:{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")
        ]
        assert "left_knee_joint" in list(z["joint_names"])
    csv = np.loadtxt(out / "motion.csv", delimiter=",", skiprows=1)
    assert csv.shape == (480, 37)
    metrics = json.loads((out / "metrics.json").read_text())
    for key in (
        "keypoints",
        "stance_skating",
        "floor_penetration",
        "joint_limit_violations",
        "command_sign_changes_per_s",
    ):
        assert key in metrics
    for png in ("keypoint_error.png", "feet.png", "joints.png"):
        assert (out / png).stat().st_size > 1000


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n", "file ends inside joint 'Hips'"),
        (
            "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 2 Xposition\n}\n",
            "says 2 channels but lists 1",
        ),
    ],
)
def test_cli_malformed_motion_exits_2_with_one_line(tmp_path, text, words):
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    p = _cli(
        "retarget",
        str(path),
        "--robot",
        "humanoid",
        "--map",
        "cmu_upleg",
        "--out",
        str(tmp_path / "o"),
        "--quiet",
    )
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1
    assert words in lines[0]
    assert lines[0].startswith("qpik retarget: error:")


def test_cli_nan_keypoints_and_unknown_map_joint_exit_2(walks, tmp_path):
    bad = tmp_path / "nan.npz"
    pos = np.zeros((5, 2, 3))
    pos[3, 1, 2] = np.nan
    np.savez(bad, names=np.array(["Hips", "LeftFoot"]), positions=pos, fps=30.0)
    for motion, words in (
        (bad, "non-finite value at frame 3, keypoint 'LeftFoot'"),
        (walks["upleg"], "unknown joint 'Chest2'"),
    ):
        p = _cli(
            "retarget",
            str(motion),
            "--robot",
            "humanoid",
            "--map",
            "cmu_hipknee",
            "--out",
            str(tmp_path / "o"),
            "--quiet",
        )
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1, lines
        assert words in lines[0], lines


@pytest.mark.slow
@pytest.mark.parametrize("fps", [24.0, 30.0, 240.0])
def test_frame_rates_from_24_to_240_hz(tmp_path, fps):
    r = qpik.retarget(
        write_walk_bvh(tmp_path / "w.bvh", frames=int(3 * fps), fps=fps), "humanoid", "cmu_upleg"
    )
    assert set(r.statuses) == {"OK"}
    _, feet = _replay(r)
    both = r.stance[1:] & r.stance[:-1]
    speed = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=2) * r.fps
    assert speed[both].max() < SKATING
    assert r.metrics["floor_penetration"]["max"] <= PENETRATION
    assert r.metrics["joint_limit_violations"]["count"] == 0


def test_keypoints_retarget_like_the_bvh_they_came_from(walks, tmp_path):
    """The same motion as keypoints (positions and orientations from the BVH's forward
    kinematics) gives the same trajectory, up to the rest pose (a keypoint file's is its
    first frame, which only the scale and the rotation offsets read: give them as the
    BVH run found them)."""
    bvh = qpik.load_motion(walks["upleg"])
    path = tmp_path / "k.npz"
    np.savez(
        path,
        names=np.array(bvh.names),
        positions=bvh.positions,
        orientations=bvh.orientations,
        fps=bvh.fps,
    )
    ref = _result(walks, "humanoid", "upleg")
    kp = qpik.load_motion(path)
    kp = type(kp)(**{**kp.__dict__, "rest": bvh.rest, "rest_orientations": bvh.rest_orientations})
    got = qpik.retarget(kp, "humanoid", "cmu_upleg")
    np.testing.assert_allclose(got.qpos, ref.qpos, atol=1e-9)


def test_map_options_midpoint_flat_offset_and_priority(walks):
    """``joints = [a, b]`` follows the midpoint, ``flat`` keeps only the heading, an explicit
    ``rotation_offset`` is applied on the right, and ``priority = 1`` puts a frame on a
    strict lower level (the run stays OK; with this elbow on the lower level the stance
    feet drift 1.2 cm/s: the shipped maps keep one level)."""
    from scipy.spatial.transform import Rotation

    from qpik.retarget import build_targets

    text = MAP.replace(
        '[frames.pelvis]\ntype = "body"\njoint = "Hips"',
        '[frames.pelvis]\ntype = "body"\njoints = ["LeftUpLeg", "RightUpLeg"]',
    ).replace(
        'joint = "LeftFoot"\nposition_cost = 10.0\norientation_cost = 2.0\n'
        'rotation_offset = "rest"',
        'joint = "LeftFoot"\nposition_cost = 10.0\norientation_cost = 2.0\nflat = true\n'
        "rotation_offset = [0.9238795, 0.0, 0.0, 0.3826834]",
    )
    text = text.replace("[frames.left_elbow_link]\n", "[frames.left_elbow_link]\npriority = 1\n")
    mp = loads_mapping(text, source="m.toml")
    motion = qpik.load_motion(walks["upleg"])
    robot = qpik.load_robot("humanoid")
    tg = build_targets(motion, mp, robot.model)
    k = [f.frame for f in mp.frames].index("pelvis")
    i, j = motion.index("LeftUpLeg"), motion.index("RightUpLeg")
    np.testing.assert_allclose(tg.positions[:, k], 0.5 * (tg.skeleton[:, i] + tg.skeleton[:, j]))
    foot = [f.frame for f in mp.frames].index("left_foot")
    R = Rotation.from_quat(tg.wxyz[:, foot], scalar_first=True).as_matrix()
    np.testing.assert_allclose(R[:, 2], np.tile([0.0, 0.0, 1.0], (len(R), 1)), atol=1e-12)
    r = qpik.retarget(motion, robot, mp)
    assert set(r.statuses) == {"OK"}
    assert r.metrics["joint_limit_violations"]["count"] == 0
    assert r.metrics["floor_penetration"]["max"] <= PENETRATION


def test_a_lift_off_is_eased_over_the_first_swing_frames():
    from qpik.retarget._targets import RELEASE_FRAMES, Targets, release_positions

    mp = load_mapping(MODELS / "humanoid" / "retarget_cmu_upleg.toml")
    T, F = 12, len(mp.frames)
    k = [f.frame for f in mp.frames].index("left_foot")
    P = np.zeros((T, F, 3))
    P[:, k, 0] = 0.01 * np.arange(T)  # the foot creeps along x, then swings
    P[6:, k, 2] = 0.01 * np.arange(1, T - 5)
    stance = np.zeros((T, 2), bool)
    stance[:6, 0] = True  # left foot: stance on frames 0-5, lift-off at frame 6
    t = Targets(positions=P, wxyz=np.zeros((T, F, 4)), stance=stance, scale=1.0, skeleton=P)
    out = release_positions(t, mp)
    held = np.array([0.0, 0.0, mp.floor_height])
    offset = held - P[5, k]
    w = 0.5 * (1 + np.cos(np.pi * np.arange(1, RELEASE_FRAMES + 1) / (RELEASE_FRAMES + 1)))
    for j in range(RELEASE_FRAMES):
        np.testing.assert_allclose(out[6 + j, k], P[6 + j, k] + w[j] * offset, atol=1e-15)
    untouched = np.ones(T, bool)
    untouched[6 : 6 + RELEASE_FRAMES] = False
    np.testing.assert_array_equal(out[untouched], P[untouched])
    np.testing.assert_array_equal(np.delete(out, k, axis=1), np.delete(P, k, axis=1))


@pytest.mark.slow
def test_on_a_slower_walk_the_knees_reverse_no_more_than_the_source(tmp_path):
    """0.8 m/s: the source's knees reverse 5.5-5.75 times/s themselves (a bar of 5 is not
    for this walk); the robot's no more often (each lift-off eased)."""
    from walk_bvh import Gait

    from qpik.retarget import load_motion

    path = write_walk_bvh(tmp_path / "slow.bvh", gait=Gait(speed=80.0, heading=-20.0))
    r = qpik.retarget(path, "humanoid", "cmu_upleg")
    m = load_motion(path)
    names = [r.model.joint(j).name for j in range(1, r.model.njnt)]
    rate = sign_changes(r.velocity[:, 6:]) / (r.qpos.shape[0] / r.fps)
    for side in ("Left", "Right"):
        a, b, c = (m.index(f"{side}{j}") for j in ("UpLeg", "Leg", "Foot"))
        u = m.positions[:, b] - m.positions[:, a]
        v = m.positions[:, c] - m.positions[:, b]
        cos = np.sum(u * v, axis=1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
        human = np.gradient(np.arccos(np.clip(cos, -1, 1))) * m.fps
        source = sign_changes(human[:, None])[0] / (m.positions.shape[0] / m.fps)
        robot = rate[names.index(f"{side.lower()}_knee_joint")]
        assert robot <= source + 1e-9, (side, robot, source)
