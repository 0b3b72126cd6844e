"""Sweeps under faults (issue 31): a Ray worker killed mid-sweep, the whole sweep
interrupted by SIGINT, a read-only sweep directory and a disk that fills mid-sweep. Each
test checks the files left behind and that the same command then completes the sweep.

The long run of each grid is ``planar_2link_reach`` for 300 s of simulated time (a few
seconds of wall time): long enough to be killed or interrupted while it runs, short
enough to rerun.
"""

from __future__ import annotations

import csv
import errno
import importlib.util
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from paths import REPO
from qpik import _files, cli
from qpik.experiment import loop
from qpik.experiment.sweep import CSV_FILE, ROW_FILE

SPEC = "planar_2link_reach"
HAS_RAY = importlib.util.find_spec("ray") is not None
WAIT = 180.0
"""Longest wait for a worker's file or process [s] (a guard against a hang, not a bound)."""


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _run_dirs(out: Path) -> dict[str, Path]:
    return {p.name: p for p in (out / "runs").iterdir()} if (out / "runs").is_dir() else {}


def _wait_for(what: str, ready: Any, proc: subprocess.Popen[str] | None = None) -> None:
    deadline = time.monotonic() + WAIT
    while not ready():
        if proc is not None and proc.poll() is not None:
            pytest.fail(
                f"the sweep ended before {what}: {proc.stderr.read() if proc.stderr else ''}"
            )
        if time.monotonic() > deadline:
            pytest.fail(f"no {what} within {WAIT:g} s")
        time.sleep(0.02)


def _finished(out: Path) -> set[str]:
    return {name for name, d in _run_dirs(out).items() if (d / ROW_FILE).is_file()}


def _long_run(out: Path) -> str:
    """The id of the 300 s run (from its resolved spec), or "" before it started."""
    found = []
    for name, d in _run_dirs(out).items():
        spec = d / "spec.toml"
        if spec.is_file() and re.search(r"^duration = 300(\.0)?$", spec.read_text(), re.M):
            found.append(name)
    assert len(found) <= 1, found
    return found[0] if found else ""


# ----------------------------------------------------------------------------------------
# A Ray worker killed mid-sweep
# ----------------------------------------------------------------------------------------


def _parent(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[1])


def _descends_from(pid: int, ancestor: int) -> bool:
    with_parent = pid
    for _ in range(16):
        try:
            with_parent = _parent(with_parent)
        except (OSError, ValueError, IndexError):
            return False
        if with_parent == ancestor:
            return True
        if with_parent <= 1:
            return False
    return False


def _busy_ray_workers() -> list[int]:
    """This test's Ray workers running a run (Ray titles a worker after its task)."""
    me, found = os.getpid(), []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            title = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if title.startswith(b"ray::run_point") and _descends_from(int(entry.name), me):
            found.append(int(entry.name))
    return found


class _Killer:
    """A thread that, once ``ready()`` holds, SIGKILLs each new busy Ray worker of this
    test (at most ``limit``): with the short runs finished, a busy worker runs the long
    one. Errors in the thread are kept for the test."""

    def __init__(self, ready: Any, limit: int) -> None:
        self.ready, self.limit = ready, limit
        self.kills: list[int] = []
        self.failure: list[str] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self) -> None:
        try:
            deadline = time.monotonic() + WAIT
            while not self.ready() and not self.stop.is_set():
                if time.monotonic() > deadline:
                    self.failure.append("the short runs did not finish")
                    return
                time.sleep(0.05)
            while not self.stop.is_set() and len(self.kills) < self.limit:
                for pid in _busy_ray_workers():
                    if pid not in self.kills and len(self.kills) < self.limit:
                        os.kill(pid, signal.SIGKILL)
                        self.kills.append(pid)
                time.sleep(0.02)
        except Exception as err:
            self.failure.append(repr(err))

    def __enter__(self) -> _Killer:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(30)
        assert not self.failure, self.failure


@pytest.mark.physics  # about 30 s: a Ray cluster's start and three sweeps
@pytest.mark.skipif(not HAS_RAY, reason="Ray is not installed (pip install 'qpik[ray]')")
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_a_ray_worker_killed_mid_sweep_is_an_error_row_and_a_rerun_redoes_only_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIGKILL to the Ray worker of the long run each time Ray starts it (the first
    attempt and its retry): the sweep ends (no hang, exit 3), that run is an error row,
    the short runs are finished rows. The same command then runs only the long run; its
    worker killed once more, Ray's one retry finishes it (a normal row)."""
    import ray

    from qpik.experiment.sweep._executors import RAY_RETRIES

    out = tmp_path / "sweep"
    args = ["sweep", SPEC, "--grid", "run.duration=1.5,2.0,300", "--ray", "local"]
    args += ["--no-run-plots", "--quiet", "--out", str(out)]
    ray.init(num_cpus=2, include_dashboard=False, object_store_memory=256 * 2**20,
             log_to_driver=False)  # fmt: skip
    try:
        with _Killer(lambda: len(_finished(out)) >= 2, limit=100) as killer:
            code = cli.main(args)
        err = capsys.readouterr().err
        assert code == 3, err  # a run raised: exit 3, the sweep did not crash
        assert len(killer.kills) == 1 + RAY_RETRIES, killer.kills  # each attempt, no more
        rows = {r["run_id"]: r for r in _csv(out / CSV_FILE)}
        long_id = _long_run(out)
        assert set(rows) == set(_run_dirs(out))
        assert len(rows) == 3
        assert rows[long_id]["status"] == "error"
        message = rows[long_id]["error"]
        assert message.startswith("Ray task failed: "), message
        assert "died" in message, message
        assert not (out / "runs" / long_id / ROW_FILE).exists()
        short = {i: (out / "runs" / i / ROW_FILE).stat().st_mtime_ns for i in rows if i != long_id}
        assert all(rows[i]["status"] in ("passed", "failed") for i in short)
        # The same command: only the long run runs; killed once, its retry finishes.
        with _Killer(lambda: True, limit=1) as killer:
            assert cli.main(args) in (0, 1)
        assert len(killer.kills) == 1
        again = {r["run_id"]: r for r in _csv(out / CSV_FILE)}
        assert set(again) == set(rows)
        assert again[long_id]["status"] in ("passed", "failed")
        assert int(again[long_id]["ticks"]) > 0
        for i, stamp in short.items():
            assert (out / "runs" / i / ROW_FILE).stat().st_mtime_ns == stamp, i
            assert again[i] == rows[i]
    finally:
        ray.shutdown()


# ----------------------------------------------------------------------------------------
# The whole sweep interrupted
# ----------------------------------------------------------------------------------------


def _sweep_cmd(out: Path) -> list[str]:
    return [sys.executable, "-m", "qpik", "sweep", SPEC, "--grid",
            "run.duration=1.5,2.0,300", "--workers", "2", "--no-run-plots", "--quiet",
            "--out", str(out)]  # fmt: skip


def test_sigint_to_qpik_sweep_keeps_the_finished_rows_and_the_same_command_completes(
    tmp_path: Path,
) -> None:
    """SIGINT to ``qpik sweep`` (the process, on the local pool) while the long run runs:
    exit 130, a valid ``sweep.csv`` holding the finished runs, no temporary file, no
    worker left; the same command then runs only the one that was interrupted."""
    out = tmp_path / "sweep"
    proc = subprocess.Popen(
        _sweep_cmd(out), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        _wait_for("two finished runs", lambda: len(_finished(out)) >= 2, proc)
        time.sleep(0.5)  # the long run is ticking
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=WAIT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert "interrupted: 2 of 3 runs finished" in err, err
    rows = _csv(out / CSV_FILE)
    assert sorted(r["run_id"] for r in rows) == sorted(_finished(out))
    assert all(r["status"] in ("passed", "failed") for r in rows)
    assert not list(out.rglob("*.tmp"))
    long_id = _long_run(out)
    assert long_id
    assert long_id not in {r["run_id"] for r in rows}
    stamps = {r["run_id"]: (out / "runs" / r["run_id"] / ROW_FILE).stat().st_mtime_ns
              for r in rows}  # fmt: skip
    done = subprocess.run(_sweep_cmd(out), cwd=REPO, capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert done.returncode in (0, 1), done.stderr
    again = {r["run_id"]: r for r in _csv(out / CSV_FILE)}
    assert set(again) == {*stamps, long_id}
    assert again[long_id]["status"] in ("passed", "failed")
    for run_id, stamp in stamps.items():
        assert (out / "runs" / run_id / ROW_FILE).stat().st_mtime_ns == stamp, run_id


# ----------------------------------------------------------------------------------------
# A read-only or full sweep directory
# ----------------------------------------------------------------------------------------

SHORT = ["sweep", SPEC, "--grid", "tasks.ee.position_cost=1.0,2.0,3.0", "--duration", "1.5",
         "--workers", "0", "--no-run-plots", "--quiet"]  # fmt: skip


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("qpik sweep: error: "), lines
    return lines[0]


def test_a_read_only_sweep_directory_is_one_line_exit_2_and_keeps_its_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A finished sweep's directory made read-only, then the sweep run again with one more
    point: one line, exit 2, before any run, and ``sweep.csv`` is the same file. As root
    (who writes through permissions) the file system's answer is injected where it is
    given: opening a file for writing in that directory fails with EROFS."""
    out = tmp_path / "sweep"
    assert cli.main([*SHORT, "--out", str(out)]) == 0
    table = (out / CSV_FILE).read_bytes()
    capsys.readouterr()
    more = [*SHORT, "--grid", "solver.name=daqp,osqp", "--out", str(out)]
    if os.geteuid() != 0:
        out.chmod(0o500)
    else:
        real_open = open

        def read_only(file: Any, mode: str = "r", *a: Any, **k: Any) -> Any:
            if Path(file).parent == out and set(mode) & set("wax+"):
                raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(file))
            return real_open(file, mode, *a, **k)

        monkeypatch.setattr(_files, "open", read_only, raising=False)
    ran: list[Any] = []
    real_run = loop.run
    monkeypatch.setattr(loop, "run", lambda *a, **k: ran.append(a) or real_run(*a, **k))
    try:
        assert cli.main(more) == 2
    finally:
        out.chmod(0o700)
    line = _one_error_line(capsys.readouterr().err)
    assert "cannot write in it" in line
    assert "Read-only" in line or "Permission" in line
    assert not ran, "a run started in a read-only sweep directory"
    assert (out / CSV_FILE).read_bytes() == table
    assert not list(out.rglob("*.tmp"))


def test_a_disk_that_fills_mid_sweep_is_one_line_exit_2_and_loses_no_finished_row(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The disk fills once the first run finished (ENOSPC at the flush to disk, where the
    kernel reports it): the later runs cannot write their outputs, the final table cannot
    be written: one line, exit 2; the first run's row is on disk, and the same command,
    with space again, keeps it and runs the other two."""
    out = tmp_path / "sweep"
    real_run, real_fsync = loop.run, _files.os.fsync
    calls = [0]
    full = [False]

    def fsync(fd: int) -> None:
        if full[0]:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_fsync(fd)

    def run(*a: Any, **k: Any) -> Any:
        calls[0] += 1
        full[0] = calls[0] >= 2
        return real_run(*a, **k)

    monkeypatch.setattr(_files.os, "fsync", fsync)
    monkeypatch.setattr(loop, "run", run)
    assert cli.main([*SHORT, "--out", str(out)]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "cannot write the table: No space left on device" in line
    assert "the same command resumes" in line
    # The sweep went on: the second run failed writing its outputs, the third its spec.
    assert calls[0] == 2
    assert len(_run_dirs(out)) == 3
    assert len(_finished(out)) == 1
    assert not list(out.rglob("*.tmp"))
    (first,) = _finished(out)
    stamp = (out / "runs" / first / ROW_FILE).stat().st_mtime_ns
    full[0], calls[0] = False, -10  # space again
    monkeypatch.setattr(loop, "run", real_run)
    assert cli.main([*SHORT, "--out", str(out)]) == 0
    rows = {r["run_id"]: r for r in _csv(out / CSV_FILE)}
    assert len(rows) == 3
    assert all(r["status"] == "passed" for r in rows.values())
    assert (out / "runs" / first / ROW_FILE).stat().st_mtime_ns == stamp
