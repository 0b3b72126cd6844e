"""A human motion as global joint positions and orientations, from BVH or keypoints.

:class:`Motion` is what retargeting reads: per frame, every joint's position [m] and (when
known) orientation in one world frame, z up, metres. :func:`load_motion` reads

- BVH files (``.bvh``, :mod:`._bvh`): forward kinematics of the skeleton, then the file's
  axes and unit converted (``up="y"``: x_world = z_file, y_world = x_file, z_world =
  y_file, a proper rotation that turns BVH's usual +z facing into +x; ``up="z"``: the
  axes as they are; ``unit`` "m", "cm", "mm" or "in"). ``"auto"`` guesses both from the rest
  pose: up is the one of y and z along which the skeleton is tallest, and the unit the
  one in which the rest pose's height is that of a person (1 to 2.5 m: the ranges of
  the units do not overlap there);
- keypoint files (``.npz``): ``names`` (K,) strings, ``positions`` (T, K, 3) [m] z up,
  optional ``orientations`` (T, K, 4) unit quaternions wxyz, ``fps`` [Hz].
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from .._errors import MotionError
from . import _bvh

Up = Literal["auto", "y", "z"]
Unit = Literal["auto", "m", "cm", "mm", "in"]
UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
"""Length of each file unit [m]."""
_HEIGHT = (1.0, 2.5)
"""Range of a person's rest-pose height [m] used by ``unit="auto"``."""


@dataclass(frozen=True)
class Motion:
    """Global joint positions and orientations of a motion, z up, in metres.

    Attributes:
        names: Joint names (K,).
        positions: (T, K, 3) joint positions [m].
        orientations: (T, K, 4) unit quaternions wxyz ``R_world_joint``, or None (keypoints
            without orientations).
        fps: Frame rate [Hz].
        rest: (K, 3) joint positions of the rest pose [m] (the first frame for keypoints).
        parents: Index of each joint's parent (-1: root), or None when unknown.
        source: Where the motion came from (a path), for messages.
        rest_orientations: (K, 4) wxyz of the rest pose (BVH: identity, the joints'
            axes at rest are the world's; keypoints: the first frame), or None.
    """

    names: tuple[str, ...]
    positions: np.ndarray
    orientations: np.ndarray | None
    fps: float
    rest: np.ndarray
    parents: tuple[int, ...] | None = None
    source: str = "<motion>"
    rest_orientations: np.ndarray | None = None

    @property
    def frames(self) -> int:
        """Number of frames T."""
        return int(self.positions.shape[0])

    def index(self, joint: str, *, where: str = "") -> int:
        """Index of ``joint``; :class:`qpik.MotionError` naming the joints otherwise."""
        try:
            return self.names.index(joint)
        except ValueError:
            from .._errors import did_you_mean, listing

            hint = did_you_mean(joint, self.names)
            raise MotionError(
                f"{where}unknown joint {joint!r} in {self.source}{hint} "
                f"(joints: {listing(self.names)})"
            ) from None


def _up_matrix(up: str) -> np.ndarray:
    """``R_world_file``: the file's axes in the world (z up)."""
    if up == "z":
        return np.eye(3)
    return np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def load_bvh(path: str | Path, *, up: Up = "auto", unit: Unit = "auto") -> Motion:
    """A BVH file as a :class:`Motion` (z up, metres).

    Args:
        path: The ``.bvh`` file.
        up: The file's up axis, "y" or "z", or "auto" (see the module docstring).
        unit: The file's length unit ("m", "cm", "mm", "in") or "auto".

    Raises:
        MotionError: A malformed file (the line and joint named), or ``"auto"`` cannot tell.
    """
    skeleton = _bvh.parse_bvh(path)
    rest = _bvh.rest_positions(skeleton)
    extent = rest.max(axis=0) - rest.min(axis=0)
    if up == "auto":
        up = "y" if extent[1] >= extent[2] else "z"
    if up not in ("y", "z"):
        raise MotionError(f"{path}: up must be 'y', 'z' or 'auto', got {up!r}")
    if unit == "auto":
        height = float(extent[1] if up == "y" else extent[2])
        fits = [u for u in ("m", "in", "cm", "mm") if _HEIGHT[0] <= height * UNITS[u] <= _HEIGHT[1]]
        if not fits:
            raise MotionError(
                f"{path}: cannot tell the length unit from the rest pose's height "
                f"{height:.4g} (file units); give unit='m', 'cm', 'mm' or 'in'"
            )
        unit = fits[0]  # type: ignore[assignment]
    if unit not in UNITS:
        raise MotionError(f"{path}: unit must be one of {', '.join(UNITS)} or 'auto', got {unit!r}")
    pos, rot = _bvh.forward_kinematics(skeleton)
    C = _up_matrix(up)
    scale = UNITS[unit]
    positions = scale * np.einsum("ij,tkj->tki", C, pos)
    R_world = np.einsum("ij,tkjl,ml->tkim", C, rot, C)  # C R C^T: world-aligned at rest
    T, K = pos.shape[:2]
    xyzw = Rotation.from_matrix(R_world.reshape(-1, 3, 3)).as_quat()
    wxyz = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1).reshape(T, K, 4)
    return Motion(
        names=tuple(skeleton.names),
        positions=positions,
        orientations=wxyz,
        fps=1.0 / skeleton.frame_time,
        rest=scale * rest @ C.T,
        parents=tuple(skeleton.parents),
        source=str(path),
        rest_orientations=np.tile([1.0, 0.0, 0.0, 0.0], (K, 1)),
    )


def load_keypoints(path: str | Path) -> Motion:
    """A keypoint ``.npz`` file as a :class:`Motion` (see the module docstring).

    Raises:
        MotionError: A missing or malformed array (names the key), non-finite values (names
            the frame and keypoint), a zero quaternion, a bad frame rate.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    except (OSError, ValueError, EOFError) as err:
        raise MotionError(f"{path}: not a readable .npz file: {err}") from None
    for key in ("names", "positions", "fps"):
        if key not in arrays:
            raise MotionError(f"{path}: missing array {key!r} (has: {', '.join(arrays) or 'none'})")
    names = arrays["names"]
    if names.ndim != 1 or names.dtype.kind not in "US":
        raise MotionError(
            f"{path}: 'names' must be a 1-D array of strings, got {names.dtype} {names.shape}"
        )
    K = names.shape[0]
    positions = arrays["positions"]
    if positions.ndim != 3 or positions.shape[1:] != (K, 3) or positions.shape[0] < 1:
        raise MotionError(f"{path}: 'positions' must be (T, {K}, 3) [m], got {positions.shape}")
    fps_raw = arrays["fps"]
    # Real numbers only: booleans, complex numbers, strings and objects are refused, not
    # converted (a complex array would lose its imaginary part without a word).
    for key, arr in (("positions", positions), ("fps", fps_raw)):
        if arr.dtype.kind not in "iuf":
            raise MotionError(f"{path}: {key!r} must hold real numbers, got dtype {arr.dtype}")
    if fps_raw.size != 1:
        raise MotionError(f"{path}: 'fps' must be one number [Hz], got shape {fps_raw.shape}")
    positions = positions.astype(float)
    fps = float(fps_raw.reshape(()))
    if not (np.isfinite(fps) and fps > 0.0):
        raise MotionError(f"{path}: 'fps' must be positive and finite [Hz], got {fps}")
    _check_finite(path, "positions", positions, names)
    wxyz = None
    if "orientations" in arrays:
        wxyz = arrays["orientations"]
        if wxyz.shape != (positions.shape[0], K, 4):
            raise MotionError(
                f"{path}: 'orientations' must be ({positions.shape[0]}, {K}, 4) wxyz, "
                f"got {wxyz.shape}"
            )
        if wxyz.dtype.kind not in "iuf":
            raise MotionError(
                f"{path}: 'orientations' must hold real numbers, got dtype {wxyz.dtype}"
            )
        wxyz = wxyz.astype(float)
        _check_finite(path, "orientations", wxyz, names)
        norm = np.linalg.norm(wxyz, axis=2)
        if (norm < 1e-9).any():
            t, k = np.argwhere(norm < 1e-9)[0]
            raise MotionError(
                f"{path}: orientations: zero quaternion at frame {t}, keypoint {str(names[k])!r}"
            )
        wxyz = wxyz / norm[..., None]
    uniq = [str(n) for n in names]
    if len(set(uniq)) != len(uniq):
        dup = next(n for n in uniq if uniq.count(n) > 1)
        raise MotionError(f"{path}: keypoint {dup!r} named twice")
    return Motion(
        names=tuple(uniq),
        positions=positions,
        orientations=wxyz,
        fps=fps,
        rest=positions[0].copy(),
        source=str(path),
        rest_orientations=None if wxyz is None else wxyz[0].copy(),
    )


def _check_finite(path: str | Path, key: str, values: np.ndarray, names: np.ndarray) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        t, k = np.argwhere(bad)[0][:2]
        raise MotionError(
            f"{path}: {key}: non-finite value at frame {t}, keypoint {str(names[k])!r}"
        )


def load_motion(path: str | Path, *, up: Up = "auto", unit: Unit = "auto") -> Motion:
    """A motion from a ``.bvh`` or keypoint ``.npz`` file (chosen by the suffix).

    Args:
        path: The file.
        up, unit: For BVH files, the file's up axis and length unit (or "auto"); keypoint
            files are z up in metres by definition.

    Raises:
        MotionError: An unknown suffix, or a malformed file (see :func:`load_bvh`,
            :func:`load_keypoints`).
    """
    if isinstance(path, Motion):
        return path
    suffix = Path(path).suffix.lower()
    if suffix == ".bvh":
        return load_bvh(path, up=up, unit=unit)
    if suffix == ".npz":
        return load_keypoints(path)
    raise MotionError(f"{path}: unknown motion format {suffix!r}: expected .bvh or .npz")
