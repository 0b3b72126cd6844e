"""What the viewer's two sides exchange: the immutable :class:`Snapshot` the control
thread publishes after each tick, and what the browser may change (:class:`Draggable`
targets, :class:`Tunable` costs and gains)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._status import Status
from ..experiment.build import TaskBinding


@dataclass(frozen=True)
class Draggable:
    """A task whose target the browser can drag.

    Attributes:
        index: The task's index in the spec (and in ``Experiment.bindings``).
        name: The task's name.
        kind: ``"pose"`` (a frame target: position and orientation) or ``"point"`` (CoM).
    """

    index: int
    name: str
    kind: str


@dataclass(frozen=True)
class Tunable:
    """A task cost or gain the browser can change live, through the task's own setter.

    Attributes:
        index: The task's index in the spec.
        label: What the slider shows (``"tcp position_cost"``).
        attr: ``"position_cost"``, ``"orientation_cost"``, ``"cost"`` or ``"gain"``.
        value: The spec's value (a scalar: costs given per axis are left out).
        maximum: Upper end of the slider.
    """

    index: int
    label: str
    attr: str
    value: float
    maximum: float


@dataclass(frozen=True)
class Snapshot:
    """What the viewer shows: the state after one tick (arrays are copies, never written).

    Attributes:
        seq: Ticks run since the start (or the last reset).
        generation: Number of resets so far (the viewer resets its widgets when it changes).
        t: Time of the last tick [s].
        xpos: Body positions of the rendered model, (nbody, 3) [m].
        xquat: Body orientations (w, x, y, z), (nbody, 4).
        contacts: Contact points, (k, 3) [m]: MuJoCo's contacts (physics) or the anchors of
            the active contact tasks (kinematic).
        polygon: The support polygon's vertices, (h, 2) [m] (empty without one).
        errors: Task errors of the last tick, one per channel.
        targets: Current target of each draggable: (position (3,), wxyz (4,)).
        held: Whether each draggable's target is held (its trajectory paused).
        status: The last tick's status.
        last_fault: ``"t=... STATUS: message"`` of the last non-OK tick ("" if none).
        warning: The last rejected browser input ("" if none).
        running: The loop is ticking (not paused).
        backend: The backend that produced the last tick's command (a fallback's name
            when the primary one failed), else the configured one.
        tick_time: Wall time of the last ``Experiment.tick`` [s].
        publish_time: Wall time of building this snapshot [s].
        stats: Tick statistics over the last ticks (see :meth:`ControlSession.stats`).
    """

    seq: int
    generation: int
    t: float
    xpos: np.ndarray
    xquat: np.ndarray
    contacts: np.ndarray
    polygon: np.ndarray
    errors: np.ndarray
    targets: tuple[tuple[np.ndarray, np.ndarray], ...]
    held: tuple[bool, ...]
    status: Status
    last_fault: str
    warning: str
    running: bool
    backend: str
    tick_time: float
    publish_time: float
    stats: dict[str, float] = field(default_factory=dict)


def tunables(index: int, b: TaskBinding) -> list[Tunable]:
    """The scalar costs and the gain of one task, as sliders."""
    task: Any = b.task
    name = b.spec.name
    out = []
    attrs = {
        "position_cost": "set_position_cost",
        "orientation_cost": "set_orientation_cost",
        "cost": "set_cost",
    }
    for attr, setter in attrs.items():
        value = getattr(b.spec, attr, None)
        if isinstance(value, float) and hasattr(task, setter) and value > 0:
            out.append(Tunable(index, f"{name} {attr}", attr, value, max(4.0 * value, 1.0)))
    gain = getattr(task, "gain", None)
    if isinstance(gain, float) and b.spec.type.value_kind is not None:
        out.append(Tunable(index, f"{name} gain", "gain", gain, 1.0))
    return out
