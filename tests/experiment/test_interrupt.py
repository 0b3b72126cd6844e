"""Interrupted runs and unwritable run directories leave valid files behind.

Ctrl-C (SIGINT) during ``qpik run`` writes the run directory from the ticks done so far,
marked interrupted (``metrics.json``: ``interrupted``, acceptance not passed) and exits
130; the output files are written atomically (no half-written file, no temporary file
left); a read-only run directory is a one-line error with exit 2.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qpik
from paths import REPO
from qpik._files import atomic_write
from qpik.experiment.experiment import Experiment
from qpik.experiment.loop import RunInterrupted
from qpik.experiment.report import TimeSeries


def _check_interrupted_dir(out: Path, ticks: int | None = None) -> dict[str, Any]:
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"]["planned"] > metrics["interrupted"]["ticks"] > 0
    assert metrics["acceptance"]["passed"] is False
    assert "interrupted after" in metrics["acceptance"]["reason"]
    ts = TimeSeries.load(out / "timeseries.npz")
    assert len(ts.t) == metrics["interrupted"]["ticks"]
    if ticks is not None:
        assert len(ts.t) == ticks
    assert np.isfinite(ts.q).all()
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
    return metrics


def test_an_interrupted_run_writes_the_ticks_so_far(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tick = Experiment.tick
    count = [0]

    def tick_then_interrupt(self: Experiment) -> Any:
        count[0] += 1
        if count[0] == 51:
            raise KeyboardInterrupt
        return tick(self)

    monkeypatch.setattr(Experiment, "tick", tick_then_interrupt)
    out = tmp_path / "run"
    with pytest.raises(RunInterrupted, match="interrupted after 50 of 625 ticks") as info:
        qpik.run("panda_circle", out=out, duration=2.5, progress=False)
    assert isinstance(info.value, KeyboardInterrupt)  # callers that stop on Ctrl-C still do
    _check_interrupted_dir(out, ticks=50)


def test_sigint_during_qpik_run_exits_130_with_a_valid_run_directory(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "qpik", "run", "panda_circle", "--duration", "600", "--out",
         str(out)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120.0
        while not out.is_dir() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert out.is_dir(), proc.stderr.read() if proc.stderr else ""
        time.sleep(1.5)  # ticking by now (the directory is made right before the loop)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120.0)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "marked interrupted" in err, err
    _check_interrupted_dir(out)


def test_a_read_only_run_directory_is_a_one_line_error(tmp_path: Path) -> None:
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only directories")
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o500)
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "qpik", "run", "planar_2link_reach", "--out", str(out)],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=300,
        )
    finally:
        out.chmod(0o700)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("qpik run: error")]
    assert len(lines) == 1, proc.stderr
    assert "cannot write the outputs" in lines[0]


def test_a_full_disk_is_a_one_line_error_and_keeps_the_files_there(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The disk fills while the outputs are written (ENOSPC from the file system, injected
    where the kernel reports it: at the flush to disk): exit 2 with one line, and the files
    of an earlier run in that directory are still whole."""
    import errno

    from qpik import _files, cli

    out = tmp_path / "run"
    assert cli.main(["run", "planar_2link_reach", "--out", str(out), "--quiet"]) == 0
    before = (out / "metrics.json").read_text()
    capsys.readouterr()

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(_files.os, "fsync", full)
    assert cli.main(["run", "planar_2link_reach", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "cannot write the outputs: No space left on device" in err[0]
    assert (out / "metrics.json").read_text() == before
    TimeSeries.load(out / "timeseries.npz")  # still the earlier run's, whole
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]


def test_atomic_write_leaves_the_old_file_on_failure(tmp_path: Path) -> None:
    path = tmp_path / "metrics.json"
    atomic_write(path, "old")

    class Boom(Exception):
        pass

    from qpik._files import atomic_file

    def write_half() -> None:
        with atomic_file(path, "w") as f:
            f.write("half of the new")
            raise Boom

    with pytest.raises(Boom):
        write_half()
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]
