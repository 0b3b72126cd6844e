"""BVH (Biovision hierarchy) files: a careful parser and the skeleton's forward kinematics.

Why not a library. The package index has four BVH readers; none handles what real files
use and fails cleanly on what broken files hold (checked on their sources, December 2026):

- ``bvhio`` 1.5.4 (the best kept, MIT): pins ``pyglm==2.8.2`` exactly (a compiled
  dependency a user's environment must then match), builds one Python object per joint
  and frame (slow on long captures), loops forever on a file truncated inside the
  hierarchy (its line reader retries an empty read at end of file), raises bare
  ``SyntaxError`` without the joint's name, and accepts NaN in the motion data.
- ``pybvh`` 0.9.0: refuses position channels on non-root joints (every joint has six
  channels in MotionBuilder's exports), accepts NaN (``numpy.loadtxt``), does not name
  the joint when a frame has the wrong number of values, and announces breaking
  changes between minor versions.
- ``bvh`` 0.3 (2017) and ``bvhtoolbox`` 0.1.3: unmaintained, no forward kinematics
  checks, errors as ``IndexError``/``ValueError`` from deep inside.

So this module parses BVH itself (about 200 lines), with every error one
:class:`qpik.MotionError` that names the file, the line and the joint. What it supports:

- any number (0 to 6) and any order of channels per joint (``Xposition`` ... ``Zrotation``),
  on the root and on any other joint. Rotation channels compose in the order listed
  (``Zrotation Xrotation Yrotation``: ``R = Rz Rx Ry``, intrinsic, BVH's convention);
  a position channel replaces that component of the joint's ``OFFSET`` (the values of
  MotionBuilder's six-channel joints equal their offsets);
- ``End Site`` blocks, kept as joints named ``<parent>_end`` with no channels;
- any frame time (the frame rate is ``1 / Frame Time``).

Forward kinematics (:func:`forward_kinematics`) is vectorised over frames:
``R_world_j = R_world_parent @ R_j`` and ``p_world_j = p_world_parent + R_world_parent @
t_j`` with ``t_j`` the offset (with its position channels). Rotations use scipy's
``Rotation.from_euler`` with upper-case (intrinsic) axes, which is BVH's convention.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .._errors import MotionError

CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
"""The channel names BVH defines (case-insensitive in files; stored in this spelling)."""
_CANON = {c.lower(): c for c in CHANNELS}
END_SUFFIX = "_end"
"""Suffix of the joint made from an ``End Site`` block: ``LeftHand`` -> ``LeftHand_end``."""


@dataclass
class BvhSkeleton:
    """A parsed BVH file.

    Attributes:
        names: Joint names in file order, End Sites included (K,).
        parents: Index of each joint's parent, -1 for the root (K,).
        offsets: Each joint's ``OFFSET`` in its parent's frame, file units (K, 3).
        channels: Each joint's channel names in file order (End Sites: none).
        columns: Each joint's first column in a motion line (-1 without channels).
        frame_time: ``Frame Time`` [s].
        frames: The motion data, file units and degrees (T, total channels).
    """

    names: list[str]
    parents: list[int]
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    columns: list[int]
    frame_time: float
    frames: np.ndarray = field(repr=False)


class _Lines:
    """The file's non-blank lines as tokens, with their 1-based line numbers."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.items = [
            (no, toks) for no, line in enumerate(text.splitlines(), 1) if (toks := line.split())
        ]
        self.i = 0

    def error(self, line: int, what: str) -> MotionError:
        return MotionError(f"{self.path}: line {line}: {what}")

    def next(self, inside: str) -> tuple[int, list[str]]:
        if self.i >= len(self.items):
            last = self.items[-1][0] if self.items else 0
            raise self.error(last, f"file ends inside {inside} (truncated?)")
        item = self.items[self.i]
        self.i += 1
        return item


def _number(lines: _Lines, no: int, token: str, what: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise lines.error(no, f"{what}: {token!r} is not a number") from None
    if not math.isfinite(value):
        raise lines.error(no, f"{what}: non-finite value {token!r}")
    return value


def _offset(lines: _Lines, joint: str) -> np.ndarray:
    no, toks = lines.next(f"joint {joint!r}")
    if toks[0].upper() != "OFFSET":
        raise lines.error(no, f"joint {joint!r}: expected OFFSET, got {toks[0]!r}")
    if len(toks) != 4:
        raise lines.error(no, f"joint {joint!r}: OFFSET needs 3 values, got {len(toks) - 1}")
    return np.array([_number(lines, no, t, f"joint {joint!r} OFFSET") for t in toks[1:]])


def _channels(lines: _Lines, joint: str) -> tuple[str, ...]:
    no, toks = lines.next(f"joint {joint!r}")
    if toks[0].upper() != "CHANNELS":
        raise lines.error(no, f"joint {joint!r}: expected CHANNELS, got {toks[0]!r}")
    try:
        count = int(toks[1]) if len(toks) > 1 else -1
    except ValueError:
        count = -1
    if count < 0 or count > 6:
        raise lines.error(no, f"joint {joint!r}: CHANNELS needs a count from 0 to 6")
    names = toks[2:]
    if len(names) != count:
        raise lines.error(
            no, f"joint {joint!r}: CHANNELS says {count} channels but lists {len(names)}"
        )
    out = []
    for name in names:
        canon = _CANON.get(name.lower())
        if canon is None:
            raise lines.error(no, f"joint {joint!r}: unknown channel {name!r}")
        if canon in out:
            raise lines.error(no, f"joint {joint!r}: channel {canon} listed twice")
        out.append(canon)
    return tuple(out)


def parse_bvh(path: str | Path) -> BvhSkeleton:
    """Read a BVH file.

    Raises:
        MotionError: The file is missing, truncated or malformed (wrong channel counts,
            non-numbers, NaN or inf, a bad frame time); the message names the line and,
            where there is one, the joint.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as err:
        raise MotionError(f"{path}: cannot read: {err.strerror or err}") from None
    lines = _Lines(path, text)
    no, toks = lines.next("the file")
    if toks[0].upper() != "HIERARCHY":
        raise lines.error(no, f"expected HIERARCHY, got {toks[0]!r}")

    names: list[str] = []
    parents: list[int] = []
    offsets: list[np.ndarray] = []
    channels: list[tuple[str, ...]] = []
    stack: list[int] = []  # open joints
    no, toks = lines.next("the hierarchy")
    if toks[0].upper() != "ROOT" or len(toks) < 2:
        raise lines.error(no, "expected 'ROOT <name>'")
    ends: set[int] = set()  # End Sites
    pending: tuple[str, int, bool] | None = (" ".join(toks[1:]), -1, False)
    while True:
        if pending is not None:
            name, parent, is_end = pending
            pending = None
            if name in names:
                raise lines.error(no, f"joint {name!r} defined twice")
            no, toks = lines.next(f"joint {name!r}")
            if toks != ["{"]:
                raise lines.error(no, f"joint {name!r}: expected '{{', got {' '.join(toks)!r}")
            offsets.append(_offset(lines, name))
            channels.append(() if is_end else _channels(lines, name))
            names.append(name)
            parents.append(parent)
            stack.append(len(names) - 1)
            if is_end:
                ends.add(len(names) - 1)
        inside = f"joint {names[stack[-1]]!r}" if stack else "the hierarchy"
        no, toks = lines.next(inside)
        head = toks[0].upper()
        if head == "JOINT" and stack:
            if len(toks) < 2:
                raise lines.error(no, f"{inside}: JOINT without a name")
            if stack[-1] in ends:
                raise lines.error(no, f"{inside}: an End Site cannot have child joints")
            pending = (" ".join(toks[1:]), stack[-1], False)
        elif head == "END" and stack:
            if stack[-1] in ends:
                raise lines.error(no, f"{inside}: an End Site cannot have an End Site")
            pending = (names[stack[-1]] + END_SUFFIX, stack[-1], True)
        elif head == "}" and stack:
            stack.pop()
            if not stack:
                break
        else:
            raise lines.error(no, f"{inside}: unexpected {' '.join(toks)!r}")

    no, toks = lines.next("the MOTION header")
    if toks[0].upper() != "MOTION":
        if toks[0].upper() == "ROOT":
            raise lines.error(no, "a second ROOT: only one skeleton per file is supported")
        raise lines.error(no, f"expected MOTION after the hierarchy, got {toks[0]!r}")
    no, toks = lines.next("the MOTION header")
    if len(toks) != 2 or toks[0].lower() != "frames:":
        raise lines.error(no, "expected 'Frames: <count>'")
    try:
        count = int(toks[1])
    except ValueError:
        count = -1
    if count < 1:
        raise lines.error(no, f"frame count must be a positive integer, got {toks[1]!r}")
    no, toks = lines.next("the MOTION header")
    if len(toks) != 3 or toks[0].lower() != "frame" or toks[1].lower() != "time:":
        raise lines.error(no, "expected 'Frame Time: <seconds>'")
    frame_time = _number(lines, no, toks[2], "Frame Time")
    if not frame_time > 0.0:
        raise lines.error(no, f"Frame Time must be positive [s], got {toks[2]!r}")

    columns, width = [], 0
    for ch in channels:
        columns.append(width if ch else -1)
        width += len(ch)
    frames = _motion_data(lines, count, width, names, channels, columns)
    return BvhSkeleton(
        names=names,
        parents=parents,
        offsets=np.array(offsets),
        channels=channels,
        columns=columns,
        frame_time=frame_time,
        frames=frames,
    )


def _column_owner(
    col: int, names: list[str], channels: list[tuple[str, ...]], columns: list[int]
) -> str:
    """``"channel Xrotation of joint 'LeftLeg'"`` for a motion-line column."""
    for name, ch, start in zip(names, channels, columns, strict=True):
        if ch and start <= col < start + len(ch):
            return f"channel {ch[col - start]} of joint {name!r}"
    return f"column {col + 1}"


def _motion_data(
    lines: _Lines,
    count: int,
    width: int,
    names: list[str],
    channels: list[tuple[str, ...]],
    columns: list[int],
) -> np.ndarray:
    rows = lines.items[lines.i :]
    if len(rows) < count:
        last = rows[-1][0] if rows else lines.items[lines.i - 1][0]
        raise lines.error(last, f"file ends after {len(rows)} of {count} frames (truncated?)")
    if len(rows) > count:
        raise lines.error(rows[count][0], f"more motion lines than the {count} frames declared")
    out = np.empty((count, width))
    for k, (no, toks) in enumerate(rows):
        if len(toks) != width:
            where = _column_owner(min(len(toks), width - 1), names, channels, columns)
            raise lines.error(
                no,
                f"frame {k}: {len(toks)} values, the hierarchy declares {width} "
                f"({'first missing' if len(toks) < width else 'last'}: {where})",
            )
        try:
            out[k] = [float(t) for t in toks]
        except ValueError:
            bad = next(i for i, t in enumerate(toks) if not _is_float(t))
            raise lines.error(
                no,
                f"frame {k}: {toks[bad]!r} is not a number "
                f"({_column_owner(bad, names, channels, columns)})",
            ) from None
        if not np.isfinite(out[k]).all():
            bad = int(np.flatnonzero(~np.isfinite(out[k]))[0])
            raise lines.error(
                no,
                f"frame {k}: non-finite value {toks[bad]!r} "
                f"({_column_owner(bad, names, channels, columns)})",
            )
    return out


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def forward_kinematics(skeleton: BvhSkeleton) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions and orientations of every frame, in the file's axes.

    Returns:
        positions: (T, K, 3) [file units].
        rotations: (T, K, 3, 3) ``R_file_joint``, the joint's axes in the file's frame.
    """
    T = skeleton.frames.shape[0]
    K = len(skeleton.names)
    pos = np.empty((T, K, 3))
    rot = np.empty((T, K, 3, 3))
    for j in range(K):
        chans, start = skeleton.channels[j], skeleton.columns[j]
        t_local = np.broadcast_to(skeleton.offsets[j], (T, 3)).copy()
        rot_axes = ""
        rot_cols = []
        for i, ch in enumerate(chans):
            axis = "XYZ".index(ch[0])
            if ch.endswith("position"):
                t_local[:, axis] = skeleton.frames[:, start + i]
            else:
                rot_axes += ch[0]
                rot_cols.append(start + i)
        if rot_axes:
            R_local = Rotation.from_euler(
                rot_axes, skeleton.frames[:, rot_cols], degrees=True
            ).as_matrix()
        else:
            R_local = np.broadcast_to(np.eye(3), (T, 3, 3))
        p = skeleton.parents[j]
        if p < 0:
            pos[:, j] = t_local
            rot[:, j] = R_local
        else:
            pos[:, j] = pos[:, p] + np.einsum("tij,tj->ti", rot[:, p], t_local)
            rot[:, j] = rot[:, p] @ R_local
    return pos, rot


def rest_positions(skeleton: BvhSkeleton) -> np.ndarray:
    """(K, 3) joint positions of the rest pose (every channel zero but the root's
    position, which is its offset) [file units]."""
    K = len(skeleton.names)
    pos = np.zeros((K, 3))
    for j in range(K):
        p = skeleton.parents[j]
        pos[j] = skeleton.offsets[j] + (pos[p] if p >= 0 else 0.0)
    return pos
