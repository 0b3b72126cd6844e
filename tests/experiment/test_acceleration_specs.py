"""The acceleration specs of issue 14 (tasks/panda_jump.toml, tasks/panda_near_limit.toml):
they validate in both modes, run short with and without their acceleration limit, and the
limit bounds every command change (the first tick from rest included)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import qpik
from qpik.experiment.experiment import Experiment
from qpik.experiment.loop import run_loop
from qpik.experiment.report.metrics import command_derivatives, joint_limit_stats
from qpik.experiment.specfile import load_spec

SPECS = ("panda_jump", "panda_near_limit")


@pytest.mark.parametrize("name", SPECS)
def test_spec_validates_in_both_modes(name: str) -> None:
    spec = qpik.validate_spec(name)
    assert spec.limits.acceleration is not None
    assert {m.value for m in spec.modes} == {"kinematic", "physics"}
    assert spec.acceptance.max_acceleration_limit_violations == 0


def _without(spec: qpik.Spec) -> qpik.Spec:
    return dataclasses.replace(spec, limits=dataclasses.replace(spec.limits, acceleration=None))


def test_panda_jump_short_with_and_without_the_limit(tmp_path: Path) -> None:
    spec = load_spec("panda_jump")
    on = qpik.run(spec, out=tmp_path / "on", duration=1.2, progress=False)
    off = qpik.run(_without(spec), out=tmp_path / "off", duration=1.2, progress=False)
    m_on, m_off = on.metrics, off.metrics
    assert m_on["acceleration_limits"]["violations"] == 0
    assert m_on["non_ok_ticks"] == 0
    # The limit's amax per joint is recorded; without it, none.
    assert on.timeseries.joints.amax is not None
    assert off.timeseries.joints.amax is None
    peak_on = m_on["smoothness"]["command"]["max_peak_acceleration"]
    peak_off = m_off["smoothness"]["command"]["max_peak_acceleration"]
    assert peak_on <= 20.0 + 1e-6
    assert peak_off > 10 * peak_on  # the step from rest at the velocity limit
    ts = on.timeseries
    acc, _ = command_derivatives(ts.t, ts.velocity[:, ts.joints.vadr])
    assert (np.abs(acc) <= ts.joints.amax * (1 + 1e-9) + 1e-9).all()
    assert (on.out / "accelerations.png").is_file()
    assert "acceleration-limit violations" in str(
        list(qpik.experiment.report.summary_table(on).columns[0].cells)
    )


def test_panda_near_limit_short_physics(tmp_path: Path) -> None:
    r = qpik.run("panda_near_limit", mode="physics", out=tmp_path, duration=0.6, progress=False)
    assert r.metrics["acceleration_limits"]["violations"] == 0
    assert r.metrics["non_ok_ticks"] == 0
    assert r.metrics["smoothness"]["measured"] is not None


def test_spec_keys_are_checked() -> None:
    base = Path(qpik.experiment.specfile.shipped_specs()["panda_jump"]).read_text()
    bad = base.replace("acceleration = true", "acceleration = { max = -1.0 }")
    with pytest.raises(qpik.SpecError, match=r"limits.acceleration.max: must be > 0"):
        qpik.loads_spec(bad)
    bad = base.replace("acceleration = true", "acceleration = { joints = { joint9 = 2.0 } }")
    with pytest.raises(qpik.SpecError, match="joint9"):
        qpik.loads_spec(bad)
    bad = base.replace("acceleration = true", "acceleration = { maxx = 2.0 }")
    with pytest.raises(qpik.SpecError, match="did you mean 'max'"):
        qpik.loads_spec(bad)
    ok = base.replace(
        "acceleration = true", "acceleration = { max = 5.0, joints = { joint1 = 2 } }"
    )
    spec = qpik.loads_spec(ok)
    assert spec.limits.acceleration == qpik.experiment.specfile.AccelerationLimitSpec(
        max=5.0, joints={"joint1": 2.0}
    )
    task = base.replace(
        "[limits]", '[[tasks]]\nname = "smooth"\ntype = "low_acceleration"\ncost = 0.1\n\n[limits]'
    )
    exp = qpik.Experiment(qpik.loads_spec(task))
    assert any(isinstance(t, qpik.AccelerationTask) for t in exp.tasks)


def _with_limit(spec: qpik.Spec, a: float) -> qpik.Spec:
    acc = qpik.experiment.specfile.AccelerationLimitSpec(max=a)
    return dataclasses.replace(
        spec, limits=dataclasses.replace(spec.limits, acceleration=acc, default=False)
    )


def _shipped_cases() -> list:
    cases = []
    for name in sorted(qpik.experiment.specfile.shipped_specs()):
        for mode in load_spec(name, check_model=False).modes:
            marks = [pytest.mark.slow] if mode.value == "physics" else []
            cases.append(pytest.param(name, mode.value, marks=marks, id=f"{name}-{mode.value}"))
    return cases


@pytest.mark.parametrize(("name", "mode"), _shipped_cases())
def test_every_shipped_spec_with_an_acceleration_limit(name: str, mode: str) -> None:
    """Issue 14: with an acceleration limit on, every command change is within it (the
    first tick from rest included), and no tick is non-OK near the position limits."""
    exp = Experiment(_with_limit(load_spec(name), 20.0), mode=mode)
    ts = run_loop(exp, exp.n_ticks(0.4))  # the loop of qpik.run, without its plots
    acc, _ = command_derivatives(ts.t, ts.velocity[:, ts.joints.vadr])
    moving = np.array([s.moves for s in ts.statuses()])
    assert (np.abs(acc[moving]) <= 20.0 * (1 + 1e-9) + 1e-9).all()
    assert joint_limit_stats(ts)["violations"] == 0
    bad = {s for s in ts.statuses() if s not in (qpik.Status.OK, qpik.Status.STUCK)}
    assert not bad, bad
