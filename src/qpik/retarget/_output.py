"""A retargeted motion's files: ``motion.npz``, ``motion.csv``, ``metrics.json``, plots.

- ``motion.npz``: ``qpos`` (T, nq), ``fps`` [Hz], ``qpos_names`` (nq,), ``joint_names``
  (njnt,), ``velocity`` (T, nv) [rad/s, m/s], ``stance`` (T, n_feet), ``feet``,
  ``targets`` and ``achieved`` (T, F, 3) [m] with ``frames`` (F,);
- ``motion.csv``: ``time`` [s] then one column per qpos entry;
- ``metrics.json``: :mod:`._metrics`;
- ``keypoint_error.png``, ``feet.png`` (foot heights with the stance phases shaded),
  ``joints.png`` (joint trajectories);
- with ``video=True``, ``motion.mp4``: the robot beside the scaled source skeleton
  (needs ``pip install 'qpik[video]'``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import InvalidInput


def write_outputs(
    result: Any, out: str | Path, *, video: bool = False, plots: bool = True
) -> list[Path]:
    """Write a :class:`RetargetResult`'s files into ``out`` (created); return their paths
    (``plots=False``: no PNG plots)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    T = result.qpos.shape[0]
    time = np.arange(T) / result.fps
    paths = [out / "motion.npz", out / "motion.csv", out / "metrics.json"]
    np.savez(
        paths[0],
        qpos=result.qpos,
        fps=np.float64(result.fps),
        qpos_names=np.array(result.qpos_names),
        joint_names=np.array(result.joint_names),
        velocity=result.velocity,
        stance=result.stance,
        feet=np.array(result.feet),
        frames=np.array(result.frames),
        targets=result.targets,
        achieved=result.achieved,
    )
    header = ",".join(["time", *result.qpos_names])
    np.savetxt(
        paths[1],
        np.column_stack([time, result.qpos]),
        delimiter=",",
        header=header,
        comments="",
        fmt="%.9g",
    )
    paths[2].write_text(json.dumps(result.metrics, indent=2) + "\n")
    if plots:
        paths += _plots(result, out, time)
    if video:
        paths.append(_video(result, out / "motion.mp4"))
    return paths


def _plots(result: Any, out: Path, time: np.ndarray) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    err = np.linalg.norm(result.achieved - result.targets, axis=2)
    fig, ax = plt.subplots(figsize=(9, 4))
    for k, name in enumerate(result.frames):
        ax.plot(time, 100 * err[:, k], label=name, lw=1)
    ax.set(xlabel="time [s]", ylabel="keypoint error [cm]", title="robot frame - scaled keypoint")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    paths.append(out / "keypoint_error.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 4))
    feet = [result.frames.index(f) for f in result.feet]
    for i, (k, name) in enumerate(zip(feet, result.feet, strict=True)):
        line = ax.plot(time, 100 * result.achieved[:, k, 2], label=f"{name} (robot)")[0]
        ax.plot(
            time,
            100 * result.targets[:, k, 2],
            "--",
            color=line.get_color(),
            lw=0.8,
            label=f"{name} (target)",
        )
        ax.fill_between(
            time,
            -0.5 * (i + 1),
            -0.5 * i,
            where=result.stance[:, i],
            color=line.get_color(),
            alpha=0.5,
            step="mid",
        )
    ax.axhline(100 * result.floor_height, color="k", lw=0.5)
    ax.set(xlabel="time [s]", ylabel="height [cm]", title="feet (bars: stance)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(out / "feet.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 5))
    names = result.qpos_names
    for j, name in enumerate(names):
        if ":" not in name:
            ax.plot(time, result.qpos[:, j], lw=0.8)
    ax.set(xlabel="time [s]", ylabel="joint position [rad]", title="joint trajectories")
    fig.tight_layout()
    paths.append(out / "joints.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    return paths


def _video(result: Any, path: Path, *, width: int = 480, height: int = 368) -> Path:
    """The robot (MuJoCo's renderer) beside the scaled source skeleton (matplotlib)."""
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise InvalidInput("--video needs imageio: pip install 'qpik[video]'") from None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco

    model = result.model
    data = mujoco.MjData(model)
    step = max(1, round(result.fps / 30.0))
    renderer = mujoco.Renderer(model, height=height, width=width)
    cam = mujoco.MjvCamera()
    cam.distance, cam.elevation, cam.azimuth = 3.0, -15.0, 90.0
    fig = plt.figure(figsize=(width / 80, height / 80), dpi=80)
    ax = fig.add_subplot(projection="3d")
    writer = imageio.get_writer(path, fps=result.fps / step)
    try:
        for t in range(0, result.qpos.shape[0], step):
            data.qpos[:] = result.qpos[t]
            mujoco.mj_forward(model, data)
            cam.lookat[:] = data.qpos[:3] if model.nq >= 7 else 0.0
            renderer.update_scene(data, camera=cam)
            robot_img = renderer.render()
            ax.cla()
            sk = result.skeleton[t]
            if result.parents is not None:
                for j, p in enumerate(result.parents):
                    if p >= 0:
                        ax.plot(*zip(sk[p], sk[j], strict=True), color="tab:blue")
            ax.scatter(*sk.T, s=4, color="tab:red")
            c = sk.mean(axis=0)
            ax.set(xlim=(c[0] - 1, c[0] + 1), ylim=(c[1] - 1, c[1] + 1), zlim=(0, 2))
            ax.view_init(elev=15, azim=0)
            fig.canvas.draw()
            human_img = np.asarray(fig.canvas.buffer_rgba())[..., :3]  # type: ignore[attr-defined]
            writer.append_data(
                np.concatenate([robot_img, _fit(human_img, robot_img.shape)], axis=1)
            )
    finally:
        writer.close()
        renderer.close()
        plt.close(fig)
    return path


def _fit(img: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``img`` cropped or padded (white) to ``shape``'s height and width."""
    out = np.full((shape[0], shape[1], 3), 255, dtype=np.uint8)
    h, w = min(shape[0], img.shape[0]), min(shape[1], img.shape[1])
    out[:h, :w] = img[:h, :w]
    return out
