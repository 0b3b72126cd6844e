"""Footprints of a walk to draw in the video and the viewer: the planned ones (the start
feet and every landing) and the achieved ones (each foot where it was measured at its
touch-down tick), as sole rectangles on the ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ...walk import Side, sole_corners

PLANNED_RGBA = {"left": (0.15, 0.35, 0.9, 0.35), "right": (0.9, 0.2, 0.2, 0.35)}
"""Colours of the planned footprints (translucent)."""
ACHIEVED_RGBA = {"left": (0.1, 0.2, 0.6, 0.85), "right": (0.6, 0.1, 0.1, 0.85)}
"""Colours of the achieved footprints."""
LIFT = 0.002
"""[m] Drawn this far above the ground (planned) and twice that (achieved)."""


@dataclass(frozen=True)
class Footprint:
    """One sole on the ground.

    Attributes:
        side: ``"left"`` or ``"right"``.
        position: (3,) sole centre [m] (world).
        yaw: Heading of the sole's length axis [rad].
        planned: A planned footprint (else achieved, measured at touch-down).
    """

    side: Side
    position: np.ndarray
    yaw: float
    planned: bool

    def corners(self, sole: tuple[float, float]) -> np.ndarray:
        """(4, 3) corners [m], counter-clockwise, at the drawing height."""
        out = np.empty((4, 3))
        out[:, :2] = sole_corners(self.position[:2], self.yaw, sole=sole)
        out[:, 2] = self.position[2] + (LIFT if self.planned else 2 * LIFT)
        return out


class Footprints:
    """The planned footprints of a walk and the achieved ones recorded so far.

    Args:
        planned: The planned footprints (start feet, then the landings in order).
        landings: ``(tick, side)`` of each landing, in order.
        sole: (length, width) [m].
    """

    def __init__(
        self,
        planned: list[Footprint],
        landings: list[tuple[int, Side]],
        sole: tuple[float, float],
    ) -> None:
        self.planned = tuple(planned)
        self._landings = dict(landings)
        self.sole = sole
        self.achieved: list[Footprint] = []

    def record(self, tick: int, side_pose: dict[Side, tuple[np.ndarray, float]]) -> None:
        """At a landing tick, add the landed foot's measured ``(position, yaw)``."""
        side = self._landings.get(tick)
        if side is None:
            return
        pos, yaw = side_pose[side]
        self.achieved.append(Footprint(side, np.array(pos, dtype=float), float(yaw), False))

    def all(self) -> list[Footprint]:
        """The planned footprints, then the achieved ones so far."""
        return [*self.planned, *self.achieved]


def draw_footprints(scene: mujoco.MjvScene, footprints: Footprints) -> None:
    """Add each footprint as a thin box to a MuJoCo scene (after ``update_scene``), as many
    as the scene has room for."""
    length, width = footprints.sole
    for f in footprints.all():
        if scene.ngeom >= scene.maxgeom:
            return
        c, s = np.cos(f.yaw), np.sin(f.yaw)
        mat = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).reshape(-1)
        pos = np.array(f.position, dtype=float)
        pos[2] += LIFT if f.planned else 2 * LIFT
        rgba = np.array(PLANNED_RGBA[f.side] if f.planned else ACHIEVED_RGBA[f.side], np.float32)
        size = np.array([length / 2, width / 2, 0.0005 if f.planned else 0.001])
        mujoco.mjv_initGeom(
            scene.geoms[scene.ngeom], int(mujoco.mjtGeom.mjGEOM_BOX), size, pos, mat, rgba
        )
        scene.ngeom += 1
