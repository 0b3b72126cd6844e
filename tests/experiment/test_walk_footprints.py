"""Footprints of a walk (issue 28): planned and achieved, recorded at each touch-down, drawn
into the video's MuJoCo scene and the viewer's scene."""

from __future__ import annotations

import time

import mujoco
import numpy as np
import pytest

import qpik
from qpik.experiment.walking.footprints import PLANNED_RGBA, draw_footprints


def _walked(ticks: int | None = None) -> qpik.Experiment:
    exp = qpik.Experiment("humanoid_walk")
    for _ in range(exp.n_ticks() if ticks is None else ticks):
        exp.tick()
    return exp


def test_achieved_footprints_are_the_landed_feet_and_match_the_plan() -> None:
    exp = _walked()
    walk = exp.walk
    assert walk is not None
    fp = walk.footprints
    assert len(fp.planned) == 2 + len(walk.plan.steps)
    assert [f.side for f in fp.achieved] == [s.side for s in walk.plan.steps]
    # Kinematic mode: each landing within 1 mm of its plan (the walk's own bar).
    for got, step in zip(fp.achieved, walk.plan.steps, strict=True):
        assert np.hypot(*(got.position[:2] - step.position)) < 1e-3
        assert abs(got.yaw - step.yaw) < 1e-3
        assert abs(got.position[2] - walk.ground) < 1e-3


def test_footprints_are_drawn_into_a_mujoco_scene() -> None:
    exp = _walked(800)  # two landings (the first single support ends at 3.0 s)
    walk = exp.walk
    assert walk is not None
    model, data = exp.plant.render_data()
    scene = mujoco.MjvScene(model, maxgeom=1000)
    mujoco.mjv_updateScene(
        model, data, mujoco.MjvOption(), None, mujoco.MjvCamera(), mujoco.mjtCatBit.mjCAT_ALL, scene
    )
    before = scene.ngeom
    draw_footprints(scene, walk.footprints)
    added = [scene.geoms[i] for i in range(before, scene.ngeom)]
    assert len(added) == len(walk.footprints.all()) > len(walk.footprints.planned)
    first = added[0]
    planned = walk.footprints.planned[0]
    assert first.type == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(first.size[:2], np.array(walk.sole) / 2)
    np.testing.assert_allclose(first.pos[:2], planned.position[:2], atol=1e-6)
    np.testing.assert_allclose(first.rgba, PLANNED_RGBA[planned.side], atol=1e-6)
    # A full scene is not overrun.
    small = mujoco.MjvScene(model, maxgeom=before + 3)
    mujoco.mjv_updateScene(
        model, data, mujoco.MjvOption(), None, mujoco.MjvCamera(), mujoco.mjtCatBit.mjCAT_ALL, small
    )
    draw_footprints(small, walk.footprints)
    assert small.ngeom == small.maxgeom


def test_the_viewer_draws_the_footprints_of_a_walk() -> None:
    pytest.importorskip("viser", reason="the viewer needs viser: pip install 'qpik[viewer]'")
    from qpik.viewer import serve

    v = serve("humanoid_walk", port=0, block=False, quiet=True)
    try:
        walk = v.session.exp.walk
        assert walk is not None
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not getattr(v.scene, "_footprints_drawn", None):
            time.sleep(0.05)
        drawn = v.scene._footprints_drawn
        assert drawn[0] is walk.footprints
        names = {h.name for h in v.scene._footprint_handles}
        assert {f"/walk/planned{i}" for i in range(len(walk.footprints.planned))} <= names
    finally:
        v.stop()
