"""DH tables: validation, the TOML layout, forward kinematics against the textbook product,
the conversions between conventions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from textbook_arms import TABLES, random_q

import qpik
from paths import MODELS
from qpik.kinematics import (
    Convention,
    DHLink,
    DHTable,
    JointType,
    dh_table_from_dict,
    load_dh_table,
    loads_dh_table,
    shipped_dh_tables,
)


def textbook_matrix(
    convention: Convention, a: float, alpha: float, d: float, theta: float
) -> np.ndarray:
    """The DH matrix written out entry by entry, as the textbooks print it (independent of
    qpik's code): standard (Spong, Siciliano: Rot_z Trans_z Trans_x Rot_x) or modified
    (Craig: Rot_x Trans_x Rot_z Trans_z)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    if convention is Convention.STANDARD:
        return np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def literal_fk(table: DHTable, q: np.ndarray) -> list[np.ndarray]:
    """World poses of frames 0..n from the textbook product, one 4x4 at a time."""
    T = table.T_world_base.copy()
    out = [T]
    for i, link in enumerate(table.links):
        theta = link.theta + (q[i] if link.revolute else 0.0)
        d = link.d + (0.0 if link.revolute else q[i])
        T = T @ textbook_matrix(table.convention, link.a, link.alpha, d, theta)
        out.append(T)
    return out


@pytest.mark.parametrize("name", sorted(TABLES))
def test_link_transform_is_the_textbook_matrix(name: str) -> None:
    table = TABLES[name]()
    rng = np.random.default_rng(4)
    for i, link in enumerate(table.links):
        for q_i in rng.uniform(-3.0, 3.0, 5):
            theta = link.theta + (q_i if link.revolute else 0.0)
            d = link.d + (0.0 if link.revolute else q_i)
            ref = textbook_matrix(table.convention, link.a, link.alpha, d, theta)
            np.testing.assert_allclose(table.link_transform(i, q_i), ref, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", sorted(TABLES))
def test_frames_equal_the_textbook_product(name: str) -> None:
    table = TABLES[name]()
    q = random_q(table, np.random.default_rng(1), 200)
    frames = table.frames(q)
    assert frames.shape == (200, table.n + 1, 4, 4)
    tool = table.fk(q)
    for k in range(len(q)):
        ref = literal_fk(table, q[k])
        np.testing.assert_allclose(frames[k], np.stack(ref), rtol=0, atol=1e-14)
        np.testing.assert_allclose(tool[k], ref[-1] @ table.T_flange_tool, rtol=0, atol=1e-14)
    # one configuration gives unbatched shapes, equal to the batch's rows
    assert table.frames(q[0]).shape == (table.n + 1, 4, 4)
    np.testing.assert_array_equal(table.fk(q[3], frame=2), frames[3, 2])
    np.testing.assert_array_equal(table.fk(q[3], frame="frame0"), table.T_world_base)


@pytest.mark.parametrize("name", ["puma560-standard", "stanford-standard"])
def test_conversion_between_conventions_keeps_the_tool_pose(name: str) -> None:
    table = TABLES[name]()
    modified = table.to_modified()
    back = modified.to_standard()
    assert modified.convention is Convention.MODIFIED
    q = random_q(table, np.random.default_rng(2), 500)
    np.testing.assert_allclose(modified.fk(q), table.fk(q), rtol=0, atol=1e-13)
    np.testing.assert_allclose(back.fk(q), table.fk(q), rtol=0, atol=1e-13)
    assert table.to_standard() is table
    assert modified.to_modified() is modified


def test_revolute_and_prismatic_joint_variables() -> None:
    t = DHTable(
        (
            DHLink(a=0.3, alpha=0.0, d=0.0),
            DHLink(a=0.0, alpha=0.0, d=0.1, joint_type="prismatic", lower=0, upper=1),
        )
    )
    assert t.links[1].joint_type is JointType.PRISMATIC
    assert t.revolute.tolist() == [True, False]
    T = t.fk([math.pi / 2, 0.25])
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.3, 0.35], atol=1e-15)
    assert t.joint_names == ("joint1", "joint2")
    np.testing.assert_array_equal(t.limits(), [[-math.pi, math.pi], [0.0, 1.0]])


BAD_TABLES = [
    ((), "the DH table is empty"),
    ((DHLink(0.1, 0.0, 0.0, joint_type="spherical"),), "unknown joint type in DH row 1"),
    ((DHLink(0.1, 0.0, 0.0, joint_type="revolut"),), "did you mean 'revolute'?"),
    ((DHLink(float("nan"), 0.0, 0.0),), "DH row 1: a = nan is not finite"),
    ((DHLink(0.1, 0.0, float("inf")),), "DH row 1: d = inf is not finite"),
    ((DHLink(0.1, 0.0, 0.0, theta=float("nan")),), "theta = nan is not finite"),
    ((DHLink(0.1, 0.0, 0.0, lower=1.0, upper=-1.0),), "lower limit 1.0 >= upper limit -1.0"),
    ((DHLink(0.1, 0.0, 0.0, lower=0.0),), "give both joint limits"),
    ((DHLink(0.1, 0.0, 0.0, lower=0.0, upper=float("nan")),), "are not finite"),
    ((DHLink(0.1, 0, 0, name="j"), DHLink(0.1, 0, 0, name="j")), "joint names repeat"),
]


@pytest.mark.parametrize(("links", "fragment"), BAD_TABLES)
def test_bad_tables_raise_invalid_input(links: tuple, fragment: str) -> None:
    with pytest.raises(qpik.InvalidInput, match=None) as info:
        DHTable(links)
    assert fragment in str(info.value)
    assert isinstance(info.value, qpik.QpikError)
    assert isinstance(info.value, ValueError)


def test_bad_transforms_and_configurations() -> None:
    link = (DHLink(0.1, 0.0, 0.0),)
    with pytest.raises(qpik.InvalidInput, match=r"T_world_base has shape \(3, 3\)"):
        DHTable(link, T_world_base=np.eye(3))
    with pytest.raises(qpik.InvalidInput, match="T_flange_tool rotation is not a rotation"):
        DHTable(link, T_flange_tool=np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(qpik.InvalidInput, match="unknown DH convention 'craig'"):
        DHTable(link, convention="craig")
    with pytest.raises(qpik.InvalidInput, match="name must be a non-empty string"):
        DHTable(link, name="")
    t = DHTable(link)
    with pytest.raises(qpik.InvalidInput, match="q must be numeric, got 'abc'"):
        t.fk("abc")
    with pytest.raises(qpik.InvalidInput, match=r"q has shape \(2,\), expected \(n=1,\)"):
        t.fk([0.0, 1.0])
    with pytest.raises(qpik.InvalidInput, match=r"q is not finite at index \[0\]"):
        t.fk([float("nan")])
    with pytest.raises(qpik.InvalidInput, match=r"DH frame 2 out of range 0\.\.1"):
        t.fk([0.0], frame=2)
    with pytest.raises(qpik.InvalidInput, match="did you mean 'tool'"):
        t.fk([0.0], frame="tol")
    prismatic = DHTable((DHLink(0.0, 0.0, 0.0, joint_type="prismatic"),))
    with pytest.raises(qpik.InvalidInput, match="joint 'joint1' has no limits"):
        prismatic.limits()


def test_shipped_tables_load() -> None:
    panda = load_dh_table(MODELS / "panda" / "dh.toml")
    assert (panda.name, panda.n, panda.convention) == ("panda", 7, Convention.MODIFIED)
    np.testing.assert_array_equal(panda.T_flange_tool[:3, 3], [0, 0, 0.107])
    ur5e = load_dh_table(MODELS / "ur5e" / "dh.toml")
    assert (ur5e.name, ur5e.n, ur5e.convention) == ("ur5e", 6, Convention.STANDARD)
    assert ur5e.joint_names[0] == "shoulder_pan_joint"


def test_toml_layout_with_degrees_base_and_tool() -> None:
    t = loads_dh_table(
        """
        name = "two"
        convention = "modified"
        angle_unit = "deg"
        [base]
        xyz = [0.0, 0.0, 1.0]
        rpy = [0.0, 0.0, 90.0]
        [tool]
        xyz = [0.1, 0.0, 0.0]
        [[joints]]
        a = 0.0
        alpha = 0.0
        d = 0.0
        limits = [-90, 90]
        [[joints]]
        type = "prismatic"
        a = 0.5
        alpha = 90
        d = 0.0
        limits = [0.0, 0.2]
        """
    )
    assert t.links[1].alpha == pytest.approx(math.pi / 2)
    assert (t.links[0].lower, t.links[1].upper) == (pytest.approx(-math.pi / 2), 0.2)
    T = t.fk([0.0, 0.1])
    # base: up 1 m and turned 90 deg; link 2 at x = 0.5 (-> world y), slides 0.1 along
    # its z, which alpha = 90 deg turns to -y of frame 1 (world +x); tool 0.1 along its x
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.6, 1.0], atol=1e-15)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("convention = 'standard'", "joints: the DH table is empty"),
        ("[[joints]]\na = 0.1\nalpha = 0.0", "joints[0].d: missing"),
        ("[[joints]]\na = 0.1\nalpha = 0.0\nd = nan", "joints[0].d: nan is not finite"),
        ("[[joints]]\na = 0.1\nalpha = 0.0\nd = 0\ntype = 'ball'", "unknown joint type 'ball'"),
        ("[[joints]]\na = 0.1\nalfa = 0.0\nd = 0", "joints[0].alfa: unknown key; did you mean"),
        ("convension = 'standard'", "convension: unknown key; did you mean 'convention'?"),
        ("convention = 'distal'\n[[joints]]\na=0\nalpha=0\nd=0", "unknown DH convention"),
        ("angle_unit = 'grad'", "angle_unit: 'grad' is not one of rad, deg"),
        ("[[joints]]\na = '0.1'\nalpha = 0.0\nd = 0", "joints[0].a: expected a number"),
        ("[[joints]]\na=0\nalpha=0\nd=0\nlimits=[1]", "joints[0].limits: expected a list of 2"),
        ("[tool]\nxyz = [0, 0]\n[[joints]]\na=0\nalpha=0\nd=0", "tool.xyz: expected a list of 3"),
        ("a = [", "cannot read the DH table"),
    ],
)
def test_bad_toml_gives_a_clear_error(text: str, fragment: str) -> None:
    with pytest.raises(qpik.InvalidInput) as info:
        loads_dh_table(text, source="arm.toml")
    assert fragment in str(info.value)
    assert str(info.value).startswith("arm.toml")


def test_shipped_tables_by_name() -> None:
    assert shipped_dh_tables() == ["panda", "ur5e"]
    assert load_dh_table("panda").n == 7
    np.testing.assert_array_equal(
        load_dh_table("ur5e").fk(np.zeros(6)),
        load_dh_table(MODELS / "ur5e" / "dh.toml").fk(np.zeros(6)),
    )
    with pytest.raises(qpik.InvalidInput, match="no shipped DH table 'pand'; did you mean 'panda'"):
        load_dh_table("pand")
    with pytest.raises(
        qpik.InvalidInput, match=r"no shipped DH table 'humanoid'\. Shipped tables: panda, ur5e"
    ):
        load_dh_table("humanoid")


def test_missing_file_and_non_table() -> None:
    with pytest.raises(qpik.InvalidInput, match="does not exist"):
        load_dh_table("/nonexistent/arm.toml")
    with pytest.raises(qpik.InvalidInput, match="expected a table"):
        dh_table_from_dict([], source="x")  # type: ignore[arg-type]
