"""Offscreen MP4 video of runs (the interactive viewer is ``qpik serve``: ``qpik.viewer``).

Video frames are rendered with :class:`mujoco.Renderer` (EGL or OSMesa when there is no
display; see :mod:`qpik._gl`) and written with imageio + imageio-ffmpeg (the ``video``
extra: ``pip install qpik[video]``). When either is missing the run goes on without a
video and says why.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np


def _camera(model: mujoco.MjModel) -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, cam)
    return cam


class VideoWriter:
    """Renders every k-th tick of an experiment into an MP4 file."""

    def __init__(self, exp: Any, path: Path, renderer: Any, writer: Any, every: int) -> None:
        self._exp = exp
        self._path = path
        self._renderer = renderer
        self._writer = writer
        self._every = every
        self._cam = _camera(exp.plant.render_data()[0])
        self._k = 0
        self.frames = 0

    @classmethod
    def open(cls, exp: Any, path: Path, *, console: Any) -> VideoWriter | None:
        """Prepare a writer, or print why no video can be made and return None."""
        try:
            import imageio.v2 as imageio
        except ImportError:
            console.print(
                "[yellow]video: imageio is not installed; no video written "
                "(pip install 'qpik[video]' or pip install imageio imageio-ffmpeg)[/yellow]"
            )
            return None
        v = exp.spec.video
        model, _ = exp.plant.render_data()
        # The offscreen framebuffer bounds the image size.
        width = min(v.width, int(model.vis.global_.offwidth))
        height = min(v.height, int(model.vis.global_.offheight))
        try:
            renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as err:  # the GL stack raises many unrelated types
            gl = os.environ.get("MUJOCO_GL", "(unset)")
            console.print(
                f"[yellow]video: offscreen rendering is unavailable (MUJOCO_GL={gl}: "
                f"{type(err).__name__}: {err}); no video written. On a headless machine set "
                "MUJOCO_GL=egl (or osmesa) before Python starts.[/yellow]"
            )
            return None
        rate = 1.0 / exp.dt
        every = max(1, round(rate / v.fps))
        try:
            writer = imageio.get_writer(
                str(path), fps=rate / every, codec="libx264", macro_block_size=1
            )
        except Exception as err:  # imageio-ffmpeg missing or ffmpeg failing
            renderer.close()
            console.print(
                f"[yellow]video: cannot write MP4 ({type(err).__name__}: {err}); "
                "pip install imageio-ffmpeg[/yellow]"
            )
            return None
        return cls(exp, path, renderer, writer, every)

    def on_tick(self, rec: Any) -> None:
        if self._k % self._every == 0:
            _, data = self._exp.plant.render_data()
            self._renderer.update_scene(data, camera=self._cam)
            self._writer.append_data(np.asarray(self._renderer.render()))
            self.frames += 1
        self._k += 1

    def close(self) -> Path | None:
        self._writer.close()
        self._renderer.close()
        return self._path if self.frames else None
