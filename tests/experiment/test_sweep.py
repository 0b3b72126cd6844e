"""Sweeps (issue 15): grid parsing and validation before anything runs, a real 2x2 sweep
on two local workers, failed and raising runs as rows, resume, the CLI, and Ray."""

from __future__ import annotations

import contextlib
import csv
import importlib.util
import io
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import pytest

import qpik
from paths import REPO as ROOT
from qpik import cli
from qpik.experiment import loop
from qpik.experiment.specfile import loads_spec, shipped_specs
from qpik.experiment.sweep import (
    CSV_FILE,
    EXIT_ERROR,
    EXIT_FAILED,
    ROW_FILE,
    dumps_toml,
    parse_grid,
    parse_value,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SPEC = "planar_2link_reach"
DURATION = 1.5  # [s]: the reach settles at 1.2 s
GRID = ["tasks.ee.position_cost=1.0,2.0", "solver.name=daqp,osqp,native,quadprog"]
SOLVERS = ("daqp", "osqp", "native", "quadprog")
N_POINTS = 2 * len(SOLVERS)  # the 8-point grid of the pool-vs-Ray comparison
HAS_RAY = importlib.util.find_spec("ray") is not None


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _png(path: Path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ----------------------------------------------------------------------------------------
# The grid
# ----------------------------------------------------------------------------------------


def test_values_are_toml_scalars_and_bare_words_strings() -> None:
    (a, b, c) = parse_grid(["run.rate=100,2e2", 'solver.name=daqp,"osqp"', "x=[0, 0, 1],true"])
    assert a.values == (100, 200.0)
    assert type(a.values[0]) is int
    assert b.values == ("daqp", "osqp")
    assert c.values == ([0, 0, 1], True)
    assert parse_value(" 1e-3 ") == 1e-3


@pytest.mark.parametrize(
    ("items", "fragment"),
    [
        (["run.rate"], "expected KEY=V1,V2,..."),
        (["=1,2"], "expected KEY=V1,V2,..."),
        (["run.rate="], "run.rate: empty value list"),
        (["run.rate=1,,2"], "value 2 of 3 is empty"),
        (["run.rate=1", "run.rate=2"], "run.rate: given twice"),
    ],
)
def test_grid_syntax_errors(items: list[str], fragment: str) -> None:
    with pytest.raises(qpik.InvalidInput, match=None) as err:
        parse_grid(items)
    assert fragment in str(err.value)


@pytest.mark.parametrize(
    ("grid", "fragment"),
    [
        (
            "tasks.ee.postion_cost=1,2",
            "[tasks.ee.postion_cost=1]: tasks[0].postion_cost: unknown key; "
            "did you mean 'position_cost'?",
        ),
        ("tasks.e.position_cost=1", "no task named 'e'; did you mean 'ee'? (tasks: ee)"),
        ("slover.name=daqp", "slover: unknown key; did you mean 'solver'?"),
        ("solver.name=daqp,dqap", "solver.name: unknown solver 'dqap'; did you mean 'daqp'?"),
        ("tasks.ee.position_cost=1,fast", "tasks[0].position_cost: expected a number"),
        ("tasks.ee.position_cost=1,-1", "tasks[0].position_cost: must be >= 0, got -1"),
        ("run.rate=1e9", "run.rate: must be <= 10000 Hz"),
        ("tasks.ee.frame=nope", "tasks[0].frame"),
        ("model.x=1", "grid key 'model.x': model is a string, not a table"),
    ],
)
def test_invalid_points_are_rejected_before_anything_runs(
    tmp_path: Path, grid: str, fragment: str
) -> None:
    out = tmp_path / "sweep"
    with pytest.raises(qpik.SpecError) as err:
        qpik.sweep(SPEC, [grid], out=out, progress=False)
    assert fragment in str(err.value)
    assert "planar_2link_reach.toml [" in str(err.value)
    assert not out.exists(), "nothing is written before every point is valid"


def test_a_key_must_fit_every_spec(tmp_path: Path) -> None:
    with pytest.raises(qpik.SpecError, match=r"panda_circle.toml .*no task named 'ee'"):
        qpik.sweep([SPEC, "panda_circle"], ["tasks.ee.position_cost=1"], out=tmp_path)


@pytest.mark.parametrize("name", sorted(shipped_specs()))
def test_resolved_specs_round_trip_through_toml(name: str) -> None:
    data = tomllib.loads(shipped_specs()[name].read_text())
    text = dumps_toml(data)
    assert tomllib.loads(text) == data
    loads_spec(text, source=shipped_specs()[name], check_model=False)


# ----------------------------------------------------------------------------------------
# A real 2x2 sweep on two local workers, through the command line
# ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pool_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("pool") / "sweep"
    args = ["sweep", SPEC, *(a for g in GRID for a in ("--grid", g))]
    args += ["--duration", str(DURATION), "--workers", "2", "--out", str(out), "--quiet"]
    assert cli.main([*args, "--no-run-plots"]) == 0
    return out


def test_pool_sweep_writes_a_row_per_run_and_plots(pool_sweep: Path) -> None:
    rows = _csv(pool_sweep / CSV_FILE)
    assert len(rows) == N_POINTS
    points = {(r["tasks.ee.position_cost"], r["solver.name"]) for r in rows}
    assert points == {(c, s) for c in ("1.0", "2.0") for s in SOLVERS}
    for r in rows:
        assert (r["status"], r["passed"], r["error"]) == ("passed", "True", "")
        assert r["solver"] == r["solver.name"]
        assert r["ticks"] == "150"
        for column in (
            "pass:max_error[ee.position]",
            "pass:final_error[ee.position]",
            "pass:max_non_ok_ticks",
        ):
            assert r[column] == "True"
        assert float(r["max_error[ee.position]"]) > 0
        assert 0 < float(r["tick_median"]) <= float(r["tick_p99"])
        assert r["ticks:ok"] == "150"
        assert r["non_ok_ticks"] == "0"
        assert r["joint_limit_violations"] == r["velocity_limit_violations"] == "0"
        assert float(r["wall_time"]) > 0
        assert r["host"]
        # Each point is a normal run directory, its spec.toml the resolved spec.
        run = Path(r["out"])
        assert run.parent == pool_sweep / "runs"
        assert run.name == r["run_id"]
        assert qpik.RunResult.load(run).passed
        assert not (run / "errors.png").exists(), "--no-run-plots"
        spec = qpik.load_spec(run / "spec.toml")
        assert spec.solver == r["solver.name"]
        assert spec.duration == DURATION
        assert spec.tasks[0].position_cost == float(r["tasks.ee.position_cost"])
    # Which worker took which run depends on timing: at most the two of the pool.
    assert 1 <= len({r["pid"] for r in rows}) <= 2, "a pool of two workers"
    assert _png(pool_sweep / "plots" / "tasks.ee.position_cost.png")
    assert _png(pool_sweep / "plots" / "solver.name.png")


def test_the_sweep_table_is_also_parquet(pool_sweep: Path) -> None:
    """``sweep.parquet`` beside ``sweep.csv`` (pyarrow: the ``parquet`` extra, installed by
    .ci/run): the same rows and columns."""
    pq = pytest.importorskip(
        "pyarrow.parquet", reason="sweep.parquet needs pyarrow: pip install 'qpik[parquet]'"
    )
    table = pq.read_table(pool_sweep / "sweep.parquet")
    rows = _csv(pool_sweep / CSV_FILE)
    assert table.num_rows == N_POINTS == len(rows)
    assert "max_error[ee.position]" in table.column_names
    assert set(rows[0]) <= set(table.column_names)


def test_the_same_command_resumes_without_rerunning(
    pool_sweep: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # On a copy: the module's pool sweep stays as it was for the other tests, in any order.
    sweep_dir = tmp_path / "sweep"
    shutil.copytree(pool_sweep, sweep_dir)
    rows = _csv(sweep_dir / CSV_FILE)
    runs = {r["run_id"]: sweep_dir / "runs" / r["run_id"] for r in rows}
    # A sweep killed before its last run wrote its row.
    lost = runs[rows[-1]["run_id"]] / ROW_FILE
    lost.unlink()
    stamps = {i: (run / "metrics.json").stat().st_mtime_ns for i, run in runs.items()}
    args = ["sweep", SPEC, *(a for g in GRID for a in ("--grid", g))]
    args += ["--duration", str(DURATION), "--workers", "0", "--out", str(sweep_dir)]
    assert cli.main(args) == 0
    err = capsys.readouterr().err
    n = N_POINTS
    assert f"{n}/{n} runs ({n - 1} from an earlier sweep): {n} passed" in err
    again = {r["run_id"]: r for r in _csv(sweep_dir / CSV_FILE)}
    assert set(again) == set(stamps)
    for r in rows:
        mtime = (runs[r["run_id"]] / "metrics.json").stat().st_mtime_ns
        assert (mtime == stamps[r["run_id"]]) == (r["run_id"] != rows[-1]["run_id"])
    assert lost.is_file()
    # Run again without --no-run-plots: a normal run directory, with qpik run's plots.
    for name in ("errors.png", "joints.png", "metrics.json", "timeseries.npz", "spec.toml"):
        assert (lost.parent / name).is_file(), name


# ----------------------------------------------------------------------------------------
# Failures are rows
# ----------------------------------------------------------------------------------------


def test_failed_and_raising_runs_are_rows_and_the_sweep_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_run = loop.run

    def run(spec: Any, **kwargs: Any) -> Any:
        if spec.solver == "osqp" and spec.tasks[0].position_cost == 2.0:
            raise RuntimeError("boom in the middle of a sweep")
        return real_run(spec, **kwargs)

    monkeypatch.setattr(loop, "run", run)
    grid = {
        "tasks.ee.position_cost": [1.0, 2.0],
        "solver.name": ["daqp", "osqp"],
        "acceptance.final_error.ee": [1e-3],
    }
    result = qpik.sweep(
        SPEC, grid, out=tmp_path, duration=DURATION, workers=0, run_plots=False, progress=False
    )
    assert (result.count("passed"), result.count("failed"), result.count("error")) == (3, 0, 1)
    assert result.exit_code == EXIT_ERROR
    bad = next(r for r in result.rows if r["status"] == "error")
    assert bad["error"] == "RuntimeError: boom in the middle of a sweep"
    assert not (Path(bad["out"]) / ROW_FILE).exists(), "an error row runs again on resume"
    rows = _csv(tmp_path / CSV_FILE)
    assert [r["status"] for r in rows].count("error") == 1

    # Errors during the reach count (no settling time): 1 nm fails, 1 m passes.
    strict = {"acceptance.settling_time": [0.0], "acceptance.max_error.ee": [1e-9, 1.0]}
    result = qpik.sweep(
        SPEC,
        strict,
        out=tmp_path / "strict",
        duration=DURATION,
        workers=0,
        run_plots=False,
        progress=False,
    )
    assert (result.count("passed"), result.count("failed")) == (1, 1)
    assert result.exit_code == EXIT_FAILED
    failed = next(r for r in result.rows if r["status"] == "failed")
    assert failed["pass:max_error[ee.position]"] is False
    assert failed["passed"] is False
    assert failed["error"] == ""


def test_cli_exit_codes_and_messages(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["sweep", SPEC, "--duration", str(DURATION), "--workers", "0", "--no-run-plots"]
    strict = ["--grid", "acceptance.settling_time=0.0", "--grid", "acceptance.max_error.ee=1e-9"]
    assert cli.main([*base, *strict, "--out", str(tmp_path)]) == EXIT_FAILED
    err = capsys.readouterr().err
    assert "qpik sweep: 1 of 1 runs did not pass; first: planar_2link_reach-" in err
    assert "FAILED" in err
    assert "max_error[ee.position]" in err
    code = cli.main([*base, "--grid", "run.rate=abc", "--out", str(tmp_path / "x"), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "run.rate: expected a number" in err
    assert not (tmp_path / "x").exists()


def test_ctrl_c_keeps_the_finished_rows_and_exits_130(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real_run = loop.run

    def run(spec: Any, **kwargs: Any) -> Any:
        if spec.tasks[0].position_cost == 2.0:
            raise KeyboardInterrupt
        return real_run(spec, **kwargs)

    monkeypatch.setattr(loop, "run", run)
    args = ["sweep", SPEC, "--grid", "tasks.ee.position_cost=1.0,2.0", "--workers", "0"]
    args += ["--duration", str(DURATION), "--no-run-plots", "--out", str(tmp_path)]
    assert cli.main(args) == 130
    err = capsys.readouterr().err
    assert "interrupted: 1 of 2 runs finished" in err
    assert "the same command resumes" in err
    rows = _csv(tmp_path / CSV_FILE)
    assert [(r["tasks.ee.position_cost"], r["status"]) for r in rows] == [("1.0", "passed")]


def test_cli_help_lists_the_options(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--help"])
    out = capsys.readouterr().out
    for option in ("--grid", "--repeat", "--workers", "--ray", "--mode", "--out", "130"):
        assert option in out


def test_repeat_runs_each_point_again(tmp_path: Path) -> None:
    result = qpik.sweep(
        SPEC,
        None,
        out=tmp_path,
        repeat=2,
        duration=DURATION,
        workers=0,
        run_plots=False,
        progress=False,
    )
    assert [r["repeat"] for r in result.rows] == [0, 1]
    a, b = result.rows
    assert b["run_id"] == a["run_id"] + "-r1"
    assert a["max_error[ee.position]"] == b["max_error[ee.position]"]
    assert result.passed
    assert result.exit_code == 0


# ----------------------------------------------------------------------------------------
# Ray
# ----------------------------------------------------------------------------------------


def test_unreachable_ray_address_fails_fast(tmp_path: Path) -> None:
    started = time.perf_counter()
    with pytest.raises(qpik.InvalidInput) as err:
        qpik.sweep(SPEC, None, out=tmp_path, ray="127.0.0.1:9", progress=False)
    # A guard against hanging on the address (how fast it fails is not asserted).
    assert time.perf_counter() - started < 120
    message = str(err.value)
    if HAS_RAY:
        assert "--ray 127.0.0.1:9: no Ray cluster answers there" in message
    else:
        assert "pip install 'qpik[ray]'" in message


@pytest.mark.skipif(not HAS_RAY, reason="Ray is not installed (pip install 'qpik[ray]')")
def test_ray_local_cluster_gives_the_pool_metrics(pool_sweep: Path, tmp_path: Path) -> None:
    """The same 8-point grid on a 2-CPU local Ray cluster: the same runs (ids) with the
    same metrics, bit for bit, in kinematic mode (timing aside)."""
    out = tmp_path / "ray"
    args = ["sweep", SPEC, *(a for g in GRID for a in ("--grid", g))]
    args += ["--duration", str(DURATION), "--ray", "local", "--workers", "2"]
    assert cli.main([*args, "--no-run-plots", "--quiet", "--out", str(out)]) == 0
    pool = {r["run_id"]: r for r in _csv(pool_sweep / CSV_FILE)}
    ray = {r["run_id"]: r for r in _csv(out / CSV_FILE)}
    assert set(pool) == set(ray)
    timing = ("tick_median", "tick_p99", "solve_p99", "loop_time", "wall_time", "host", "pid")
    for run_id, r in ray.items():
        for column, value in r.items():
            if column not in (*timing, "out"):
                assert value == pool[run_id][column], (run_id, column)
        a = json.loads((Path(r["out"]) / "metrics.json").read_text())["errors"]
        b = json.loads((Path(pool[run_id]["out"]) / "metrics.json").read_text())["errors"]
        assert a == b


def test_bench_sweep_tiny(capsys: pytest.CaptureFixture[str]) -> None:
    bench = importlib.util.spec_from_file_location(
        "_bench_sweep", ROOT / "benchmarks" / "bench_sweep.py"
    )
    assert bench is not None
    assert bench.loader is not None
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        module = importlib.util.module_from_spec(bench)
        bench.loader.exec_module(module)
        args = ["--points", "2", "--duration", "0.4", "--workers", "0", "--no-write"]
        assert module.main(args) == 0
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    assert "| 0 | 2 |" in capsys.readouterr().out


def test_docs_and_extra_exist() -> None:
    assert "ray = [" in (ROOT / "pyproject.toml").read_text()
    text = (ROOT / "docs" / "sweeps.md").read_text()
    for fragment in ("qpik sweep", "ray start --head", "10^5"):
        assert fragment in text


# ----------------------------------------------------------------------------------------
# What the summary table and the plots say (issue 30)
# ----------------------------------------------------------------------------------------


def test_summary_table_shows_whole_grid_keys_and_criteria(pool_sweep: Path) -> None:
    from rich.console import Console

    from qpik.experiment.sweep._results import summary_table

    rows: list[dict[str, Any]] = []
    for r in _csv(pool_sweep / CSV_FILE):
        row: dict[str, Any] = dict(r)
        row["tick_p99"], row["wall_time"] = float(r["tick_p99"]), float(r["wall_time"])
        rows.append(row)
    rows[0]["status"] = "failed"
    rows[0]["pass:max_error[ee.position]"] = False
    keys = [g.split("=")[0] for g in GRID]

    def shown(width: int) -> str:
        console = Console(width=width, record=True, file=io.StringIO())
        console.print(summary_table(rows, keys))
        return console.export_text()

    wide = shown(120)
    for key in keys:
        head, dot, last = key.rpartition(".")  # a long key on two lines, split at a dot
        assert key in wide or (head + dot in wide and last in wide), wide
    assert "max_error[ee.position]" in wide  # not eaten as rich markup
    assert "wall [s]" in wide
    assert "…" not in wide
    narrow = shown(80)
    assert max(len(line) for line in narrow.splitlines()) <= 80
    assert "…" not in narrow  # folded where it must, never cut
    assert "tasks.ee." in narrow
    assert "position_cost" in narrow


def test_sweep_plots_label_the_grid_key_and_the_units(pool_sweep: Path) -> None:
    from qpik.experiment.sweep._results import sweep_figures

    rows: list[dict[str, Any]] = []
    for r in _csv(pool_sweep / CSV_FILE):
        row: dict[str, Any] = dict(r)
        for k, v in r.items():
            with contextlib.suppress(ValueError):
                row[k] = float(v)
        row["solver.name"] = r["solver.name"]
        rows.append(row)
    keys = [g.split("=")[0] for g in GRID]
    figures = sweep_figures(rows, keys)
    assert set(figures) == set(keys)
    for key, fig in figures.items():
        titles = {ax.get_title(): ax for ax in fig.axes}
        for ax in fig.axes:
            assert ax.get_xlabel() == key
        assert "max_error[ee.position] [m]" in titles, list(titles)
        assert "tick_p99 [s]" in titles
