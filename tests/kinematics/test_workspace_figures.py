"""``qpik workspace``'s figures say what they show (issue 30): every label inside the
figure, the view of each projection, the colour scales explained, and the panels limited
to where the samples are (a coarse dexterity grid reaches past them)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

import qpik
from qpik.kinematics import estimate_workspace, sample_model_workspace
from qpik.kinematics._workspace_output import workspace_figures


@pytest.mark.parametrize(("model", "frame"), [("panda", "tcp"), ("planar_2link", "ee")])
def test_workspace_figures_are_labelled_and_fit(model: str, frame: str) -> None:
    samples = sample_model_workspace(qpik.load_model(model), frame, samples=2000, seed=0)
    est = estimate_workspace(samples)
    coords = (samples.points - est.origin) @ est.basis if est.planar else samples.points
    low, high = coords.min(axis=0), coords.max(axis=0)
    pad = 0.02 * float(np.max(high - low))
    for name, fig in workspace_figures(samples, est).items():
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        renderer = canvas.get_renderer()
        bbox = fig.bbox
        panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
        bars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
        assert len(panels) == (1 if est.planar else 3)
        assert len(bars) == len(panels)
        titles = [ax.get_title() for ax in panels]
        if not est.planar:
            assert titles == ["top view: x-y", "side view: x-z", "front view: y-z"]
        views = [(0, 1)] if est.planar else [(0, 1), (0, 2), (1, 2)]
        for ax, (i, j) in zip(panels, views, strict=True):
            for label in (ax.xaxis.label, ax.yaxis.label):
                assert label.get_text()
                box = label.get_window_extent(renderer)
                inside = [
                    bbox.x0 <= box.x0,
                    box.x1 <= bbox.x1,
                    bbox.y0 <= box.y0,
                    box.y1 <= bbox.y1,
                ]
                assert all(inside), (name, label.get_text())
            np.testing.assert_allclose(ax.get_xlim(), (low[i] - pad, high[i] + pad))
            np.testing.assert_allclose(ax.get_ylim(), (low[j] - pad, high[j] + pad))
        for bar in bars:
            text = bar.get_ylabel()
            if name == "dexterity":
                assert "orientation coverage" in text
                assert f"{est.orientation_bins}" in text
                assert f"{est.dexterity_voxel_size:.3g} m" in text
            else:
                assert "manipulability" in text
