"""Every example runs (shortened) and produces what it promises."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

# example -> extra arguments that keep it short
ARGS = {
    "closed_loop_arm.py": ["--duration", "1.0"],
    "physics_run.py": ["--duration", "1.0"],
    "humanoid_experiment.py": ["--duration", "1.0", "--radii", "0.04", "0.08"],
    "plot_run.py": [],
}


def _run(name: str, out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), "--out", str(out), *ARGS[name], *extra],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        cwd=out.parent,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def test_every_example_is_tested() -> None:
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(ARGS)


def test_closed_loop_arm(tmp_path: Path) -> None:
    out = tmp_path / "out"
    _run("closed_loop_arm.py", out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ticks"] == 250
    assert summary["max_tcp_error_after_0.2s_m"] < 2e-3  # closed loop on the simulation


def test_physics_run(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _run("physics_run.py", out)
    assert "acceptance" in proc.stdout
    assert "FAIL" not in proc.stdout
    for mode in ("kinematic", "physics"):
        metrics = json.loads((out / mode / "metrics.json").read_text())
        assert metrics["mode"] == mode


def test_humanoid_experiment(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _run("humanoid_experiment.py", out)
    rows = [line for line in proc.stdout.splitlines() if line.strip().startswith("0.0")]
    assert len(rows) == 2
    assert all(row.rstrip().endswith("True") for row in rows)
    assert (out / "r0.04" / "metrics.json").is_file()


def test_plot_run(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _run("plot_run.py", out)
    assert "acceptance passed" in proc.stdout
    png = out / "custom_plot.png"
    assert png.is_file()
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("name", sorted(ARGS))
def test_examples_have_help(name: str) -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), "--help"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0
    assert "--out" in proc.stdout
