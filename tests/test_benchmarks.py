"""The benchmarks still run: each script's ``main`` at a tiny size, without writing
``benchmarks/RESULTS.md`` (the measured runs are documented there, with their commands)."""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType

import pytest

from paths import REPO

BENCH = REPO / "benchmarks"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", BENCH / f"{name}.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(autouse=True)
def _results_untouched() -> object:
    before = (BENCH / "RESULTS.md").read_bytes()
    yield
    assert (BENCH / "RESULTS.md").read_bytes() == before


def test_bench_ik_tiny(capsys: pytest.CaptureFixture[str]) -> None:
    assert _load("bench_ik").main(["--poses", "3", "--no-write"]) == 0
    out = capsys.readouterr().out
    assert "qpik.solve_pose lm" in out
    assert "mink.solve_ik loop" in out


def test_bench_scaling_tiny(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["--sizes", "7", "15", "--ticks", "3", "--backend", "daqp", "--backend", "quadprog"]
    assert _load("bench_scaling").main([*args, "--no-write"]) == 0
    out = capsys.readouterr().out
    assert "| 15 |" in out
    assert "Growth from N = 7 to N = 15" in out


def test_bench_scaling_chain_is_n_joints() -> None:
    import mujoco

    model = mujoco.MjModel.from_xml_string(_load("bench_scaling").chain_mjcf(30))
    assert model.nv == 30
    assert model.jnt_limited.all()


def test_bench_closed_loop_tiny(capsys: pytest.CaptureFixture[str]) -> None:
    assert _load("bench_closed_loop").main(["--ticks", "5", "--no-write"]) == 0
    out = capsys.readouterr().out
    assert "| panda_circle | physics |" in out
    assert "| humanoid_reach | kinematic |" in out


def test_bench_singularity_tiny(capsys: pytest.CaptureFixture[str]) -> None:
    assert _load("bench_singularity").main(["--duration", "0.3", "--no-write"]) == 0
    out = capsys.readouterr().out
    assert "| panda_singularity | off |" in out
    assert "| ur5e_singularity | 0.2, 0.04 |" in out


def test_bench_acceleration_tiny(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["--ticks", "5", "--tick-count", "5", "--tick-rounds", "1", "--no-write"]
    assert _load("bench_acceleration").main(args) == 0
    out = capsys.readouterr().out
    assert "| panda_jump | kinematic | on |" in out
    assert "| default + AccelerationLimit |" in out


def test_bench_contacts_tiny(capsys: pytest.CaptureFixture[str]) -> None:
    assert _load("bench_contacts").main(["--ticks", "5", "--no-write"]) == 0
    out = capsys.readouterr().out
    assert "qpik contacts" in out
    assert "mink weighted feet" in out


def test_bench_priorities_tiny(capsys: pytest.CaptureFixture[str]) -> None:
    assert _load("bench_priorities").main(["--tiny"]) == 0
    out = capsys.readouterr().out
    assert "| panda | native | weighted |" in out
    assert "| humanoid | daqp | 4 |" in out
