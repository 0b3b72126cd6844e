"""A procedural walking person written as a BVH file (Y up, centimetres), in both of the
skeleton namings of the CMU motion database's BVH conversions.

The gait is built from the feet up, so the source itself does not skate: each ankle is
planted on the floor for 60 % of the cycle and swings forward (a cosine profile, 9 cm
of clearance) for the rest; the pelvis moves forward at a constant speed, sways
sideways, yaws and rolls a little, and bobs 2 cm twice per cycle as high as the legs
reach; the legs are solved by two-link IK in the leg's plane with the feet flat in
stance and the toes dropping in swing; the arms hang from a T-pose rest and swing
against the legs. Joint rotations are written as Euler angles in each joint's channel
order (different orders on different joints), so reading the file exercises the
channel-order handling, and the whole walk heads at ``heading`` [deg] from the file's
+z axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

NAMINGS = {
    "upleg": {
        "hips": "Hips",
        "l_hip": "LeftUpLeg",
        "l_knee": "LeftLeg",
        "l_ankle": "LeftFoot",
        "l_toe": "LeftToeBase",
        "r_hip": "RightUpLeg",
        "r_knee": "RightLeg",
        "r_ankle": "RightFoot",
        "r_toe": "RightToeBase",
        "spine": "Spine",
        "chest": "Spine1",
        "neck": "Neck",
        "head": "Head",
        "l_collar": "LeftShoulder",
        "l_shoulder": "LeftArm",
        "l_elbow": "LeftForeArm",
        "l_wrist": "LeftHand",
        "r_collar": "RightShoulder",
        "r_shoulder": "RightArm",
        "r_elbow": "RightForeArm",
        "r_wrist": "RightHand",
    },
    "hipknee": {
        "hips": "Hips",
        "l_hip": "LeftHip",
        "l_knee": "LeftKnee",
        "l_ankle": "LeftAnkle",
        "l_toe": "LeftToe",
        "r_hip": "RightHip",
        "r_knee": "RightKnee",
        "r_ankle": "RightAnkle",
        "r_toe": "RightToe",
        "spine": "Chest",
        "chest": "Chest2",
        "neck": "Neck",
        "head": "Head",
        "l_collar": "LeftCollar",
        "l_shoulder": "LeftShoulder",
        "l_elbow": "LeftElbow",
        "l_wrist": "LeftWrist",
        "r_collar": "RightCollar",
        "r_shoulder": "RightShoulder",
        "r_elbow": "RightElbow",
        "r_wrist": "RightWrist",
    },
}
"""Generic joint -> the joint's name in each naming."""

THIGH, SHANK, ANKLE_H = 42.0, 42.0, 8.0  # [cm]
# (joint, parent, offset [cm], channel order); None: no parent. The rest pose is a T-pose.
_SKELETON: list[tuple[str, str | None, tuple[float, float, float], str]] = [
    ("hips", None, (0, 0, 0), "ZXY"),
    ("l_hip", "hips", (9, -8, 0), "ZXY"),
    ("l_knee", "l_hip", (0, -THIGH, 0), "ZXY"),
    ("l_ankle", "l_knee", (0, -SHANK, 0), "XYZ"),
    ("l_toe", "l_ankle", (0, -6, 12), "ZXY"),
    ("r_hip", "hips", (-9, -8, 0), "ZXY"),
    ("r_knee", "r_hip", (0, -THIGH, 0), "ZXY"),
    ("r_ankle", "r_knee", (0, -SHANK, 0), "YXZ"),
    ("r_toe", "r_ankle", (0, -6, 12), "ZXY"),
    ("spine", "hips", (0, 10, 0), "ZXY"),
    ("chest", "spine", (0, 20, 0), "ZYX"),
    ("neck", "chest", (0, 22, 0), "ZXY"),
    ("head", "neck", (0, 9, 0), "ZXY"),
    ("l_collar", "chest", (4, 18, 0), "ZXY"),
    ("l_shoulder", "l_collar", (13, 0, 0), "ZXY"),
    ("l_elbow", "l_shoulder", (28, 0, 0), "ZXY"),
    ("l_wrist", "l_elbow", (25, 0, 0), "ZXY"),
    ("r_collar", "chest", (-4, 18, 0), "ZXY"),
    ("r_shoulder", "r_collar", (-13, 0, 0), "ZXY"),
    ("r_elbow", "r_shoulder", (-28, 0, 0), "ZXY"),
    ("r_wrist", "r_elbow", (-25, 0, 0), "ZXY"),
]
_END_SITES = {
    "l_toe": (0, -2, 5),
    "r_toe": (0, -2, 5),
    "head": (0, 15, 0),
    "l_wrist": (9, 0, 0),
    "r_wrist": (-9, 0, 0),
}


@dataclass(frozen=True)
class Gait:
    """Gait parameters. speed [cm/s], cycle [s], stance fraction, clearance [cm]."""

    speed: float = 100.0
    cycle: float = 1.05
    stance: float = 0.6
    clearance: float = 9.0
    hips_height: float = 97.0
    heading: float = 30.0  # [deg] about +y from the file's +z


def _rot(axis: str, angle: np.ndarray | float) -> np.ndarray:
    """Rotation matrices about one axis, (T, 3, 3) for (T,) angles [rad]."""
    a = np.asarray(angle, dtype=float)
    return Rotation.from_euler(axis, a.reshape(-1, 1) if a.ndim else a).as_matrix()


def _swing(t: np.ndarray, phase: float, g: Gait) -> np.ndarray:
    """(T,) progress through the swing, 0 in stance, 0 -> 1 over the swing."""
    u = (t / g.cycle + phase) % 1.0
    return np.clip((u - g.stance) / (1.0 - g.stance), 0.0, 1.0)


def _ankle(t: np.ndarray, phase: float, g: Gait, side: float) -> np.ndarray:
    """(T, 3) ankle position in the walking frame (x left, y up, z forward) [cm]."""
    stride = g.speed * g.cycle
    n = np.floor(t / g.cycle + phase)
    swing_u = _swing(t, phase, g)
    # planted at the cycle's start; over the swing it advances one stride
    s = 0.5 - 0.5 * np.cos(np.pi * swing_u)
    z = stride * (n + s) - phase * stride + 0.3 * stride
    y = ANKLE_H + g.clearance * np.sin(np.pi * swing_u) ** 2
    x = np.full_like(t, side * 10.0)
    return np.stack([x, y, z], axis=1)


def _two_link(hip: np.ndarray, ankle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Thigh and shank world rotations (T, 3, 3) putting the ankle at ``ankle``."""
    d = ankle - hip
    alpha = np.arctan2(d[:, 0], -d[:, 1])  # lean of the leg's plane about +z
    R_a = _rot("z", alpha)
    dp = np.einsum("tji,tj->ti", R_a, d)  # in the leg's plane: (0, y, z)
    r = np.clip(np.hypot(dp[:, 1], dp[:, 2]), 1e-6, THIGH + SHANK - 1e-6)
    beta = np.arccos(np.clip((THIGH**2 + r**2 - SHANK**2) / (2 * THIGH * r), -1, 1))
    phi = np.arctan2(dp[:, 2], -dp[:, 1])
    phi1 = phi + beta  # thigh angle forward of the vertical (knee points forward)
    knee = np.stack([np.zeros_like(r), -THIGH * np.cos(phi1), THIGH * np.sin(phi1)], axis=1)
    shank = dp - knee
    phi2 = np.arctan2(shank[:, 2], -shank[:, 1])
    R_thigh = R_a @ _rot("x", -phi1)
    R_shank = R_a @ _rot("x", -phi2)
    return R_thigh, R_shank


def walk(frames: int = 480, fps: float = 120.0, gait: Gait | None = None) -> dict[str, np.ndarray]:
    """Global rotations (T, 3, 3) of every generic joint and the hips' position (T, 3) [cm]."""
    g = gait or Gait()
    t = np.arange(frames) / fps
    w = 2 * np.pi / g.cycle
    ankles = {"l": _ankle(t, 0.0, g, 1.0), "r": _ankle(t, 0.5, g, -1.0)}
    yaw = np.deg2rad(4.0) * np.sin(w * t)
    roll = np.deg2rad(2.0) * np.sin(w * t + np.pi / 2)
    R_hips = Rotation.from_euler("YZ", np.stack([yaw, roll], axis=1)).as_matrix()
    x = 2.0 * np.sin(w * t)
    z = g.speed * t
    off = {s: np.array([9.0 * (1 if s == "l" else -1), -8.0, 0.0]) for s in "lr"}
    reach = 0.985 * (THIGH + SHANK)
    heights = []
    for s in "lr":
        hip_xz = np.stack([x, np.zeros_like(t), z], axis=1) + np.einsum("tij,j->ti", R_hips, off[s])
        d = ankles[s] - hip_xz
        dh = np.sqrt(np.maximum(reach**2 - d[:, 0] ** 2 - d[:, 2] ** 2, 1.0))
        heights.append(ankles[s][:, 1] + dh - hip_xz[:, 1])  # hips y such that the leg fits
    # The hips bob 2 cm twice per cycle (a sinusoid), lowest around the double supports
    # (0.1 cycle before their centre, which keeps the knee to one flexion in stance and
    # one in swing), as high as the legs reach: the mean height is the largest that
    # keeps both legs within reach.
    u_low = (g.stance - 0.5) / 2.0 - 0.1  # [cycles]
    bob = 2.0 * np.cos(2 * w * t + np.pi - 4 * np.pi * u_low)
    y = np.min(np.minimum(heights[0], heights[1]) - bob) + bob
    y = np.minimum(y, g.hips_height)
    hips = np.stack([x, y, z], axis=1)
    R: dict[str, np.ndarray] = {"hips": R_hips}
    for s in "lr":
        hip = hips + np.einsum("tij,j->ti", R_hips, off[s])
        R[f"{s}_hip"], R[f"{s}_knee"] = _two_link(hip, ankles[s])
        # flat in stance; in swing the toes drop (up to about 15 deg, in early swing) and
        # come back level for the landing, always above the floor (the drop grows with
        # the square of the swing's progress, as the ankle's lift does, but slower)
        sw = _swing(t, 0.0 if s == "l" else 0.5, g)
        R[f"{s}_ankle"] = _rot("x", 0.5 * np.sin(np.pi * sw) ** 2 * (1.0 - sw))
        R[f"{s}_toe"] = R[f"{s}_ankle"]
    counter = _rot("y", -0.7 * yaw)
    R["spine"] = R_hips @ counter
    R["chest"] = R["spine"]
    R["neck"] = R["chest"]
    R["head"] = _rot("y", 0.0 * t)
    for s, sign in (("l", 1.0), ("r", -1.0)):
        R[f"{s}_collar"] = R["chest"]
        swing = np.deg2rad(18.0) * np.sin(w * t + (0.0 if s == "l" else np.pi))
        down = _rot("z", -sign * np.deg2rad(80.0))
        R[f"{s}_shoulder"] = _rot("x", swing) @ down
        bend = _rot("y", -sign * np.deg2rad(20.0 + 8.0 * np.sin(w * t)))
        R[f"{s}_elbow"] = R[f"{s}_shoulder"] @ bend
        R[f"{s}_wrist"] = R[f"{s}_elbow"]
    head = _rot("y", np.deg2rad(g.heading))
    R = {j: head @ m for j, m in R.items()}
    return {"rotations": R, "hips": hips @ head.T}  # type: ignore[dict-item]


def write_walk_bvh(
    path: str | Path,
    *,
    naming: str = "upleg",
    frames: int = 480,
    fps: float = 120.0,
    gait: Gait | None = None,
) -> Path:
    """Write the walk as a BVH file (Y up, cm) with the joint names of ``naming``."""
    names = NAMINGS[naming]
    motion = walk(frames, fps, gait)
    R = motion["rotations"]
    lines = ["HIERARCHY"]
    children: dict[str | None, list[int]] = {}
    for i, (_, parent, _, _) in enumerate(_SKELETON):
        children.setdefault(parent, []).append(i)
    columns: list[np.ndarray] = []

    def emit(i: int, depth: int) -> None:
        joint, parent, offset, order = _SKELETON[i]
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {names[joint]}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {offset[0]:.4f} {offset[1]:.4f} {offset[2]:.4f}")
        rot = [f"{a}rotation" for a in order]
        local = R[joint] if parent is None else np.swapaxes(R[parent], 1, 2) @ R[joint]
        angles = Rotation.from_matrix(local).as_euler(order, degrees=True)
        if parent is None:
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition {' '.join(rot)}")
            columns.append(motion["hips"])
        else:
            lines.append(f"{pad}  CHANNELS 3 {' '.join(rot)}")
        columns.append(angles)
        for c in children.get(joint, []):
            emit(c, depth + 1)
        if joint in _END_SITES:
            e = _END_SITES[joint]
            lines.extend(
                [
                    f"{pad}  End Site",
                    pad + "  {",
                    f"{pad}    OFFSET {e[0]} {e[1]} {e[2]}",
                    pad + "  }",
                ]
            )
        lines.append(pad + "}")

    emit(0, 0)
    data = np.concatenate(columns, axis=1)
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1.0 / fps:.7f}"]
    lines += [" ".join(f"{v:.5f}" for v in row) for row in data]
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path
