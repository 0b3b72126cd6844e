"""A robot's metadata: the ``robot.toml`` beside a shipped model (its MJCF and scene files,
velocity limits, the free joint's, frame roles, feet), parsed strictly.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Union

from .._errors import ModelError, did_you_mean

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

METADATA_FILE = "robot.toml"
"""Name of the metadata file in a shipped model's folder."""


FRAME_ROLES = ("end_effectors", "feet", "hands", "head", "torso", "pelvis")
"""Roles a ``[frames]`` table may assign site names to."""


PathLike = Union[str, "os.PathLike[str]"]


MetadataSource = Union[PathLike, Mapping[str, Any], "RobotMetadata"]


@dataclass(frozen=True)
class FootInfo:
    """A foot: the site at the centre of its sole and the sole's size."""

    site: str
    """Name of the site at the sole centre (z axis normal to the sole, pointing up)."""
    sole_size: tuple[float, float] | None = None
    """(length along the site x axis, width along its y axis) in [m], or None if unknown."""


@dataclass(frozen=True)
class RobotMetadata:
    """The contents of a ``robot.toml`` file, parsed strictly (unknown keys are errors)."""

    description: str = ""
    """One line describing the robot."""
    model: str | None = None
    """File name of the robot MJCF, relative to the metadata file."""
    scene: str | None = None
    """File name of the scene MJCF (robot plus floor and light), relative to the metadata file."""
    default_keyframe: str | None = None
    """Keyframe to start from when none is given."""
    velocity_limits: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    """Joint name -> maximum absolute velocity in [rad/s] (hinge) or [m/s] (slide)."""
    free_joint_velocity_limit: tuple[float, float] | None = None
    """(linear [m/s], angular [rad/s]) bound on every free joint's twist, or None."""
    acceleration_limits: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    """Joint name -> maximum absolute acceleration in [rad/s^2] (hinge) or [m/s^2] (slide),
    the default of ``qpik.AccelerationLimit(robot)``."""
    frames: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: MappingProxyType({}))
    """Role (one of :data:`FRAME_ROLES`) -> site names."""
    feet: Mapping[str, FootInfo] = field(default_factory=lambda: MappingProxyType({}))
    """Foot site name -> :class:`FootInfo`, in the order of ``frames.feet``."""
    source: str = "<metadata>"
    """Where the metadata came from (a file path, or ``<metadata dict>``), for messages."""

    @classmethod
    def from_file(cls, path: PathLike) -> RobotMetadata:
        """Read and check a ``robot.toml`` file.

        Raises:
            ModelError: The file is missing, is not TOML, or has an unknown or invalid key;
                the message names the file and the key.
        """
        path = Path(path)
        try:
            with path.open("rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError as err:
            raise ModelError(f"robot metadata file {str(path)!r} does not exist") from err
        except (OSError, tomllib.TOMLDecodeError) as err:
            raise ModelError(f"{path}: cannot read robot metadata: {err}") from err
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, source: str = "<metadata dict>"
    ) -> RobotMetadata:
        """Check a metadata mapping with the layout of ``robot.toml``.

        Args:
            data: The mapping (as ``tomllib`` returns it).
            source: Name used in error messages.

        Raises:
            ModelError: A key is unknown or a value is invalid; the message names ``source``
                and the key path.
        """
        p = _Parser(source)
        data = p.table(data, "")
        p.keys(
            data,
            "",
            (
                "description",
                "model",
                "scene",
                "default_keyframe",
                "velocity_limits",
                "free_joint_velocity_limit",
                "frames",
                "feet",
                "acceleration_limits",
            ),
        )
        description = p.string(data.get("description", ""), "description")
        model = p.opt_string(data.get("model"), "model")
        scene = p.opt_string(data.get("scene"), "scene")
        default_keyframe = p.opt_string(data.get("default_keyframe"), "default_keyframe")

        velocity_limits: dict[str, float] = {}
        vel = p.table(data.get("velocity_limits", {}), "velocity_limits")
        for joint, value in vel.items():
            velocity_limits[joint] = p.positive(value, f"velocity_limits.{joint}")

        acceleration_limits: dict[str, float] = {}
        acc = p.table(data.get("acceleration_limits", {}), "acceleration_limits")
        for joint, value in acc.items():
            acceleration_limits[joint] = p.positive(value, f"acceleration_limits.{joint}")

        free_limit: tuple[float, float] | None = None
        if "free_joint_velocity_limit" in data:
            key = "free_joint_velocity_limit"
            fj = p.table(data[key], key)
            p.keys(fj, key, ("linear", "angular"), required=("linear", "angular"))
            free_limit = (
                p.positive(fj["linear"], f"{key}.linear"),
                p.positive(fj["angular"], f"{key}.angular"),
            )

        frames: dict[str, tuple[str, ...]] = {}
        fr = p.table(data.get("frames", {}), "frames")
        p.keys(fr, "frames", FRAME_ROLES)
        for role, names in fr.items():
            frames[role] = p.names(names, f"frames.{role}")

        feet_tab = p.table(data.get("feet", {}), "feet")
        foot_sites = frames.get("feet")
        if foot_sites is None:
            foot_sites = tuple(feet_tab)
            if foot_sites:
                frames["feet"] = foot_sites
        feet: dict[str, FootInfo] = {}
        for site, info in feet_tab.items():
            if site not in foot_sites:
                raise ModelError(
                    f"{source}: feet.{site}: {site!r} is not listed in frames.feet "
                    f"{list(foot_sites)}{did_you_mean(site, foot_sites)}"
                )
            key = f"feet.{site}"
            info = p.table(info, key)
            p.keys(info, key, ("sole_size",))
            sole = None
            if "sole_size" in info:
                sole = p.pair(info["sole_size"], f"{key}.sole_size")
            feet[site] = FootInfo(site=site, sole_size=sole)
        feet = {s: feet.get(s, FootInfo(site=s)) for s in foot_sites}

        return cls(
            description=description,
            model=model,
            scene=scene,
            default_keyframe=default_keyframe,
            velocity_limits=MappingProxyType(velocity_limits),
            free_joint_velocity_limit=free_limit,
            acceleration_limits=MappingProxyType(acceleration_limits),
            frames=MappingProxyType(frames),
            feet=MappingProxyType(feet),
            source=source,
        )


class _Parser:
    """Type checks for metadata values; every error names the source and the key path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> ModelError:
        where = f"{key}: " if key else ""
        return ModelError(f"{self.source}: {where}{problem}")

    def table(self, value: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a table, got {type(value).__name__}")
        return value

    def keys(
        self,
        table: Mapping[str, Any],
        key: str,
        allowed: Sequence[str],
        *,
        required: Sequence[str] = (),
    ) -> None:
        prefix = f"{key}." if key else ""
        for k in table:
            if k not in allowed:
                raise self.fail(
                    f"{prefix}{k}",
                    f"unknown key{did_you_mean(k, allowed)} (allowed: {', '.join(allowed)})",
                )
        for k in required:
            if k not in table:
                raise self.fail(f"{prefix}{k}", "missing required key")

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"expected a string, got {value!r}")
        return value

    def opt_string(self, value: Any, key: str) -> str | None:
        return None if value is None else self.string(value, key)

    def positive(self, value: Any, key: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"expected a number, got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise self.fail(key, f"expected a finite number > 0, got {value!r}")
        return float(value)

    def names(self, value: Any, key: str) -> tuple[str, ...]:
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.fail(key, f"expected a list of site names, got {value!r}")
        if len(set(value)) != len(value):
            raise self.fail(key, f"duplicate names in {value!r}")
        return tuple(value)

    def pair(self, value: Any, key: str) -> tuple[float, float]:
        if not isinstance(value, list) or len(value) != 2:
            raise self.fail(key, f"expected [length, width] in [m], got {value!r}")
        a, b = (self.positive(v, key) for v in value)
        return (a, b)
