"""No chatter at active constraints (issue 27, docs/smoothness.md): with qpik's defaults
(the relative damping floor, ``Controller(damping=None)``, the frame and CoM tasks'
Levenberg-Marquardt damping 2.0 and 1.5, and the specs' 50 rad/s^2
command-change bound), targets the robot cannot meet — a CoM target outside the support
polygon, joints driven into their limits, frame targets out of reach — on random arms and
on humanoids never make a joint's command alternate sign for more than a few ticks."""

from __future__ import annotations

from pathlib import Path

import mink
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpik
from dh_arms import dh_model, random_dh
from paths import MENAGERIE
from qpik.experiment.loop import run_loop

MAX_ALTERNATING_TICKS = 3
"""A joint's command may reverse sign on at most this many consecutive ticks."""
DEADBAND = 1e-3  # [rad/s] as the metrics' sign-change count
COMMAND_ACCELERATION = 50.0  # [rad/s^2] the command-change bound the singular specs set


def longest_alternation(v: np.ndarray) -> int:
    """The longest run of consecutive ticks on which a joint's command (N, n) reversed
    sign (both ticks beyond the deadband), over every joint."""
    s = np.where(v > DEADBAND, 1, np.where(v < -DEADBAND, -1, 0))
    flip = (s[1:] * s[:-1]) < 0  # (N-1, n)
    best = 0
    for c in range(flip.shape[1]):
        run = 0
        for f in flip[:, c]:
            run = run + 1 if f else 0
            best = max(best, run)
    return best


def test_longest_alternation_counts_consecutive_reversals() -> None:
    v = np.array([[1.0], [-1.0], [1.0], [-1.0], [-1.0], [1.0], [0.0], [-1.0]])
    assert longest_alternation(v) == 3
    assert longest_alternation(np.ones((5, 2))) == 0


# ---------------------------------------------------------------- random arms


_arm_draws = {
    "seed": st.integers(0, 2**31 - 1),
    # [m] target distance: from just beyond (the residual-curvature overshoot is largest
    # against the damping there) to far out of reach of every random arm
    "reach": st.floats(0.3, 4.0),
    "posture_cost": st.sampled_from([1e-3, 1e-2, 1.0]),
    "into_limits": st.booleans(),
}


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**_arm_draws)
def test_random_arm_out_of_reach_under_defaults(
    seed: int, reach: float, posture_cost: float, into_limits: bool
) -> None:
    """qpik's default frame lm_damping (2.0; 0.1 before: 12 of 100 draws 1.5-4 m out of
    reach alternated, docs/smoothness.md mechanism 4)."""
    run = _arm_run(seed, reach, posture_cost, into_limits, lm_damping=None)
    assert run <= MAX_ALTERNATING_TICKS


def _arm_run(
    seed: int, reach: float, posture_cost: float, into_limits: bool, *, lm_damping: float | None
) -> int:
    """A random DH arm (3-8 joints) with a frame target ``reach`` [m] away and a posture
    (beyond every joint's range when ``into_limits``), qpik's damping floor and the
    command-change bound: the longest alternation of 400 ticks at 200 Hz."""
    rng = np.random.default_rng(seed)
    joints = random_dh(rng, int(rng.integers(3, 9)))
    model = dh_model(joints)
    q0 = np.array([rng.uniform(0.5 * j.lower, 0.5 * j.upper) for j in joints])
    velocity = {f"j{i + 1}": j.velocity for i, j in enumerate(joints)}
    lm = {} if lm_damping is None else {"lm_damping": lm_damping}
    frame = qpik.FrameTask("tool", "site", position_cost=1.0, orientation_cost=0.1, **lm)
    posture = qpik.PostureTask(model, cost=posture_cost)
    cfg = mink.Configuration(model, q0)
    direction = rng.normal(size=3)
    target = cfg.get_transform_frame_to_world("tool", "site").translation()
    target = target + reach * direction / np.linalg.norm(direction)
    frame.set_target(mink.SE3.from_translation(target))
    # Into the limits: the posture asks for every joint beyond an end of its range.
    beyond = np.array([j.upper + 1.0 if rng.random() < 0.5 else j.lower - 1.0 for j in joints])
    posture.set_target(beyond if into_limits else q0)
    ctrl = qpik.Controller(
        model,
        tasks=[frame, posture],
        limits=[
            mink.ConfigurationLimit(model),
            mink.VelocityLimit(model, velocity),
            qpik.AccelerationLimit(model, COMMAND_ACCELERATION),
        ],
        q0=q0,
        damping=None,
    )
    v = np.array([ctrl.step(dt=0.005).velocity for _ in range(400)])
    assert np.isfinite(v).all()
    return longest_alternation(v)


# ---------------------------------------------------------------- humanoids

_HUMANOID_SPEC = """
model = "{model}"
keyframe = "{keyframe}"

[run]
rate = 200.0
duration = {duration}
mode = "kinematic"
modes = ["kinematic"]

[[tasks]]
name = "left_foot"
type = "contact"
frame = "left_foot"
sole = [0.18, 0.07]

[[tasks]]
name = "right_foot"
type = "contact"
frame = "right_foot"
sole = [0.18, 0.07]

[[tasks]]
name = "com"
type = "com"
cost = [10.0, 10.0, 1.0]
[tasks.target]
type = "com_shift"
offset = [{cx}, {cy}, 0.0]
duration = 0.5

[[tasks]]
name = "left_reach"
type = "position"
frame = "{left}"
position_cost = 1.0
[tasks.target]
type = "offset"
position = [{lx}, {ly}, {lz}]
duration = 0.5

[[tasks]]
name = "right_reach"
type = "position"
frame = "{right}"
position_cost = 1.0
[tasks.target]
type = "offset"
position = [{rx}, {ry}, {rz}]
duration = 0.5

[[tasks]]
name = "posture"
type = "posture"
cost = {posture}

[limits]
support_polygon = {{ margin = 0.02 }}
"""


def _humanoid_run(tmp_path: Path, model: str, keyframe: str, arms: tuple[str, str], draw) -> int:
    cx, cy = draw["com"]
    (lx, ly, lz), (rx, ry, rz) = draw["left"], draw["right"]
    text = _HUMANOID_SPEC.format(
        model=model,
        keyframe=keyframe,
        duration=2.0,
        cx=cx,
        cy=cy,
        left=arms[0],
        right=arms[1],
        lx=lx,
        ly=ly,
        lz=lz,
        rx=rx,
        ry=ry,
        rz=rz,
        posture=draw["posture"],
    )
    path = tmp_path / "spec.toml"
    path.write_text(text)
    exp = qpik.Experiment(path)
    ts = run_loop(exp, exp.n_ticks())
    v = ts.velocity[:, ts.joints.vadr]
    assert np.isfinite(v).all()
    return longest_alternation(v)


_offset = st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-0.5, 1.0))
# Beyond the double-support polygon (about 0.25 x 0.3 m, less the 2 cm margin).
_com = st.tuples(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4)).filter(
    lambda p: abs(p[0]) > 0.15 or abs(p[1]) > 0.2
)
_draw = st.fixed_dictionaries(
    {"com": _com, "left": _offset, "right": _offset, "posture": st.sampled_from([1e-2, 1e-1])}
)


@pytest.mark.slow
@settings(
    max_examples=4,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(draw=_draw)
def test_humanoid_com_outside_the_polygon_and_hands_out_of_reach(tmp_path: Path, draw) -> None:
    run = _humanoid_run(tmp_path, "humanoid", "stand", ("left_hand", "right_hand"), draw)
    assert run <= MAX_ALTERNATING_TICKS


@pytest.mark.slow
@settings(
    max_examples=3,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(draw=_draw)
def test_menagerie_g1_elbows_and_com_out_of_reach(tmp_path: Path, draw) -> None:
    """The issue's second case: a Menagerie G1 (no velocity metadata), elbow-position
    tasks, contacts, CoM [10, 10, 1], posture 1e-2."""
    g1 = MENAGERIE / "g1_29dof.xml"
    if not g1.is_file():
        pytest.skip(f"../shared/models/menagerie/g1_29dof.xml not present ({g1})")
    run = _humanoid_run(
        tmp_path, g1.as_posix(), "knees_bent", ("left_elbow_link", "right_elbow_link"), draw
    )
    assert run <= MAX_ALTERNATING_TICKS
