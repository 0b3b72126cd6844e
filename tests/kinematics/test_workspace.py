"""Workspace analysis: the planar_2link annulus, DH and MuJoCo samplers agreeing, outputs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from textbook_arms import planar_2link_lengths

import qpik
from paths import MODELS
from qpik.kinematics import (
    DHLink,
    DHTable,
    estimate_workspace,
    load_dh_table,
    sample_dh_workspace,
    sample_model_workspace,
    write_workspace,
)

FULL = [[-math.pi, math.pi], [-math.pi, math.pi]]


def annulus(l1: float, l2: float) -> float:
    return math.pi * ((l1 + l2) ** 2 - (l1 - l2) ** 2)


def test_planar_2link_area_matches_the_annulus_within_1_percent() -> None:
    l1, l2 = planar_2link_lengths()
    model = qpik.load_model("planar_2link")
    samples = sample_model_workspace(model, "ee", samples=100_000, full_range=True, seed=1)
    np.testing.assert_array_equal(samples.ranges, FULL)
    est = estimate_workspace(samples)
    assert est.planar
    assert est.unit == "m^2"
    assert est.measure == pytest.approx(annulus(l1, l2), rel=0.01)
    # the raw voxel count over-estimates (cut boundary voxels count whole)
    assert est.measure_raw > est.measure
    # a 2-link arm reaches each point in at most two orientations: no dexterous area
    assert est.dexterous_measure < 0.05 * est.measure


@pytest.mark.parametrize("seed", [2, 3])
def test_planar_2link_area_from_the_dh_chain(seed: int) -> None:
    l1, l2 = planar_2link_lengths()
    table = DHTable((DHLink(a=l1, alpha=0.0, d=0.0), DHLink(a=l2, alpha=0.0, d=0.0)))
    samples = sample_dh_workspace(table, samples=100_000, ranges=FULL, seed=seed)
    est = estimate_workspace(samples)
    assert est.measure == pytest.approx(annulus(l1, l2), rel=0.01)
    # manipulability over the workspace: w = l1 l2 |sin q2| at every sample (to 1e-8: w is
    # the square root of det(J J^T), whose rounding error (~1e-17) it lifts near w = 0)
    rng = np.random.default_rng(seed)
    q = rng.uniform([-math.pi] * 2, [math.pi] * 2, size=(65536, 2))
    np.testing.assert_allclose(
        est.manipulability[:65536], l1 * l2 * np.abs(np.sin(q[:, 1])), rtol=0, atol=1e-8
    )


def test_dh_and_mujoco_samplers_agree_on_the_panda() -> None:
    table = load_dh_table(MODELS / "panda" / "dh.toml")
    model = qpik.load_model("panda")
    a = sample_dh_workspace(table, samples=3000, seed=4)
    b = sample_model_workspace(model, "flange", samples=3000, seed=4)
    np.testing.assert_array_equal(a.ranges, b.ranges)
    np.testing.assert_allclose(a.points, b.points, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.z_axis, b.z_axis, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.gram, b.gram, rtol=0, atol=1e-12)
    est = estimate_workspace(a)
    assert not est.planar
    assert est.unit == "m^3"
    assert 0 < est.dexterous_measure <= est.measure < est.measure_raw


def test_outputs(tmp_path: Path) -> None:
    model = qpik.load_model("planar_2link")
    calls: list[tuple[int, int]] = []
    samples = sample_model_workspace(
        model, "ee", samples=5000, seed=5, name="planar_2link", progress=lambda *a: calls.append(a)
    )
    assert calls[-1] == (5000, 5000)
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)
    est = estimate_workspace(samples)
    files = write_workspace(tmp_path / "ws", samples, est)
    assert sorted(files) == ["dexterity", "manipulability", "workspace"]
    for f in files.values():
        assert f.is_file()
        assert f.stat().st_size > 0
    report = json.loads(files["workspace"].read_text())
    assert report["model"] == "planar_2link"
    assert report["frame"] == "ee"
    assert report["samples"] == 5000
    assert report["planar"] is True
    assert report["area_m2"] == pytest.approx(est.measure)
    assert "volume_m3" not in report
    assert report["ranges"] == samples.ranges.tolist()
    assert report["joints"] == ["joint1", "joint2"]
    assert (tmp_path / "ws" / "manipulability.png").read_bytes()[:4] == b"\x89PNG"


def test_free_and_ball_joints_stay_at_qpos0() -> None:
    model = mujoco.MjModel.from_xml_string(
        """<mujoco><worldbody><body><freejoint/><geom size="0.1"/>
        <body pos="0 0 0.5"><joint name="h" range="-1 1"/><geom size="0.05"/>
        <site name="s" pos="0.3 0 0"/></body></body></worldbody></mujoco>"""
    )
    samples = sample_model_workspace(model, "s", samples=200)
    assert samples.joint_names == ("h",)
    assert np.abs(samples.points[:, 2] - 0.5).max() < 1e-12


def test_bad_input() -> None:
    model = qpik.load_model("planar_2link")
    with pytest.raises(qpik.FrameNotFound, match=r"site 'tool' not found.*Available sites: 'ee'"):
        sample_model_workspace(model, "tool", samples=10)
    with pytest.raises(qpik.InvalidInput, match="samples must be a positive integer"):
        sample_model_workspace(model, "ee", samples=0)
    with pytest.raises(qpik.InvalidInput, match="give ranges or full_range=True, not both"):
        sample_model_workspace(model, "ee", samples=10, ranges=FULL, full_range=True)
    with pytest.raises(qpik.InvalidInput, match=r"ranges must be finite .* shape \(2, 2\)"):
        sample_model_workspace(model, "ee", samples=10, ranges=[[0, 1]])
    slide = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint name="p" type="slide"/><geom size="0.1"/>'
        '<site name="s"/></body></worldbody></mujoco>'
    )
    with pytest.raises(qpik.InvalidInput, match="slide joint 'p' has no range"):
        sample_model_workspace(slide, "s", samples=10)
    static = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><site name="s"/></worldbody></mujoco>'
    )
    with pytest.raises(qpik.InvalidInput, match="no hinge or slide joint"):
        sample_model_workspace(static, "s", samples=10)
    table = DHTable((DHLink(0.1, 0.0, 0.0),))
    samples = sample_dh_workspace(table, samples=100)
    with pytest.raises(qpik.InvalidInput, match="voxel_size must be > 0"):
        estimate_workspace(samples, voxel_size=0.0)
    with pytest.raises(qpik.InvalidInput, match="dexterity_threshold must be in"):
        estimate_workspace(samples, dexterity_threshold=1.5)
    with pytest.raises(qpik.InvalidInput, match="need at least 10 samples"):
        estimate_workspace(sample_dh_workspace(table, samples=5))
