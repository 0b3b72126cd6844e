"""The experiment loop's construction: the MJCF is compiled once, and QP backend names are
resolved through the backend registry (a registered backend works in a spec)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

import qpik
from paths import REPO
from qpik.experiment.sim.plant import KinematicPlant, PhysicsPlant


@pytest.fixture
def compilations(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Every MJCF compilation (file or string) from here on, by source."""
    calls: list[str] = []
    from_path = mujoco.MjModel.from_xml_path
    from_string = mujoco.MjModel.from_xml_string

    def count_path(filename: str, *args: Any, **kwargs: Any) -> mujoco.MjModel:
        calls.append(str(filename))
        return from_path(filename, *args, **kwargs)

    def count_string(xml: str, *args: Any, **kwargs: Any) -> mujoco.MjModel:
        calls.append("<string>")
        return from_string(xml, *args, **kwargs)

    monkeypatch.setattr(mujoco.MjModel, "from_xml_path", staticmethod(count_path))
    monkeypatch.setattr(mujoco.MjModel, "from_xml_string", staticmethod(count_string))
    return calls


def test_a_kinematic_experiment_compiles_the_model_once(compilations: list[str]) -> None:
    exp = qpik.Experiment("panda_circle")
    assert isinstance(exp.plant, KinematicPlant)
    assert [Path(c).name for c in compilations] == ["panda.xml"]
    exp.tick()
    assert len(compilations) == 1  # ticking compiles nothing


def test_a_physics_experiment_compiles_the_robot_and_its_scene_once(
    compilations: list[str],
) -> None:
    # The simulation is the robot's scene.xml (robot plus floor): another file.
    exp = qpik.Experiment("panda_circle", mode="physics")
    assert isinstance(exp.plant, PhysicsPlant)
    assert [Path(c).name for c in compilations] == ["panda.xml", "scene.xml"]


def test_rendering_a_kinematic_run_compiles_its_scene_on_first_use(
    compilations: list[str],
) -> None:
    exp = qpik.Experiment("planar_2link_reach")
    exp.plant.render_data()
    exp.plant.render_data()
    assert [Path(c).name for c in compilations] == ["planar_2link.xml", "scene.xml"]


MADE: list[int] = []


@pytest.fixture
def mine() -> Iterator[str]:
    """A backend registered as ``"mine"`` (daqp under another name); ``MADE`` records the
    size of every instance it builds."""

    def factory(n: int, **kwargs: Any) -> qpik.Backend:
        MADE.append(n)
        return qpik.make_backend("daqp", n, **kwargs)

    MADE.clear()
    qpik.register_backend("mine", factory)
    try:
        yield "mine"
    finally:
        qpik.unregister_backend("mine")


def test_a_registered_backend_can_be_named_in_a_spec(mine: str, tmp_path: Path) -> None:
    text = (REPO / "tasks" / "planar_2link_reach.toml").read_text()
    spec_file = tmp_path / "mine.toml"
    spec_file.write_text(text.replace("[run]", f'[solver]\nname = "{mine}"\n\n[run]', 1))
    spec = qpik.load_spec(spec_file)
    assert spec.solver == "mine"
    result = qpik.run(spec, out=tmp_path / "run", progress=False)
    assert result.metrics["solver"] == "mine"
    assert result.passed
    assert MADE == [2]  # the controller's backend came from the registered factory


def test_a_registered_backend_can_override_a_spec_s_solver(mine: str) -> None:
    exp = qpik.Experiment("planar_2link_reach", solver="MINE")
    assert exp.spec.solver == "mine"
    assert [exp.model.nv] == MADE


def test_an_unknown_solver_lists_the_registered_ones(mine: str) -> None:
    with pytest.raises(qpik.SpecError, match=r"did you mean 'mine'.*choose from .*mine"):
        qpik.Experiment("planar_2link_reach", solver="mien")


# ----------------------------------------------------------------------------------------
# The start of a spec without `keyframe`
# ----------------------------------------------------------------------------------------


def _without_keyframe(tmp_path: Path, model: str | None = None) -> Path:
    text = (REPO / "tasks" / "planar_2link_reach.toml").read_text()
    assert 'keyframe = "home"\n' in text
    text = text.replace('keyframe = "home"\n', "", 1)
    if model is not None:
        text = text.replace('model = "planar_2link"', f"model = {model!r}", 1)
    path = tmp_path / "no_keyframe.toml"
    path.write_text(text)
    return path


def test_a_spec_without_keyframe_starts_at_the_default_keyframe(tmp_path: Path) -> None:
    """The keyframe `qpik models` marks with * (planar_2link's bent `home`), not qpos0
    (the stretched arm, at the boundary singularity, where the reach is out of reach)."""
    robot = qpik.load_robot("planar_2link")
    assert robot.default_keyframe == "home"
    exp = qpik.Experiment(_without_keyframe(tmp_path))
    np.testing.assert_array_equal(exp.q0, robot.keyframe("home"))
    assert not np.array_equal(exp.q0, robot.model.qpos0)
    result = qpik.run(_without_keyframe(tmp_path), out=tmp_path / "run", progress=False)
    assert result.passed, result.failures
    np.testing.assert_array_equal(result.timeseries.q[0], robot.keyframe("home"))


def test_a_model_without_a_default_keyframe_starts_at_qpos0(tmp_path: Path) -> None:
    xml = tmp_path / "arm.xml"  # the MJCF alone: no robot.toml, so no default keyframe
    xml.write_text((REPO / "models" / "planar_2link" / "planar_2link.xml").read_text())
    exp = qpik.Experiment(_without_keyframe(tmp_path, str(xml)))
    assert exp.robot.default_keyframe is None
    np.testing.assert_array_equal(exp.q0, exp.model.qpos0)
