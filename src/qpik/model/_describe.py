"""Plain-text descriptions of robots for ``qpik models`` (the list and one robot's detail).

Plain text, not rich tables: stable for pipes and tests, and every line fits ``WIDTH``
columns (long lists wrap, long cells are shortened).
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence

import mujoco
import numpy as np

from .robot import Robot

WIDTH = 100
"""Columns every line of the output fits in."""

_TYPES = {
    mujoco.mjtJoint.mjJNT_FREE: ("free", ""),
    mujoco.mjtJoint.mjJNT_BALL: ("ball", "rad"),
    mujoco.mjtJoint.mjJNT_SLIDE: ("slide", "m"),
    mujoco.mjtJoint.mjJNT_HINGE: ("hinge", "rad"),
}


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Left-aligned plain-text table with a rule under the header."""
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(header), rule, *(line(r) for r in rows)])


def _clip(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 1] + "…"


def _wrapped(label: str, names: Sequence[str]) -> str:
    """``label (N): a, b, c`` wrapped to :data:`WIDTH` with a hanging indent."""
    text = f"{label} ({len(names)}): " + (", ".join(names) if names else "none")
    return textwrap.fill(
        text, WIDTH, subsequent_indent="    ", break_on_hyphens=False, break_long_words=False
    )


def _keyframes(robot: Robot) -> list[str]:
    return [f"{k}*" if k == robot.default_keyframe else k for k in robot.keyframes]


def models_table(robots: Sequence[Robot]) -> str:
    """The list of ``qpik models``: one row per robot, then each robot's description."""
    rows = [
        [
            r.name,
            str(r.nq),
            str(r.nv),
            str(r.nu),
            _clip(", ".join(r.end_effectors) or "-", 24),
            _clip(", ".join(r.feet) or "-", 24),
            _clip(", ".join(_keyframes(r)) or "-", 20),
        ]
        for r in robots
    ]
    header = ["model", "nq", "nv", "nu", "end effectors", "feet", "keyframes"]
    lines = [table(header, rows), ""]
    for r in robots:
        lines.append(
            textwrap.fill(
                f"{r.name}: {r.metadata.description or '-'}",
                WIDTH,
                subsequent_indent="    ",
                break_on_hyphens=False,
            )
        )
    lines += [
        "",
        "* default keyframe (where a spec without `keyframe` starts). End effectors and feet",
        "are MuJoCo sites; 'qpik models NAME' lists every frame, joint and keyframe of one.",
    ]
    return "\n".join(lines)


def _velocity_limit(robot: Robot, joint: int) -> str:
    name = robot.joint_names[joint]
    jtype = mujoco.mjtJoint(int(robot.model.jnt_type[joint]))
    if jtype == mujoco.mjtJoint.mjJNT_FREE:
        if robot.free_joint_velocity_limit is None:
            return "-"
        lin, ang = robot.free_joint_velocity_limit
        return f"{lin:g} m/s, {ang:g} rad/s"
    if name not in robot.velocity_limits:
        return "-"
    return f"{robot.velocity_limits[name]:g} {_TYPES[jtype][1]}/s"


def describe_robot(robot: Robot) -> str:
    """``qpik models NAME``: sizes, frames (sites, bodies, their roles), joints with their
    position and velocity limits, keyframes."""
    model = robot.model
    lines = [
        textwrap.fill(
            f"{robot.name}: {robot.metadata.description or 'no description'}",
            WIDTH,
            subsequent_indent="    ",
            break_on_hyphens=False,
        ),
        *([f"file: {robot.path}"] if robot.path is not None else []),
        f"nq {robot.nq}, nv {robot.nv}, nu {robot.nu}; "
        + (
            f"floating base ({', '.join(j.name for j in robot.free_joints)})"
            if robot.free_joints
            else "fixed base"
        ),
        "",
    ]
    for role, sites in robot.frame_roles.items():
        lines.append(f"{role.replace('_', ' ')}: {', '.join(sites)}")
    lines.append(_wrapped("sites", [s or "(unnamed)" for s in robot.sites]))
    lines.append(_wrapped("bodies", [b or "(unnamed)" for b in robot.bodies]))
    lines.append("")
    limited = {j.id: j for j in robot.limited_joints}
    rows = []
    for j in range(model.njnt):
        jtype = mujoco.mjtJoint(int(model.jnt_type[j]))
        kind, unit = _TYPES[jtype]
        if j in limited:
            lo, hi = limited[j].range
            span = f"{lo:.4g} .. {hi:.4g} {unit}"
        else:
            span = "-" if jtype == mujoco.mjtJoint.mjJNT_FREE else "unlimited"
        actuated = "yes" if robot.joint_names[j] in robot.joint_actuators else "-"
        rows.append(
            [
                _clip(robot.joint_names[j] or f"(joint {j})", 32),
                kind,
                span,
                _velocity_limit(robot, j),
                actuated,
            ]
        )
    lines.append(f"joints ({model.njnt}):")
    lines.append(table(["joint", "type", "position limits", "velocity limit", "actuator"], rows))
    lines.append("")
    keys = _keyframes(robot)
    lines.append(_wrapped("keyframes", keys))
    if robot.default_keyframe is not None:
        lines.append("* default keyframe: where a spec without `keyframe` starts")
    return "\n".join(lines)


_UNITS = {
    mujoco.mjtJoint.mjJNT_FREE: "(x, y, z [m], quaternion w, x, y, z)",
    mujoco.mjtJoint.mjJNT_BALL: "(quaternion w, x, y, z)",
    mujoco.mjtJoint.mjJNT_SLIDE: "m",
    mujoco.mjtJoint.mjJNT_HINGE: "rad",
}
_QPOS_SIZE = {mujoco.mjtJoint.mjJNT_FREE: 7, mujoco.mjtJoint.mjJNT_BALL: 4}


def joint_values(model: mujoco.MjModel, q: np.ndarray) -> str:
    """``q:`` then one line per joint: its name, its qpos entries and their unit."""
    rows = []
    for j in range(model.njnt):
        jtype = mujoco.mjtJoint(int(model.jnt_type[j]))
        adr = int(model.jnt_qposadr[j])
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"(joint {j})"
        values = " ".join(f"{float(x):.6f}" for x in q[adr : adr + _QPOS_SIZE.get(jtype, 1)])
        rows.append((name, values, _UNITS[jtype]))
    width = max((len(r[0]) for r in rows), default=0)
    return "q:\n" + "\n".join(f"  {n:<{width}}  {v} {u}" for n, v, u in rows)
