"""The benchmarks still run: every script in ``benchmarks/`` at a tiny size, without writing
``benchmarks/RESULTS.md`` (the measured runs are documented there, with their commands);
and the comparison harness times the same stages for every side of each comparison.

A script whose peer library is not installed (placo, pink, the Robotics Toolbox: the
``bench`` extra) is skipped with that reason.
"""

from __future__ import annotations

import importlib.util
import inspect
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from paths import MENAGERIE, REPO

BENCH = REPO / "benchmarks"


def _load(name: str) -> ModuleType:
    if str(BENCH) not in sys.path:
        sys.path.insert(0, str(BENCH))
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", BENCH / f"{name}.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _main(name: str, args: list[str], monkeypatch: pytest.MonkeyPatch) -> Any:
    """Run ``name``'s ``main`` with ``args`` (through ``sys.argv`` if it takes none)."""
    module = _load(name)
    if inspect.signature(module.main).parameters:
        return module.main(args)
    monkeypatch.setattr(sys, "argv", [f"{name}.py", *args])
    return module.main()


def _needs(*packages: str, extra: str = "bench") -> None:
    for p in packages:
        if importlib.util.find_spec(p) is None:
            pytest.skip(f"{p} is not installed (pip install '.[{extra}]')")


@pytest.fixture(autouse=True)
def _results_untouched() -> Iterator[None]:
    before = (BENCH / "RESULTS.md").read_bytes()
    yield
    assert (BENCH / "RESULTS.md").read_bytes() == before


def test_every_script_has_a_smoke_test() -> None:
    scripts = {p.stem for p in BENCH.glob("*.py") if not p.stem.startswith("_")}
    tested = {
        name.removeprefix("test_").removesuffix("_tiny")
        for name, _ in inspect.getmembers(sys.modules[__name__], inspect.isfunction)
        if name.endswith("_tiny")
    }
    assert scripts <= tested, f"benchmarks without a smoke test: {sorted(scripts - tested)}"


# --------------------------------------------------------------------------- the harness


def _harness() -> ModuleType:
    return _load("_harness")


def test_harness_refuses_sides_with_different_stages() -> None:
    h = _harness()
    a = h.Side("a", [(("solve", "integrate"), lambda x: None)])
    b = h.Side("b", [(("solve",), lambda x: None), (("integrate",), lambda x: None)])
    c = h.Side("c", [(("solve",), lambda x: None)])
    h.Comparison([a, b])  # the same stages, grouped differently: accepted
    with pytest.raises(ValueError, match="different stages"):
        h.Comparison([a, c])


def test_harness_rotates_blocks_and_repeats() -> None:
    h = _harness()
    log: list[tuple[str, int]] = []

    def side(name: str) -> Any:
        return h.Side(
            name,
            [(("work",), lambda i: log.append((name, i)))],
            prepare=lambda i: i,
        )

    comp = h.Comparison([side("a"), side("b"), side("c")]).run(
        range(4), block=2, repeats=2, warmup=[9]
    )
    # Warm-up first (one sample each, outside the measured ones), then 2 repeats x 2 blocks.
    assert log[:3] == [("a", 9), ("b", 9), ("c", 9)]
    firsts = [log[3 + 6 * k][0] for k in range(4)]
    assert firsts == ["a", "b", "c", "a"]  # the order rotates by one side per block
    assert [i for n, i in log[3:5]] == [0, 1]  # one side runs the whole block
    for n in "abc":
        assert len(comp.times[n]) == 8
        assert len(comp.block_medians[n]) == 4
        assert len(comp.repeat_medians[n]) == 2
        assert comp.ran[n] == ["work"]
    p = comp.pair("a", "b")
    assert p.block_ratio_range[0] <= p.median_of_block_ratios <= p.block_ratio_range[1]


def test_seed_all_seeds_numpy_random_and_c_rand() -> None:
    import ctypes
    import ctypes.util
    import random

    import numpy as np

    h = _harness()
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    draws = []
    for _ in range(2):
        g = h.seed_all(7)
        draws.append((g.random(), np.random.random(), random.random(), libc.rand()))
    assert draws[0] == draws[1]


def _same_stages(comp: Any, stages: tuple[str, ...]) -> None:
    ran = {name: tuple(r) for name, r in comp.ran.items()}
    assert set(ran.values()) == {stages}, ran


def test_peers_sides_run_the_same_stages(tmp_path: Path) -> None:
    _needs("placo", "pink", "pinocchio")
    bench = _load("bench_peers")
    row = bench.run(bench._panda, blocks=1, block=3, repeats=1, workdir=tmp_path)
    _same_stages(row["tick"], ("solve", "integrate", "kinematics"))
    _same_stages(row["loop"], ("set targets", "solve", "integrate", "kinematics"))
    assert set(row["tick"].ran) == {"qpik", "placo", "pink", "mink"}


def test_ik_sides_run_the_same_stages(tmp_path: Path) -> None:
    _needs("roboticstoolbox")
    bench = _load("bench_ik")
    rows = bench.run_robot("ur5e", poses=2, seed=0, block=2, repeats=1, rtb=True, workdir=tmp_path)
    assert {r["start"] for r in rows} == {"home", "random"}
    assert {r["solver"] for r in rows} >= {"qpik.solve_pose", "rtb ets.ik_LM tol 5e-11"}
    for r in rows:
        assert tuple(r["ran"]) == bench.STAGES


def test_contacts_sides_run_the_same_stages() -> None:
    bench = _load("bench_contacts")
    loops, comp = bench.compare(ticks=3, rounds=1, block=3)
    _same_stages(comp, ("solve", "integrate", "kinematics"))
    assert {lp.name for lp in loops} >= {"qpik weighted feet", "mink weighted feet"}


def test_tick_sides_run_the_same_stages() -> None:
    bench = _load("bench_tick")
    row = bench.run(bench._panda, blocks=2, block=4, solver="native", dt=0.005)
    _same_stages(row["comparison"], ("solve", "integrate", "kinematics"))
    assert set(row["comparison"].ran) == {"qpik", "mink"}


def test_oneshot_sides_run_the_same_stages() -> None:
    bench = _load("bench_oneshot")
    row = bench.run_oneshot(bench.shipped_humanoid, blocks=1, block=3)
    call, tick = row["comparisons"]
    _same_stages(call, ("solve",))
    _same_stages(tick, ("solve", "integrate", "kinematics"))
    coll = bench.run_collision("two-arms", blocks=1, block=3)
    _same_stages(coll["comparison"], ("solve", "integrate", "kinematics"))


def test_acceleration_sides_run_the_same_stages() -> None:
    bench = _load("bench_acceleration")
    for rec in bench.tick_times(4, 1, block=2).values():
        _same_stages(rec["comp"], ("solve", "integrate", "kinematics"))


# --------------------------------------------------------------------------- smoke runs


def test_agreement_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    assert _main("agreement", ["--ticks", "3"], monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| scenario | ticks with a bound active |" in out
    assert "/3 |" in out


def test_bench_tick_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    assert _main("bench_tick", ["--blocks", "1", "--block", "8", "--no-write"], monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| panda" in out
    assert "| humanoid" in out


def test_bench_overhead_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    args = ["--blocks", "1", "--block", "8", "--no-write"]
    assert _main("bench_overhead", args, monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| panda (nv=7) | fast |" in out
    assert "| humanoid (nv=35) | one-call |" in out
    assert "`set_target(SE3)`" in out
    assert "max |v_fast - v_one-call| = 0.0e+00" in out  # the same ticks, bit for bit


def test_bench_peers_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    _needs("placo", "pink", "pinocchio")
    args = ["--blocks", "1", "--block", "3", "--repeats", "1", "--no-write"]
    assert _main("bench_peers", args, monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| panda (nv 7) | placo |" in out
    assert "| humanoid (nv 35) | mink |" in out


def test_bench_ik_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    args = ["--poses", "3", "--repeats", "1", "--no-write"]
    if importlib.util.find_spec("roboticstoolbox") is None:
        args.append("--no-rtb")
    assert _main("bench_ik", args, monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| panda | home | qpik.solve_pose |" in out
    assert "| ur5e | random | qpik.solve_pose |" in out


def test_bench_batch_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    pytest.importorskip("qpik._native", reason="qpik._native is not built")
    args = ["--sizes", "1", "3", "--poses", "20", "--rounds", "1", "--no-write"]
    assert _main("bench_batch", args, monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| panda | 3 |" in out
    assert "| humanoid | 3 |" in out
    assert "| 20 |" in out


def test_bench_scaling_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    args = ["--sizes", "7", "15", "--ticks", "3", "--backend", "daqp", "--backend", "quadprog"]
    assert _main("bench_scaling", [*args, "--no-write"], monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| 15 |" in out
    assert "Growth from N = 7 to N = 15" in out


def test_bench_scaling_chain_is_n_joints() -> None:
    import mujoco

    model = mujoco.MjModel.from_xml_string(_load("bench_scaling").chain_mjcf(30))
    assert model.nv == 30
    assert model.jnt_limited.all()


def test_bench_closed_loop_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    assert _main("bench_closed_loop", ["--ticks", "5", "--no-write"], monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| panda_circle | physics |" in out
    assert "| humanoid_reach | kinematic |" in out


def test_bench_singularity_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    assert _main("bench_singularity", ["--duration", "0.3", "--no-write"], monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| panda_singularity | off |" in out
    assert "| ur5e_singularity | 0.2, 0.04 |" in out


def test_bench_acceleration_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    args = ["--ticks", "5", "--tick-count", "5", "--tick-rounds", "1", "--no-write"]
    assert _main("bench_acceleration", args, monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| panda_jump | kinematic | on |" in out
    assert "| default + AccelerationLimit |" in out
    assert "fast circle" in out


def test_bench_contacts_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    args = ["--ticks", "5", "--rounds", "1", "--no-write"]
    assert _main("bench_contacts", args, monkeypatch) == 0
    out = capsys.readouterr().out
    assert "qpik contacts" in out
    assert "mink weighted feet" in out


def test_bench_priorities_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    assert _main("bench_priorities", ["--tiny"], monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| panda | native | weighted |" in out
    assert "| humanoid | daqp | 4 |" in out


def test_bench_sweep_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    args = ["--points", "2", "--duration", "0.4", "--workers", "0", "--repeats", "1"]
    assert _main("bench_sweep", [*args, "--no-write"], monkeypatch) == 0
    assert "| 0 | 2 |" in capsys.readouterr().out


def test_bench_oneshot_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    assert _main("bench_oneshot", ["--blocks", "1", "--block", "3", "--no-write"], monkeypatch) == 0
    assert "| panda" in capsys.readouterr().out


def test_bench_accuracy_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    _main("bench_accuracy", ["--blocks", "1", "--block", "2", "--no-write"], monkeypatch)
    assert "| panda | osqp |" in capsys.readouterr().out


def test_bench_backends_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    if not MENAGERIE.is_dir():
        pytest.skip(f"../shared/models/menagerie not present ({MENAGERIE})")
    args = ["--ticks", "8", "--repeats", "1", "--no-write"]
    assert _main("bench_backends", args, monkeypatch) == 0
    assert "| panda (nv=7) | daqp |" in capsys.readouterr().out


def test_bench_native_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    _main("bench_native", ["--ticks", "3", "--repeats", "1"], monkeypatch)
    out = capsys.readouterr().out
    assert "| panda |" in out
    assert "| humanoid |" in out


def test_bench_workspace_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    _main("bench_workspace", ["--samples", "200"], monkeypatch)
    assert "| MJCF, MuJoCo (site flange) | 200 |" in capsys.readouterr().out


def test_bench_viewer_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    _needs("viser", extra="viewer")
    args = ["--specs", "panda_circle", "--seconds", "0.5", "--clients", "1"]
    _main("bench_viewer", args, monkeypatch)
    assert "panda_circle" in capsys.readouterr().out


def test_bench_walk_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    _needs("placo")
    assert _main("bench_walk", ["--quick"], monkeypatch) in (0, None)
    assert "placo" in capsys.readouterr().out


def test_bench_retarget_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    assert _main("bench_retarget", ["--quick"], monkeypatch) in (0, None)
    out = capsys.readouterr().out
    assert "qpik" in out
    assert "mink" in out


def test_bench_soak_tiny(capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    args = ["--ticks", "600", "--window", "200", "--traced", "400", "--no-write"]
    assert _main("bench_soak", args, monkeypatch) == 0
    out = capsys.readouterr().out
    assert "| last / first |" in out
    assert "contact switches" in out
