"""The data model of a spec's ``[walk]`` table (read by :mod:`.walk_table`; documented there
and in ``tasks/README.md``)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class WalkCriteria:
    """Acceptance criteria of a walk (None: not checked).

    Attributes:
        min_progress: Smallest pelvis travel [m] along the start heading (start to end).
        max_placement_error: Largest distance [m] of a foot at touch-down from its plan.
        max_stance_drift: Largest drift [m] of a held foot from its contact anchor.
        min_zmp_margin: Smallest distance [m] of the planned ZMP inside the support
            polygon, on every tick.
        max_heading_error: Largest difference [deg] between the pelvis's final heading
            change and the plan's.
    """

    min_progress: float | None = None
    max_placement_error: float | None = None
    max_stance_drift: float | None = None
    min_zmp_margin: float | None = None
    max_heading_error: float | None = None


DEFAULT_DCM_GAIN = 2.0
"""The DCM feedback gain of physics walking's CoM target (dimensionless)."""
DEFAULT_ZMP_GAIN = 2.0
"""[1/s] The DCM gain of physics walking's desired ZMP."""
DEFAULT_FEEDFORWARD = 1.5
"""The scale of physics walking's wrench feedforward (``experiment/walking/stabilizer.py``:
1.5 walks the shipped humanoid, 1.0 falls at about 5 s)."""


@dataclass(frozen=True)
class WalkSpec:
    """The ``[walk]`` table.

    Attributes:
        feet: The (left, right) contact task names.
        swing: The (left, right) swing frame task names.
        com: The CoM task name.
        pelvis: The orientation (or frame) tasks whose yaw follows the feet (the pelvis,
            the torso), possibly none.
        steps: Advancing steps (the closing step comes on top).
        step_length: [m] per step.
        turn: [deg] per step.
        lateral: [m] per step.
        step_height: [m].
        single_support: [s].
        double_support: [s].
        com_height: [m] CoM height above the soles while walking, or None (standing).
        dcm_gain: Physics mode: the gain of the DCM feedback on the CoM target
            (``experiment/walking/stabilizer.py``; 0: none).
        zmp_gain: Physics mode: [1/s] the DCM gain of the desired ZMP.
        feedforward: Physics mode: the scale of the supports' wrench feedforward (0:
            the quasi-static gravity compensation).
        acceptance: The walk's criteria.
    """

    feet: tuple[str, str]
    swing: tuple[str, str]
    com: str
    pelvis: tuple[str, ...]
    steps: int
    step_length: float
    turn: float
    lateral: float
    step_height: float
    single_support: float
    double_support: float
    com_height: float | None
    acceptance: WalkCriteria
    dcm_gain: float = DEFAULT_DCM_GAIN
    zmp_gain: float = DEFAULT_ZMP_GAIN
    feedforward: float = DEFAULT_FEEDFORWARD
