"""The run's figures and summary table say what they show (issue 30): labels and scales
read back from the matplotlib figures, the rich table rendered to text."""

from __future__ import annotations

import dataclasses
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from rich.console import Console

import qpik
from qpik.experiment.report.metrics import command_derivatives
from qpik.experiment.report.plots import run_figures
from qpik.experiment.report.summary import summary_table


@pytest.fixture(scope="module")
def humanoid(tmp_path_factory: pytest.TempPathFactory) -> qpik.RunResult:
    out = tmp_path_factory.mktemp("humanoid")
    return qpik.run("humanoid_reach", out=out, duration=1.0, progress=False, plots=False)


@pytest.fixture(scope="module")
def priorities(tmp_path_factory: pytest.TempPathFactory) -> qpik.RunResult:
    out = tmp_path_factory.mktemp("priorities")
    return qpik.run("humanoid_priorities", out=out, duration=0.5, progress=False, plots=False)


def _text(result: qpik.RunResult) -> str:
    console = Console(width=200, record=True, file=open("/dev/null", "w"))  # noqa: SIM115
    console.print(summary_table(result))
    return console.export_text()


def test_many_joint_accelerations_are_in_rad_per_s2(humanoid: qpik.RunResult) -> None:
    """The humanoid (more than 12 joints, no acceleration limits) gets panels of raw
    accelerations, not the velocity plot's "v / velocity limit" with its +-1 band."""
    ts = humanoid.timeseries
    j = ts.joints
    assert len(j.names) > 12
    assert j.amax is None or not np.isfinite(j.amax).all()
    fig = run_figures(ts)["accelerations"]
    acc, _ = command_derivatives(ts.t, ts.velocity[:, j.vadr])
    drawn = []
    for ax in fig.axes:
        assert ax.get_ylabel() == "a [rad/s²]"
        assert not any(np.allclose(line.get_ydata(), 1.0) for line in ax.get_lines())
        drawn += [np.asarray(line.get_ydata()) for line in ax.get_lines()]
    assert len(drawn) == len(j.names)
    np.testing.assert_allclose(np.column_stack(drawn), acc)  # stride 1: < 2000 ticks
    assert np.abs(acc).max() > 1.0  # the data is not a ratio to a limit
    assert run_figures(ts)["velocities"].axes[0].get_ylabel() == "v / velocity limit [-]"


def test_many_joint_accelerations_with_limits_are_normalized(humanoid: qpik.RunResult) -> None:
    ts = humanoid.timeseries
    amax = np.full(len(ts.joints.names), 50.0)
    ts = dataclasses.replace(ts, joints=dataclasses.replace(ts.joints, amax=amax))
    for ax in run_figures(ts)["accelerations"].axes:
        assert ax.get_ylabel() == "a / acceleration limit [-]"


def test_tick_time_is_a_log_histogram(humanoid: qpik.RunResult) -> None:
    ax = run_figures(humanoid.timeseries)["tick_time"].axes[0]
    assert ax.get_xscale() == "log"
    assert "log scale" in ax.get_xlabel()
    counts = sum(p.get_height() for p in ax.patches)
    assert counts == 2 * len(humanoid.timeseries)  # every tick and solve, none clipped


@pytest.mark.parametrize(
    ("low", "high"),
    [(0.255, 0.313), (0.01, 0.07), (0.003, 0.1), (1e-7, 0.2)],  # planar_3link .. panda
)
def test_sigma_min_tick_labels_do_not_overlap(
    humanoid: qpik.RunResult, low: float, high: float
) -> None:
    ts = humanoid.timeseries
    sigma = np.geomspace(low, high, len(ts))
    ts = dataclasses.replace(ts, sigma_min=sigma)
    fig = run_figures(ts)["sigma_min"]
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    lo, hi = ax.get_ylim()
    labels = [
        t
        for t in ax.get_yticklabels(minor=False) + ax.get_yticklabels(minor=True)
        if t.get_text() and lo <= t.get_position()[1] <= hi
    ]
    assert len(labels) >= 2, [t.get_text() for t in labels]
    assert all("times" not in t.get_text() for t in labels)  # plain numbers, no 2.6x10^-1
    boxes = sorted((t.get_window_extent(renderer) for t in labels), key=lambda b: b.y0)
    for a, b in pairwise(boxes):
        assert a.y1 <= b.y0, [t.get_text() for t in labels]


def test_support_margin_rows_say_which_bound_is_which(humanoid: qpik.RunResult) -> None:
    text = _text(humanoid)
    row = next(line for line in text.splitlines() if "support margin min" in line)
    assert ">= 0 m" in row  # the criterion is a lower bound
    assert "limit margin" not in text
    row = next(line for line in text.splitlines() if "support limit's margin" in line)
    assert "0.02 m" in row


def test_level_residuals_are_explained(priorities: qpik.RunResult) -> None:
    text = " ".join(_text(priorities).split())
    assert "level 2" in text
    assert "residual |F v + r|" in text
    assert "the command v leaves unmet" in text


def test_no_plot_file_is_missing(humanoid: qpik.RunResult, tmp_path: Path) -> None:
    files = qpik.experiment.report.write_plots(humanoid.timeseries, tmp_path)
    assert set(files) >= set(qpik.experiment.report.PLOTS)
    assert all(p.is_file() and p.stat().st_size > 1000 for p in files.values())
