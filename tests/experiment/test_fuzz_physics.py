"""Fuzzers of the physics plant, the ``[physics]`` table and ``[walk]`` plans (issue 31).

The spec fuzzer (``test_fuzz_specs.py``) mutates the values the shipped specs hold; these
go beyond them:

- ``plant``: :class:`~qpik.experiment.sim.plant.PhysicsPlant`'s constructor arguments
  (``q0``, ``dt``, gains as numbers and tables, ``bandwidth``, ``damping_ratio``, the
  flags, ``supports``) on three plants: a small arm with a position servo, a velocity
  servo and a motor; the shipped Panda (position servos); the Panda with its servos made
  torque motors. An accepted plant is held at ``q0`` for 10 control ticks.
- ``physics``: every ``[physics]`` key injected into ``panda_circle`` (servos) and into it
  simulated on the motor Panda (``scene = ...``), then ``qpik validate`` and, when valid,
  a 0.05 s ``qpik run --mode physics``.
- ``walk``: every ``[walk]`` key of ``humanoid_walk`` redrawn (in range, at the edges,
  out of range, NaN, wrong types), then ``qpik validate`` and, when valid, the whole walk
  in kinematic mode (the plan is built at the start; the run must cover it).

The contract (``docs/reliability.md``): an input is refused with one line (InvalidInput /
SpecError, exit 2) or accepted and runs with finite states and commands within their
limits (each actuator's ``ctrlrange``; every recorded series finite); no other exception,
no case over its time budget. The default run tries a few dozen inputs; ``-m fuzz``
hundreds::

    python -m pytest -q -p no:cacheprovider -s tests/experiment/test_fuzz_physics.py
    python -m pytest -q -p no:cacheprovider -s -m fuzz tests/experiment/test_fuzz_physics.py

Both print the counts (tried, refused, accepted; crashes and hangs are failures).
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import sys
import tempfile
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpik
from fuzz_contract import LINE_LIMIT, qpik_exit, time_budget
from paths import MODELS
from qpik import cli
from qpik._errors import QpikError
from qpik.experiment.sim.plant import PhysicsPlant, robot_scene
from qpik.experiment.specfile import shipped_specs

"""Longest error line [characters] (``qpik._errors.MESSAGE_LIMIT``)."""
BUDGET = 120.0
"""Time budget of one case [s] (a hang guard; a plant case takes milliseconds, a walk
about 5 s)."""
EXAMPLES = {"plant": (60, 1500), "physics": (16, 300), "walk": (3, 60)}
_LEVELS = [
    pytest.param(0, id="default"),
    pytest.param(1, id="hundreds", marks=pytest.mark.fuzz),
]
TALLY: Counter[tuple[str, str]] = Counter()
REASONS: Counter[str] = Counter()
"""The plant's refusals by the argument named first in the message (printed with -s)."""


@pytest.fixture(scope="module", autouse=True)
def report() -> Iterator[None]:
    yield
    if not TALLY:
        return
    lines = ["", "physics/walk fuzzers: tried, refused, accepted (crashes, hangs: 0)"]
    for category in EXAMPLES:
        refused, accepted = TALLY[(category, "refused")], TALLY[(category, "accepted")]
        if refused + accepted:
            lines.append(
                f"  {category:<8} {refused + accepted:>5} tried, {refused:>5} refused, "
                f"{accepted:>5} accepted"
            )
    if TALLY[("plant", "unstable")]:
        lines.append(
            f"  of the accepted plants, {TALLY[('plant', 'unstable')]} went unstable (MuJoCo's "
            "warning, counted in PhysicsPlant.warnings(): a run's sanity check fails on it)"
        )
    if REASONS:
        lines.append("  plant refusals by argument: " + ", ".join(
            f"{k} {n}" for k, n in REASONS.most_common()))  # fmt: skip
    sys.stderr.write("\n".join(lines) + "\n")


def fuzz_settings(category: str, level: int) -> Any:
    return settings(
        max_examples=EXAMPLES[category][level],
        deadline=None,
        database=None,
        derandomize=level == 0,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


HOSTILE = [math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, -0.0, -1.0, 5e-324, 1e-12, 10**400]


def hostile_numbers() -> st.SearchStrategy[Any]:
    return st.one_of(
        st.sampled_from(HOSTILE),
        st.floats(allow_nan=True, allow_infinity=True),
        st.floats(0.0, 1e4),
        st.integers(-(10**6), 10**6),
    )


def mostly(nominal: st.SearchStrategy[Any], hostile: st.SearchStrategy[Any]) -> Any:
    """``nominal`` seven times in eight, else ``hostile`` (a case with one bad argument
    among good ones reaches deeper than one with all bad)."""
    return st.integers(0, 7).flatmap(lambda i: nominal if i else hostile)


def wrong_types() -> st.SearchStrategy[Any]:
    return st.one_of(
        st.booleans(),
        st.none(),
        st.text(max_size=6),
        st.lists(st.floats(allow_nan=False), max_size=3),
        st.just({}),
        st.just(1 + 2j),
    )


# ----------------------------------------------------------------------- the plant


_MIXED = """<mujoco><option timestep="0.002"/><worldbody><body name="a">
  <joint name="j1" type="hinge" axis="0 1 0" range="-2 2"/>
  <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0" mass="1"/>
  <body name="b" pos="0.3 0 0"><joint name="j2" type="hinge" axis="0 1 0"/>
  <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.5"/>
  <body name="c" pos="0.2 0 0"><joint name="j3" type="slide" axis="1 0 0" range="-0.1 0.1"/>
  <geom type="box" size="0.02 0.02 0.02" mass="0.2"/></body></body></body></worldbody>
  <actuator><position joint="j1" kp="50" kv="5" ctrlrange="-2 2" ctrllimited="true"/>
  <velocity joint="j2" kv="3" ctrlrange="-4 4" ctrllimited="true"/>
  <motor joint="j3" gear="2" ctrlrange="-5 5" ctrllimited="true"/></actuator></mujoco>"""


def _motor_panda_xml() -> str:
    """The shipped Panda with every actuator a torque motor (``ctrlrange``: its force
    range), as MJCF text."""
    spec = mujoco.MjSpec.from_file(str(MODELS / "panda" / "panda.xml"))
    model = spec.compile()
    for act in spec.actuators:
        lo, hi = model.actuator_forcerange[model.actuator(act.name).id]
        act.set_to_motor()
        act.inheritrange = 0
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [float(lo), float(hi)]
    return str(spec.to_xml())


_PLANTS: dict[str, tuple[mujoco.MjModel, mujoco.MjModel, np.ndarray, tuple[str, ...]]] = {}


def plant_case(name: str) -> tuple[mujoco.MjModel, mujoco.MjModel, np.ndarray, tuple[str, ...]]:
    """(robot model, scene, q0, joint names) of a fuzzed plant (built once)."""
    if name not in _PLANTS:
        if name == "mixed":
            robot = scene = mujoco.MjModel.from_xml_string(_MIXED)
            q0 = np.array([0.3, -0.2, 0.05])
        else:
            panda = qpik.load_robot("panda")
            robot = panda.model
            scene = (
                robot_scene(panda)
                if name == "panda"
                else mujoco.MjModel.from_xml_string(_motor_panda_xml())
            )
            q0 = np.array(robot.key_qpos[0]) if robot.nkey else np.zeros(robot.nq)
        names = tuple(
            mujoco.mj_id2name(robot, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(robot.njnt)
        )
        _PLANTS[name] = (robot, scene, q0, names)
    return _PLANTS[name]


@st.composite
def gains(draw: st.DrawFn, joints: tuple[str, ...]) -> Any:
    kind = draw(st.sampled_from(["none", "none", "number", "table", "wrong"]))
    if kind == "none":
        return None
    if kind == "number":
        return draw(mostly(st.floats(0.0, 1e9), hostile_numbers()))
    if kind == "wrong":
        return draw(wrong_types())
    keys = st.one_of(st.sampled_from(joints), st.text(max_size=6))
    values = mostly(st.floats(0.0, 1e9), st.one_of(hostile_numbers(), wrong_types()))
    return draw(st.dictionaries(keys, values, max_size=4))


@st.composite
def q0s(draw: st.DrawFn, q0: np.ndarray) -> Any:
    kind = draw(st.sampled_from(["good"] * 6 + ["entry", "scaled", "shape", "type"]))
    if kind == "good":
        return q0.copy()
    if kind == "entry":
        q = q0.copy()
        q[draw(st.integers(0, len(q) - 1))] = draw(
            hostile_numbers().map(
                lambda v: float(v) if not isinstance(v, int) or abs(v) < 1e300 else math.inf
            )
        )
        return q
    if kind == "scaled":
        with np.errstate(over="ignore"):
            return q0 * draw(st.sampled_from([1e3, 1e7, -1e308, 0.0]))
    if kind == "shape":
        return draw(st.sampled_from([q0[:-1], np.append(q0, 0.0), q0[None, :], np.array(0.0)]))
    return draw(st.sampled_from([q0.astype(complex), q0.astype(str), list(q0), None, "q0"]))


def _held(plant: PhysicsPlant, q0: np.ndarray, ticks: int = 10) -> None:
    """Hold ``q0`` for ``ticks`` control ticks: states finite, commands within limits."""
    model, data = plant.model, plant.data
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    limited = model.actuator_ctrllimited.astype(bool)
    v = np.zeros(plant.measured_velocity().shape)  # type: ignore[union-attr]
    for _ in range(ticks):
        plant.command(np.asarray(q0, dtype=float), v)
        assert np.all(np.isfinite(plant.measure()))
        assert np.all(np.isfinite(data.ctrl))
        if any(plant.warnings().values()):
            # MuJoCo found the state unstable (gains the time step cannot integrate, a start
            # far beyond a joint limit), counted it and reset the state and ctrl to zero
            # (which may lie outside a ctrlrange): reported, and a run's sanity check fails.
            return
        ctrl = data.ctrl[limited]
        assert np.all((ctrl >= lo[limited] - 1e-9) & (ctrl <= hi[limited] + 1e-9)), ctrl


@pytest.mark.parametrize("level", _LEVELS)
def test_plant_arguments(level: int) -> None:
    """PhysicsPlant(...) with fuzzed arguments: InvalidInput in one line, or a plant that
    holds its start with finite states and in-range controls."""

    @fuzz_settings("plant", level)
    @given(st.sampled_from(["mixed", "panda", "motor_panda"]), st.data())
    def case(name: str, data: st.DataObject) -> None:
        robot, scene, q0, joints = plant_case(name)
        args: dict[str, Any] = {
            "dt": data.draw(
                mostly(
                    st.sampled_from([0.002, 0.005, 0.01, 0.02, 2.0]),
                    st.one_of(st.just(1e6), hostile_numbers(), wrong_types()),
                )
            ),
            "kp": data.draw(gains(joints)),
            "kd": data.draw(gains(joints)),
        }
        for key in ("bandwidth", "damping_ratio"):
            if data.draw(st.booleans()):
                args[key] = data.draw(
                    mostly(st.floats(0.1, 100.0), st.one_of(hostile_numbers(), wrong_types()))
                )
        if data.draw(st.booleans()):
            args["gravity_compensation"] = data.draw(
                mostly(st.sampled_from([True, False, None]), wrong_types())
            )
        if data.draw(st.booleans()):
            args["velocity_feedforward"] = data.draw(mostly(st.booleans(), wrong_types()))
        if data.draw(st.integers(0, 4)) == 0:
            args["supports"] = data.draw(st.sampled_from([[1], ["left_foot"], "abc", [None]]))
        start = data.draw(q0s(q0))
        with time_budget(BUDGET):
            message = ""
            try:
                plant = PhysicsPlant(robot, copy.deepcopy(scene), start, **args)
            except QpikError as err:
                message = str(err)
            if message:
                assert "\n" not in message
                assert 0 < len(message) <= LINE_LIMIT, message
                TALLY[("plant", "refused")] += 1
                REASONS[message.removeprefix("PhysicsPlant: ").split(" ")[0].rstrip(":")] += 1
                return
            _held(plant, np.asarray(start, dtype=float))
        TALLY[("plant", "accepted")] += 1
        if any(plant.warnings().values()):  # gains the time step cannot integrate: reported
            TALLY[("plant", "unstable")] += 1

    case()


# ----------------------------------------------------------------------- specs


def qpik_main(category: str, argv: list[str]) -> int:
    """``qpik argv`` in-process under the time budget: exit 0/1/2, one line on exit 2,
    no line too long (warnings of an accepted run included)."""
    code, text = qpik_exit(argv, budget=BUDGET)
    assert all(len(line) <= LINE_LIMIT for line in text.splitlines()), text[:400]
    return code


def toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, int):
        return str(v) if abs(v) < 2**63 else "1e999"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {toml(x)}" for k, x in v.items()) + " }"
    return json.dumps(str(v))


def _finite_outputs(out: Path) -> None:
    series = np.load(out / "timeseries.npz")
    for key in ("t", "q", "velocity", "qvel", "errors"):  # as the spec fuzzer's runs
        assert np.all(np.isfinite(series[key])), key
    metrics = json.loads((out / "metrics.json").read_text())
    assert "NaN" not in json.dumps(metrics)
    assert "Infinity" not in json.dumps(metrics)


def toml_scalars() -> st.SearchStrategy[Any]:
    return st.one_of(hostile_numbers(), st.booleans(), st.text(max_size=6),
                     st.lists(st.floats(0, 10), max_size=2))  # fmt: skip


PANDA_JOINTS = tuple(f"joint{i}" for i in range(1, 8))


@st.composite
def physics_tables(draw: st.DrawFn) -> dict[str, Any]:
    """A ``[physics]`` table: each key present or not, its value mostly a sensible one."""
    nominal = {
        "timestep": st.sampled_from([0.001, 0.002, 0.0025]),
        "bandwidth": st.floats(1.0, 100.0),
        "damping_ratio": st.floats(0.0, 2.0),
    }
    hostile = st.one_of(st.sampled_from([1e-6, 0.1, 0.5, 1e4, 1e5]), toml_scalars())
    table: dict[str, Any] = {}
    for key, good in nominal.items():
        if draw(st.booleans()):
            table[key] = draw(mostly(good, hostile))
    for key in ("gravity_compensation", "velocity_feedforward", "floor"):
        if draw(st.booleans()):
            table[key] = draw(mostly(st.booleans(), toml_scalars()))
    joints = st.one_of(st.sampled_from(PANDA_JOINTS), st.text(max_size=4))
    for key in ("kp", "kd"):
        if draw(st.booleans()):
            good_gain = st.one_of(
                st.floats(0, 1e4),
                st.dictionaries(st.sampled_from(PANDA_JOINTS), st.floats(0, 1e4), max_size=3),
            )
            bad_gain = st.one_of(
                toml_scalars(),
                st.floats(1e4, 1e10),
                st.dictionaries(joints, st.one_of(st.floats(0, 1e4), toml_scalars()), max_size=3),
            )
            table[key] = draw(mostly(good_gain, bad_gain))
    return table


@pytest.fixture(scope="module")
def motor_scene() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="qpf") as tmp:
        path = Path(tmp) / "panda_motors.xml"
        path.write_text(_motor_panda_xml())
        # The Panda's meshes are found relative to the scene: point at the shipped folder.
        text = path.read_text().replace('meshdir="', f'meshdir="{MODELS / "panda"}/')
        if 'meshdir="' not in text:
            text = text.replace(
                "<compiler ", f'<compiler meshdir="{MODELS / "panda" / "assets"}" ', 1
            )
        path.write_text(text)
        yield path


@pytest.mark.parametrize("level", _LEVELS)
def test_physics_tables(level: int, motor_scene: Path, tmp_path: Path) -> None:
    """A ``[physics]`` table of fuzzed keys on ``panda_circle`` (its servos, or the motor
    Panda as its scene): refused in one line, or a 0.05 s physics run with finite
    outputs."""
    base = shipped_specs()["panda_circle"].read_text().split("[physics]")
    head, tail = base[0], base[1].split("\n[", 1)
    rest = "\n[" + tail[1] if len(tail) > 1 else ""

    @fuzz_settings("physics", level)
    @given(physics_tables(), st.booleans())
    def case(table: dict[str, Any], motors: bool) -> None:
        if motors:
            table.pop("floor", None)
            table["scene"] = str(motor_scene)
        body = "".join(f"{k} = {toml(v)}\n" for k, v in table.items())
        with tempfile.TemporaryDirectory(prefix="qf", dir=tmp_path) as tmp:
            spec = Path(tmp) / "m.toml"
            spec.write_text(f"{head}[physics]\n{body}{rest}")
            out = Path(tmp) / "out"
            argv = ["run", str(spec), "--mode", "physics", "--duration", "0.05", "--quiet",
                    "--no-plots", "--out", str(out)]  # fmt: skip
            if (
                qpik_main("physics", ["validate", str(spec)]) != 0
                or qpik_main("physics", argv) == 2
            ):
                TALLY[("physics", "refused")] += 1
                return
            _finite_outputs(out)
        TALLY[("physics", "accepted")] += 1

    case()


WALK = {
    "steps": st.one_of(st.integers(1, 4), st.sampled_from([0, -1, 1000, 1001])),
    "step_length": st.one_of(st.floats(-0.2, 0.2), st.sampled_from([-1.0, 1.0, 1.5])),
    "turn": st.one_of(st.floats(-20, 20), st.sampled_from([-45.0, 45.0, 90.0])),
    "lateral": st.one_of(st.floats(-0.05, 0.05), st.sampled_from([0.5, -3.0])),
    "step_height": st.one_of(st.floats(0.0, 0.1), st.sampled_from([0.0, 2.0, -0.01])),
    "single_support": st.one_of(st.floats(0.3, 1.0), st.sampled_from([0.0, 1e-3, 100.0])),
    "double_support": st.one_of(st.floats(0.1, 0.5), st.sampled_from([0.0, 1e-3, 100.0])),
    "com_height": st.one_of(st.floats(0.5, 0.7), st.sampled_from([0.0, 0.1, 5.0])),
    "feet": st.sampled_from([["left_foot", "right_foot"], ["right_foot", "left_foot"],
                             ["left_foot", "left_foot"], ["com", "right_foot"], ["left_foot"]]),
    "pelvis": st.sampled_from([["pelvis", "torso"], "pelvis", [], ["nope"], "left_foot"]),
    "com": st.sampled_from(["com", "pelvis", "nope"]),
}  # fmt: skip


@pytest.mark.parametrize("level", _LEVELS)
def test_walk_plans(level: int, tmp_path: Path) -> None:
    """``humanoid_walk``'s ``[walk]`` keys redrawn: refused in one line, or the whole
    walk (the duration the plan needs) in kinematic mode with finite outputs."""
    text = shipped_specs()["humanoid_walk"].read_text()
    head, rest = text.split("[walk]\n", 1)
    walk_body, after = rest.split("\n[walk.acceptance]", 1)
    plain = {ln.split("=")[0].strip(): ln for ln in walk_body.splitlines() if "=" in ln}

    @fuzz_settings("walk", level)
    @given(st.data())
    def case(data: st.DataObject) -> None:
        keys = data.draw(
            st.lists(st.sampled_from(sorted(WALK)), min_size=1, max_size=4, unique=True)
        )
        lines = dict(plain)
        for key in keys:
            value = data.draw(
                st.one_of(WALK[key], toml_scalars())
                if data.draw(st.integers(0, 4)) == 0
                else WALK[key]
            )
            lines[key] = f"{key} = {toml(value)}"
        spec_text = f"{head}[walk]\n" + "\n".join(lines.values()) + "\n\n[walk.acceptance]" + after
        with tempfile.TemporaryDirectory(prefix="qw", dir=tmp_path) as tmp:
            spec = Path(tmp) / "w.toml"
            spec.write_text(spec_text.replace("duration = 13.0", "duration = 600.0"))
            if qpik_main("walk", ["validate", str(spec)]) != 0:
                TALLY[("walk", "refused")] += 1
                return
            # The plan's own length: the error names it; run exactly that long.
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                cli.main(["run", str(spec), "--duration", "0.01", "--quiet", "--out", tmp])
            needed = err.getvalue().split("shorter than the walk (", 1)[-1].split(" s", 1)[0]
            duration = str(min(float(needed), 30.0)) if needed.replace(".", "").isdigit() else "5.0"
            out = Path(tmp) / "out"
            code = qpik_main("walk", ["run", str(spec), "--duration", duration, "--quiet",
                                      "--no-plots", "--out", str(out)])  # fmt: skip
            if code == 2:
                TALLY[("walk", "refused")] += 1
                return
            _finite_outputs(out)
        TALLY[("walk", "accepted")] += 1

    case()


_FOUND = {
    "dt NaN (was a ValueError from round)": {"dt": math.nan},
    "dt 1e6 (was a hang: 5e8 physics steps a tick)": {"dt": 1e6},
    "dt -1 (was accepted as one step)": {"dt": -1.0},
    "dt a string (was a TypeError)": {"dt": "0.01"},
    "q0 NaN (was accepted: MuJoCo reset the state)": {"q0": "nan"},
    "q0 short (was a numpy broadcast error)": {"q0": "short"},
    "bandwidth NaN on servos (was accepted unchecked)": {"bandwidth": math.nan},
    "gravity_compensation 'yes' (was accepted as on)": {"gravity_compensation": "yes"},
    "supports [1] (was an AttributeError)": {"supports": [1]},
    "kp table value a string (was a ValueError)": {"kp": {"joint1": "x"}},
    "kp 1e300 (overflowed kp * error + kd * qdot)": {"kp": 1e300},
}


@pytest.mark.parametrize("case", list(_FOUND), ids=list(_FOUND))
def test_what_the_plant_fuzzer_found_is_refused_in_one_line(case: str) -> None:
    robot, scene, q0, _ = plant_case("motor_panda")
    args: dict[str, Any] = {"dt": 0.01, **_FOUND[case]}
    start = {"nan": np.full(len(q0), np.nan), "short": q0[:-1]}.get(args.pop("q0", ""), q0)
    with pytest.raises(qpik.InvalidInput) as err:
        PhysicsPlant(robot, copy.deepcopy(scene), start, **args)
    assert "\n" not in str(err.value)
    assert len(str(err.value)) <= LINE_LIMIT
