"""Every shipped spec runs headless, in each mode it allows, and meets its own acceptance
criteria."""

from __future__ import annotations

from pathlib import Path

import pytest

import qpik
from qpik.experiment.specfile import shipped_specs

SHIPPED = {
    "planar_2link_reach",
    "planar_3link_redundancy",
    "panda_circle",
    "panda_waypoints",
    "ur5e_square",
    "humanoid_reach",
    "humanoid_squat",
    "humanoid_single_leg",
    "humanoid_look",
    "humanoid_walk",
    "humanoid_turn",
    "humanoid_side_step",
}


def _cases() -> list[tuple[str, str]]:
    cases = []
    for name, path in shipped_specs().items():
        spec = qpik.load_spec(path, check_model=False)
        cases.extend((name, m.value) for m in spec.modes)
    return cases


OUT_OF_REACH = {"panda_singularity", "ur5e_singularity"}
"""Specs that drive the tool past the workspace boundary (singularity traversal)."""


def test_the_issue_s_specs_are_shipped() -> None:
    assert set(shipped_specs()) >= SHIPPED
    for name, path in shipped_specs().items():
        spec = qpik.load_spec(path)
        assert spec.description, name
        criteria = [spec.criteria(m) for m in spec.modes]
        # Each spec checks tracking and safety, in every mode it supports.
        for c in criteria:
            assert c.max_error, name
            assert c.max_joint_limit_violations == 0, name
            assert c.max_velocity_limit_violations == 0, name
            if name in OUT_OF_REACH:
                # The target leaves the workspace on purpose: STUCK is the right report
                # there (the specs bound the count; the run's statuses are checked).
                assert 0 < c.max_non_ok_ticks <= 400, name
            else:
                assert c.max_non_ok_ticks == 0, name


@pytest.mark.parametrize(("name", "mode"), _cases())
def test_shipped_spec_meets_its_acceptance(tmp_path: Path, name: str, mode: str) -> None:
    result = qpik.run(name, mode=mode, out=tmp_path, progress=False)
    assert result.metrics["mode"] == mode
    assert result.passed, [f"{c.name} = {c.value:.4g} > {c.limit:.4g}" for c in result.failures]
    # Each criterion was evaluated on real data (not vacuously on an empty window).
    assert all(c.value == c.value and c.value != float("inf") for c in result.criteria)
    balance = result.metrics.get("balance")
    if balance is not None and mode == "kinematic":
        # Issue 10, every humanoid spec with contacts: contact drift <= 0.1 mm and
        # 0.1 mrad over the whole run (first tick included), the CoM inside the support
        # polygon on every tick.
        for contact, figures in balance["contacts"].items():
            assert figures["drift_position"] <= 1e-4, contact
            assert figures["drift_orientation"] <= 1e-4, contact
        # A walk is balanced dynamically: its criterion is the planned ZMP inside the
        # support polygon (the walk's own acceptance); the CoM leaves the stance foot.
        if "walk" not in result.metrics:
            series = result.timeseries.balance
            assert series is not None
            assert (series.support_margin >= 0.0).all()
            assert balance["support_margin"]["min"] >= 0.0
