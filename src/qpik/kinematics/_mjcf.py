"""MJCF from a DH table: a model whose MuJoCo kinematics equals the table's product.

With the factorisation ``A_i(q) = P_i · J_i(q) · S_i`` of :mod:`._dh`, body ``link<i>``
carries joint ``i`` (its hinge or slide on the body's z axis through its origin) and is
placed at ``S_{i-1} · P_i`` in its parent (``P_1`` in the fixed body ``base``, which sits at
``T_world_base``). Site ``frame<i>`` sits at ``S_i`` in body ``link<i>`` (``frame0`` in
``base``), so it *is* DH frame i; site ``tool`` sits at ``S_n · T_flange_tool``.
In the modified convention (``S_i = I``) body ``link<i>`` is DH frame i itself.

Links are capsules along the DH offsets (``d`` then ``a``), a sphere where a link has no
length; masses and inertias come from the geoms (MuJoCo's default density, 1000 kg/m^3).
Every joint gets a position actuator (ctrl range = joint range where limited).
"""

from __future__ import annotations

import itertools
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np

from .._errors import ModelError
from ._dh import Convention, DHTable


def _fmt(v: float) -> str:
    return f"{float(v):.17g}"


def _vec(v: np.ndarray) -> str:
    return " ".join(_fmt(x) for x in v)


def _pose_attrs(T: np.ndarray) -> str:
    """``pos="..." quat="..."`` for a (4, 4) transform (the quaternion from MuJoCo)."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).reshape(9))
    attrs = []
    if np.any(T[:3, 3] != 0.0):
        attrs.append(f'pos="{_vec(T[:3, 3])}"')
    if not np.array_equal(quat, [1.0, 0.0, 0.0, 0.0]):
        attrs.append(f'quat="{_vec(quat)}"')
    return " ".join(attrs)


def _link_points(table: DHTable, i: int) -> list[np.ndarray]:
    """Points [m] in body link<i+1>'s frame along its link: from the joint to the next joint
    (or the tool), through the DH offsets."""
    parts = table.fixed_parts()
    S = parts[i][1]
    if table.convention is Convention.STANDARD:
        link = table.links[i]
        corner = np.array([0.0, 0.0, link.d])
        end = S[:3, 3] if i + 1 < table.n else (S @ table.T_flange_tool)[:3, 3]
        return [np.zeros(3), corner, S[:3, 3], end]
    if i + 1 < table.n:
        nxt = table.links[i + 1]
        P = parts[i + 1][0]
        return [np.zeros(3), np.array([nxt.a, 0.0, 0.0]), P[:3, 3]]
    return [np.zeros(3), table.T_flange_tool[:3, 3]]


def _geoms(points: list[np.ndarray], radius: float) -> list[str]:
    out = []
    for p, q in itertools.pairwise(points):
        if np.linalg.norm(q - p) > 1e-9:
            out.append(f'<geom type="capsule" size="{radius:g}" fromto="{_vec(p)} {_vec(q)}"/>')
    if not out:
        out.append(f'<geom type="sphere" size="{1.5 * radius:g}"/>')
    return out


def dh_to_mjcf(
    table: DHTable,
    *,
    link_radius: float = 0.03,
    kp: float = 100.0,
    kv: float = 10.0,
) -> str:
    """The MJCF text of a DH chain (layout in the module doc).

    Args:
        table: The chain.
        link_radius: Capsule radius of the links [m].
        kp: Position actuator stiffness [N m/rad] or [N/m].
        kv: Position actuator damping [N m s/rad] or [N s/m].

    Returns:
        MJCF text; bodies ``base``, ``link1``..``link<n>``, joints named as in the table,
        sites ``frame0``..``frame<n>`` and ``tool``.
    """
    parts = table.fixed_parts()
    inner = (
        f'<site name="frame{table.n}" {_pose_attrs(parts[-1][1])}/>'
        f'<site name="tool" {_pose_attrs(parts[-1][1] @ table.T_flange_tool)}/>'
    )
    for i in reversed(range(table.n)):
        link = table.links[i]
        kind = "hinge" if link.revolute else "slide"
        rng = ""
        if link.lower is not None and link.upper is not None:
            rng = f' range="{_fmt(link.lower)} {_fmt(link.upper)}"'
        body = (
            f'<joint name={quoteattr(link.name)} type="{kind}" axis="0 0 1"{rng}/>'
            + "".join(_geoms(_link_points(table, i), link_radius))
            + (f'<site name="frame{i + 1}" {_pose_attrs(parts[i][1])}/>' if i + 1 < table.n else "")
            + inner
        )
        place = parts[i][0] if i == 0 else parts[i - 1][1] @ parts[i][0]
        inner = f'<body name="link{i + 1}" {_pose_attrs(place)}>{body}</body>'
    base = (
        f'<body name="base" {_pose_attrs(table.T_world_base)}>'
        f'<site name="frame0"/>'
        f'<geom type="cylinder" size="{2 * link_radius:g} {link_radius:g}" '
        f'pos="0 0 {-link_radius:g}" rgba="0.3 0.3 0.35 1"/>{inner}</body>'
    )
    actuators = "".join(
        f'<position name={quoteattr(lk.name)} joint={quoteattr(lk.name)} kp="{kp:g}" kv="{kv:g}"'
        + (' inheritrange="1"' if lk.limited else "")
        + "/>"
        for lk in table.links
    )
    return (
        f"<mujoco model={quoteattr(table.name)}>\n"
        '  <compiler angle="radian" autolimits="true"/>\n'
        '  <option timestep="0.002" integrator="implicitfast"/>\n'
        '  <default><geom contype="0" conaffinity="0" rgba="0.75 0.75 0.8 1"/>'
        '<site size="0.01" rgba="1 0.2 0.2 1" group="4"/></default>\n'
        f"  <worldbody>{base}</worldbody>\n"
        f"  <actuator>{actuators}</actuator>\n"
        "</mujoco>\n"
    )


def dh_model(table: DHTable, **options: float) -> mujoco.MjModel:
    """The compiled MuJoCo model of :func:`dh_to_mjcf` (same keyword options).

    Raises:
        ModelError: MuJoCo rejects the generated model (a bug: please report it).
    """
    xml = dh_to_mjcf(table, **options)
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except Exception as err:  # MuJoCo reports compile failures as plain exceptions
        raise ModelError(
            f"the MJCF generated from DH table {table.name!r} did not compile: {err}"
        ) from err
