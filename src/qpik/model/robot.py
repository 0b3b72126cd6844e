"""Find and load robot models: the shipped ones (``models/<name>/``) and any MJCF file.

A shipped model is a folder holding the robot MJCF, a ``scene.xml`` (floor and light around
it) and a ``robot.toml`` with the facts MuJoCo does not store: velocity limits, which sites
are end effectors or feet, the sole size of each foot and the default keyframe. A user's
own MJCF loads without any metadata; metadata can be given explicitly (a path or a dict).

:class:`Robot` bundles a compiled model with those facts, checked against the model.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import mujoco
import numpy as np

from .._errors import InvalidInput, ModelError, did_you_mean
from .frames import FrameKind
from .metadata import METADATA_FILE, FootInfo, MetadataSource, PathLike, RobotMetadata
from .resources import data_dir

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover - exercised on Python 3.10 only
    pass


_MJCF_SUFFIXES = (".xml", ".mjcf")


def shipped_models() -> list[str]:
    """Names of the robot models shipped with qpik, sorted."""
    root = data_dir("models")
    return sorted(p.name for p in root.iterdir() if (p / METADATA_FILE).is_file())


def _shipped_dir(name: str) -> Path:
    names = shipped_models()
    if name not in names:
        raise ModelError(
            f"unknown robot model {name!r}{did_you_mean(name, names)} "
            f"Shipped models: {', '.join(names)}. "
            "To load your own MJCF, pass a path to the .xml file."
        )
    return data_dir("models") / name


def _looks_like_path(name_or_path: PathLike) -> bool:
    if isinstance(name_or_path, os.PathLike):
        return True
    s = str(name_or_path)
    return (
        "/" in s
        or os.sep in s
        or (os.altsep is not None and os.altsep in s)
        or s.lower().endswith(_MJCF_SUFFIXES)
    )


@contextmanager
def _mujoco_messages() -> Iterator[list[str]]:
    """Collect MuJoCo's warnings instead of letting it print them (and write a
    ``MUJOCO_LOG.TXT`` into the working directory).

    MuJoCo's warning hook is process-global; it is restored on exit.
    """
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


def _compile(path: Path) -> mujoco.MjModel:
    if not path.exists():
        raise ModelError(f"model file {str(path)!r} does not exist")
    if path.is_dir():
        raise ModelError(f"model path {str(path)!r} is a directory, expected an MJCF .xml file")
    with _mujoco_messages() as messages:
        try:
            model = mujoco.MjModel.from_xml_path(str(path))
        except Exception as err:  # MuJoCo reports every compile failure as an exception
            detail = " ".join(str(err).split())
            raise ModelError(f"{path}: MuJoCo could not compile the model: {detail}") from err
    for msg in messages:
        warnings.warn(f"{path}: MuJoCo warning: {msg}", RuntimeWarning, stacklevel=3)
    return model


def _resolve(name_or_path: PathLike, *, scene: bool) -> tuple[str, Path, RobotMetadata | None]:
    """Return (name, MJCF path to compile, metadata or None)."""
    if _looks_like_path(name_or_path):
        if scene:
            raise InvalidInput(
                "scene=True selects the scene of a shipped model; pass the scene file's "
                "path instead when loading your own MJCF"
            )
        path = Path(name_or_path).expanduser()
        return path.stem, path, None
    name = str(name_or_path)
    folder = _shipped_dir(name)
    meta = RobotMetadata.from_file(folder / METADATA_FILE)
    file = meta.scene if scene else meta.model
    if file is None:
        key = "scene" if scene else "model"
        raise ModelError(f"{meta.source}: {key}: missing; cannot locate the MJCF file")
    return name, folder / file, meta


def load_model(name_or_path: PathLike, *, scene: bool = False) -> mujoco.MjModel:
    """Compile a shipped robot model (by name) or any MJCF file (by path).

    Args:
        name_or_path: A shipped model name (see :func:`shipped_models`) or a path to an MJCF
            file. Strings containing a path separator or ending in ``.xml`` are paths.
        scene: For a shipped model, load its ``scene.xml`` (robot on a floor, with a
            light) instead of the bare robot.

    Returns:
        The compiled model.

    Raises:
        ModelError: Unknown shipped name (the message lists the shipped names), a missing
            file, or an MJCF that does not compile (the message names the file and carries
            MuJoCo's message).
    """
    _, path, _ = _resolve(name_or_path, scene=scene)
    return _compile(path)


def load_robot(
    name_or_path: PathLike,
    *,
    scene: bool = False,
    metadata: MetadataSource | None = None,
) -> Robot:
    """Load a model with its metadata as a :class:`Robot`.

    Args:
        name_or_path: A shipped model name or a path to an MJCF file.
        scene: For a shipped model, load its ``scene.xml`` instead of the bare robot.
        metadata: Metadata to use instead of the shipped ``robot.toml``: a path to a TOML
            file, a mapping with the same layout, or a :class:`RobotMetadata`. A user's own
            MJCF has no metadata unless this is given.

    Raises:
        ModelError: As :func:`load_model`; also invalid metadata, or metadata that names
            joints, sites or keyframes the model lacks.
    """
    name, path, meta = _resolve(name_or_path, scene=scene)
    model = _compile(path)
    if metadata is not None:
        meta = _as_metadata(metadata)
    return Robot._build(model, name=name, path=path, metadata=meta)


def _as_metadata(metadata: MetadataSource) -> RobotMetadata:
    if isinstance(metadata, RobotMetadata):
        return metadata
    if isinstance(metadata, Mapping):
        return RobotMetadata.from_dict(metadata)
    if isinstance(metadata, (str, os.PathLike)):
        return RobotMetadata.from_file(metadata)
    raise TypeError(
        f"metadata must be a path, a mapping or a RobotMetadata, not {type(metadata).__name__}"
    )


def model_fingerprint(model: mujoco.MjModel) -> tuple[int, int, tuple[str, ...]]:
    """(nq, nv, joint names): equal for models a task or limit can be shared between."""
    names = tuple(
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i) or "" for i in range(model.njnt)
    )
    return (int(model.nq), int(model.nv), names)


@dataclass(frozen=True)
class FreeJoint:
    """A free (6-DoF floating-base) joint."""

    name: str
    """Joint name."""
    id: int
    """Joint id."""
    body_id: int
    """Id of the body it moves."""
    qpos: slice
    """Its 7 entries of ``qpos``: position [m] then unit quaternion (w, x, y, z)."""
    qvel: slice
    """Its 6 entries of ``qvel``: linear [m/s] then angular [rad/s] velocity."""


@dataclass(frozen=True)
class LimitedJoint:
    """A joint with a position range (``jnt_limited``)."""

    name: str
    """Joint name."""
    id: int
    """Joint id."""
    type: mujoco.mjtJoint
    """Joint type (hinge, slide or ball)."""
    qposadr: int
    """Address of its first entry in ``qpos``."""
    dofadr: int
    """Address of its first entry in ``qvel``."""
    range: np.ndarray = field(repr=False)
    """(2,) lower and upper bound in [rad] or [m]; for a ball joint (0, max angle [rad])."""


class Robot:
    """A compiled MuJoCo model plus the robot facts qpik needs, checked against the model.

    Build one with :func:`load_robot` or :meth:`Robot.from_model`. Attributes are read-only;
    mappings are read-only views and arrays are read-only (``keyframe()`` returns a copy).
    """

    model: mujoco.MjModel
    """The compiled model (shared, not copied)."""
    name: str
    """Shipped model name, else the MJCF file's stem, else the model's own name."""
    path: Path | None
    """The MJCF file the model was compiled from, or None."""
    metadata: RobotMetadata
    """The metadata (empty when none was given)."""
    nq: int
    """Number of configuration coordinates."""
    nv: int
    """Number of degrees of freedom."""
    nu: int
    """Number of actuators."""
    joint_names: tuple[str, ...]
    """Names of all joints, by id."""
    free_joints: tuple[FreeJoint, ...]
    """The free joints (floating bases)."""
    limited_joints: tuple[LimitedJoint, ...]
    """The joints with a position range, by id."""
    velocity_limits: Mapping[str, float]
    """Joint name -> max absolute velocity in [rad/s] or [m/s] (from metadata; may be empty)."""
    free_joint_velocity_limit: tuple[float, float] | None
    """(linear [m/s], angular [rad/s]) limit for free joints (from metadata), or None."""
    sites: tuple[str, ...]
    """Names of all sites, by id."""
    bodies: tuple[str, ...]
    """Names of all bodies, by id (``world`` first)."""
    geoms: tuple[str, ...]
    """Names of all geoms, by id (unnamed geoms are ``""``)."""
    frame_roles: Mapping[str, tuple[str, ...]]
    """Role (``end_effectors``, ``feet``, ``hands``, ``head``, ``torso``, ``pelvis``) -> sites."""
    end_effectors: tuple[str, ...]
    """Site names of the end effectors (metadata role ``end_effectors``)."""
    feet: Mapping[str, FootInfo]
    """Foot site name -> :class:`FootInfo` (metadata ``[frames] feet`` and ``[feet.*]``)."""
    keyframes: Mapping[str, np.ndarray]
    """Keyframe name -> read-only (nq,) qpos; unnamed keyframes are called ``key<i>``."""
    default_keyframe: str | None
    """Keyframe to start from (metadata ``default_keyframe``), or None."""
    joint_actuators: Mapping[str, int]
    """Joint name -> id of the first actuator that drives that joint directly."""
    fingerprint: tuple[int, int, tuple[str, ...]]
    """(nq, nv, joint names), to detect tasks or limits built for another model."""

    __slots__ = (
        "bodies",
        "default_keyframe",
        "end_effectors",
        "feet",
        "fingerprint",
        "frame_roles",
        "free_joint_velocity_limit",
        "free_joints",
        "geoms",
        "joint_actuators",
        "joint_names",
        "keyframes",
        "limited_joints",
        "metadata",
        "model",
        "name",
        "nq",
        "nu",
        "nv",
        "path",
        "sites",
        "velocity_limits",
    )

    def __init__(self) -> None:
        raise TypeError("use qpik.load_robot(...) or qpik.Robot.from_model(model)")

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Robot is read-only (cannot set {name!r})")

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nq={self.nq}, nv={self.nv}, nu={self.nu})"

    @classmethod
    def from_model(
        cls,
        model: mujoco.MjModel,
        *,
        metadata: MetadataSource | None = None,
        name: str | None = None,
    ) -> Robot:
        """Wrap an already compiled model.

        Args:
            model: The model.
            metadata: A path to a ``robot.toml``-style file, a mapping with its layout, a
                :class:`RobotMetadata`, or None for none.
            name: Name to report; default the model's own name.

        Raises:
            ModelError: ``nv == 0`` (nothing to control), a non-finite or empty joint range,
                or metadata naming joints, sites or keyframes the model lacks.
        """
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, not {type(model).__name__}")
        meta = None if metadata is None else _as_metadata(metadata)
        return cls._build(model, name=name, path=None, metadata=meta)

    @classmethod
    def _build(
        cls,
        model: mujoco.MjModel,
        *,
        name: str | None,
        path: Path | None,
        metadata: RobotMetadata | None,
    ) -> Robot:
        self = object.__new__(cls)
        meta = metadata if metadata is not None else RobotMetadata()
        where = str(path) if path is not None else (name or "model")
        if model.nv == 0:
            raise ModelError(f"{where}: nothing to control: the model has no degrees of freedom")

        def names(obj: mujoco.mjtObj, count: int) -> tuple[str, ...]:
            return tuple(mujoco.mj_id2name(model, obj, i) or "" for i in range(count))

        joint_names = names(mujoco.mjtObj.mjOBJ_JOINT, model.njnt)
        sites = names(mujoco.mjtObj.mjOBJ_SITE, model.nsite)
        bodies = names(mujoco.mjtObj.mjOBJ_BODY, model.nbody)
        geoms = names(mujoco.mjtObj.mjOBJ_GEOM, model.ngeom)

        free: list[FreeJoint] = []
        limited: list[LimitedJoint] = []
        for j in range(model.njnt):
            jtype = mujoco.mjtJoint(int(model.jnt_type[j]))
            qadr, vadr = int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])
            if jtype == mujoco.mjtJoint.mjJNT_FREE:
                free.append(
                    FreeJoint(
                        name=joint_names[j],
                        id=j,
                        body_id=int(model.jnt_bodyid[j]),
                        qpos=slice(qadr, qadr + 7),
                        qvel=slice(vadr, vadr + 6),
                    )
                )
            elif model.jnt_limited[j]:
                rng = np.array(model.jnt_range[j], dtype=float)
                if not np.all(np.isfinite(rng)):
                    raise ModelError(
                        f"{where}: joint {joint_names[j]!r} has non-finite range {rng.tolist()}"
                    )
                if not rng[0] < rng[1]:
                    raise ModelError(
                        f"{where}: joint {joint_names[j]!r} has an empty range {rng.tolist()}"
                    )
                rng.setflags(write=False)
                limited.append(
                    LimitedJoint(
                        name=joint_names[j],
                        id=j,
                        type=jtype,
                        qposadr=qadr,
                        dofadr=vadr,
                        range=rng,
                    )
                )

        # Metadata must describe this model: check every name it uses.
        src = meta.source
        joint_set = set(joint_names)
        for joint in meta.velocity_limits:
            if joint not in joint_set:
                raise ModelError(
                    f"{src}: velocity_limits.{joint}: no joint {joint!r} in the model"
                    f"{did_you_mean(joint, joint_names)}"
                )
            jtype = mujoco.mjtJoint(int(model.jnt_type[joint_names.index(joint)]))
            if jtype not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                raise ModelError(
                    f"{src}: velocity_limits.{joint}: only hinge and slide joints take a "
                    f"scalar velocity limit ({joint!r} is {jtype.name}); use "
                    "free_joint_velocity_limit for free joints"
                )
        for joint in meta.acceleration_limits:
            if joint not in joint_set:
                raise ModelError(
                    f"{src}: acceleration_limits.{joint}: no joint {joint!r} in the model"
                    f"{did_you_mean(joint, joint_names)}"
                )
        site_set = set(sites)
        for role, role_sites in meta.frames.items():
            for site in role_sites:
                if site not in site_set:
                    raise ModelError(
                        f"{src}: frames.{role}: no site {site!r} in the model"
                        f"{did_you_mean(site, sites)}"
                    )
        if meta.free_joint_velocity_limit is not None and not free:
            raise ModelError(f"{src}: free_joint_velocity_limit: the model has no free joint")

        keyframes: dict[str, np.ndarray] = {}
        for k in range(model.nkey):
            kname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_KEY, k) or f"key{k}"
            q = np.array(model.key_qpos[k], dtype=float)
            q.setflags(write=False)
            keyframes[kname] = q
        if meta.default_keyframe is not None and meta.default_keyframe not in keyframes:
            raise ModelError(
                f"{src}: default_keyframe: no keyframe {meta.default_keyframe!r} in the model"
                f"{did_you_mean(meta.default_keyframe, keyframes)} "
                f"(keyframes: {', '.join(keyframes) or 'none'})"
            )

        joint_actuators: dict[str, int] = {}
        for a in range(model.nu):
            if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
                jname = joint_names[int(model.actuator_trnid[a, 0])]
                joint_actuators.setdefault(jname, a)

        # MuJoCo stores the model's own name first in its name buffer.
        own_name = bytes(model.names).split(b"\x00", 1)[0].decode() or "model"

        set_ = object.__setattr__
        set_(self, "model", model)
        set_(self, "name", name if name is not None else own_name)
        set_(self, "path", path)
        set_(self, "metadata", meta)
        set_(self, "nq", int(model.nq))
        set_(self, "nv", int(model.nv))
        set_(self, "nu", int(model.nu))
        set_(self, "joint_names", joint_names)
        set_(self, "free_joints", tuple(free))
        set_(self, "limited_joints", tuple(limited))
        set_(self, "velocity_limits", MappingProxyType(dict(meta.velocity_limits)))
        set_(self, "free_joint_velocity_limit", meta.free_joint_velocity_limit)
        set_(self, "sites", sites)
        set_(self, "bodies", bodies)
        set_(self, "geoms", geoms)
        set_(self, "frame_roles", MappingProxyType(dict(meta.frames)))
        set_(self, "end_effectors", meta.frames.get("end_effectors", ()))
        set_(self, "feet", MappingProxyType(dict(meta.feet)))
        set_(self, "keyframes", MappingProxyType(keyframes))
        set_(self, "default_keyframe", meta.default_keyframe)
        set_(self, "joint_actuators", MappingProxyType(joint_actuators))
        set_(self, "fingerprint", (int(model.nq), int(model.nv), joint_names))
        return self

    def frames(self, kind: FrameKind | str) -> tuple[str, ...]:
        """Names of all frames of one kind (``"body"``, ``"geom"`` or ``"site"``), by id.

        Raises:
            InvalidInput: Unknown kind.
        """
        try:
            k = FrameKind(kind)
        except ValueError:
            kinds = [m.value for m in FrameKind]
            raise InvalidInput(
                f"unknown frame kind {kind!r}{did_you_mean(str(kind), kinds)} "
                f"(kinds: {', '.join(kinds)})"
            ) from None
        return {
            FrameKind.BODY: self.bodies,
            FrameKind.GEOM: self.geoms,
            FrameKind.SITE: self.sites,
        }[k]

    def _key_name(self, name: str | None) -> str:
        if name is None:
            if self.default_keyframe is None:
                raise InvalidInput(
                    f"robot {self.name!r} has no default keyframe; pass a name "
                    f"(keyframes: {', '.join(self.keyframes) or 'none'})"
                )
            return self.default_keyframe
        if name not in self.keyframes:
            raise InvalidInput(
                f"robot {self.name!r} has no keyframe {name!r}"
                f"{did_you_mean(name, self.keyframes)} "
                f"Keyframes: {', '.join(repr(k) for k in self.keyframes) or '(none)'}"
            )
        return name

    def keyframe(self, name: str | None = None) -> np.ndarray:
        """A copy of a keyframe's qpos, shape (nq,).

        Args:
            name: Keyframe name; None means :attr:`default_keyframe`.

        Raises:
            InvalidInput: Unknown name (the message lists the keyframes), or ``name`` is
                None and there is no default keyframe.
        """
        return np.array(self.keyframes[self._key_name(name)])

    def keyframe_ctrl(self, name: str | None = None) -> np.ndarray:
        """A copy of a keyframe's ctrl, shape (nu,) (same lookup rules as :meth:`keyframe`)."""
        index = list(self.keyframes).index(self._key_name(name))
        return np.array(self.model.key_ctrl[index])
