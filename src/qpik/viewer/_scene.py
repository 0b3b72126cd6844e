"""The 3-D scene: the model's geoms as viser meshes under one frame per body, the floor,
the contacts and the support polygon, and a gizmo per draggable target.

Geoms are added once, in their body's frame (``geom_pos``, ``geom_quat``); a frame update
moves only the bodies (``xpos``, ``xquat`` of the snapshot). Primitives become meshes
(trimesh), the model's meshes are taken as they are; planes become a grid on a flat tile.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from ._state import Draggable, Snapshot

_VISIBLE_GROUPS = 3
"""Geom groups 0-2 are drawn (MuJoCo's viewer default); higher groups (often collision
geoms) are not."""

_PLANE_HALF = 2.0
"""Half size [m] of the tile drawn for an infinite plane."""

_STILL = 2e-5
"""A body that moved less than this ([m], or quaternion components) since it was last sent
is not sent again (a hundredth of a pixel at a metre)."""

_TARGET_COLORS = {"pose": (255, 140, 0), "point": (40, 200, 255)}


def _color(model: mujoco.MjModel, g: int) -> tuple[tuple[int, int, int], float]:
    rgba = np.array(model.geom_rgba[g], dtype=float)
    mat = int(model.geom_matid[g])
    if mat >= 0:
        rgba = np.array(model.mat_rgba[mat], dtype=float)
    rgb = tuple(round(255 * float(np.clip(c, 0.0, 1.0))) for c in rgba[:3])
    return (rgb[0], rgb[1], rgb[2]), float(rgba[3])


def geom_mesh(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices (n, 3) [m] and triangles (m, 3) of geom ``g`` in its own frame, or None for
    a type not drawn as a mesh (plane, height field, SDF)."""
    import trimesh

    t = int(model.geom_type[g])
    size = np.asarray(model.geom_size[g], dtype=float)
    G = mujoco.mjtGeom
    if t == G.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif t == G.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(size[:3])
    elif t == G.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2.0 * size[1], radius=size[0], count=[12, 24])
    elif t == G.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=24)
    elif t == G.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2.0 * size[:3])
    elif t == G.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
        f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
        return (
            np.array(model.mesh_vert[v0 : v0 + nv], dtype=np.float32),
            np.array(model.mesh_face[f0 : f0 + nf], dtype=np.uint32),
        )
    else:
        return None
    v = np.asarray(mesh.vertices, dtype=np.float32)
    # trimesh's capsule may start at the origin; MuJoCo's primitives are centred.
    v -= 0.5 * (v.min(axis=0) + v.max(axis=0))
    return v, np.asarray(mesh.faces, dtype=np.uint32)


class Scene:
    """The viser scene of one model (shared by every connected browser).

    Args:
        server: The ``viser.ViserServer``.
        model: The rendered model (the plant's: the robot's scene when it has one).
        draggables: The targets to give a gizmo.
        on_drag: Called with (draggable index, position, wxyz, the browser's event) when a
            gizmo moves.
    """

    def __init__(
        self,
        server: Any,
        model: mujoco.MjModel,
        draggables: tuple[Draggable, ...],
        on_drag: Callable[[int, np.ndarray, np.ndarray, Any], None],
    ) -> None:
        self._server = server
        scene = server.scene
        self.bodies: list[int] = []
        """The bodies drawn (those with a visible geom), world body excluded."""
        self.frames: dict[int, Any] = {}
        """Body -> its viser frame (the parent of its geoms)."""
        drawn = 0
        for g in range(model.ngeom):
            if int(model.geom_group[g]) >= _VISIBLE_GROUPS:
                continue
            rgb, alpha = _color(model, g)
            if alpha <= 0.0:
                continue
            body = int(model.geom_bodyid[g])
            if int(model.geom_type[g]) == mujoco.mjtGeom.mjGEOM_PLANE:
                self._plane(model, g, rgb)
                continue
            mesh = geom_mesh(model, g)
            if mesh is None:
                continue
            parent = "/world" if body == 0 else self._body_frame(model, body)
            scene.add_mesh_simple(
                f"{parent}/geom{g}",
                vertices=mesh[0],
                faces=mesh[1],
                color=rgb,
                opacity=None if alpha >= 1.0 else alpha,
                position=tuple(model.geom_pos[g]),
                wxyz=tuple(model.geom_quat[g]),
            )
            drawn += 1
        self.geoms_drawn = drawn
        self._last_pose = np.full((model.nbody, 7), np.inf)
        self._contacts = scene.add_point_cloud(
            "/contacts",
            points=np.zeros((1, 3), dtype=np.float32),
            colors=(230, 30, 30),
            point_size=0.02,
            point_shape="circle",
            visible=False,
        )
        self._polygon = scene.add_line_segments(
            "/support_polygon",
            points=np.zeros((1, 2, 3), dtype=np.float32),
            colors=(20, 160, 60),
            thickness=3.0,
            thickness_units="screen",
            visible=False,
        )
        self.gizmos: list[Any] = []
        for i, d in enumerate(draggables):
            gizmo = scene.add_transform_controls(
                f"/targets/{d.name}",
                scale=0.2,
                disable_rotations=d.kind == "point",
                depth_test=False,
            )
            scene.add_icosphere(
                f"/targets/{d.name}/marker", radius=0.012, color=_TARGET_COLORS[d.kind]
            )
            gizmo.on_update(_gizmo_callback(i, gizmo, on_drag))
            self.gizmos.append(gizmo)

    def show_footprints(self, footprints: Any) -> None:
        """Draw a walk's footprints (:class:`qpik.experiment.walking.footprints.Footprints`):
        the planned ones as outlines, the achieved ones (recorded so far) filled; call
        again to add the new achieved ones."""
        from ..experiment.walking.footprints import ACHIEVED_RGBA, PLANNED_RGBA

        drawn = getattr(self, "_footprints_drawn", None)
        if drawn is None or drawn[0] is not footprints:
            for handle in getattr(self, "_footprint_handles", []):
                handle.remove()
            self._footprint_handles: list[Any] = []
            segments = [(f, PLANNED_RGBA[f.side]) for f in footprints.planned]
            for i, (f, rgba) in enumerate(segments):
                p = f.corners(footprints.sole).astype(np.float32)
                self._footprint_handles.append(
                    self._server.scene.add_line_segments(
                        f"/walk/planned{i}",
                        points=np.stack([p, np.roll(p, -1, axis=0)], axis=1),
                        colors=tuple(int(255 * c) for c in rgba[:3]),
                        thickness=2.0,
                        thickness_units="screen",
                    )
                )
            drawn = (footprints, 0)
        n = drawn[1]
        for i, f in enumerate(footprints.achieved[n:], start=n):
            length, width = footprints.sole
            self._footprint_handles.append(
                self._server.scene.add_box(
                    f"/walk/achieved{i}",
                    color=tuple(int(255 * c) for c in ACHIEVED_RGBA[f.side][:3]),
                    dimensions=(length, width, 0.002),
                    position=tuple(f.corners(footprints.sole)[:, :3].mean(axis=0)),
                    wxyz=(float(np.cos(f.yaw / 2)), 0.0, 0.0, float(np.sin(f.yaw / 2))),
                    opacity=0.7,
                )
            )
        self._footprints_drawn = (footprints, len(footprints.achieved))

    def _body_frame(self, model: mujoco.MjModel, body: int) -> str:
        if body not in self.frames:
            name = f"/robot/body{body}"
            self.frames[body] = self._server.scene.add_frame(name, show_axes=False)
            self.bodies.append(body)
        return str(self.frames[body].name)

    def _plane(self, model: mujoco.MjModel, g: int, rgb: tuple[int, int, int]) -> None:
        sx, sy = (float(s) if s > 0 else _PLANE_HALF for s in model.geom_size[g][:2])
        scene = self._server.scene
        pos = tuple(model.geom_pos[g])
        quat = tuple(model.geom_quat[g])
        scene.add_box(
            f"/world/plane{g}",
            color=rgb,
            dimensions=(2 * sx, 2 * sy, 0.002),
            position=(pos[0], pos[1], pos[2] - 0.001),
            wxyz=quat,
            opacity=0.6,
        )
        scene.add_grid(
            f"/world/plane{g}_grid",
            width=2 * sx,
            height=2 * sy,
            position=pos,
            wxyz=quat,
            cell_size=0.1,
            section_size=0.5,
        )

    def update(self, snap: Snapshot, *, moving_targets: bool = True) -> None:
        """Move the bodies, contacts, polygon and the (not held) gizmos to ``snap``."""
        # Only the bodies that moved (one vectorized test; viser checks each pose alone).
        pose = np.concatenate([snap.xpos, snap.xquat], axis=1)
        moved = np.any(np.abs(pose - self._last_pose) > _STILL, axis=1)
        self._last_pose[moved] = pose[moved]
        for b in self.bodies:
            if moved[b]:
                frame = self.frames[b]
                frame.position = snap.xpos[b]
                frame.wxyz = snap.xquat[b]
        if len(snap.contacts):
            self._contacts.points = snap.contacts.astype(np.float32)
            self._contacts.visible = True
        elif self._contacts.visible:
            self._contacts.visible = False
        if len(snap.polygon) >= 2:
            p = np.zeros((len(snap.polygon), 3), dtype=np.float32)
            p[:, :2] = snap.polygon
            p[:, 2] = 0.003
            self._polygon.points = np.stack([p, np.roll(p, -1, axis=0)], axis=1)
            self._polygon.visible = True
        elif self._polygon.visible:
            self._polygon.visible = False
        for gizmo, (pos, wxyz), held in zip(self.gizmos, snap.targets, snap.held, strict=True):
            if not held and moving_targets:
                gizmo.position = pos
                gizmo.wxyz = wxyz


def _gizmo_callback(
    index: int, gizmo: Any, on_drag: Callable[[int, np.ndarray, np.ndarray, Any], None]
) -> Callable[[Any], None]:
    def callback(event: Any) -> None:
        on_drag(index, np.asarray(gizmo.position), np.asarray(gizmo.wxyz), event)

    return callback
