"""An upper bound of how far a frame can get from the base of its kinematic chain.

The chain of a frame is the joints between it and the world. A hinge or ball joint rotates
everything after it about its anchor, so it keeps the distance from its anchor to the next
joint's anchor (and to the frame); a slide joint changes it by at most its travel. By the
triangle inequality the frame stays within

    radius = sum of |a_(i+1) - a_i| (anchors a_1..a_n, then the frame, at qpos0)
             + sum of the slide joints' largest travel from qpos0

of the first joint's anchor ``a_1`` (fixed in the world when that joint turns). A target
farther than that is out of reach at any configuration, joint limits or not.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..model.frames import FrameKind, resolve_frame


@dataclass(frozen=True)
class ReachBound:
    """Where a frame can be: within ``radius`` of ``base``."""

    base: np.ndarray
    """(3,) world position [m] of the anchor of the chain's first joint (at qpos0)."""
    joint: str
    """Name of that joint."""
    radius: float
    """Upper bound [m] of the frame's distance from ``base`` at any configuration."""

    def out_of_reach(self, point: np.ndarray, *, tolerance: float = 0.0) -> bool:
        """Whether world point ``point`` (3,) [m] is farther than ``radius + tolerance``."""
        distance = float(np.linalg.norm(np.asarray(point, dtype=float) - self.base))
        return distance > self.radius + tolerance


def _frame_body_and_position(
    model: mujoco.MjModel, data: mujoco.MjData, fid: int, kind: FrameKind
) -> tuple[int, np.ndarray]:
    if kind is FrameKind.SITE:
        return int(model.site_bodyid[fid]), np.array(data.site_xpos[fid])
    if kind is FrameKind.GEOM:
        return int(model.geom_bodyid[fid]), np.array(data.geom_xpos[fid])
    return fid, np.array(data.xpos[fid])


def reach_bound(
    model: mujoco.MjModel, frame: str, *, kind: FrameKind | str = FrameKind.SITE
) -> ReachBound | None:
    """The reach bound of ``frame`` (see the module docstring).

    Args:
        model: The model.
        frame: Name of a site, body or geom.
        kind: Its kind.

    Returns:
        The bound, or None when there is none: no joint moves the frame, a free joint
        does (a floating base goes anywhere), or an unlimited slide joint does.

    Raises:
        FrameNotFound: No such frame (the message lists the frames of that kind).
    """
    kind = FrameKind(kind)
    fid = resolve_frame(model, frame, kind.value)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # MjData starts at qpos0
    body, p_frame = _frame_body_and_position(model, data, fid, kind)
    joints: list[int] = []
    while body > 0:
        adr, num = int(model.body_jntadr[body]), int(model.body_jntnum[body])
        joints[:0] = range(adr, adr + num)
        body = int(model.body_parentid[body])
    if not joints:
        return None
    travel = 0.0
    for j in joints:
        jtype = int(model.jnt_type[j])
        if jtype == mujoco.mjtJoint.mjJNT_FREE:
            return None
        if jtype == mujoco.mjtJoint.mjJNT_SLIDE:
            if not model.jnt_limited[j]:
                return None
            q0 = float(model.qpos0[model.jnt_qposadr[j]])
            lo, hi = (float(x) for x in model.jnt_range[j])
            travel += max(abs(hi - q0), abs(lo - q0))
    points = np.vstack([data.xanchor[joints], p_frame])
    radius = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) + travel
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, joints[0]) or f"joint {joints[0]}"
    return ReachBound(base=np.array(points[0]), joint=name, radius=radius)


def out_of_reach(model: mujoco.MjModel, frame: str, position: np.ndarray) -> str | None:
    """Why world point ``position`` (3,) [m] is out of reach of ``frame`` (a site, body or
    geom, looked up in that order), or None when it may be in reach (or has no bound)."""
    from ..model.frames import kinds_named

    kinds = kinds_named(model, frame)
    if not kinds:
        return None  # the solver names the frames
    bound = reach_bound(model, frame, kind=kinds[0])
    # 1e-6 m: the target tolerance, so a pose on the rim is still tried.
    if bound is None or not bound.out_of_reach(position, tolerance=1e-6):
        return None
    distance = float(np.linalg.norm(np.asarray(position, dtype=float) - bound.base))
    base = ", ".join(f"{x:.4g}" for x in bound.base)
    return (
        f"the target is out of reach: it is {distance:.4g} m from the base of {frame}'s "
        f"chain ({bound.joint} at {base}), and {frame} reaches at most {bound.radius:.4g} m "
        "from there (the sum of the link offsets along the chain); no search was made"
    )
