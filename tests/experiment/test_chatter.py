"""The chatter diagnosis of a run (issue 27, docs/smoothness.md): the joints, the windows,
what was active and the setting that removes it, in metrics.json and the summary."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import qpik
from qpik.experiment.report.chatter import change_times, chatter_windows
from qpik.experiment.report.metrics import sign_changes
from qpik.experiment.specfile.reader import load_spec

REPO = Path(__file__).resolve().parents[2]


def test_change_times_count_what_the_metrics_count() -> None:
    rng = np.random.default_rng(3)
    v = rng.normal(size=(300, 4)) * np.array([1.0, 1e-4, 0.01, 5.0])
    t = np.arange(300) * 0.01
    times = change_times(t, v)
    np.testing.assert_array_equal([len(x) for x in times], sign_changes(v))


def test_chatter_windows_hold_more_than_rate_changes_per_window() -> None:
    steady = np.arange(0.0, 10.0, 0.5)  # 2 changes per second: never chatter
    assert chatter_windows(steady) == []
    burst = np.concatenate([steady, 3.0 + np.arange(20) * 0.01])  # 20 in 0.2 s at 3 s
    spans = chatter_windows(np.sort(burst))
    assert len(spans) == 1
    start, end, peak = spans[0]
    assert 2.0 <= start <= 3.0 <= end <= 3.2 + 1.0  # a window reaches 1 s past the burst
    assert peak > 5.0


@pytest.mark.slow
def test_single_leg_with_mink_damping_names_the_joints_window_and_setting(tmp_path) -> None:
    """humanoid_single_leg with mink's damping (1e-12) and no acceleration bound: the
    chatter of 1.4-2.4 s and 5.4-6.4 s (issue 27) is reported with its cause."""
    spec = load_spec(REPO / "tasks" / "humanoid_single_leg.toml")
    limits = dataclasses.replace(spec.limits, acceleration=None)
    spec = dataclasses.replace(spec, damping=1e-12, limits=limits)
    result = qpik.run(spec, out=tmp_path / "run", progress=False, plots=False)
    chatter = json.loads((tmp_path / "run" / "metrics.json").read_text())["chatter"]
    assert chatter["episodes"], chatter
    assert "waist_roll_joint" in chatter["joints"]
    covered = [(e["start"], e["end"]) for e in chatter["episodes"]]
    assert any(a <= 1.6 and b >= 2.2 for a, b in covered), covered
    assert any(a <= 5.6 and b >= 6.2 for a, b in covered), covered
    first = chatter["episodes"][0]
    assert first["dominant_task"] == "com"
    assert abs(sum(first["shares"].values()) - 1.0) < 1e-9
    assert "damping" in first["hint"]
    assert "1e-12" in first["hint"]
    assert result.metrics["smoothness"]["command"]["max_sign_changes_per_s"] > 5.0


@pytest.mark.slow
def test_single_leg_under_its_settings_reports_no_chatter(tmp_path) -> None:
    result = qpik.run("humanoid_single_leg", out=tmp_path / "run", progress=False, plots=False)
    assert result.metrics["chatter"]["episodes"] == []
    assert result.passed, [c.describe() for c in result.failures]
