"""``qpik retarget FOLDER`` over many motions on the sweep executors (process pool, Ray):
one row per motion with the figures the single retarget gives, a failing motion as an
error row (not a crash), and a rerun that redoes only the missing and failed motions."""

from __future__ import annotations

import csv
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
from walk_bvh import Gait, write_walk_bvh

import qpik
from qpik.retarget import retarget_many
from qpik.retarget._batch import ROW_FILE, TABLE_FILE

HAS_RAY = importlib.util.find_spec("ray") is not None
FRAMES, FPS = 40, 30.0


@pytest.fixture(scope="module")
def motions(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two walks that fit the map, one in the other naming (the map's joints are
    unknown to it) and one truncated file."""
    folder = tmp_path_factory.mktemp("motions")
    write_walk_bvh(folder / "walk_a.bvh", frames=FRAMES, fps=FPS)
    write_walk_bvh(
        folder / "walk_b.bvh", frames=FRAMES, fps=FPS, gait=Gait(speed=80.0, heading=-20.0)
    )
    write_walk_bvh(folder / "walk_c.bvh", naming="hipknee", frames=FRAMES, fps=FPS)
    (folder / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n")
    (folder / "notes.txt").write_text("not a motion")
    return folder


def _table(out: Path) -> dict[str, dict[str, str]]:
    with (out / TABLE_FILE).open() as f:
        return {Path(r["motion"]).name: r for r in csv.DictReader(f)}


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "qpik", "retarget", *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.slow
def test_a_folder_on_the_process_pool_gives_one_row_per_motion_and_resumes(
    motions: Path, tmp_path: Path
) -> None:
    out = tmp_path / "batch"
    args = [str(motions), "--robot", "humanoid", "--map", "cmu_upleg", "--out", str(out)]
    p = _cli(*args, "--workers", "2", "--no-plots", "--quiet")
    assert p.returncode == 3, p.stderr  # a motion failed: the batch's error exit
    assert "4 motions: 2 retargeted, 2 failed" in p.stdout
    rows = _table(out)
    assert set(rows) == {"walk_a.bvh", "walk_b.bvh", "walk_c.bvh", "broken.bvh"}
    for name in ("walk_a.bvh", "walk_b.bvh"):
        r = rows[name]
        assert r["status"] == "ok"
        assert r["error"] == ""
        assert int(r["frames"]) == FRAMES
        assert float(r["stance_skating_max"]) < 0.01
        assert float(r["floor_penetration_max"]) <= 0.005
        assert int(r["joint_limit_violations"]) == 0
        assert (Path(r["out"]) / "motion.npz").is_file()
        assert not (Path(r["out"]) / "feet.png").exists()  # --no-plots
    assert "file ends inside joint 'Hips'" in rows["broken.bvh"]["error"]
    assert "unknown joint" in rows["walk_c.bvh"]["error"]
    for name in ("walk_c.bvh", "broken.bvh"):
        assert rows[name]["status"] == "error"
        assert "\n" not in rows[name]["error"]
    # the table's figures are the single retarget's
    single = qpik.retarget(motions / "walk_a.bvh", "humanoid", "cmu_upleg").metrics
    assert float(rows["walk_a.bvh"]["keypoint_rms_mean"]) == pytest.approx(
        single["keypoint_rms_mean"], rel=1e-9
    )
    assert float(rows["walk_a.bvh"]["sign_changes_max"]) == pytest.approx(
        single["command_sign_changes_per_s"]["max"], rel=1e-9
    )
    # a rerun keeps the finished motions and redoes the failed ones
    kept = {
        n: (Path(rows[n]["out"]) / ROW_FILE).stat().st_mtime_ns
        for n in ("walk_a.bvh", "walk_b.bvh")
    }
    write_walk_bvh(motions / "broken.bvh", frames=FRAMES, fps=FPS)  # now a valid walk
    p = _cli(*args, "--workers", "2", "--no-plots", "--quiet")
    assert p.returncode == 3, p.stderr  # walk_c still does not fit the map
    assert "4 motions (2 from an earlier run): 3 retargeted, 1 failed" in p.stdout
    rows = _table(out)
    assert rows["broken.bvh"]["status"] == "ok"
    for n, mtime in kept.items():
        assert (Path(rows[n]["out"]) / ROW_FILE).stat().st_mtime_ns == mtime


def test_no_motion_and_a_missing_input_are_one_line_errors(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    for inputs, words in (
        ([str(tmp_path / "empty")], "no motion (.bvh or .npz)"),
        ([str(tmp_path / "a.bvh"), str(tmp_path / "nope.bvh")], "no such motion file"),
    ):
        p = _cli(*inputs, "--robot", "humanoid", "--map", "cmu_upleg", "--out", str(tmp_path))
        assert p.returncode == 2, p.stderr
        lines = [line for line in p.stderr.splitlines() if line.strip()]
        assert len(lines) == 1, p.stderr
        assert words in lines[0], p.stderr


@pytest.mark.slow
@pytest.mark.skipif(not HAS_RAY, reason="Ray is not installed (pip install 'qpik[ray]')")
def test_ray_gives_the_rows_of_this_process(motions: Path, tmp_path: Path) -> None:
    inputs = [motions / "walk_a.bvh", motions / "walk_c.bvh"]
    here = retarget_many(
        inputs, "humanoid", "cmu_upleg", out=tmp_path / "serial", workers=0, plots=False
    )
    ray = retarget_many(
        inputs, "humanoid", "cmu_upleg", out=tmp_path / "ray", ray="local", workers=2, plots=False
    )
    a = {Path(r["motion"]).name: r for r in here.rows}
    b = {Path(r["motion"]).name: r for r in ray.rows}
    assert set(a) == set(b) == {"walk_a.bvh", "walk_c.bvh"}
    assert b["walk_a.bvh"]["status"] == "ok"
    assert b["walk_c.bvh"]["status"] == "error"
    assert b["walk_c.bvh"]["error"] == a["walk_c.bvh"]["error"]
    for key in ("keypoint_rms_mean", "stance_skating_max", "sign_changes_max", "frames"):
        assert b["walk_a.bvh"][key] == pytest.approx(a["walk_a.bvh"][key], rel=1e-12)
