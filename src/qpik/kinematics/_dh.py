"""Denavit-Hartenberg tables: links, the two conventions, forward kinematics.

A DH chain is written here, for both conventions, as the product

    T_world_tool(q) = T_world_base · Π_i (P_i · J_i(q_i) · S_i) · T_flange_tool

with ``J_i`` the joint motion about (revolute) or along (prismatic) the local z axis, and
``P_i``, ``S_i`` the fixed parts of link ``i`` at ``q_i = 0`` (the offsets ``theta``/``d``
included):

- standard (distal): ``A_i = RotZ(theta+q) TransZ(d) TransX(a) RotX(alpha)``, so
  ``P_i = I`` and ``S_i = RotZ(theta) TransZ(d) TransX(a) RotX(alpha)`` (for a prismatic
  joint ``TransZ(q)`` commutes with ``RotZ(theta)``, so the same split holds);
- modified (proximal, Craig): ``A_i = RotX(alpha) TransX(a) RotZ(theta+q) TransZ(d)``, so
  ``P_i = RotX(alpha) TransX(a) RotZ(theta) TransZ(d)`` and ``S_i = I``.

DH frame ``i`` is the pose after link ``i``'s factor; frame 0 is the base. Joint ``i`` moves
about the z axis of ``T_world_base · Π_{k<i}(P_k J_k S_k) · P_i`` (frame ``i-1`` in the
standard convention, frame ``i`` in the modified one). This one split serves forward
kinematics, the Jacobian and the MJCF writer.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import InvalidInput, did_you_mean, listing, shown


class Convention(str, enum.Enum):
    """The DH convention of a table."""

    STANDARD = "standard"
    """Distal: ``RotZ(theta) TransZ(d) TransX(a) RotX(alpha)``; joint i on the z of frame i-1."""
    MODIFIED = "modified"
    """Proximal (Craig): ``RotX(alpha) TransX(a) RotZ(theta) TransZ(d)``; joint i on frame i's z."""


class JointType(str, enum.Enum):
    """The kind of a DH joint."""

    REVOLUTE = "revolute"
    """The joint variable is added to ``theta`` [rad]."""
    PRISMATIC = "prismatic"
    """The joint variable is added to ``d`` [m]."""


def parse_enum(cls: type[enum.Enum], value: Any, what: str) -> Any:
    """``cls(value)`` for a member or its string value; :class:`InvalidInput` with a "did
    you mean" hint otherwise."""
    if isinstance(value, cls):
        return value
    names = [str(m.value) for m in cls]
    if isinstance(value, str) and value in names:
        return cls(value)
    hint = did_you_mean(str(value), names) or "."
    raise InvalidInput(f"unknown {what} {shown(value)}{hint} Valid: {', '.join(names)}")


def as_floats(value: Any, what: str) -> np.ndarray:
    """``value`` as a float array; :class:`InvalidInput` naming ``what`` if it is not numeric."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidInput(f"{what} must be numeric, got {shown(value)}") from err


# ------------------------------------------------------------------------------------------
# Elementary transforms (4x4 homogeneous matrices)


def rot_x(angle: float) -> np.ndarray:
    """RotX(angle) as a (4, 4) homogeneous transform; ``angle`` in [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def rot_z(angle: float) -> np.ndarray:
    """RotZ(angle) as a (4, 4) homogeneous transform; ``angle`` in [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1]])


def translation(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Trans(x, y, z) as a (4, 4) homogeneous transform; offsets in [m]."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def transform_from_xyz_rpy(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    """(4, 4) transform from a translation [m] and roll-pitch-yaw [rad] (URDF's fixed-axis
    convention: ``R = RotZ(yaw) RotY(pitch) RotX(roll)``)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    T = np.eye(4)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = [float(v) for v in xyz]
    return T


def check_transform(T: Any, what: str) -> np.ndarray:
    """``T`` as a read-only (4, 4) float array, checked: finite, rotation orthonormal with
    det +1 (to 1e-9), last row (0, 0, 0, 1)."""
    arr = np.array(as_floats(T, what), dtype=float)
    if arr.shape != (4, 4):
        raise InvalidInput(f"{what} has shape {arr.shape}, expected (4, 4)")
    if not np.isfinite(arr).all():
        raise InvalidInput(f"{what} is not finite: {arr.tolist()}")
    R = arr[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > 1e-9 or np.linalg.det(R) < 0:
        raise InvalidInput(
            f"{what} rotation is not a rotation (|R^T R - I| = {err:.3g}, "
            f"det = {np.linalg.det(R):.6g})"
        )
    if not np.array_equal(arr[3], [0.0, 0.0, 0.0, 1.0]):
        raise InvalidInput(f"{what} last row is {arr[3].tolist()}, expected [0, 0, 0, 1]")
    arr.flags.writeable = False
    return arr


# ------------------------------------------------------------------------------------------
# Links and tables


@dataclass(frozen=True)
class DHLink:
    """One row of a DH table: a joint and the link after it.

    In the modified convention ``a`` and ``alpha`` are the row's own values as published
    (Craig's ``a_{i-1}``, ``alpha_{i-1}``), used before the joint's rotation.
    """

    a: float
    """Link length [m] (along x)."""
    alpha: float
    """Link twist [rad] (about x)."""
    d: float
    """Link offset [m] (along z); for a prismatic joint the offset at q = 0."""
    theta: float = 0.0
    """Joint angle offset [rad] (about z); for a revolute joint the angle at q = 0."""
    joint_type: JointType = JointType.REVOLUTE
    """Revolute or prismatic."""
    name: str = ""
    """Joint name (the MJCF joint's name); empty: ``joint<i>``."""
    lower: float | None = None
    """Lower joint limit [rad] or [m]; None: unlimited."""
    upper: float | None = None
    """Upper joint limit [rad] or [m]; None: unlimited."""

    @property
    def revolute(self) -> bool:
        """True for a revolute joint."""
        return self.joint_type is JointType.REVOLUTE

    @property
    def limited(self) -> bool:
        """True when both limits are given."""
        return self.lower is not None and self.upper is not None


def _check_link(i: int, link: DHLink) -> DHLink:
    where = f"DH row {i + 1}" + (f" ({link.name!r})" if link.name else "")
    jt = parse_enum(JointType, link.joint_type, f"joint type in {where}")
    for key in ("a", "alpha", "d", "theta"):
        value = getattr(link, key)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
            raise InvalidInput(f"{where}: {key} must be a number, not {shown(value)}")
        if not math.isfinite(float(value)):
            raise InvalidInput(f"{where}: {key} = {float(value)!r} is not finite")
    if (link.lower is None) != (link.upper is None):
        raise InvalidInput(f"{where}: give both joint limits (lower and upper) or neither")
    lower = upper = None
    if link.lower is not None and link.upper is not None:
        lower, upper = float(link.lower), float(link.upper)
        if not (math.isfinite(lower) and math.isfinite(upper)):
            raise InvalidInput(f"{where}: joint limits [{lower!r}, {upper!r}] are not finite")
        if lower >= upper:
            raise InvalidInput(f"{where}: lower limit {lower!r} >= upper limit {upper!r}")
    if not isinstance(link.name, str):
        raise InvalidInput(f"{where}: name must be a string, not {shown(link.name)}")
    return DHLink(
        a=float(link.a),
        alpha=float(link.alpha),
        d=float(link.d),
        theta=float(link.theta),
        joint_type=jt,
        name=link.name or f"joint{i + 1}",
        lower=lower,
        upper=upper,
    )


def _eye() -> np.ndarray:
    return check_transform(np.eye(4), "identity")


@dataclass(frozen=True, eq=False)
class DHTable:
    """A serial chain as a DH table, with its base and tool transforms.

    Construction checks every value: an empty table, an unknown joint type, a non-finite
    parameter or limit, or an invalid transform raise :class:`qpik.InvalidInput`.

    Attributes are read-only; ``T_world_base`` and ``T_flange_tool`` are read-only
    (4, 4) arrays. Tables compare by identity.
    """

    links: tuple[DHLink, ...]
    """The rows, from the base outwards (n >= 1)."""
    convention: Convention = Convention.STANDARD
    """Standard (distal) or modified (Craig)."""
    T_world_base: np.ndarray = field(default_factory=_eye)
    """(4, 4) pose of DH frame 0 in the world."""
    T_flange_tool: np.ndarray = field(default_factory=_eye)
    """(4, 4) pose of the tool in the last DH frame (n)."""
    name: str = "dh_arm"
    """Name of the arm (the MJCF model's name)."""

    def __post_init__(self) -> None:
        links = tuple(self.links) if isinstance(self.links, (list, tuple)) else None
        if links is None:
            raise InvalidInput(f"links must be a sequence of DHLink, not {shown(self.links)}")
        if not links:
            raise InvalidInput("the DH table is empty: give at least one joint row")
        for i, link in enumerate(links):
            if not isinstance(link, DHLink):
                raise InvalidInput(f"DH row {i + 1} must be a DHLink, not {shown(link)}")
        checked = tuple(_check_link(i, link) for i, link in enumerate(links))
        names = [link.name for link in checked]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InvalidInput(f"joint names repeat in the DH table: {listing(dup)}")
        if not isinstance(self.name, str) or not self.name:
            raise InvalidInput(f"name must be a non-empty string, not {shown(self.name)}")
        set_ = object.__setattr__
        set_(self, "links", checked)
        set_(self, "convention", parse_enum(Convention, self.convention, "DH convention"))
        set_(self, "T_world_base", check_transform(self.T_world_base, "T_world_base"))
        set_(self, "T_flange_tool", check_transform(self.T_flange_tool, "T_flange_tool"))
        set_(self, "_fixed", tuple(self._split(link) for link in checked))

    # -- structure -----------------------------------------------------------------------

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.links)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joint names, from the base outwards."""
        return tuple(link.name for link in self.links)

    @property
    def revolute(self) -> np.ndarray:
        """(n,) bool: which joints are revolute."""
        return np.array([link.revolute for link in self.links])

    def limits(self, *, unlimited_revolute: float | None = math.pi) -> np.ndarray:
        """(n, 2) joint limits [rad] or [m].

        Args:
            unlimited_revolute: Range ``[-x, x]`` [rad] used for a revolute joint without
                limits; None raises instead.

        Raises:
            InvalidInput: A prismatic joint (or, with ``unlimited_revolute=None``, any
                joint) has no limits.
        """
        out = np.empty((self.n, 2))
        for i, link in enumerate(self.links):
            if link.lower is not None and link.upper is not None:
                out[i] = (link.lower, link.upper)
            elif link.revolute and unlimited_revolute is not None:
                out[i] = (-unlimited_revolute, unlimited_revolute)
            else:
                raise InvalidInput(f"joint {link.name!r} has no limits; give lower and upper")
        return out

    def _split(self, link: DHLink) -> tuple[np.ndarray, np.ndarray]:
        """(P, S): the fixed transforms before and after the joint motion (module doc)."""
        if self.convention is Convention.STANDARD:
            S = (
                rot_z(link.theta)
                @ translation(z=link.d)
                @ translation(x=link.a)
                @ rot_x(link.alpha)
            )
            return np.eye(4), S
        P = rot_x(link.alpha) @ translation(x=link.a) @ rot_z(link.theta) @ translation(z=link.d)
        return P, np.eye(4)

    def fixed_parts(self) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """Per link the (4, 4) pair ``(P_i, S_i)`` of the factorisation in the module doc:
        ``A_i(q) = P_i · J_i(q) · S_i``."""
        fixed: tuple[tuple[np.ndarray, np.ndarray], ...] = self.__dict__["_fixed"]
        return fixed

    def link_transform(self, i: int, q_i: float) -> np.ndarray:
        """The literal textbook transform ``A_i`` (4, 4) of row ``i`` (0-based) at joint value
        ``q_i`` [rad] or [m], in this table's convention (independent of the factorisation)."""
        link = self.links[i]
        theta = link.theta + (q_i if link.revolute else 0.0)
        d = link.d + (0.0 if link.revolute else q_i)
        if self.convention is Convention.STANDARD:
            return rot_z(theta) @ translation(z=d) @ translation(x=link.a) @ rot_x(link.alpha)
        return rot_x(link.alpha) @ translation(x=link.a) @ rot_z(theta) @ translation(z=d)

    # -- configurations ------------------------------------------------------------------

    def check_q(self, q: Any) -> np.ndarray:
        """``q`` as a float array of shape (n,) or (N, n), finite; else :class:`InvalidInput`."""
        arr = as_floats(q, "q")
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.n:
            raise InvalidInput(f"q has shape {arr.shape}, expected (n={self.n},) or (N, {self.n})")
        if not np.isfinite(arr).all():
            bad = np.argwhere(~np.isfinite(arr))[0].tolist()
            raise InvalidInput(f"q is not finite at index {bad}")
        return arr

    def frame_index(self, frame: int | str) -> int:
        """DH frame number 0..n for ``frame`` (an int, ``"tool"`` = n+1, or ``"frame<i>"``)."""
        if isinstance(frame, str):
            if frame == "tool":
                return self.n + 1
            if frame.startswith("frame") and frame[5:].isdigit():
                frame = int(frame[5:])
            else:
                names = ["tool", *(f"frame{i}" for i in range(self.n + 1))]
                raise InvalidInput(
                    f"unknown DH frame {shown(frame)}{did_you_mean(frame, names)} "
                    f"Valid: 0..{self.n}, 'frame0'..'frame{self.n}', 'tool'"
                )
        if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
            raise InvalidInput(f"frame must be an int or 'tool', not {shown(frame)}")
        if not 0 <= int(frame) <= self.n:
            raise InvalidInput(f"DH frame {int(frame)} out of range 0..{self.n} (or 'tool')")
        return int(frame)

    # -- forward kinematics --------------------------------------------------------------

    def frames(self, q: Any) -> np.ndarray:
        """World poses of all DH frames 0..n.

        Args:
            q: (n,) or (N, n) joint values [rad] (revolute) or [m] (prismatic).

        Returns:
            (n+1, 4, 4) or (N, n+1, 4, 4): ``T_world_frame_i``; index 0 is the base.
        """
        arr = self.check_q(q)
        batch = np.atleast_2d(arr)
        out = np.empty((batch.shape[0], self.n + 1, 4, 4))
        for i, step in enumerate(walk(self, batch)):
            out[:, i + 1] = step.T
        out[:, 0] = self.T_world_base
        return out[0] if arr.ndim == 1 else out

    def fk(self, q: Any, *, frame: int | str = "tool") -> np.ndarray:
        """World pose of one frame.

        Args:
            q: (n,) or (N, n) joint values [rad] or [m].
            frame: DH frame number 0..n, or ``"tool"`` (frame n times ``T_flange_tool``).

        Returns:
            (4, 4) or (N, 4, 4) ``T_world_frame``.
        """
        arr = self.check_q(q)
        k = self.frame_index(frame)
        batch = np.atleast_2d(arr)
        T = np.broadcast_to(self.T_world_base, (batch.shape[0], 4, 4)).copy()
        for i, step in enumerate(walk(self, batch)):
            if i + 1 == min(k, self.n):
                T = step.T
                break
        if k == self.n + 1:
            T = T @ self.T_flange_tool
        return T[0] if arr.ndim == 1 else T

    # -- conversions ---------------------------------------------------------------------

    def to_modified(self) -> DHTable:
        """The same chain in the modified convention (same tool pose for every q).

        Row i gets ``(a, alpha)`` of standard row i-1 (zero for the first), since
        ``TransX(a) RotX(alpha) = RotX(alpha) TransX(a)``; the last row's ``(a, alpha)`` move
        into the tool: ``T_flange_tool' = TransX(a_n) RotX(alpha_n) T_flange_tool``.
        The intermediate frames differ (each convention places them differently).
        """
        if self.convention is Convention.MODIFIED:
            return self
        prev = [(0.0, 0.0)] + [(lk.a, lk.alpha) for lk in self.links[:-1]]
        links = tuple(
            _replace(lk, a=a, alpha=al) for lk, (a, al) in zip(self.links, prev, strict=True)
        )
        last = self.links[-1]
        tool = translation(x=last.a) @ rot_x(last.alpha) @ self.T_flange_tool
        return DHTable(links, Convention.MODIFIED, self.T_world_base, tool, self.name)

    def to_standard(self) -> DHTable:
        """The same chain in the standard convention (same tool pose for every q): the
        inverse of :meth:`to_modified`; the first row's ``(a, alpha)`` move into the base."""
        if self.convention is Convention.STANDARD:
            return self
        nxt = [(lk.a, lk.alpha) for lk in self.links[1:]] + [(0.0, 0.0)]
        links = tuple(
            _replace(lk, a=a, alpha=al) for lk, (a, al) in zip(self.links, nxt, strict=True)
        )
        first = self.links[0]
        base = self.T_world_base @ rot_x(first.alpha) @ translation(x=first.a)
        return DHTable(links, Convention.STANDARD, base, self.T_flange_tool, self.name)


def _replace(link: DHLink, **changes: float) -> DHLink:
    values = {k: getattr(link, k) for k in DHLink.__dataclass_fields__}
    values.update(changes)
    return DHLink(**values)


# ------------------------------------------------------------------------------------------
# The vectorised chain walk


@dataclass
class ChainStep:
    """The chain after link i, for a batch of N configurations."""

    T: np.ndarray
    """(N, 4, 4) world pose of DH frame i+1."""
    axis: np.ndarray
    """(N, 3) world direction of joint i's axis (unit)."""
    origin: np.ndarray
    """(N, 3) a world point on joint i's axis [m]."""


def _joint_motion(T: np.ndarray, q: np.ndarray, revolute: bool) -> None:
    """``T <- T · J(q)`` in place for (N, 4, 4) T and (N,) q, without forming J."""
    if revolute:
        c, s = np.cos(q)[:, None], np.sin(q)[:, None]
        x, y = T[:, :3, 0].copy(), T[:, :3, 1]
        T[:, :3, 0] = c * x + s * y
        T[:, :3, 1] = c * y - s * x
    else:
        T[:, :3, 3] += q[:, None] * T[:, :3, 2]


def walk(table: DHTable, q: np.ndarray) -> Iterator[ChainStep]:
    """Yield the chain link by link for checked (N, n) configurations ``q`` (forward
    kinematics, the Jacobian and the workspace sampler all walk it)."""
    T = np.broadcast_to(table.T_world_base, (q.shape[0], 4, 4))
    standard = table.convention is Convention.STANDARD
    for i, (link, (P, S)) in enumerate(zip(table.links, table.fixed_parts(), strict=True)):
        # a fresh array each link (the yielded poses are never changed afterwards)
        T = T.copy() if standard else T @ P
        axis, origin = T[:, :3, 2].copy(), T[:, :3, 3].copy()
        _joint_motion(T, q[:, i], link.revolute)
        if standard:
            T = T @ S
        yield ChainStep(T, axis, origin)
