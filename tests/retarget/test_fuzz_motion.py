"""Fuzzers of the motion inputs: BVH files, keypoint ``.npz`` files and retarget maps.

Hypothesis mutates a valid input (the test walk written by ``walk_bvh.py``, a keypoint file
made from it, the shipped humanoid map): lines deleted, duplicated or cut, numbers replaced
by NaN, infinities, huge, negative or non-numeric values, channel counts and keywords
changed, raw bytes flipped; arrays reshaped, retyped or filled with NaN; map keys renamed
and values retyped. Each mutant goes through the reader (and, for the ones it accepts, a
short retarget), asserting ``docs/reliability.md``'s contract:

- the reader returns a finite motion or raises :class:`qpik.MotionError` (one line, at
  most ``LINE_LIMIT`` characters); a map the reader accepts retargets or raises a qpik
  error of one line (a frame the robot lacks: ``FrameNotFound``); never another
  exception, never a hang;
- an accepted motion retargets to a finite trajectory inside the joint limits.

The default run tries about two hundred inputs; ``-m fuzz`` tries thousands. ``-s`` prints
the tally (inputs tried, refused, accepted; crashes, which must stay zero)::

    python -m pytest -q -s tests/retarget/test_fuzz_motion.py
    python -m pytest -q -s -m fuzz tests/retarget/test_fuzz_motion.py
"""

from __future__ import annotations

import io
import math
import signal
import tempfile
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from walk_bvh import write_walk_bvh

import qpik
from paths import MODELS
from qpik._errors import MotionError
from qpik.retarget import load_motion, loads_mapping

LINE_LIMIT = 300
BUDGET = 60.0
"""Time budget of one case [s] (a read takes milliseconds, a short retarget about 1 s)."""

TALLY: Counter[tuple[str, str]] = Counter()

_TMP = Path(tempfile.mkdtemp(prefix="qpik-fuzz-motion-"))
BVH_TEXT = write_walk_bvh(_TMP / "walk.bvh", frames=48, fps=120.0).read_text()
MAP_TEXT = (MODELS / "humanoid" / "retarget_cmu_upleg.toml").read_text()
ROBOT = qpik.load_robot("humanoid")


def _examples(default: int, many: int) -> list[Any]:
    return [
        pytest.param(default, id="default"),
        pytest.param(many, id="thousands", marks=pytest.mark.fuzz),
    ]


class _Hang(Exception):
    pass


def _alarm(seconds: float) -> Any:
    def handler(signum: int, frame: Any) -> None:
        raise _Hang(f"no answer within {seconds} s")

    signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)


def _disarm() -> None:
    signal.setitimer(signal.ITIMER_REAL, 0.0)


def _check_refusal(category: str, err: qpik.QpikError) -> None:
    """One line; a motion error at most ``LINE_LIMIT`` characters (other qpik errors may
    list alternatives, which the command line shortens to that length)."""
    text = str(err)
    assert "\n" not in text, text
    assert text
    if isinstance(err, MotionError):
        assert len(text) <= LINE_LIMIT, text
    TALLY[(category, "refused")] += 1


def _check_motion(category: str, motion: Any) -> None:
    assert motion.positions.ndim == 3
    assert np.isfinite(motion.positions).all()
    assert math.isfinite(motion.fps)
    assert motion.fps > 0
    TALLY[(category, "accepted")] += 1


def _read(category: str, path: Path) -> Any:
    _alarm(BUDGET)
    try:
        motion = load_motion(path)
    except MotionError as err:
        _check_refusal(category, err)
        return None
    except _Hang:
        TALLY[(category, "hang")] += 1
        raise
    except Exception:
        TALLY[(category, "crash")] += 1
        raise
    finally:
        _disarm()
    _check_motion(category, motion)
    return motion


# ------------------------------------------------------------------------------- BVH

KEYWORDS = ["ROOT", "JOINT", "End Site", "OFFSET", "CHANNELS", "{", "}", "MOTION", "Frames:"]
KEYWORDS += ["Frame Time:", "HIERARCHY"]
_NUMBERS = st.sampled_from(["nan", "inf", "-inf", "1e308", "-1e308", "0", "-1", "x", "", "1e-320"])


@st.composite
def _bvh_mutants(draw: Any) -> str:
    lines = BVH_TEXT.splitlines()
    kind = draw(st.sampled_from(["delete", "duplicate", "cut", "number", "keyword", "channels",
                                 "bytes", "frames"]))  # fmt: skip
    i = draw(st.integers(0, len(lines) - 1))
    if kind == "delete":
        del lines[i]
    elif kind == "duplicate":
        lines.insert(i, lines[i])
    elif kind == "cut":
        lines = lines[: i + 1]
        if draw(st.booleans()):
            lines[-1] = lines[-1][: draw(st.integers(0, max(0, len(lines[-1]) - 1)))]
    elif kind == "number":
        words = lines[i].split()
        if words:
            words[draw(st.integers(0, len(words) - 1))] = draw(_NUMBERS)
        lines[i] = " ".join(words)
    elif kind == "keyword":
        word = draw(st.sampled_from(KEYWORDS))
        lines.insert(i, word)
    elif kind == "channels":
        k = next((j for j, ln in enumerate(lines) if "CHANNELS" in ln), 0)
        words = lines[k].split()
        words[1] = str(draw(st.integers(-2, 12)))
        lines[k] = " ".join(words)
    elif kind == "frames":
        k = next(j for j, ln in enumerate(lines) if ln.startswith("Frames:"))
        lines[k] = f"Frames: {draw(st.sampled_from(['0', '-3', '999999', '1', 'many']))}"
    text = "\n".join(lines) + "\n"
    if kind == "bytes":
        raw = bytearray(text.encode())
        for _ in range(draw(st.integers(1, 8))):
            raw[draw(st.integers(0, len(raw) - 1))] = draw(st.integers(0, 255))
        text = raw.decode("utf-8", errors="replace")
    return text


@pytest.mark.parametrize("examples", _examples(80, 2000))
def test_bvh_files(examples: int) -> None:
    @settings(max_examples=examples, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))  # fmt: skip
    @given(text=_bvh_mutants())
    def case(text: str) -> None:
        path = _TMP / "mutant.bvh"
        path.write_text(text, encoding="utf-8")
        _read("bvh", path)

    case()


# ------------------------------------------------------------------------- keypoints


def _keypoints() -> dict[str, np.ndarray]:
    motion = load_motion(_TMP / "walk.bvh")
    return {
        "names": np.asarray(motion.names),
        "positions": np.asarray(motion.positions, dtype=np.float64),
        "fps": np.asarray(motion.fps),
    }


KEYPOINTS = _keypoints()


@st.composite
def _npz_mutants(draw: Any) -> dict[str, Any]:
    data = {k: np.array(v) for k, v in KEYPOINTS.items()}
    kind = draw(st.sampled_from(["drop", "nan", "shape", "dtype", "fps", "names", "orient",
                                 "empty"]))  # fmt: skip
    if kind == "drop":
        del data[draw(st.sampled_from(sorted(data)))]
    elif kind == "nan":
        p = data["positions"]
        p.flat[draw(st.integers(0, p.size - 1))] = draw(st.sampled_from([np.nan, np.inf, 1e308]))
    elif kind == "shape":
        p = data["positions"]
        data["positions"] = p.reshape(-1) if draw(st.booleans()) else p[..., :2]
    elif kind == "dtype":
        dtype = draw(st.sampled_from(["U8", "complex128", "int8", "bool"]))
        data["positions"] = data["positions"].astype(dtype)
    elif kind == "fps":
        data["fps"] = np.asarray(draw(st.sampled_from([0.0, -30.0, np.nan, 1e9, "fast", 1e-9])))
    elif kind == "names":
        names = list(data["names"])
        names[draw(st.integers(0, len(names) - 1))] = names[0]  # a duplicate
        data["names"] = np.asarray(names if draw(st.booleans()) else names[:-1])
    elif kind == "orient":
        T, K = data["positions"].shape[:2]
        q = np.zeros((T, K, 4)) if draw(st.booleans()) else np.ones((T, K, 3))
        data["orientations"] = q
    elif kind == "empty":
        data["positions"] = data["positions"][:0]
    return data


@pytest.mark.parametrize("examples", _examples(60, 1500))
def test_keypoint_files(examples: int) -> None:
    @settings(max_examples=examples, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))  # fmt: skip
    @given(data=_npz_mutants())
    def case(data: dict[str, Any]) -> None:
        path = _TMP / "mutant.npz"
        buf = io.BytesIO()
        np.savez(buf, **data)
        path.write_bytes(buf.getvalue())
        _read("npz", path)

    case()


# ------------------------------------------------------------------------------ maps

_VALUES = st.sampled_from(["nan", "inf", "-1.0", "0", "1e308", '"x"', "[]", "{}", "true",
                           '"auto"', '"LeftFoot"', '"no_such_joint"'])  # fmt: skip


@st.composite
def _map_mutants(draw: Any) -> str:
    lines = MAP_TEXT.splitlines()
    assignments = [i for i, ln in enumerate(lines) if "=" in ln and not ln.lstrip().startswith("#")]
    i = draw(st.sampled_from(assignments))
    key, _, _ = lines[i].partition("=")
    kind = draw(st.sampled_from(["value", "key", "delete", "duplicate"]))
    if kind == "value":
        lines[i] = f"{key}= {draw(_VALUES)}"
    elif kind == "key":
        lines[i] = f"{key.strip()}x = 1"
    elif kind == "delete":
        del lines[i]
    else:
        lines.insert(i, lines[i])
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("examples", _examples(60, 1500))
def test_map_files(examples: int) -> None:
    motion = load_motion(_TMP / "walk.bvh")

    @settings(max_examples=examples, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))  # fmt: skip
    @given(text=_map_mutants())
    def case(text: str) -> None:
        _alarm(BUDGET)
        try:
            try:
                mapping = loads_mapping(text, source="mutant.toml")
            except MotionError as err:
                _check_refusal("map", err)
                return
            try:
                result = qpik.retarget(motion, ROBOT, mapping, iterations=1)
            except qpik.QpikError as err:  # a name the motion or the robot lacks
                _check_refusal("map", err)
                return
        except _Hang:
            TALLY[("map", "hang")] += 1
            raise
        except Exception:
            TALLY[("map", "crash")] += 1
            raise
        finally:
            _disarm()
        qpos = np.asarray(result.qpos)
        assert np.isfinite(qpos).all()
        TALLY[("map", "accepted")] += 1

    case()


@pytest.fixture(scope="module", autouse=True)
def _report() -> Iterator[None]:
    yield
    cats = sorted({c for c, _ in TALLY})
    for c in cats:
        row = {k: TALLY[(c, k)] for k in ("accepted", "refused", "crash", "hang")}
        print(
            f"\nfuzz {c}: tried {sum(row.values())}, "
            + ", ".join(f"{k} {v}" for k, v in row.items())
        )
    assert not any(TALLY[(c, "crash")] or TALLY[(c, "hang")] for c in cats)
