"""Checks of a spec against its model: frames, joints, keyframes, equalities and geoms
the spec names must exist; frame types are resolved (``site``, ``body`` or ``geom``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import mujoco

from ..._errors import QpikError, did_you_mean, listing, shown
from ...model.frames import frame_names, kinds_named
from ...model.robot import Robot, load_robot
from ..targets import Keyframe, Offset, Static
from .schema import Spec, TaskType, spec_error


def load_spec_robot(spec: Spec) -> Robot:
    """Load the robot a spec names; a missing model is a :class:`SpecError` on ``model``."""
    model: str | Path = spec.model
    if spec.source is not None and (spec.model.endswith(".xml") or "/" in spec.model):
        candidate = spec.source.parent / spec.model
        model = candidate if candidate.exists() else Path(spec.model)
    try:
        return load_robot(model)
    except QpikError as err:
        raise spec_error(spec, "model", str(err)) from None


def _names_of(model: mujoco.MjModel, obj: mujoco.mjtObj, count: int) -> list[str]:
    names = (mujoco.mj_id2name(model, obj, i) for i in range(count))
    return [n for n in names if n]


def _resolve_frame(
    spec: Spec, model: mujoco.MjModel, path: str, name: str, frame_type: str | None
) -> str:
    found = kinds_named(model, name)
    if frame_type is not None:
        if frame_type in found:
            return frame_type
        hint = did_you_mean(name, frame_names(model, frame_type))
        other = found
        also = f" (it is a {other[0]}: set {path}_type = {other[0]!r})" if other else ""
        raise spec_error(
            spec, path, f"{frame_type} {shown(name)} not found in the model{hint}{also}"
        )
    if found:
        return found[0]
    every = frame_names(model, "site") + frame_names(model, "body")
    hint = did_you_mean(name, every)
    raise spec_error(
        spec,
        path,
        f"no site, body or geom named {shown(name)} in the model{hint} (frames: {listing(every)})",
    )


def check_against_model(spec: Spec, model: mujoco.MjModel | None = None) -> Spec:
    """Check the names a spec uses against its model; resolve frame types.

    Args:
        spec: A structurally valid spec.
        model: The model to check against; None loads the spec's robot.

    Returns:
        The spec with every ``frame_type`` / ``root_type`` filled in.
    """
    if model is None:
        model = load_spec_robot(spec).model
    keys = _names_of(model, mujoco.mjtObj.mjOBJ_KEY, model.nkey)
    joints = _names_of(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt)
    if spec.keyframe is not None and spec.keyframe not in keys:
        hint = did_you_mean(spec.keyframe, keys)
        raise spec_error(
            spec,
            "keyframe",
            f"keyframe {shown(spec.keyframe)} not found in the model{hint} "
            f"(keyframes: {listing(keys)})",
        )
    tasks = []
    for task in spec.tasks:
        changes: dict[str, Any] = {}
        if task.frame is not None:
            changes["frame_type"] = _resolve_frame(
                spec, model, f"{task.path}.frame", task.frame, task.frame_type
            )
        if task.root is not None:
            changes["root_type"] = _resolve_frame(
                spec, model, f"{task.path}.root", task.root, task.root_type
            )
        if (
            task.type in (TaskType.POSTURE, TaskType.DAMPING, TaskType.LOW_ACCELERATION)
            and isinstance(task.cost, tuple)
            and len(task.cost) != model.nv
        ):
            raise spec_error(
                spec,
                f"{task.path}.cost",
                f"expected a number or an array of length nv = {model.nv}, "
                f"got an array of length {len(task.cost)}",
            )
        for i, j in enumerate(task.joints):
            _check_joint(spec, f"{task.path}.joints[{i}]", j, joints)
        if task.type is TaskType.EQUALITY:
            eqs = _names_of(model, mujoco.mjtObj.mjOBJ_EQUALITY, model.neq)
            if model.neq == 0:
                raise spec_error(spec, task.path, "the model has no equality constraints")
            for i, e in enumerate(task.equalities or ()):
                if e not in eqs:
                    raise spec_error(
                        spec,
                        f"{task.path}.equalities[{i}]",
                        f"equality {shown(e)} not found{did_you_mean(e, eqs)}",
                    )
        target = task.target
        tpath = f"{task.path}.target"
        if isinstance(target, (Static, Offset)):
            for j in target.joints:
                _check_joint(spec, f"{tpath}.joints.{j}", j, joints)
        if isinstance(target, Keyframe) and target.keyframe not in keys:
            raise spec_error(
                spec,
                f"{tpath}.keyframe",
                f"keyframe {shown(target.keyframe)} not found in the model"
                f"{did_you_mean(target.keyframe, keys)} (keyframes: {listing(keys)})",
            )
        tasks.append(dataclasses.replace(task, **changes) if changes else task)
    lim = spec.limits
    if lim.velocity is not None:
        for j in lim.velocity.joints:
            _check_joint(spec, f"limits.velocity.joints.{j}", j, joints)
    if lim.acceleration is not None:
        for j in lim.acceleration.joints:
            _check_joint(spec, f"limits.acceleration.joints.{j}", j, joints)
    if lim.collision is not None:
        geoms = _names_of(model, mujoco.mjtObj.mjOBJ_GEOM, model.ngeom)
        for i, pair in enumerate(lim.collision.pairs):
            for side, group in enumerate(pair):
                for k, g in enumerate(group):
                    if g not in geoms:
                        raise spec_error(
                            spec,
                            f"limits.collision.pairs[{i}][{side}][{k}]",
                            f"geom {shown(g)} not found in the model{did_you_mean(g, geoms)}",
                        )
    return dataclasses.replace(spec, tasks=tuple(tasks))


def _check_joint(spec: Spec, path: str, name: str, joints: list[str]) -> None:
    if name not in joints:
        hint = did_you_mean(name, joints)
        raise spec_error(spec, path, f"joint {shown(name)} not found in the model{hint}")
