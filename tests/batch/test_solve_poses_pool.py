"""qpik.solve_poses on the native pool: results in input order, equal to one-at-a-time
solve_pose calls (each seeded with its SeedSequence child), whatever the number of
workers; the children's streams equal numpy's; bad arguments raise before any solve."""

from __future__ import annotations

import multiprocessing
import sys

import mink
import mujoco
import numpy as np
import pytest

import qpik
from qpik.ik.solve.seeds import child_states

pytest.importorskip("qpik._native", reason="qpik._native is not built")


@pytest.fixture(scope="module")
def panda() -> tuple[mujoco.MjModel, str, list[mink.SE3]]:
    robot = qpik.load_robot("panda")
    model, site = robot.model, robot.end_effectors[0]
    rng = np.random.default_rng(3)
    d = mujoco.MjData(model)
    sid = model.site(site).id
    poses = []
    for _ in range(24):
        d.qpos[:] = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        mujoco.mj_kinematics(model, d)
        R = mink.SO3.from_matrix(d.site_xmat[sid].reshape(3, 3))
        poses.append(mink.SE3.from_rotation_and_translation(R, d.site_xpos[sid].copy()))
    return model, site, poses


def _one_at_a_time(model, site, targets, seed, **options):  # type: ignore[no-untyped-def]
    streams = np.random.SeedSequence(seed).spawn(len(targets))
    return [
        qpik.solve_pose(model, {site: t}, seed=np.random.default_rng(streams[i]), **options)
        for i, t in enumerate(targets)
    ]


def _same(a: qpik.PoseResult, b: qpik.PoseResult) -> None:
    assert np.array_equal(a.q, b.q)
    assert (a.success, a.iterations, a.restarts) == (b.success, b.iterations, b.restarts)
    assert (a.position_error, a.orientation_error) == (b.position_error, b.orientation_error)
    assert a.message == b.message


@pytest.mark.parametrize("kind", ["poses", "positions"])
def test_pool_equals_one_at_a_time_whatever_the_workers(panda, kind: str) -> None:  # type: ignore[no-untyped-def]
    model, site, poses = panda
    if kind == "poses":
        targets: list = poses  # type: ignore[type-arg]
    else:  # 30 cm off: many out of reach, so the seeded restarts run
        targets = [p.translation() + np.array([0.3, 0.0, 0.3]) for p in poses]
    options = {"max_restarts": 4, "time_limit": 1e3}
    want = _one_at_a_time(model, site, targets, 5, **options)
    if kind == "positions":
        assert sum(r.restarts for r in want) > 10
    for workers in (1, 2, 3):
        got = qpik.solve_poses(
            model, site, targets, seed=5, workers=workers, progress=False, **options
        )
        assert len(got) == len(want)
        for a, b in zip(got, want, strict=True):
            _same(a, b)
            assert not a.q.flags.writeable


def test_an_array_of_positions_is_taken_whole(panda) -> None:  # type: ignore[no-untyped-def]
    model, site, poses = panda
    arr = np.array([p.translation() for p in poses])
    got = qpik.solve_poses(model, site, arr, seed=1, workers=2, progress=False)
    for a, b in zip(got, _one_at_a_time(model, site, list(arr), 1), strict=True):
        _same(a, b)


def test_the_progress_bar_path_gives_the_same_results(panda) -> None:  # type: ignore[no-untyped-def]
    model, site, poses = panda
    quiet = qpik.solve_poses(model, site, poses, seed=9, workers=2, progress=False)
    shown = qpik.solve_poses(model, site, poses, seed=9, workers=2, progress=True)
    for a, b in zip(quiet, shown, strict=True):
        _same(a, b)


@pytest.mark.parametrize("seed", [0, 1, 12345, 2**40 + 7, 2**130 + 3])
def test_child_streams_are_numpys(seed: int) -> None:
    want = [c.generate_state(4, np.uint64) for c in np.random.SeedSequence(seed).spawn(50)]
    assert np.array_equal(child_states(seed, 50), np.array(want))
    assert child_states(None, 3).shape == (3, 4)


def test_bad_arguments_raise_before_any_solve(panda) -> None:  # type: ignore[no-untyped-def]
    model, site, poses = panda
    with pytest.raises(qpik.InvalidInput, match="workers"):
        qpik.solve_poses(model, site, poses, workers=0)
    with pytest.raises(qpik.InvalidInput, match="seed"):
        qpik.solve_poses(model, site, poses, seed=1.5)  # type: ignore[arg-type]
    bad = [*poses[:3], mink.SE3(wxyz_xyz=np.full(7, np.nan))]
    with pytest.raises(qpik.InvalidTarget):
        qpik.solve_poses(model, site, bad, workers=2, progress=False)
    mixed = [poses[0], poses[1].translation()]
    with pytest.raises(qpik.InvalidInput, match="same kind"):
        qpik.solve_poses(model, site, mixed, workers=2, progress=False)
    with pytest.raises(qpik.FrameNotFound):
        qpik.solve_poses(model, "no_such_frame", poses, workers=2, progress=False)
    with pytest.raises(TypeError):
        qpik.solve_poses(model, site, poses, workers=2, progress=False, no_such_option=1)


def test_many_targets_in_chunks_keep_order_and_answers(panda) -> None:  # type: ignore[no-untyped-def]
    """Past 1024 targets with several workers the results of a chunk are built while the
    pool solves the next (a feeder thread): the same results, in order."""
    model, site, poses = panda
    rng = np.random.default_rng(8)
    base = np.array([p.translation() for p in poses])
    targets = base[rng.integers(0, len(base), 1100)] + rng.normal(0.0, 0.02, (1100, 3))
    chunked = qpik.solve_poses(model, site, targets, seed=4, workers=2, progress=False)
    whole = qpik.solve_poses(model, site, targets, seed=4, workers=1, progress=False)
    assert len(chunked) == len(whole) == 1100
    for a, b in zip(chunked, whole, strict=True):
        _same(a, b)
    picks = [0, 255, 256, 700, 1099]
    streams = np.random.SeedSequence(4).spawn(1100)
    for i in picks:
        ref = qpik.solve_pose(model, {site: targets[i]}, seed=np.random.default_rng(streams[i]))
        _same(chunked[i], ref)


def _child_solves(model, site, targets, q) -> None:  # type: ignore[no-untyped-def]
    res = qpik.solve_poses(model, site, targets, seed=3, workers=2, progress=False)
    q.put([r.q.tolist() for r in res])


@pytest.mark.skipif(sys.platform != "linux", reason="fork() is the Linux default")
def test_a_forked_child_gets_its_own_pool(panda) -> None:  # type: ignore[no-untyped-def]
    """The parent's pool threads do not exist in a child made by fork() (a process pool,
    a sweep's executor): the child starts its own pool instead of waiting for them."""
    model, site, poses = panda
    targets = [p.translation() for p in poses]
    here = qpik.solve_poses(model, site, targets, seed=3, workers=2, progress=False)
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    child = ctx.Process(target=_child_solves, args=(model, site, targets, q))
    child.start()
    child.join(60)
    assert child.exitcode == 0
    there = q.get(timeout=5)
    assert there == [r.q.tolist() for r in here]
