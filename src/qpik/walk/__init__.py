"""Walking pattern generation for humanoids: footsteps from a command, a contact
schedule, swing-foot trajectories, the linear inverted pendulum and ZMP preview control
(Kajita et al., 2003). Pure numpy; every piece usable on its own.

A walk in four calls::

    plan = plan_footsteps(steps=10, step_length=0.15, width=0.237)
    schedule = plan_schedule(plan, single_support=0.6, double_support=0.2, dt=0.005)
    pattern = plan_walk(schedule, com_height=0.6, step_height=0.05, sole=(0.18, 0.07))
    pattern.com.position, pattern.feet["left"].position, pattern.zmp_margin()
"""

from qpik.walk._footsteps import SIDES as SIDES
from qpik.walk._footsteps import Footstep as Footstep
from qpik.walk._footsteps import FootstepPlan as FootstepPlan
from qpik.walk._footsteps import Side as Side
from qpik.walk._footsteps import other_side as other_side
from qpik.walk._footsteps import plan_footsteps as plan_footsteps
from qpik.walk._geometry import convex_hull as convex_hull
from qpik.walk._geometry import polygon_margin as polygon_margin
from qpik.walk._geometry import sole_corners as sole_corners
from qpik.walk._lipm import GRAVITY as GRAVITY
from qpik.walk._lipm import LinearInvertedPendulum as LinearInvertedPendulum
from qpik.walk._pattern import FootTrack as FootTrack
from qpik.walk._pattern import WalkPattern as WalkPattern
from qpik.walk._pattern import plan_walk as plan_walk
from qpik.walk._preview import ComTrajectory as ComTrajectory
from qpik.walk._preview import PreviewGains as PreviewGains
from qpik.walk._preview import cart_table as cart_table
from qpik.walk._preview import preview_com as preview_com
from qpik.walk._preview import preview_gains as preview_gains
from qpik.walk._preview import solve_dare as solve_dare
from qpik.walk._schedule import ContactSchedule as ContactSchedule
from qpik.walk._schedule import Phase as Phase
from qpik.walk._schedule import plan_schedule as plan_schedule
from qpik.walk._swing import SwingTrajectory as SwingTrajectory

__all__ = [
    "GRAVITY",
    "SIDES",
    "ComTrajectory",
    "ContactSchedule",
    "FootTrack",
    "Footstep",
    "FootstepPlan",
    "LinearInvertedPendulum",
    "Phase",
    "PreviewGains",
    "Side",
    "SwingTrajectory",
    "WalkPattern",
    "cart_table",
    "convex_hull",
    "other_side",
    "plan_footsteps",
    "plan_schedule",
    "plan_walk",
    "polygon_margin",
    "preview_com",
    "preview_gains",
    "sole_corners",
    "solve_dare",
]
