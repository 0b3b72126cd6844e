"""Pick an offscreen OpenGL backend for MuJoCo before mujoco is imported.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, so the choice has to
be made before that: importing this module (the first thing ``qpik/__init__.py`` does)
calls :func:`choose_offscreen_gl`.
Nothing is changed when the user set ``MUJOCO_GL`` or a display exists.
"""

from __future__ import annotations

import ctypes.util
import os
import sys


def has_display() -> bool:
    """True when an X11 or Wayland display is available (always True off Linux)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def choose_offscreen_gl() -> str | None:
    """Set ``MUJOCO_GL`` to ``egl`` (or ``osmesa`` without EGL) on a headless Linux.

    Returns:
        The value chosen, or None when nothing was changed.
    """
    if "MUJOCO_GL" in os.environ or has_display() or "mujoco" in sys.modules:
        return None
    for backend, lib in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(lib):
            os.environ["MUJOCO_GL"] = backend
            return backend
    return None


choose_offscreen_gl()
