"""The retargeting map: which human joint each robot frame follows, and how.

A map is a TOML file (shipped ones: ``models/<robot>/retarget_<naming>.toml``)::

    scale = "auto"            # or a number: robot length / human length
    [human]
    left_hip = "LeftUpLeg"    # the hips set the heading of frame 0 (the robot faces +x)
    right_hip = "RightUpLeg"
    leg = ["LeftUpLeg", "LeftLeg", "LeftFoot"]      # hip -> knee -> ankle, for "auto"
    [robot]
    leg = ["left_hip_pitch_link", "left_knee_link", "left_ankle_roll_link"]  # bodies
    keyframe = "stand"        # start pose (optional)
    posture_cost = 0.01       # [1/rad] regularisation toward the start pose
    [feet]
    frames = ["left_foot", "right_foot"]   # robot frames of [frames.*] that are feet
    floor_height = 0.0        # [m]
    sole = [0.18, 0.07]       # [m] length, width (optional): corners kept above the floor
    [stance]
    height = 0.03             # [m] foot keypoint above the floor (after scaling)
    speed = 0.35              # [m/s] foot keypoint speed (after scaling)
    [limits]
    velocity = 20.0           # [rad/s] joints the robot gives no velocity limit
    acceleration = 0          # [rad/s^2], 0: none
    base_linear = 5.0         # [m/s] floating-base speed bound
    base_angular = 12.0       # [rad/s] floating-base angular speed bound
    [frames.left_foot]        # a robot frame, by name
    type = "site"             # "site", "body" or "geom"
    joint = "LeftFoot"        # or joints = ["A", "B"]: their midpoint
    position_cost = 10.0      # [1/m]
    orientation_cost = 1.0    # [1/rad]
    rotation_offset = "rest"  # "rest", or [w, x, y, z]: R_joint_frame
    flat = true               # orientation target: the yaw only (feet)
    [frames.left_wrist_pitch_link]
    joint = "LeftHand"
    limb.human = ["LeftArm", "LeftForeArm", "LeftHand"]
    limb.robot = ["left_shoulder_pitch_link", "left_elbow_link", "left_wrist_pitch_link"]
    limb.via = "pelvis"       # the frame whose target pose carries the limb's root

A ``limb`` moves the target to ``c + r (p' - p'_root)``: ``p'_root`` is the (scaled) limb's
first joint, ``r`` the robot's limb length (its bodies at ``qpos0``) over the scaled
human's (its joints in the rest pose), and ``c`` where the robot's first limb body would be
if the ``via`` frame were on its target (the body's offset from that frame at ``qpos0``).
Without it an arm longer than the robot's (after the leg-based scale) asks for a hand the
robot cannot reach, stretching the arm into its singular straight pose; and a hand placed
from the human's (scaled) shoulder asks a robot with a shorter torso to bend its elbow.

``rotation_offset = "rest"`` takes ``R_joint_frame`` from the two rest poses (the human's
rest pose, the robot at ``qpos0``): right for frames whose rest poses agree (pelvis, torso,
feet), wrong for arms (a T-pose against arms down): give those a quaternion, or no
orientation cost.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import MotionError, did_you_mean
from ..model.frames import FrameKind
from ..model.resources import data_dir

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_KINDS = tuple(k.value for k in FrameKind)
_TOP = {"scale", "human", "robot", "feet", "stance", "limits", "frames"}

MAX_VALUE = 1e6
"""Largest accepted cost, length [m], speed [m/s or rad/s] or threshold of a map: beyond it
no map means anything, and squares of it would overflow the solve."""
MAX_SCALE = 100.0
"""Largest accepted scale (robot length over human length)."""
_TABLES: dict[str, set[str]] = {
    "human": {"left_hip", "right_hip", "leg"},
    "robot": {"leg", "keyframe", "posture_cost"},
    "feet": {"frames", "floor_height", "sole"},
    "stance": {"height", "speed"},
    "limits": {"velocity", "acceleration", "base_linear", "base_angular"},
}
_FRAME_KEYS = {
    "type",
    "joint",
    "joints",
    "position_cost",
    "orientation_cost",
    "rotation_offset",
    "flat",
    "limb",
    "priority",
}


@dataclass(frozen=True)
class FrameMap:
    """One robot frame and the human joint(s) it follows.

    Attributes:
        frame: Robot frame name.
        kind: "site", "body" or "geom".
        joints: One human joint, or two (their midpoint).
        position_cost: [1/m].
        orientation_cost: [1/rad] (0: position only).
        rotation_offset: ``R_joint_frame`` as wxyz, or None for "rest".
        flat: Follow only the yaw of the joint's orientation.
        limb: (human joints, robot bodies, carrier frame) of the limb the frame ends, or
            None: the target is then rescaled along the limb from its first joint to the
            robot's limb length, from the robot's limb root as the carrier frame's target
            pose carries it.
        priority: 0 (the first level) or 1 (a strict lower level, solved in the freedom
            the first leaves, with the posture task).
    """

    frame: str
    kind: str
    joints: tuple[str, ...]
    position_cost: float
    orientation_cost: float
    rotation_offset: np.ndarray | None
    flat: bool
    limb: tuple[tuple[str, ...], tuple[str, ...], str] | None = None
    priority: int = 0


@dataclass(frozen=True)
class Mapping:
    """A parsed retargeting map (the module docstring describes the file).

    Attributes:
        frames: The mapped robot frames.
        feet: Names (among ``frames``) of the feet.
        scale: Robot length / human length, or None for "auto".
        left_hip, right_hip: Human joints that give the heading.
        human_leg, robot_leg: Chains (human joints, robot bodies) whose lengths give "auto".
        floor_height: [m].
        sole: (length, width) [m] of each foot's sole, or None.
        stance_height: [m]; stance_speed: [m/s].
        keyframe: Start keyframe, or None (the robot's default, else qpos0).
        posture_cost: [1/rad].
        velocity: Default joint velocity limit [rad/s].
        acceleration: Joint acceleration limit [rad/s^2], or None.
        base_linear, base_angular: Floating-base speed bounds [m/s], [rad/s].
        source: The file (for messages).
    """

    frames: tuple[FrameMap, ...]
    feet: tuple[str, ...]
    scale: float | None
    left_hip: str
    right_hip: str
    human_leg: tuple[str, ...]
    robot_leg: tuple[str, ...]
    floor_height: float
    sole: tuple[float, float] | None
    stance_height: float
    stance_speed: float
    keyframe: str | None
    posture_cost: float
    velocity: float
    acceleration: float | None
    base_linear: float
    base_angular: float
    source: str

    def frame(self, name: str) -> FrameMap:
        """The entry of robot frame ``name``."""
        return next(f for f in self.frames if f.frame == name)


class _Reader:
    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, key: str, what: str) -> MotionError:
        return MotionError(f"{self.source}: {key}: {what}")

    def keys(self, table: dict[str, Any], allowed: set[str], where: str) -> None:
        for key in table:
            if key not in allowed:
                raise self.error(
                    f"{where}{key}", f"unknown key{did_you_mean(key, sorted(allowed))}"
                )

    def number(
        self, value: Any, key: str, *, positive: bool = False, high: float = MAX_VALUE
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"must be a number, got {value!r}")
        x = float(value)
        if not math.isfinite(x) or x < 0.0 or (positive and x == 0.0):
            raise self.error(
                key, f"must be {'positive' if positive else '>= 0'} and finite, got {value!r}"
            )
        if x > high:
            raise self.error(key, f"must be at most {high:g}, got {value!r}")
        return x

    def name(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.error(key, f"must be a non-empty name, got {value!r}")
        return value

    def names(self, value: Any, key: str, *, n: tuple[int, int] = (1, 100)) -> tuple[str, ...]:
        if not isinstance(value, list) or not (n[0] <= len(value) <= n[1]):
            raise self.error(key, f"must be a list of {n[0]} to {n[1]} names, got {value!r}")
        return tuple(self.name(v, f"{key}[{i}]") for i, v in enumerate(value))

    def table(self, doc: dict[str, Any], key: str) -> dict[str, Any]:
        value = doc.get(key, {})
        if not isinstance(value, dict):
            raise self.error(key, "must be a table")
        self.keys(value, _TABLES[key], f"{key}.")
        return value


def _frame(r: _Reader, name: str, t: Any, doc_frames: dict[str, Any]) -> FrameMap:
    where = f"frames.{name}"
    if not isinstance(t, dict):
        raise r.error(where, "must be a table")
    r.keys(t, _FRAME_KEYS, f"{where}.")
    kind = t.get("type", "body")
    if kind not in _KINDS:
        raise r.error(f"{where}.type", f"must be one of {', '.join(_KINDS)}, got {kind!r}")
    if ("joint" in t) == ("joints" in t):
        raise r.error(where, "give exactly one of 'joint' (a name) or 'joints' (two names)")
    joints = (
        (r.name(t["joint"], f"{where}.joint"),)
        if "joint" in t
        else r.names(t["joints"], f"{where}.joints", n=(2, 2))
    )
    offset = t.get("rotation_offset", "rest")
    wxyz = None
    if offset != "rest":
        if not (isinstance(offset, list) and len(offset) == 4):
            raise r.error(
                f"{where}.rotation_offset", f"must be 'rest' or [w, x, y, z], got {offset!r}"
            )
        wxyz = np.array([r.number(abs(v), f"{where}.rotation_offset") * np.sign(v) for v in offset])
        norm = float(np.linalg.norm(wxyz))
        if norm < 1e-9:
            raise r.error(f"{where}.rotation_offset", "zero quaternion")
        wxyz = wxyz / norm
    flat = t.get("flat", False)
    if not isinstance(flat, bool):
        raise r.error(f"{where}.flat", f"must be true or false, got {flat!r}")
    limb = None
    if "limb" in t:
        lt = t["limb"]
        if not isinstance(lt, dict) or not {"human", "robot"} <= set(lt) <= {
            "human",
            "robot",
            "via",
        }:
            raise r.error(
                f"{where}.limb",
                "must be {{ human = [joints...], robot = [bodies...], via = frame }}",
            )
        h = r.names(lt["human"], f"{where}.limb.human", n=(2, 6))
        b = r.names(lt["robot"], f"{where}.limb.robot", n=(2, 6))
        via = r.name(lt.get("via", next(iter(doc_frames))), f"{where}.limb.via")
        if via not in doc_frames:
            raise r.error(f"{where}.limb.via", f"{via!r} is not a mapped frame")
        limb = (h, b, via)
    priority = t.get("priority", 0)
    if priority not in (0, 1) or isinstance(priority, bool):
        raise r.error(f"{where}.priority", f"must be 0 or 1, got {priority!r}")
    return FrameMap(
        priority=priority,
        limb=limb,
        frame=name,
        kind=kind,
        joints=joints,
        position_cost=r.number(t.get("position_cost", 1.0), f"{where}.position_cost"),
        orientation_cost=r.number(t.get("orientation_cost", 0.0), f"{where}.orientation_cost"),
        rotation_offset=wxyz,
        flat=flat,
    )


def loads_mapping(text: str, *, source: str = "<map>") -> Mapping:
    """Parse a map from TOML text (see :func:`load_mapping`)."""
    r = _Reader(source)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise MotionError(f"{source}: not valid TOML: {err}") from None
    r.keys(doc, _TOP, "")
    human, robot = r.table(doc, "human"), r.table(doc, "robot")
    feet, stance, limits = r.table(doc, "feet"), r.table(doc, "stance"), r.table(doc, "limits")
    for table, key in ((human, "left_hip"), (human, "right_hip"), (feet, "frames")):
        if key not in table:
            raise r.error(f"{'human' if table is human else 'feet'}.{key}", "missing")
    frames_doc = doc.get("frames")
    if not isinstance(frames_doc, dict) or not frames_doc:
        raise r.error("frames", "missing: give one [frames.<robot frame>] table per frame")
    frames = tuple(_frame(r, name, t, frames_doc) for name, t in frames_doc.items())
    foot_names = r.names(feet["frames"], "feet.frames", n=(1, 4))
    for i, foot in enumerate(foot_names):
        if foot not in frames_doc:
            raise r.error(f"feet.frames[{i}]", f"{foot!r} has no [frames.{foot}] table")
    scale_value = doc.get("scale", "auto")
    scale = (
        None
        if scale_value == "auto"
        else r.number(scale_value, "scale", positive=True, high=MAX_SCALE)
    )
    human_leg = r.names(human.get("leg", []), "human.leg", n=(2, 8)) if scale is None else ()
    robot_leg = r.names(robot.get("leg", []), "robot.leg", n=(2, 8)) if scale is None else ()
    sole = None
    if "sole" in feet:
        s = feet["sole"]
        if not (isinstance(s, list) and len(s) == 2):
            raise r.error("feet.sole", f"must be [length, width] [m], got {s!r}")
        sole = (
            r.number(s[0], "feet.sole[0]", positive=True),
            r.number(s[1], "feet.sole[1]", positive=True),
        )
    accel = r.number(limits.get("acceleration", 0.0), "limits.acceleration")
    floor = feet.get("floor_height", 0.0)
    if (
        isinstance(floor, bool)
        or not isinstance(floor, int | float)
        or not (math.isfinite(floor) and abs(floor) <= MAX_VALUE)
    ):
        raise r.error(
            "feet.floor_height",
            f"must be a finite number [m] of at most {MAX_VALUE:g}, got {floor!r}",
        )
    keyframe = robot.get("keyframe")
    return Mapping(
        frames=frames,
        feet=foot_names,
        scale=scale,
        left_hip=r.name(human["left_hip"], "human.left_hip"),
        right_hip=r.name(human["right_hip"], "human.right_hip"),
        human_leg=human_leg,
        robot_leg=robot_leg,
        floor_height=float(floor),
        sole=sole,
        stance_height=r.number(stance.get("height", 0.03), "stance.height", positive=True),
        stance_speed=r.number(stance.get("speed", 0.35), "stance.speed", positive=True),
        keyframe=None if keyframe is None else r.name(keyframe, "robot.keyframe"),
        posture_cost=r.number(robot.get("posture_cost", 1e-2), "robot.posture_cost"),
        velocity=r.number(limits.get("velocity", 20.0), "limits.velocity", positive=True),
        acceleration=accel or None,
        base_linear=r.number(limits.get("base_linear", 5.0), "limits.base_linear", positive=True),
        base_angular=r.number(
            limits.get("base_angular", 12.0), "limits.base_angular", positive=True
        ),
        source=source,
    )


def load_mapping(path: str | Path, *, robot: str | None = None) -> Mapping:
    """Read a map file.

    Args:
        path: A TOML file, or the name of a map shipped with robot ``robot``
            (``"cmu_upleg"`` is ``models/<robot>/retarget_cmu_upleg.toml``).
        robot: The shipped robot whose maps a bare name refers to.

    Raises:
        MotionError: A missing file, invalid TOML, an unknown key or a bad value (the
            message names the file and key path).
    """
    p = Path(path)
    if not p.suffix and robot is not None and "/" not in str(path):
        folder = data_dir("models") / robot
        shipped = sorted(x.stem.removeprefix("retarget_") for x in folder.glob("retarget_*.toml"))
        if str(path) not in shipped:
            raise MotionError(
                f"no map {str(path)!r} shipped with {robot!r}{did_you_mean(str(path), shipped)} "
                f"(shipped: {', '.join(shipped) or 'none'}); or give a .toml path"
            )
        p = folder / f"retarget_{path}.toml"
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise MotionError(f"{p}: cannot read the map: {err.strerror or err}") from None
    return loads_mapping(text, source=str(p))
