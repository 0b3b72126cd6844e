"""Offscreen MP4 video of runs (the interactive viewer is ``qpik serve``: ``qpik.viewer``).

Video frames are rendered with :class:`mujoco.Renderer` (EGL or OSMesa when there is no
display; see :mod:`qpik._gl`) and written with imageio + imageio-ffmpeg (the ``video``
extra: ``pip install qpik[video]``). A video that cannot be made (a package missing, no
offscreen OpenGL, ffmpeg failing) is refused before the first tick: :func:`check_video`
before anything is built, :meth:`VideoWriter.open` before the loop starts.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from .._errors import InvalidInput

VIDEO_HINT = "pip install 'qpik[video]' (or pip install imageio imageio-ffmpeg)"
"""How to install what a video needs (printed as is: no rich markup)."""


def check_video() -> None:
    """Raise :class:`InvalidInput` with an install hint unless imageio and imageio-ffmpeg
    import (a video was asked for and could not be written)."""
    import importlib

    missing = []
    for module, package in (("imageio.v2", "imageio"), ("imageio_ffmpeg", "imageio-ffmpeg")):
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(package)
    if missing:
        raise InvalidInput(
            f"--video needs {' and '.join(missing)}, which {'is' if len(missing) == 1 else 'are'}"
            f" not installed: {VIDEO_HINT}; nothing was run"
        )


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
        walk = getattr(exp, "walk", None)
        if walk is not None:  # the whole walk in view
            pts = np.array([f.position for f in walk.footprints.planned])
            self._cam.lookat[:] = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
            self._cam.lookat[2] += 0.4
            extent = float(np.ptp(pts[:, :2], axis=0).max())
            self._cam.distance = max(float(self._cam.distance), 1.3 * extent + 1.0)
            self._cam.azimuth, self._cam.elevation = 120.0, -25.0
        self._k = 0
        self.frames = 0

    @classmethod
    def open(cls, exp: Any, path: Path) -> VideoWriter:
        """Prepare a writer (before the first tick).

        Raises:
            InvalidInput: No video can be made here (the message says why and what to do).
        """
        check_video()
        import imageio.v2 as imageio

        v = exp.spec.video
        model, _ = exp.plant.render_data()
        # The offscreen framebuffer bounds the image size.
        width = min(v.width, int(model.vis.global_.offwidth))
        height = min(v.height, int(model.vis.global_.offheight))
        try:
            renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as err:  # the GL stack raises many unrelated types
            gl = os.environ.get("MUJOCO_GL", "(unset)")
            raise InvalidInput(
                f"--video: offscreen rendering is unavailable (MUJOCO_GL={gl}: "
                f"{type(err).__name__}: {err}); on a headless machine set MUJOCO_GL=egl (or "
                "osmesa) before Python starts; nothing was run"
            ) from None
        rate = 1.0 / exp.dt
        every = max(1, round(rate / v.fps))
        try:
            writer = imageio.get_writer(
                str(path), fps=rate / every, codec="libx264", macro_block_size=1
            )
        except Exception as err:  # ffmpeg missing or failing
            renderer.close()
            raise InvalidInput(
                f"--video: cannot write an MP4 ({type(err).__name__}: {err}): {VIDEO_HINT}; "
                "nothing was run"
            ) from None
        return cls(exp, path, renderer, writer, every)

    def on_tick(self, rec: Any) -> None:
        if self._k % self._every == 0:
            _, data = self._exp.plant.render_data()
            self._renderer.update_scene(data, camera=self._cam)
            walk = getattr(self._exp, "walk", None)
            if walk is not None:
                from .walking.footprints import draw_footprints

                draw_footprints(self._renderer.scene, walk.footprints)
            self._writer.append_data(np.asarray(self._renderer.render()))
            self.frames += 1
        self._k += 1

    def close(self) -> Path | None:
        self._writer.close()
        self._renderer.close()
        return self._path if self.frames else None
