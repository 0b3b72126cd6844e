"""The peak-acceleration part of the chatter diagnosis (issue 27, docs/smoothness.md): the
G1 elbow case's 456 rad/s^2 is a joint running at its velocity bound into its position
limit; the run names it and the setting, and that setting removes it."""

from __future__ import annotations

import dataclasses
import json

import pytest

import qpik
from paths import REPO, menagerie
from qpik.experiment.report.chatter import describe
from qpik.experiment.specfile.reader import load_spec
from qpik.experiment.specfile.schema import AccelerationLimitSpec

G1_SPEC = REPO / "benchmarks" / "smoothness" / "g1_elbows.toml"


@pytest.mark.slow
def test_g1_elbows_names_the_limit_stop_and_the_setting_that_removes_it(tmp_path) -> None:
    menagerie("g1_29dof.xml")
    spec = load_spec(G1_SPEC)
    qpik.run(spec, out=tmp_path / "run", progress=False, plots=False)
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    peak = metrics["chatter"]["peak"]
    assert peak["joint"] == "waist_pitch_joint"
    assert peak["cause"] == "limit_stop"
    assert peak["acceleration"] == pytest.approx(
        max(metrics["smoothness"]["command"]["peak_acceleration"].values())
    )
    assert "[limits] acceleration" in peak["hint"]
    assert any("[limits] acceleration" in line for line in describe(metrics["chatter"]))
    # The setting named removes it: the peak is the bound, the command does not chatter.
    acc = AccelerationLimitSpec(max=50.0)
    limits = dataclasses.replace(spec.limits, acceleration=acc, default=False)
    bounded = qpik.run(
        dataclasses.replace(spec, limits=limits), out=tmp_path / "b", progress=False, plots=False
    )
    command = bounded.metrics["smoothness"]["command"]
    assert command["max_peak_acceleration"] <= 50.0 * 1.001
    assert command["max_sign_changes_per_s"] <= 5.0
    assert bounded.metrics["chatter"]["peak"] is None


@pytest.mark.slow
def test_a_spec_within_its_bound_reports_no_peak(tmp_path) -> None:
    result = qpik.run("panda_singularity", out=tmp_path / "run", progress=False, plots=False)
    assert result.metrics["chatter"]["peak"] is None
    assert result.passed, [c.describe() for c in result.failures]
