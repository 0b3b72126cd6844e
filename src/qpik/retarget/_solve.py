"""Contact-aware retargeting: one qpik.Controller tick (or a few) per motion frame.

Per frame: every mapped robot frame is a :class:`qpik.FrameTask` on its target; a small
posture task toward the start pose takes up the redundancy; a foot in stance is an exact
:class:`qpik.Contact`, anchored on the floor where the foot is when the stance starts
(its height set to the floor, its orientation to the foot's yaw), so it neither skates
nor sinks while the stance lasts; every foot (and its sole's corners) is kept above the
floor by :class:`FloorLimit`; the joint position and velocity limits (and, optionally, an
acceleration limit) hold at the motion's frame rate, since each tick's period is the
frame time (divided by ``iterations`` when several ticks are taken per frame). The
controller is warm: each frame starts where the last one ended.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mink
import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from .. import _errors
from .._errors import InvalidInput, MotionError

# The ik layer's public classes (qpik.Controller, qpik.FrameTask, ... re-export these;
# the facade itself is above this layer). One block, for the modules' moves of issue 24.
from ..ik.control.controller import Controller
from ..ik.problem.acceleration import AccelerationLimit
from ..ik.problem.contacts import Contact
from ..ik.problem.limits import default_limits
from ..ik.problem.tasks import FrameTask, PostureTask
from ..model.frames import kind_info, resolve_frame
from ..model.robot import load_robot
from ._mapping import Mapping, load_mapping
from ._motion import Motion, Unit, Up, load_motion
from ._targets import Targets, build_targets, release_positions

_SCALAR_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
MIN_TICK_RATE = 120.0
"""Lowest controller tick rate [Hz] of the default number of ticks per frame: a stance
foot's contact holds it to first order per tick, so what it drifts per tick shrinks with
the square of the tick's motion; at 24 Hz one tick per frame lets a planted foot drift
3.2 cm/s on the tests' walk, five ticks under 0.01 cm/s (at 120 Hz, one tick: 0.6 cm/s)."""
WARMUP_TICKS = 80
"""Ticks spent converging to the first frame before the motion starts (fewer than the
controller's stall detection needs to report STUCK on a target that does not move)."""
WARMUP_DT = 0.02
"""Period of the warm-up ticks [s]."""
TASK_GAIN = 1.0
POSTURE_GAIN = 1.0
LM_DAMPING = 1e-3
"""Levenberg-Marquardt damping of the frame tasks: small, since the targets are mostly
reachable and the posture task regularises."""


class FloorLimit(mink.Limit):
    """Points of the feet stay at or above the floor: ``z + J_z dq >= floor``.

    A foot held by a contact is left to the contact (``held[i] = True``): its rows become
    ``0 dq <= 1``, so the number of rows never changes and the two never conflict over
    the rounding of a foot that stands exactly on the floor.

    Args:
        model: The MuJoCo model.
        frames: (name, kind) of each foot frame.
        floor: Floor height [m].
        sole: (length, width) [m] of a sole centred on each frame (its four corners are
            bounded too), or None (the frame's origin only).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        frames: list[tuple[str, str]],
        *,
        floor: float,
        sole: tuple[float, float] | None = None,
    ) -> None:
        self.model = model
        self.floor = float(floor)
        self._frames = [(resolve_frame(model, n, k), kind_info(k)) for n, k in frames]
        self._bodies = [_body_of(model, k, resolve_frame(model, n, k)) for n, k in frames]
        if sole is None:
            self._local = np.zeros((1, 3))
        else:
            hl, hw = 0.5 * sole[0], 0.5 * sole[1]
            self._local = np.array([[hl, hw, 0], [-hl, hw, 0], [-hl, -hw, 0], [hl, -hw, 0.0]])
        n = len(self._frames) * len(self._local)
        self._G = np.zeros((n, model.nv))
        self._h = np.zeros(n)
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self.held = [False] * len(self._frames)
        """Per foot: held by a contact (its rows are inactive)."""

    def points(self, data: mujoco.MjData) -> np.ndarray:
        """(n_feet, n_points, 3) world positions of the bounded points [m]."""
        out = []
        for fid, info in self._frames:
            pos = getattr(data, info.xpos)[fid]
            R = getattr(data, info.xmat)[fid].reshape(3, 3)
            out.append(self._local @ R.T + pos)
        return np.array(out)

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Any:
        """``G dq <= h``: ``-J_z dq <= z - floor`` for every point (a held foot's rows:
        ``0 dq <= 1``). A point ``r`` off the body's origin moves at ``v + w x r``, so one
        body Jacobian per foot gives all its points' rows."""
        del dt
        model, data = self.model, configuration.data
        n = len(self._local)
        for i, (body, pts, held) in enumerate(
            zip(self._bodies, self.points(data), self.held, strict=True)
        ):
            rows = slice(i * n, (i + 1) * n)
            if held:
                self._G[rows] = 0.0
                self._h[rows] = 1.0
                continue
            mujoco.mj_jacBody(model, data, self._jacp, self._jacr, body)
            r = pts - data.xpos[body]
            # z of (v + w x r) = v_z + w_x r_y - w_y r_x
            self._G[rows] = -(
                self._jacp[2] + np.outer(r[:, 1], self._jacr[0]) - np.outer(r[:, 0], self._jacr[1])
            )
            self._h[rows] = pts[:, 2] - self.floor
        return mink.Constraint(G=self._G.copy(), h=self._h.copy())


def _body_of(model: mujoco.MjModel, kind: str, fid: int) -> int:
    """The body a frame (site, geom or body) moves with."""
    if kind == "site":
        return int(model.site_bodyid[fid])
    if kind == "geom":
        return int(model.geom_bodyid[fid])
    return fid


@dataclass
class RetargetResult:
    """A retargeted motion.

    Attributes:
        qpos: (T, nq) the robot's configuration at each frame.
        velocity: (T, nv) the command that reached each frame from the previous one
            [rad/s, m/s] (frame 0: from the warmed-up start).
        fps: Frame rate [Hz].
        qpos_names: Name of each qpos column (nq,).
        joint_names: The model's joint names (njnt,).
        frames: The mapped robot frames (F,).
        feet: The foot frames (n_feet,).
        targets: (T, F, 3) the scaled keypoints the frames follow [m] (before the
            lift-offs are eased: :func:`~qpik.retarget._targets.release_positions`).
        achieved: (T, F, 3) where the frames were [m].
        target_wxyz, achieved_wxyz: (T, F, 4) the same for orientations.
        costs: (F, 2) each frame's position [1/m] and orientation [1/rad] cost.
        stance: (T, n_feet) the foot was in stance (an exact contact).
        foot_points: (T, n_feet, n_points, 3) the feet's floor-bounded points [m].
        statuses: Status name of each frame's last tick.
        scale: Robot length / human length.
        skeleton: (T, K, 3) the human's joints after scaling [m]; human_names, parents.
        solve_time: Wall time of the per-frame loop [s] (warm-up excluded).
        metrics: Filled by :func:`qpik.retarget.metrics.compute_metrics`.
    """

    qpos: np.ndarray
    velocity: np.ndarray
    fps: float
    qpos_names: list[str]
    joint_names: list[str]
    frames: list[str]
    feet: list[str]
    targets: np.ndarray
    achieved: np.ndarray
    target_wxyz: np.ndarray
    achieved_wxyz: np.ndarray
    costs: np.ndarray
    stance: np.ndarray
    foot_points: np.ndarray
    statuses: list[str]
    scale: float
    skeleton: np.ndarray
    human_names: list[str]
    parents: list[int] | None
    solve_time: float
    floor_height: float
    model: mujoco.MjModel = field(repr=False)
    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    vmax: np.ndarray = field(repr=False)
    metrics: dict[str, Any] = field(default_factory=dict)


def qpos_names(model: mujoco.MjModel) -> list[str]:
    """A name for each qpos entry: ``joint`` for hinges and slides, ``joint:x`` ...
    ``joint:qz`` for free joints, ``joint:qw`` ... for balls."""
    out: list[str] = []
    for j in range(model.njnt):
        name = model.joint(j).name or f"joint{j}"
        t = model.jnt_type[j]
        if t == mujoco.mjtJoint.mjJNT_FREE:
            out += [f"{name}:{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
        elif t == mujoco.mjtJoint.mjJNT_BALL:
            out += [f"{name}:{c}" for c in ("qw", "qx", "qy", "qz")]
        else:
            out.append(name)
    return out


def _velocity_limits(robot: Any, mapping: Mapping) -> dict[str, float]:
    """The robot's joint velocity limits, the map's default for the joints it has none."""
    model = robot.model
    given = dict(getattr(robot, "velocity_limits", None) or {})
    out = {}
    for j in range(model.njnt):
        if int(model.jnt_type[j]) in _SCALAR_JOINTS:
            name = model.joint(j).name
            out[name] = float(given.get(name, mapping.velocity))
    return out


def _start_pose(robot: Any, mapping: Mapping, floor_pts: FloorLimit) -> np.ndarray:
    model = robot.model
    keys = [model.key(k).name for k in range(model.nkey)]
    name = mapping.keyframe or getattr(robot, "default_keyframe", None)
    if mapping.keyframe and mapping.keyframe not in keys:
        raise MotionError(
            f"{mapping.source}: robot.keyframe: the robot has no keyframe {mapping.keyframe!r}"
            f"{_errors.did_you_mean(mapping.keyframe, keys)}"
        )
    q = model.key(name).qpos.copy() if name in keys else model.qpos0.copy()
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    data = mujoco.MjData(model)
    if free:
        adr = model.jnt_qposadr[free[0]]
        q[adr : adr + 2] = 0.0
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        q[adr + 2] += mapping.floor_height - floor_pts.points(data)[..., 2].min()
    return q


def _build_controller(
    robot: Any, mapping: Mapping, q0: np.ndarray, floor: FloorLimit, *, solver: str
) -> tuple[Any, list[Any], list[Any]]:
    tasks: list[Any] = [
        FrameTask(
            f.frame,
            f.kind,
            position_cost=f.position_cost,
            orientation_cost=f.orientation_cost,
            gain=TASK_GAIN,
            lm_damping=LM_DAMPING,
        )
        for f in mapping.frames
    ]
    posture = PostureTask(robot.model, cost=mapping.posture_cost, gain=POSTURE_GAIN)
    contacts = [
        Contact(mapping.frame(n).frame, frame_type=mapping.frame(n).kind, active=False)
        for n in mapping.feet
    ]
    limits: list[Any] = default_limits(
        robot.model,
        velocity_limits=_velocity_limits(robot, mapping),
        free_joint_velocity_limit=(mapping.base_linear, mapping.base_angular),
    )
    limits.append(floor)
    if mapping.acceleration is not None:
        limits.append(AccelerationLimit(robot.model, mapping.acceleration))
    ctrl = Controller(
        robot,
        tasks=_levels(mapping, tasks, posture),
        limits=limits,
        constraints=contacts,
        solver=solver,
        q0=q0,
        max_dt=1.0,
    )
    posture.set_target(q0)
    return ctrl, tasks, contacts


def _levels(mapping: Mapping, tasks: list[Any], posture: Any) -> Any:
    """One weighted level, or (frames with ``priority = 1`` in the map) two strict levels."""
    low = [t for f, t in zip(mapping.frames, tasks, strict=True) if f.priority > 0]
    if not low:
        return [*tasks, posture]
    high = [t for f, t in zip(mapping.frames, tasks, strict=True) if f.priority == 0]
    return [high, [*low, posture]]


def _anchor(ctrl: Any, contact: Any, floor: float) -> mink.SE3:
    """The foot's pose put on the floor, level, keeping its position and yaw."""
    T = ctrl.configuration.get_transform_frame_to_world(contact.frame_name, contact.frame_type)
    R = T.rotation().as_matrix()
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    p = T.translation().copy()
    p[2] = floor
    return mink.SE3.from_rotation_and_translation(mink.SO3.from_rpy_radians(0.0, 0.0, yaw), p)


def retarget(
    motion: str | Path | Motion,
    robot: Any,
    mapping: str | Path | Mapping,
    *,
    iterations: int | None = None,
    solver: str = "native",
    up: Up = "auto",
    unit: Unit = "auto",
    progress: Callable[[int, int], None] | None = None,
) -> RetargetResult:
    """Retarget a human motion onto a robot.

    Args:
        motion: A ``.bvh`` or keypoint ``.npz`` file, or a :class:`Motion`.
        robot: A shipped robot name, an MJCF path, or a ``qpik.Robot``.
        mapping: A map file, a shipped map's name (``"cmu_upleg"``), or a :class:`Mapping`.
        iterations: Controller ticks per frame (each of period ``1 / (fps iterations)``);
            None: enough for a tick rate of at least :data:`MIN_TICK_RATE` (one at 120 Hz,
            five at 24 Hz).
        solver: The QP backend.
        up, unit: The BVH file's up axis and length unit ("auto": guessed, see
            :func:`load_motion`).
        progress: Called as ``progress(done, total)`` after each frame.

    Returns:
        The :class:`RetargetResult`, with its metrics computed.

    Raises:
        MotionError: A malformed motion or map, or a map that does not fit the motion.
        FrameNotFound, ModelError: The map names frames the robot lacks, a bad robot.
    """
    if iterations is not None and (
        isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1
    ):
        raise InvalidInput(f"iterations must be a positive integer or None, got {iterations!r}")
    from .._version import __version__  # noqa: F401  (keeps the base layer import explicit)
    from ._metrics import compute_metrics

    rob = load_robot(robot) if isinstance(robot, str | Path) else robot
    robot_name = Path(str(robot)).stem if isinstance(robot, str | Path) else None
    mot = load_motion(motion, up=up, unit=unit) if not isinstance(motion, Motion) else motion
    mp = mapping if isinstance(mapping, Mapping) else load_mapping(mapping, robot=robot_name)
    model = rob.model
    targets = build_targets(mot, mp, model)
    foot_frames = [(mp.frame(n).frame, mp.frame(n).kind) for n in mp.feet]
    floor = FloorLimit(model, foot_frames, floor=mp.floor_height, sole=mp.sole)
    q0 = _start_pose(rob, mp, floor)
    ctrl, tasks, contacts = _build_controller(rob, mp, q0, floor, solver=solver)
    if iterations is None:
        iterations = max(1, math.ceil(MIN_TICK_RATE / mot.fps - 1e-9))
    result = _run(ctrl, tasks, contacts, floor, targets, mot, mp, iterations, progress)
    result.model = model
    compute_metrics(result)
    return result


class _TargetSetter:
    """Sets the frame tasks' targets of a motion frame.

    The targets were checked finite when they were built (:func:`build_targets`), so they
    are written into each task's own target pose in place (set once through mink's
    ``FrameTask.set_target``), not through qpik's validating setter, whose checks cost
    more than the solve here. A frame without an orientation
    cost gets its current orientation as its rotation target: mink's frame error is the
    SE(3) logarithm, whose translation part depends on the rotation error, so an
    arbitrary rotation target would let the frame's rotation seem to move its origin.
    """

    def __init__(
        self,
        tasks: list[Any],
        targets: Targets,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        mapping: Mapping,
    ) -> None:
        self.tasks = tasks
        self.targets = targets
        self.free = [
            (k, getattr(data, kind_info(f.kind).xmat)[resolve_frame(model, f.frame, f.kind)])
            for k, f in enumerate(mapping.frames)
            if f.orientation_cost == 0.0
        ]
        self._pose = np.empty((len(tasks), 7))

    def __call__(self, t: int) -> None:
        pose = self._pose
        pose[:, :4] = self.targets.wxyz[t]
        pose[:, 4:] = self.targets.positions[t]
        for k, xmat in self.free:
            mujoco.mju_mat2Quat(pose[k, :4], xmat)
        for k, task in enumerate(self.tasks):
            target = task.transform_target_to_world
            if target is None:  # first call: the task gets its own SE3, written in place after
                mink.FrameTask.set_target(task, mink.SE3(pose[k].copy()))
            else:
                target.wxyz_xyz[:] = pose[k]


def _run(
    ctrl: Any,
    tasks: list[Any],
    contacts: list[Any],
    floor: FloorLimit,
    targets: Targets,
    motion: Motion,
    mapping: Mapping,
    iterations: int,
    progress: Callable[[int, int], None] | None,
) -> RetargetResult:
    model = ctrl.model
    T, F = targets.positions.shape[:2]
    dt = 1.0 / motion.fps / iterations
    data = ctrl.configuration.data
    frame_ids = [(resolve_frame(model, f.frame, f.kind), kind_info(f.kind)) for f in mapping.frames]
    followed = dataclasses.replace(targets, positions=release_positions(targets, mapping))
    set_targets = _TargetSetter(tasks, followed, model, data, mapping)
    for _ in range(WARMUP_TICKS):
        set_targets(0)
        ctrl.step(dt=WARMUP_DT)
    qpos = np.empty((T, model.nq))
    vel = np.zeros((T, model.nv))
    achieved = np.empty((T, F, 3))
    achieved_R = np.empty((T, F, 9))
    pts = np.empty((T, len(contacts), *floor.points(data).shape[1:]))
    statuses: list[str] = []
    in_stance = [False] * len(contacts)
    start = time.perf_counter()
    for t in range(T):
        set_targets(t)
        for i, contact in enumerate(contacts):
            now = bool(targets.stance[t, i])
            if now and not in_stance[i]:
                contact.active = True
                contact.set_anchor(_anchor(ctrl, contact, mapping.floor_height))
            elif not now and in_stance[i]:
                contact.active = False
            in_stance[i] = floor.held[i] = now
        v = np.zeros(model.nv)
        res = None
        for it in range(iterations):
            if it:
                set_targets(t)  # the free frames' rotation targets where they are now
            res = ctrl.step(dt=dt)
            v += res.velocity
        assert res is not None
        vel[t] = v / iterations
        statuses.append(res.status.name)
        qpos[t] = ctrl.q
        for k, (fid, info) in enumerate(frame_ids):
            achieved[t, k] = getattr(data, info.xpos)[fid]
            achieved_R[t, k] = getattr(data, info.xmat)[fid]
        pts[t] = floor.points(data)
        if progress is not None:
            progress(t + 1, T)
    elapsed = time.perf_counter() - start
    lower, upper = _ranges(model)
    vlim = _velocity_limits(ctrl.robot or _Bare(model), mapping)
    vmax = np.full(model.nv, np.inf)
    for name, value in vlim.items():
        vmax[model.jnt_dofadr[model.joint(name).id]] = value
    return RetargetResult(
        qpos=qpos,
        velocity=vel,
        fps=motion.fps,
        qpos_names=qpos_names(model),
        joint_names=[model.joint(j).name for j in range(model.njnt)],
        frames=[f.frame for f in mapping.frames],
        feet=list(mapping.feet),
        targets=targets.positions.copy(),
        achieved=achieved,
        target_wxyz=targets.wxyz,
        achieved_wxyz=Rotation.from_matrix(achieved_R.reshape(-1, 3, 3))
        .as_quat(scalar_first=True)
        .reshape(T, F, 4),
        costs=np.array([[f.position_cost, f.orientation_cost] for f in mapping.frames]),
        stance=targets.stance,
        foot_points=pts,
        statuses=statuses,
        scale=targets.scale,
        skeleton=targets.skeleton,
        human_names=list(motion.names),
        parents=None if motion.parents is None else list(motion.parents),
        solve_time=elapsed,
        floor_height=mapping.floor_height,
        model=model,
        lower=lower,
        upper=upper,
        vmax=vmax,
    )


@dataclass
class _Bare:
    model: mujoco.MjModel


def _ranges(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(nq,) lower and upper position bounds (inf where unlimited)."""
    lo = np.full(model.nq, -np.inf)
    hi = np.full(model.nq, np.inf)
    for j in range(model.njnt):
        if model.jnt_limited[j] and int(model.jnt_type[j]) in _SCALAR_JOINTS:
            a = model.jnt_qposadr[j]
            lo[a], hi[a] = model.jnt_range[j]
    return lo, hi
