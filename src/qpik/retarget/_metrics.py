"""Quality figures of a retargeted motion (``metrics.json``).

- ``keypoints``: per mapped frame, the distance between the frame and its scaled keypoint
  (``rms``, ``max`` over the frames [m]; frames with a position cost) and the angle between
  its orientation and its target (``rms_rad``, ``max_rad``; frames with an orientation
  cost). A stance foot counts too: where the human's foot slides, the robot's does not;
- ``stance_skating``: horizontal speed of a foot frame between two consecutive frames both
  in stance [m/s], max and mean over the stance frames;
- ``floor_penetration``: the deepest any bounded foot point goes below the floor [m];
- ``joint_limit_violations``: qpos entries beyond their range by more than
  :data:`LIMIT_TOL` (count, and the largest excess [rad or m]); the same for the joint
  velocity limits (``velocity_limit_violations``);
- ``command_sign_changes_per_s``: per joint, how often its command changes sign (values
  within :data:`SIGN_DEADBAND` of zero are skipped, so resting joints do not count),
  per second of motion: max (with the joint) and mean over the joints.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import mujoco
import numpy as np

_SCALAR_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
LIMIT_TOL = 1e-6
"""Excess over a position [rad, m] or velocity limit counted as a violation."""
SIGN_DEADBAND = 0.05
"""Commands smaller than this [rad/s] have no sign: about 3 deg/s, below which a joint
is at rest (its command is solver-level noise around zero, not a reversal)."""


def sign_changes(v: np.ndarray, deadband: float = SIGN_DEADBAND) -> np.ndarray:
    """Number of sign changes of each column of ``v`` (T, n), ignoring ``|v| <= deadband``."""
    out = np.zeros(v.shape[1], dtype=int)
    for j in range(v.shape[1]):
        s = np.sign(v[np.abs(v[:, j]) > deadband, j])
        out[j] = int(np.count_nonzero(s[1:] != s[:-1]))
    return out


def compute_metrics(result: Any) -> dict[str, Any]:
    """Fill ``result.metrics`` (and return it)."""
    T = result.qpos.shape[0]
    fps = result.fps
    err = np.linalg.norm(result.achieved - result.targets, axis=2)  # (T, F)
    dot = np.abs(np.sum(result.achieved_wxyz * result.target_wxyz, axis=2))
    angle = 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))  # (T, F)
    keypoints: dict[str, dict[str, float]] = {}
    for k, name in enumerate(result.frames):
        entry = keypoints[name] = {}
        if result.costs[k, 0] > 0:
            entry["rms"] = float(np.sqrt(np.mean(err[:, k] ** 2)))
            entry["max"] = float(err[:, k].max())
        if result.costs[k, 1] > 0:
            entry["rms_rad"] = float(np.sqrt(np.mean(angle[:, k] ** 2)))
            entry["max_rad"] = float(angle[:, k].max())
    feet = [result.frames.index(f) for f in result.feet]
    pos = result.achieved[:, feet]  # (T, n_feet, 3)
    both = result.stance[1:] & result.stance[:-1]
    speed = np.linalg.norm(np.diff(pos[..., :2], axis=0), axis=2) * fps
    skating = speed[both]
    depth = result.floor_height - result.foot_points[..., 2].min(axis=2)  # (T, n_feet)
    model = result.model
    excess = np.maximum(result.qpos - result.upper, result.lower - result.qpos)
    excess = np.where(np.isfinite(excess), excess, -np.inf)
    vexcess = np.abs(result.velocity) - result.vmax
    hinge = [j for j in range(model.njnt) if int(model.jnt_type[j]) in _SCALAR_JOINTS]
    dofs = [int(model.jnt_dofadr[j]) for j in hinge]
    changes = sign_changes(result.velocity[:, dofs]) / (T / fps)
    worst = int(np.argmax(changes)) if len(changes) else 0
    metrics = {
        "frames": T,
        "fps": fps,
        "scale": result.scale,
        "frames_per_second": T / result.solve_time if result.solve_time > 0 else None,
        "solve_time_s": result.solve_time,
        "keypoints": keypoints,
        "keypoint_rms_mean": float(np.mean([v["rms"] for v in keypoints.values() if "rms" in v])),
        "stance_fraction": {
            f: float(result.stance[:, i].mean()) for i, f in enumerate(result.feet)
        },
        "stance_skating": {
            "max": float(skating.max()) if skating.size else 0.0,
            "mean": float(skating.mean()) if skating.size else 0.0,
        },
        "floor_penetration": {"max": float(max(0.0, depth.max()))},
        "joint_limit_violations": {
            "count": int(np.count_nonzero(excess > LIMIT_TOL)),
            "max": float(max(0.0, excess.max())),
        },
        "velocity_limit_violations": {
            "count": int(np.count_nonzero(vexcess > LIMIT_TOL)),
            "max": float(max(0.0, np.where(np.isfinite(vexcess), vexcess, 0.0).max())),
        },
        "command_sign_changes_per_s": {
            "max": float(changes.max()) if len(changes) else 0.0,
            "joint": model.joint(hinge[worst]).name if hinge else None,
            "mean": float(changes.mean()) if len(changes) else 0.0,
        },
        "statuses": dict(Counter(result.statuses)),
    }
    result.metrics = metrics
    return metrics
