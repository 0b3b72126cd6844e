"""From a human motion to the robot's per-frame targets: scale, heading, stance.

Every human point ``p`` becomes ``p' = s Rz (p - o) + [0, 0, floor]``: ``Rz`` turns the
human's heading at frame 0 (from the hips) to +x, ``o`` is the root's position at frame 0
on the human's floor, and ``s`` is the map's scale, or the ratio of the legs' lengths down
to the floor: the robot's (the chain of bodies ``robot.leg`` at ``qpos0``, plus the height
of its last body above the foot frame) over the human's (the chain of joints ``human.leg``
in the rest pose, plus the height of its last joint above the rest pose's lowest point).

A frame with a ``limb`` (a hand, an elbow) follows its keypoint relative to the limb's
root, rescaled to the robot's limb length, from where the robot's root body (its
shoulder) would be with the ``via`` frame (the pelvis) on its target: the robot's torso
is not the human's scaled, and a hand placed from the human's shoulder would ask a
robot with a shorter torso to bend its elbow. The root is taken from the targets, not
from the robot's state, so no target depends on the solution (a feedback that makes
the arms jitter).

A foot frame (a sole) follows its human joint (an ankle) that much lower: the ankle's
rest height above the rest pose's lowest point, scaled; and, where the frame sits ahead of
(or beside) its robot ankle (a sole-centre site on the ankle's body), that much further
on, turned with the foot's target orientation, so that the robot's ankle, not its sole
centre, comes over the human's ankle. Without it the robot's ankles trail the human's by
the sole offset (3.5-4 cm on the humanoid and the G1): the trailing leg nears full
extension at the end of each stance, its knee straightens fast toward the singular
straight pose, the pelvis lags its target there and catches up once the foot leaves the
floor, and the other (stance) knee's command dips through zero each step (measured:
5.75 sign changes/s on the tests' walk against the source's 3.75; 4.0 with the offset).
The human's floor is where the feet then reach their lowest over the motion. Orientations
become ``Rz R_world_joint R_joint_frame``, with the map's rotation offset
``R_joint_frame`` (or the one the two rest poses give).

A foot is in stance on a frame when its target is within ``stance.height`` of the floor
and moves slower than ``stance.speed`` (central differences); runs of stance or swing
shorter than :data:`MIN_RUN` frames are merged into their neighbours, so one noisy frame
does not release or plant a foot.

A lift-off is eased (:func:`release_positions`, the targets the solve follows; the metrics
compare with the unchanged ones): by the frame a foot leaves stance its target has already
moved a little from where the stance held it (under the speed threshold), and the free foot
would catch that up in one tick; over the first :data:`RELEASE_FRAMES` swing frames the
target starts from the held position instead and reaches its own by a cosine blend. On a
slower walk (0.8 m/s) the swing knee's command otherwise wiggles through zero at each
lift-off (7.25 sign changes/s against the source's 5.75; 5.75 eased).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from .._errors import MotionError
from ..model.frames import kind_info, resolve_frame
from ._mapping import Mapping
from ._motion import Motion

MIN_RUN = 3
"""Shortest run of stance or swing frames kept [frames]."""
RELEASE_FRAMES = 3
"""Frames over which a foot's target leaves its stance position after a lift-off."""


@dataclass(frozen=True)
class Targets:
    """The robot's targets for every frame.

    Attributes:
        positions: (T, F, 3) target position of each mapped frame [m].
        wxyz: (T, F, 4) target orientation (unit quaternion), meaningful where the frame
            has an orientation cost.
        stance: (T, n_feet) a foot is in stance.
        scale: The scale used (robot / human).
        skeleton: (T, K, 3) every human joint after the same transform [m] (for plots).
    """

    positions: np.ndarray
    wxyz: np.ndarray
    stance: np.ndarray
    scale: float
    skeleton: np.ndarray


def _yaw(vec: np.ndarray) -> float:
    return float(np.arctan2(vec[1], vec[0]))


def _heading(left: np.ndarray, right: np.ndarray) -> float:
    """Heading [rad] of a body whose left and right hips are at ``left``, ``right``."""
    d = left - right
    return _yaw(np.array([d[1], -d[0]]))  # forward = left x up


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _chain_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def robot_rest(model: mujoco.MjModel) -> mujoco.MjData:
    """The robot at ``qpos0`` with its kinematics computed."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    return data


def auto_scale(motion: Motion, mapping: Mapping, model: mujoco.MjModel) -> float:
    """Robot leg length (bodies ``robot.leg`` at ``qpos0``) over the human's (joints
    ``human.leg`` in the rest pose)."""
    where = f"{mapping.source}: human.leg: "
    ids_h = [motion.index(j, where=where) for j in mapping.human_leg]
    human = _chain_length(motion.rest[ids_h]) + motion.rest[ids_h[-1], 2] - motion.rest[:, 2].min()
    data = robot_rest(model)
    ids = []
    for name in mapping.robot_leg:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise MotionError(f"{mapping.source}: robot.leg: the robot has no body {name!r}")
        ids.append(bid)
    foot = mapping.frame(mapping.feet[0])
    sole_z = getattr(data, kind_info(foot.kind).xpos)[resolve_frame(model, foot.frame, foot.kind)][
        2
    ]
    robot = _chain_length(data.xpos[ids]) + data.xpos[ids[-1], 2] - sole_z
    if human <= 1e-6 or robot <= 1e-6:
        raise MotionError(
            f"{mapping.source}: a leg chain of zero length (human {human}, robot {robot})"
        )
    return robot / human


def _limb(
    motion: Motion,
    mapping: Mapping,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    f: Any,
    skeleton: np.ndarray,
    positions: np.ndarray,
    wxyz: np.ndarray,
    k: int,
    scale: float,
) -> np.ndarray:
    """(T, 3) the target of frame ``k`` (which has a ``limb``): its keypoint relative to
    the limb's root, rescaled to the robot's limb length, from the robot's limb root as
    the ``via`` frame's target pose carries it (see the module docstring)."""
    human, robot, via = f.limb
    where = f"{mapping.source}: frames.{f.frame}.limb: "
    ids = [motion.index(j, where=where) for j in human]
    bodies = []
    for name in robot:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise MotionError(f"{where}the robot has no body {name!r}")
        bodies.append(bid)
    ratio = _chain_length(data.xpos[bodies]) / (scale * _chain_length(motion.rest[ids]))
    v = next(i for i, g in enumerate(mapping.frames) if g.frame == via)
    carrier = mapping.frames[v]
    info = kind_info(carrier.kind)
    cid = resolve_frame(model, carrier.frame, carrier.kind)
    R_rest = np.asarray(getattr(data, info.xmat)[cid]).reshape(3, 3)
    offset = R_rest.T @ (data.xpos[bodies[0]] - getattr(data, info.xpos)[cid])  # in via's axes
    R_via = Rotation.from_quat(wxyz[:, v], scalar_first=True).as_matrix()
    root = positions[:, v] + R_via @ offset
    return root + ratio * (positions[:, k] - skeleton[:, ids[0]])


def _frame_pose(model: mujoco.MjModel, data: mujoco.MjData, name: str, kind: str) -> np.ndarray:
    """``R_world_frame`` (3, 3) of a robot frame."""
    info = kind_info(kind)
    fid = resolve_frame(model, name, kind)
    return np.asarray(getattr(data, info.xmat)[fid]).reshape(3, 3).copy()


def _sole_shift(model: mujoco.MjModel, rest: mujoco.MjData, f: Any, wxyz: np.ndarray) -> np.ndarray:
    """(T, 3) horizontal offset from a foot frame (a sole site ahead of its ankle) to its
    robot ankle (the frame's body), turned with the frame's target orientation: subtracted
    from the frame's target, it puts the robot's ankle, not its sole centre, over the
    human's ankle (see the module docstring)."""
    info = kind_info(f.kind)
    fid = resolve_frame(model, f.frame, f.kind)
    body = fid if f.kind == "body" else int(getattr(model, f"{f.kind}_bodyid")[fid])
    R0 = np.asarray(getattr(rest, info.xmat)[fid]).reshape(3, 3)
    ankle = R0.T @ (rest.xpos[body] - getattr(rest, info.xpos)[fid])  # in the frame's axes
    behind = R0 @ np.array([ankle[0], ankle[1], 0.0])  # ankle minus frame, world, at qpos0
    if f.orientation_cost == 0.0:  # no orientation target: the heading of frame 0 (+x)
        shift = np.tile(behind, (wxyz.shape[0], 1))
    else:
        R = Rotation.from_quat(wxyz, scalar_first=True).as_matrix() @ R0.T
        shift = R @ behind
    shift[:, 2] = 0.0
    return shift


def _stance(height: np.ndarray, speed: np.ndarray, mapping: Mapping) -> np.ndarray:
    raw = (height < mapping.stance_height) & (speed < mapping.stance_speed)
    out = raw.copy()
    for foot in range(raw.shape[1]):
        col = out[:, foot]
        for value in (True, False):  # drop short stance runs, then fill short swing gaps
            runs = np.flatnonzero(np.diff(np.r_[-1, col.astype(int), -1]) != 0)
            for a, b in itertools.pairwise(runs):
                if col[a] == value and b - a < MIN_RUN and a > 0 and b < len(col):
                    col[a:b] = not value
        out[:, foot] = col
    return out


def build_targets(motion: Motion, mapping: Mapping, model: mujoco.MjModel) -> Targets:
    """The per-frame targets of the mapped robot frames (see the module docstring).

    Raises:
        MotionError: The map names a joint the motion lacks, or a frame's orientation is
            mapped on a motion without orientations.
        FrameNotFound: The map names a robot frame the model lacks.
    """
    src = f"{mapping.source}: "
    idx = [
        [motion.index(j, where=f"{src}frames.{f.frame}: ") for j in f.joints]
        for f in mapping.frames
    ]
    left = motion.index(mapping.left_hip, where=f"{src}human.left_hip: ")
    right = motion.index(mapping.right_hip, where=f"{src}human.right_hip: ")
    scale = mapping.scale if mapping.scale is not None else auto_scale(motion, mapping, model)
    P = motion.positions
    pts = np.stack([P[:, i].mean(axis=1) for i in idx], axis=1)  # (T, F, 3)
    feet = [next(k for k, f in enumerate(mapping.frames) if f.frame == n) for n in mapping.feet]
    Rz = _rz(-_heading(P[0, left], P[0, right]))
    ankle = np.array([motion.rest[idx[k], 2].mean() for k in feet]) - motion.rest[:, 2].min()
    floor_h = (pts[:, feet, 2] - ankle).min()
    origin = np.array([P[0, idx[0][0], 0], P[0, idx[0][0], 1], floor_h])
    lift = np.array([0.0, 0.0, mapping.floor_height])
    positions = scale * (pts - origin) @ Rz.T + lift
    positions[:, feet, 2] -= scale * ankle
    skeleton = scale * (P - origin) @ Rz.T + lift
    T, F = pts.shape[:2]
    wxyz = np.tile([1.0, 0.0, 0.0, 0.0], (T, F, 1))
    rest = robot_rest(model)
    rest_yaw = _heading(motion.rest[left], motion.rest[right])
    for k, (f, ids) in enumerate(zip(mapping.frames, idx, strict=True)):
        R_rest_frame = _frame_pose(model, rest, f.frame, f.kind)  # FrameNotFound if unknown
        if f.orientation_cost == 0.0:
            continue
        if motion.orientations is None:
            raise MotionError(
                f"{src}frames.{f.frame}: orientation_cost > 0 but {motion.source} has no "
                "orientations (keypoints without 'orientations'): set it to 0"
            )
        R_world_joint = Rotation.from_quat(motion.orientations[:, ids[0]], scalar_first=True)
        if f.rotation_offset is None:
            rest_q = (
                motion.rest_orientations[ids[0]]
                if motion.rest_orientations is not None
                else [1, 0, 0, 0]
            )
            R_rest_joint = Rotation.from_matrix(_rz(-rest_yaw)) * Rotation.from_quat(
                rest_q, scalar_first=True
            )
            R_joint_frame = R_rest_joint.inv() * Rotation.from_matrix(R_rest_frame)
        else:
            R_joint_frame = Rotation.from_quat(f.rotation_offset, scalar_first=True)
        R = (Rotation.from_matrix(Rz) * R_world_joint * R_joint_frame).as_matrix()
        if f.flat:
            yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
            R = Rotation.from_euler("z", yaw[:, None]).as_matrix()
        wxyz[:, k] = Rotation.from_matrix(R).as_quat(scalar_first=True)

    for k in feet:
        positions[:, k] -= _sole_shift(model, rest, mapping.frames[k], wxyz[:, k])
    for k, f in enumerate(mapping.frames):
        if f.limb is not None:
            positions[:, k] = _limb(
                motion, mapping, model, rest, f, skeleton, positions, wxyz, k, scale
            )
    foot_pos = positions[:, feet]
    dt = 1.0 / motion.fps
    vel = np.gradient(foot_pos, dt, axis=0) if T > 1 else np.zeros_like(foot_pos)
    stance = _stance(foot_pos[..., 2] - mapping.floor_height, np.linalg.norm(vel, axis=2), mapping)
    return Targets(
        positions=positions,
        wxyz=wxyz,
        stance=stance,
        scale=scale,
        skeleton=skeleton,
    )


def release_positions(
    targets: Targets, mapping: Mapping, frames: int = RELEASE_FRAMES
) -> np.ndarray:
    """(T, F, 3) the target positions with each lift-off eased (see the module docstring):
    on the ``j``-th swing frame after a stance (j = 0 .. ``frames`` - 1), the foot's target
    is moved by ``w_j (p_hold - p_last)``, ``p_hold`` the stance's first target on the
    floor, ``p_last`` its last, ``w_j = (1 + cos(pi (j + 1) / (frames + 1))) / 2``."""
    P = targets.positions.copy()
    T = P.shape[0]
    w = 0.5 * (1.0 + np.cos(np.pi * np.arange(1, frames + 1) / (frames + 1)))
    for i, name in enumerate(mapping.feet):
        k = next(j for j, f in enumerate(mapping.frames) if f.frame == name)
        st = targets.stance[:, i]
        start = 0
        for b in range(1, T):
            if st[b] and not st[b - 1]:
                start = b
            elif st[b - 1] and not st[b]:
                hold = targets.positions[start, k].copy()
                hold[2] = mapping.floor_height
                offset = hold - targets.positions[b - 1, k]
                n = min(frames, T - b)
                swing = np.flatnonzero(st[b : b + n])
                n = int(swing[0]) if swing.size else n
                P[b : b + n, k] += w[:n, None] * offset
    return P
