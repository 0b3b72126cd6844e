"""What a physics run stands on: the robot's scene, a scene file named by the spec, or a
floor plane added under the robot (``[physics] floor = true``).

The floor is a plane at the height of the lowest point of the robot's collision geoms at
the start configuration, added with :class:`mujoco.MjSpec` to the robot's own MJCF. It
collides with the robot's geoms by their ``contype``/``conaffinity``; a geom that collides
with nothing (``contype = conaffinity = 0``, as in MJX models that list their contacts as
``<pair>``) on a body that carries one of the spec's contact frames (the feet) gets an
explicit pair with the floor (``condim = 3``, MuJoCo's default friction).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from ..._errors import ModelError

FLOOR_NAME = "qpik_floor"
"""Name of the plane ``floor = true`` adds."""


def has_free_joint(model: mujoco.MjModel) -> bool:
    """The model has a floating base (a free joint)."""
    return bool(np.any(model.jnt_type == int(mujoco.mjtJoint.mjJNT_FREE)))


def has_ground(model: mujoco.MjModel) -> bool:
    """The model has a geom fixed to the world that something can touch (a floor, a
    terrain): a world-body geom that collides by its bits or takes part in a ``<pair>``."""
    world = np.flatnonzero(model.geom_bodyid == 0)
    paired = set(model.pair_geom1.tolist()) | set(model.pair_geom2.tolist())
    for g in world:
        if model.geom_contype[g] or model.geom_conaffinity[g] or int(g) in paired:
            return True
    return False


def lowest_point(model: mujoco.MjModel, data: mujoco.MjData, geoms: Sequence[int]) -> float:
    """The lowest world height [m] of ``geoms`` at ``data``'s kinematics (exact for
    spheres, capsules, cylinders, boxes and ellipsoids; the bounding box of others)."""
    low = np.inf
    for g in geoms:
        R = data.geom_xmat[g].reshape(3, 3)
        z = float(data.geom_xpos[g, 2])
        s = model.geom_size[g]
        t = int(model.geom_type[g])
        rz = np.abs(R[2])  # |world z| of each local axis
        if t == int(mujoco.mjtGeom.mjGEOM_PLANE):
            continue
        if t == int(mujoco.mjtGeom.mjGEOM_SPHERE):
            drop = s[0]
        elif t == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
            drop = rz[2] * s[1] + s[0]
        elif t == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
            drop = rz[2] * s[1] + s[0] * np.sqrt(max(0.0, 1.0 - rz[2] ** 2))
        elif t == int(mujoco.mjtGeom.mjGEOM_BOX):
            drop = float(rz @ s[:3])
        elif t == int(mujoco.mjtGeom.mjGEOM_ELLIPSOID):
            drop = float(np.sqrt(np.sum((R[2] * s[:3]) ** 2)))
        else:  # mesh, sdf, hfield: the local bounding box
            center, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
            z = z + float(R[2] @ center)
            drop = float(rz @ half)
        low = min(low, z - float(drop))
    return float(low)


def frame_bodies(model: mujoco.MjModel, frames: Sequence[tuple[str, str]]) -> set[int]:
    """Bodies of ``(name, kind)`` frames (site, body or geom)."""
    out: set[int] = set()
    for name, kind in frames:
        if kind == "site":
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
            if i >= 0:
                out.add(int(model.site_bodyid[i]))
        elif kind == "geom":
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            if i >= 0:
                out.add(int(model.geom_bodyid[i]))
        elif kind == "body":
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if i >= 0:
                out.add(i)
    return out


def floor_geoms(
    model: mujoco.MjModel, feet: Sequence[tuple[str, str]]
) -> tuple[list[int], list[int]]:
    """The robot's geoms that would touch a floor: those that collide by their bits, and
    those on the bodies of ``feet`` (contact frames ``(name, kind)``) that collide with
    nothing and need an explicit pair."""
    bodies = frame_bodies(model, feet)
    by_bits, paired = [], []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0:
            continue
        if model.geom_contype[g] or model.geom_conaffinity[g]:
            by_bits.append(g)
        elif int(model.geom_bodyid[g]) in bodies:
            paired.append(g)
    return by_bits, paired


def with_floor(
    path: Path, model: mujoco.MjModel, q0: np.ndarray, feet: Sequence[tuple[str, str]]
) -> tuple[mujoco.MjModel, float]:
    """The robot's MJCF at ``path`` plus a floor plane under its lowest collision geom at
    ``q0`` (see the module's docstring), compiled, and the floor's height [m].

    Args:
        path: The robot's MJCF file (``model`` compiled from it).
        model: The compiled robot.
        q0: Start configuration of ``model``, (nq,).
        feet: The spec's contact frames ``(name, kind)``.

    Raises:
        ModelError: No geom of the robot can touch a floor, or the edited file does not
            compile.
    """
    by_bits, paired = floor_geoms(model, feet)
    if not by_bits and not paired:
        raise ModelError(
            "no geom of the robot can touch a floor (every geom has contype = conaffinity = 0 "
            "and no contact task names a frame on a geom's body)"
        )
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    mujoco.mj_kinematics(model, data)
    height = lowest_point(model, data, by_bits + paired)
    spec = mujoco.MjSpec.from_file(str(path))
    geoms = list(spec.geoms)
    names = [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(model.ngeom)
    ]
    if len(geoms) != model.ngeom or any(
        n and g.name != n for g, n in zip(geoms, names, strict=False)
    ):
        raise ModelError(f"{path}: the file's geoms do not match its compiled model")
    spec.worldbody.add_geom(
        name=FLOOR_NAME,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],
        pos=[0.0, 0.0, height],
        contype=1,
        conaffinity=1,
        condim=3,
    )
    for g in paired:
        geom = geoms[g]
        if not geom.name:
            geom.name = f"qpik_geom_{g}"
        spec.add_pair(geomname1=geom.name, geomname2=FLOOR_NAME, condim=3)
    try:
        return spec.compile(), height
    except ValueError as err:
        raise ModelError(f"{path} with a floor does not compile: {err}") from None
