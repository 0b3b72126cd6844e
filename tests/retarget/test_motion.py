"""Motion input: the BVH parser and forward kinematics against MuJoCo, units and axes,
keypoint files, and the one-line errors of malformed files."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from walk_bvh import write_walk_bvh

import qpik
from qpik.retarget import forward_kinematics, load_bvh, load_keypoints, load_motion, parse_bvh

# A small skeleton with a different channel order on every joint, position channels on a
# non-root joint, and End Sites.
BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 1.0 2.0 3.0
  CHANNELS 6 Yrotation Xposition Zrotation Yposition Zposition Xrotation
  JOINT Spine
  {
    OFFSET 0.0 10.0 1.0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT Head
    {
      OFFSET 2.0 12.0 0.0
      CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0.0 5.0 0.0
      }
    }
  }
  JOINT Leg
  {
    OFFSET 4.0 -9.0 0.5
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0.0 -40.0 3.0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0083333
"""


def _frames(rng: np.random.Generator, n: int) -> list[list[float]]:
    rows = []
    for _ in range(n):
        hips = [rng.uniform(-90, 90), 5.0, rng.uniform(-90, 90), 90.0, -3.0, rng.uniform(-90, 90)]
        spine = list(rng.uniform(-60, 60, 3))
        head = [2.5, 11.0, -0.5, *rng.uniform(-60, 60, 3)]
        leg = list(rng.uniform(-60, 60, 3))
        rows.append(hips + spine + head + leg)
    return rows


@pytest.fixture
def small_bvh(tmp_path):
    rng = np.random.default_rng(3)
    rows = _frames(rng, 3)
    text = BVH + "".join(" ".join(f"{v:.6f}" for v in r) + "\n" for r in rows)
    path = tmp_path / "small.bvh"
    path.write_text(text)
    return path, np.array(rows)


def _mujoco_reference(rows: np.ndarray) -> np.ndarray:
    """The same skeleton as MJCF: a slide joint per position channel, then a hinge per
    rotation channel in the channel order (a body's joints compose from the parent
    outwards, as BVH's rotation channels do); a joint with position channels sits at a
    zero offset (its channels replace the offset). Returns (T, 6, 3) world
    positions of Hips, Spine, Head, Head_end, Leg, Leg_end."""
    ax = {"X": "1 0 0", "Y": "0 1 0", "Z": "0 0 1"}

    def joints(chans: str, name: str) -> str:
        # translations first (in the parent's axes; they commute), then the rotations in
        # the order listed: BVH's meaning of a channel list, whatever its order
        out = []
        for c in sorted(chans.split(), key=lambda c: not c.endswith("position")):
            kind = "slide" if c.endswith("position") else "hinge"
            out.append(f'<joint name="{name}_{c}" type="{kind}" axis="{ax[c[0]]}"/>')
        return "".join(out)

    hips = joints("Yrotation Xposition Zrotation Yposition Zposition Xrotation", "Hips")
    spine = joints("Xrotation Yrotation Zrotation", "Spine")
    head = joints("Xposition Yposition Zposition Zrotation Xrotation Yrotation", "Head")
    leg = joints("Zrotation Yrotation Xrotation", "Leg")
    xml = f"""<mujoco><worldbody>
      <body name="Hips" pos="0 0 0">{hips}
        <geom size="0.1"/>
        <body name="Spine" pos="0 10 1">{spine}<geom size="0.1"/>
          <body name="Head" pos="0 0 0">{head}<geom size="0.1"/>
            <body name="Head_end" pos="0 5 0"><geom size="0.1"/></body>
          </body>
        </body>
        <body name="Leg" pos="4 -9 0.5">{leg}<geom size="0.1"/>
          <body name="Leg_end" pos="0 -40 3"><geom size="0.1"/></body>
        </body>
      </body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    out = []
    for row in rows:
        # position channels replace the offset: the root's offset (1, 2, 3) and the head's
        # (2, 12, 0) are overwritten by the channels, so the slides carry the values.
        qpos, start = [], 0
        for n in (6, 3, 6, 3):
            chans = _channel_names()[start : start + n]
            vals = row[start : start + n]
            order = sorted(range(n), key=lambda i: not chans[i].endswith("position"))
            qpos += [
                vals[i] if chans[i].endswith("position") else np.deg2rad(vals[i]) for i in order
            ]
            start += n
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        names = ["Hips", "Spine", "Head", "Head_end", "Leg", "Leg_end"]
        out.append([data.body(n).xpos.copy() for n in names])
    return np.array(out)


def _channel_names() -> list[str]:
    return [
        "Yrotation",
        "Xposition",
        "Zrotation",
        "Yposition",
        "Zposition",
        "Xrotation",
        "Xrotation",
        "Yrotation",
        "Zrotation",
        "Xposition",
        "Yposition",
        "Zposition",
        "Zrotation",
        "Xrotation",
        "Yrotation",
        "Zrotation",
        "Yrotation",
        "Xrotation",
    ]


def test_forward_kinematics_matches_mujoco_for_any_channel_order(small_bvh):
    path, rows = small_bvh
    sk = parse_bvh(path)
    assert sk.names == ["Hips", "Spine", "Head", "Head_end", "Leg", "Leg_end"]
    assert sk.channels[0] == tuple(_channel_names()[:6])
    pos, rot = forward_kinematics(sk)
    np.testing.assert_allclose(sk.frames, rows, atol=1e-6)  # as written, 6 decimals
    rows = sk.frames
    ref = _mujoco_reference(rows)
    np.testing.assert_allclose(pos, ref, atol=1e-9)
    # orientations: orthonormal, and the Leg's is Rz Ry Rx of its channels under the hips'
    assert np.allclose(rot @ np.swapaxes(rot, -1, -2), np.eye(3), atol=1e-12)
    hips = Rotation.from_euler("YZX", rows[:, [0, 2, 5]], degrees=True).as_matrix()
    leg = Rotation.from_euler("ZYX", rows[:, 15:18], degrees=True).as_matrix()
    np.testing.assert_allclose(rot[:, 4], hips @ leg, atol=1e-12)


def test_units_axes_and_frame_rate(small_bvh, tmp_path):
    path, _ = small_bvh
    cm = load_bvh(path, up="y", unit="cm")
    m = load_bvh(path, up="y", unit="m")
    np.testing.assert_allclose(cm.positions * 100.0, m.positions)
    inch = load_bvh(path, up="y", unit="in")
    np.testing.assert_allclose(inch.positions / 0.0254, m.positions)
    assert cm.fps == pytest.approx(120.0, rel=1e-4)
    # y up: world z is the file's y, world x the file's z (a proper rotation)
    sk = parse_bvh(path)
    pos, _ = forward_kinematics(sk)
    np.testing.assert_allclose(m.positions[..., 2], pos[..., 1])
    np.testing.assert_allclose(m.positions[..., 0], pos[..., 2])
    np.testing.assert_allclose(m.positions[..., 1], pos[..., 0])
    z = load_bvh(path, up="z", unit="m")
    np.testing.assert_allclose(z.positions, pos)
    # the walk: 1.8 m tall in cm, y up, found by "auto"; every frame time from 24 to 240 Hz
    for fps in (24.0, 30.0, 60.0, 120.0, 240.0):
        walk = load_motion(write_walk_bvh(tmp_path / "w.bvh", frames=10, fps=fps))
        assert walk.fps == pytest.approx(fps, rel=1e-5)
        height = walk.rest[:, 2].max() - walk.rest[:, 2].min()
        assert 1.7 < height < 1.9  # metres: the centimetres were recognised
        assert walk.positions[:, walk.index("Head"), 2].min() > 1.4  # z is up


def test_same_walk_in_metres_and_z_up_is_recognised(tmp_path):
    """A file written in metres with z up reads as the same motion with "auto"."""
    ref = load_motion(write_walk_bvh(tmp_path / "a.bvh", frames=20))
    text = (tmp_path / "a.bvh").read_text().splitlines()
    # rewrite: scale OFFSETs and root positions by 1/100 (metres)
    out, motion = [], False
    for line in text:
        toks = line.split()
        if toks and toks[0] == "OFFSET":
            vals = [float(v) / 100 for v in toks[1:]]
            line = line[: line.index("OFFSET")] + "OFFSET " + " ".join(f"{v:.7f}" for v in vals)
        elif motion and toks and toks[0] not in ("Frames:", "Frame"):
            vals = [float(v) for v in toks]
            vals[:3] = [v / 100 for v in vals[:3]]
            line = " ".join(f"{v:.7f}" for v in vals)
        if toks and toks[0] == "MOTION":
            motion = True
        out.append(line)
    (tmp_path / "b.bvh").write_text("\n".join(out) + "\n")
    got = load_motion(tmp_path / "b.bvh")
    np.testing.assert_allclose(got.positions, ref.positions, atol=1e-6)


def test_keypoint_file_round_trip(tmp_path):
    walk = load_motion(write_walk_bvh(tmp_path / "w.bvh", frames=30))
    path = tmp_path / "k.npz"
    np.savez(
        path,
        names=np.array(walk.names),
        positions=walk.positions,
        orientations=walk.orientations,
        fps=walk.fps,
    )
    kp = load_keypoints(path)
    assert kp.names == walk.names
    np.testing.assert_allclose(kp.positions, walk.positions)
    np.testing.assert_allclose(kp.orientations, walk.orientations)
    np.savez(path, names=np.array(walk.names), positions=walk.positions, fps=30.0)
    assert load_motion(path).orientations is None


def _write(tmp_path, text: str):
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    return path


WIDTH = 18  # channels of the small skeleton
ROW = " ".join(["0"] * WIDTH) + "\n"
FIRST_DATA_LINE = BVH.count("\n") + 1
SPINE_CHANNELS_LINE = BVH.splitlines().index("    CHANNELS 3 Xrotation Yrotation Zrotation") + 1


def _row_with(index: int, token: str) -> str:
    vals = ["0"] * WIDTH
    vals[index] = token
    return " ".join(vals) + "\n"


MALFORMED_BVH = {
    # case: (the broken file, words the one-line message must hold)
    "truncated-hierarchy": (BVH[: BVH.index("JOINT Leg")], ["file ends inside", "'Hips'"]),
    "truncated-motion": (BVH + ROW, [f"line {FIRST_DATA_LINE}", "ends after 1 of 3 frames"]),
    "channel-count": (
        BVH.replace("CHANNELS 3 Xrotation", "CHANNELS 4 Xrotation") + ROW * 3,
        [f"line {SPINE_CHANNELS_LINE}", "'Spine'", "says 4 channels but lists 3"],
    ),
    "values-per-frame": (
        BVH + " ".join(["0"] * (WIDTH - 2)) + "\n" + ROW * 2,
        [f"line {FIRST_DATA_LINE}", "frame 0: 16 values", "declares 18", "joint 'Leg'"],
    ),
    "nan": (
        BVH + ROW + _row_with(12, "nan") + ROW,
        [f"line {FIRST_DATA_LINE + 1}", "non-finite", "Zrotation of joint 'Head'"],
    ),
    "not-a-number": (
        BVH + _row_with(0, "x") + ROW * 2,
        [f"line {FIRST_DATA_LINE}", "'x' is not a number", "joint 'Hips'"],
    ),
    "unknown-channel": (
        BVH.replace("Zrotation Yrotation Xrotation", "Zrotation Wrotation Xrotation") + ROW * 3,
        ["'Leg'", "unknown channel 'Wrotation'"],
    ),
    "frame-time": (
        BVH.replace("Frame Time: 0.0083333", "Frame Time: 0") + ROW * 3,
        ["Frame Time must be positive"],
    ),
}


@pytest.mark.parametrize("case", sorted(MALFORMED_BVH))
def test_malformed_bvh_is_one_line_error(tmp_path, case):
    text, words = MALFORMED_BVH[case]
    path = _write(tmp_path, text)
    with pytest.raises(qpik.MotionError) as info:
        load_motion(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    for w in words:
        assert w in message, (w, message)
    assert isinstance(info.value, ValueError)


MALFORMED_NPZ = {
    "missing-positions": ({"names": np.array(["a"]), "fps": 30.0}, "missing array 'positions'"),
    "shape": (
        {"names": np.array(["a", "b"]), "positions": np.zeros((4, 3, 3)), "fps": 30.0},
        "(T, 2, 3)",
    ),
    "nan": (
        {
            "names": np.array(["a", "b"]),
            "positions": np.where(np.arange(24).reshape(4, 2, 3) == 10, np.nan, 0.0),
            "fps": 30.0,
        },
        "non-finite value at frame 1, keypoint 'b'",
    ),
    "zero-quaternion": (
        {
            "names": np.array(["a"]),
            "positions": np.zeros((2, 1, 3)),
            "orientations": np.zeros((2, 1, 4)),
            "fps": 30.0,
        },
        "zero quaternion at frame 0, keypoint 'a'",
    ),
    "fps": (
        {"names": np.array(["a"]), "positions": np.zeros((2, 1, 3)), "fps": -1.0},
        "'fps' must be positive",
    ),
}


@pytest.mark.parametrize("case", sorted(MALFORMED_NPZ))
def test_malformed_keypoints_is_one_line_error(tmp_path, case):
    arrays, words = MALFORMED_NPZ[case]
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(qpik.MotionError) as info:
        load_motion(path)
    assert "\n" not in str(info.value)
    assert words in str(info.value)
