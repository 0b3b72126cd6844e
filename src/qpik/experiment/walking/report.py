"""What a walk achieved: the per-step table of ``metrics.json`` (planned against achieved
foot placement, slip, times), the walk's acceptance criteria and the top view
(``walk_top_view.png``: footprints planned and achieved, CoM and ZMP paths)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from ...model.frames import kind_info, resolve_frame
from ...walk import SIDES, Side, polygon_margin, sole_corners
from ..report.metrics import CriterionResult
from ..report.series import TimeSeries
from .driver import WalkDriver, yaw_of

TOP_VIEW_FILE = "walk_top_view.png"


@dataclass(frozen=True)
class Measured:
    """What the robot did, per recorded tick (N ticks).

    Attributes:
        feet: side -> (N, 3) sole centre [m].
        feet_yaw: side -> (N,) sole yaw [rad], unwrapped.
        com: (N, 3) whole-body CoM [m].
        pelvis: (N, 3) floating base position [m].
        pelvis_yaw: (N,) floating base yaw [rad], unwrapped.
    """

    feet: dict[Side, np.ndarray]
    feet_yaw: dict[Side, np.ndarray]
    com: np.ndarray
    pelvis: np.ndarray
    pelvis_yaw: np.ndarray


def measure(driver: WalkDriver, model: mujoco.MjModel, ts: TimeSeries) -> Measured:
    """Forward kinematics of every recorded configuration."""
    data = mujoco.MjData(model)
    n = ts.q.shape[0]
    feet = {s: np.empty((n, 3)) for s in SIDES}
    yaw = {s: np.empty(n) for s in SIDES}
    com = np.empty((n, 3))
    pelvis = np.empty((n, 3))
    pelvis_yaw = np.empty(n)
    ids = {}
    for s in SIDES:
        name, kind = driver.feet[s].frame
        ids[s] = (resolve_frame(model, name, kind), kind_info(kind))
    for k in range(n):
        data.qpos[:] = ts.q[k]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for s in SIDES:
            fid, info = ids[s]
            pos = getattr(data, info.xpos)[fid]
            mat = getattr(data, info.xmat)[fid]
            feet[s][k] = pos
            yaw[s][k] = yaw_of(mat.reshape(3, 3))
        com[k] = data.subtree_com[1]
        pelvis[k] = data.xpos[1]
        pelvis_yaw[k] = yaw_of(data.xmat[1].reshape(3, 3))
    return Measured(
        feet=feet,
        feet_yaw={s: np.unwrap(yaw[s]) for s in SIDES},
        com=com,
        pelvis=pelvis,
        pelvis_yaw=np.unwrap(pelvis_yaw),
    )


def walk_metrics(driver: WalkDriver, model: mujoco.MjModel, ts: TimeSeries) -> dict[str, Any]:
    """The ``walk`` section of ``metrics.json``."""
    pat = driver.pattern
    plan = driver.plan
    sch = driver.schedule
    got = measure(driver, model, ts)
    n = ts.q.shape[0]
    singles = [p for p in sch.phases if p.kind == "single"]
    steps = []
    for i, (phase, step) in enumerate(zip(singles, plan.steps, strict=True)):
        land = phase.end
        if land >= n:
            break
        side = step.side
        # The foot's stance after this landing: until its next lift-off (or the end).
        later = [p.start for p in singles[i + 1 :] if p.swing == side]
        stop = min(later[0] if later else n, n)
        achieved = got.feet[side][land]
        planned = np.array([*step.position, driver.ground])
        stance = got.feet[side][land:stop, :2]
        yaw_err = math.remainder(float(got.feet_yaw[side][land]) - step.yaw, 2 * math.pi)
        steps.append(
            {
                "step": i + 1,
                "side": side,
                "lift_off": phase.start * driver.dt,
                "touch_down": land * driver.dt,
                "planned": [float(v) for v in planned],
                "achieved": [float(v) for v in achieved],
                "placement_error": float(np.linalg.norm(achieved - planned)),
                "yaw_error_deg": math.degrees(yaw_err),
                "slip": float(np.max(np.linalg.norm(stance - stance[0], axis=1))),
            }
        )
    drift = 0.0
    for contact in driver.walk.feet:
        name = f"{contact}.position"
        if name in ts.error_names:
            drift = max(drift, float(np.max(ts.errors[:, ts.error_names.index(name)])))
    margin = pat.zmp_margin()[: min(n, pat.time.shape[0])]
    start = plan.initial
    heading0 = 0.5 * (start["left"].yaw + start["right"].yaw)
    forward = np.array([math.cos(heading0), math.sin(heading0)])
    travel = got.pelvis[-1, :2] - got.pelvis[0, :2]
    planned_turn = plan.heading() - heading0
    achieved_turn = float(got.pelvis_yaw[-1] - got.pelvis_yaw[0])
    zc, g = driver.com_height, pat.gains.gravity
    c = got.com[:, :2]
    zmp = c[1:-1] - zc / g * (c[2:] - 2 * c[1:-1] + c[:-2]) / driver.dt**2
    return {
        "command": {
            "steps": driver.walk.steps,
            "step_length": driver.walk.step_length,
            "turn_deg": driver.walk.turn,
            "lateral": driver.walk.lateral,
            "step_height": driver.walk.step_height,
            "single_support": driver.walk.single_support,
            "double_support": driver.walk.double_support,
        },
        "plan": {
            "footsteps": len(plan.steps),
            "width": plan.width,
            "com_height": zc,
            "reach": driver.reach,
            "duration": sch.duration,
        },
        "steps": steps,
        "placement_error_max": max((s["placement_error"] for s in steps), default=None),
        "slip_max": max((s["slip"] for s in steps), default=None),
        "stance_drift_max": drift,
        "planned_zmp_margin_min": float(margin.min()),
        "achieved_zmp_margin_min": float(
            min(_margin(zmp[k - 1], driver, k) for k in range(1, min(n, pat.time.shape[0]) - 1))
        ),
        "com_tracking_max": float(
            np.max(np.linalg.norm(c[: pat.time.shape[0]] - pat.com.position[:n], axis=1))
        ),
        "progress": float(travel @ forward),
        "heading": {
            "planned_deg": math.degrees(planned_turn),
            "achieved_deg": math.degrees(achieved_turn),
            "error_deg": abs(math.degrees(achieved_turn - planned_turn)),
        },
    }


def _margin(point: np.ndarray, driver: WalkDriver, tick: int) -> float:
    return polygon_margin(point, driver.pattern.support_polygon(tick))


def walk_criteria(driver: WalkDriver, walk: dict[str, Any]) -> list[CriterionResult]:
    """The ``[walk.acceptance]`` criteria evaluated on the ``walk`` metrics."""
    a = driver.walk.acceptance
    out = []

    def add(name: str, value: float | None, limit: float | None, unit: str, lower: bool) -> None:
        if limit is None:
            return
        if value is None:
            out.append(
                CriterionResult(
                    name,
                    math.nan,
                    limit,
                    False,
                    unit,
                    "not evaluable: no step landed within the run",
                    lower=lower,
                )
            )
            return
        ok = value >= limit if lower else value <= limit
        out.append(CriterionResult(name, float(value), limit, ok, unit, lower=lower))

    add("walk.min_progress", walk["progress"], a.min_progress, "m", True)
    add("walk.max_placement_error", walk["placement_error_max"], a.max_placement_error, "m", False)
    add("walk.max_stance_drift", walk["stance_drift_max"], a.max_stance_drift, "m", False)
    add("walk.min_zmp_margin", walk["planned_zmp_margin_min"], a.min_zmp_margin, "m", True)
    add("walk.max_heading_error", walk["heading"]["error_deg"], a.max_heading_error, "deg", False)
    return out


def write_top_view(
    driver: WalkDriver, model: mujoco.MjModel, ts: TimeSeries, path: Path, *, title: str
) -> Path:
    """The top view: planned footprints (dashed) and achieved ones at touch-down (filled),
    the reference and planned ZMP, the planned and achieved CoM, and the ZMP of the
    achieved CoM."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    pat = driver.pattern
    got = measure(driver, model, ts)
    n = ts.q.shape[0]
    pts = np.vstack([pat.com.zmp, *(got.feet[s][:, :2] for s in SIDES)])
    span = np.ptp(pts, axis=0) + 0.4
    width = 10.0
    height = float(np.clip(width * span[1] / span[0], 3.0, 10.0)) + 0.8
    fig = Figure(figsize=(width, height))
    ax = fig.add_subplot(1, 1, 1)
    colour = {"left": "tab:blue", "right": "tab:red"}
    feet = [*driver.plan.initial.values(), *driver.plan.steps]
    for f in feet:
        corners = sole_corners(f.position, f.yaw, sole=driver.sole)
        ax.add_patch(Polygon(corners, closed=True, fill=False, ls="--", ec=colour[f.side], lw=1))
    singles = [p for p in driver.schedule.phases if p.kind == "single"]
    for phase, step in zip(singles, driver.plan.steps, strict=True):
        if phase.end < n:
            pos = got.feet[step.side][phase.end]
            yaw = float(got.feet_yaw[step.side][phase.end])
            corners = sole_corners(pos, yaw, sole=driver.sole)
            ax.add_patch(Polygon(corners, closed=True, fc=colour[step.side], alpha=0.25, ec="none"))
    m = min(n, pat.time.shape[0])
    ax.plot(pat.zmp_ref[:m, 0], pat.zmp_ref[:m, 1], color="0.6", lw=1, label="reference ZMP")
    ax.plot(pat.com.zmp[:m, 0], pat.com.zmp[:m, 1], color="tab:green", lw=1.2, label="planned ZMP")
    ax.plot(
        pat.com.position[:m, 0], pat.com.position[:m, 1], color="k", lw=1.5, label="planned CoM"
    )
    ax.plot(got.com[:, 0], got.com[:, 1], color="tab:orange", ls=":", lw=2, label="achieved CoM")
    if n >= 3:  # the cart-table ZMP of the achieved CoM, x - z_c / g * x_ddot
        c = got.com[:, :2]
        acc = (c[2:] - 2 * c[1:-1] + c[:-2]) / driver.dt**2
        zmp = c[1:-1] - driver.com_height / pat.gains.gravity * acc
        ax.plot(zmp[:, 0], zmp[:, 1], color="tab:purple", ls=":", lw=1, label="achieved ZMP")
    ax.plot([], [], color="0.3", ls="--", lw=1, label="planned footprints")
    ax.fill([], [], color="0.3", alpha=0.25, label="achieved footprints (touch-down)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0.0, 0.6 / height, 1.0, 1.0))
    fig.savefig(path, dpi=90)
    return path


def add_walk_metrics(
    metrics: dict[str, Any], driver: WalkDriver, model: mujoco.MjModel, ts: TimeSeries
) -> None:
    """Add the ``walk`` section to ``metrics`` and its criteria to the acceptance."""
    walk = walk_metrics(driver, model, ts)
    metrics["walk"] = walk
    results = walk_criteria(driver, walk)
    acceptance = metrics["acceptance"]
    acceptance["criteria"] = [*acceptance["criteria"], *(r.as_dict() for r in results)]
    acceptance["passed"] = bool(acceptance["passed"]) and all(r.passed for r in results)
