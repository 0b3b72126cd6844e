"""The ``qpik`` command line (one module: the registry, the subcommands, ``main``).

Each subcommand is a small ``_cmd_<name>`` function registered with ``@command``;
``main`` parses arguments, runs the command and maps qpik errors to exit code 2 with a
one-line message (never a traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NoReturn

from ._errors import InvalidInput, QpikError, shorten
from .viewer import _playback

_Run = Callable[[argparse.Namespace], int]
_Configure = Callable[[argparse.ArgumentParser], None]


@dataclass(frozen=True)
class _Command:
    """One subcommand: its help line, what adds its arguments, and what runs it."""

    help: str
    configure: _Configure
    run: _Run


_COMMANDS: dict[str, _Command] = {}


def command(name: str, help: str, *, configure: _Configure | None = None) -> Callable[[_Run], _Run]:
    """Register the decorated ``run(args) -> exit code`` as subcommand ``name``;
    ``configure(parser)`` adds its arguments."""

    def deco(fn: _Run) -> _Run:
        _COMMANDS[name] = _Command(help, configure or (lambda p: None), fn)
        return fn

    return deco


def _configure_models(p: argparse.ArgumentParser) -> None:
    p.description = (
        "Without NAME: the shipped robots, one line each (sizes, end effectors, feet, "
        "keyframes) and their descriptions. With NAME (a shipped model or an MJCF path): "
        "that robot's frames (sites, bodies, their roles), its joints with position and "
        "velocity limits, and its keyframes (* the default one)."
    )
    p.add_argument(
        "name", metavar="NAME", nargs="?", default=None, help="a shipped model or an MJCF path"
    )


@command(
    "models",
    "List the shipped robots, or one robot's frames, joints and keyframes.",
    configure=_configure_models,
)
def _cmd_models(args: argparse.Namespace) -> int:
    from .model._describe import describe_robot, models_table
    from .model.robot import load_robot, shipped_models

    if args.name is not None:
        print(describe_robot(load_robot(args.name)))
    else:
        print(models_table([load_robot(name) for name in shipped_models()]))
    return 0


# ----------------------------------------------------------------------------------------
# qpik run / validate / specs (experiment specs)
# ----------------------------------------------------------------------------------------


def _configure_run(p: argparse.ArgumentParser) -> None:
    p.description = (
        "Run an experiment spec headless: tick the controller for the spec's duration, "
        "write metrics.json, timeseries.npz and PNG plots into the run directory, print a "
        "summary table, and exit with 1 when an acceptance criterion fails (2 for spec or "
        "usage errors)."
    )
    p.add_argument(
        "spec", metavar="SPEC", help="spec file (tasks/*.toml) or the name of a shipped spec"
    )
    p.add_argument(
        "--out", metavar="DIR", default=None, help="run directory (default: runs/<spec name>)"
    )
    from .experiment.specfile import Mode
    from .ik.backends.registry import backend_names

    p.add_argument(
        "--mode",
        choices=[m.value for m in Mode],
        default=None,
        help="kinematic: pure IK; physics: MuJoCo simulation with position actuators, "
        "closed loop on the measured state (default: the spec's mode)",
    )
    p.add_argument(
        "--solver",
        metavar="NAME",
        default=None,
        help="QP backend overriding the spec's: one of "
        + ", ".join(backend_names())
        + " (or a name given to qpik.register_backend)",
    )
    p.add_argument(
        "--duration",
        metavar="S",
        type=float,
        default=None,
        help="run length in seconds overriding the spec's",
    )
    p.add_argument(
        "--video",
        action="store_true",
        help="also render video.mp4 offscreen (needs pip install 'qpik[video]'; refused "
        "before the run when it cannot be made)",
    )
    p.add_argument(
        "--no-plots", action="store_true", help="no PNG plots (metrics and time series only)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary table")


@command(
    "run", help="run an experiment spec and check its acceptance criteria", configure=_configure_run
)
def _cmd_run(args: argparse.Namespace) -> int:
    from .experiment.loop import run

    result = run(
        args.spec,
        out=args.out,
        mode=args.mode,
        solver=args.solver,
        duration=args.duration,
        video=args.video,
        progress=not args.quiet,
        plots=not args.no_plots,
    )
    if result.passed:
        return 0
    # The failures that say why (a fall, an unstable simulation) first: the line is cut.
    failures = sorted(result.failures, key=lambda c: not c.reason)
    failed = "; ".join(c.describe() for c in failures)
    print(shorten(f"qpik run: acceptance failed: {failed}"), file=sys.stderr)
    return 1


def _configure_serve(p: argparse.ArgumentParser) -> None:
    p.description = (
        "Serve an experiment spec to a web browser (viser; pip install 'qpik[viewer]'): the "
        "robot drawn from its MJCF geoms and updated every control tick in real time, a "
        "gizmo per frame-task target and a point gizmo for a CoM target (dragging holds "
        "that task's target; a button puts it back on its trajectory), start / pause / "
        "step / reset, live task errors and tick times, the status with the last fault, "
        "and sliders for task costs and gains. Binds to loopback unless --host says "
        "otherwise. Stop with Ctrl-C."
    )
    p.add_argument(
        "spec", nargs="?", metavar="SPEC", help="spec file or shipped spec (or --motion)"
    )
    _playback.configure(p)
    p.add_argument(
        "--port", type=int, default=8080, help="TCP port (default 8080; 0: any free port)"
    )
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind (default 127.0.0.1, this machine only; 0.0.0.0 serves every "
        "network interface, and then a browser needs the control token to change anything)",
    )
    p.add_argument(
        "--token",
        default=None,
        help="the control token browsers must enter to change anything (default: none on "
        "loopback, a random one printed at start on any other address)",
    )
    p.add_argument(
        "--read-only", action="store_true", help="browsers can watch but not change anything"
    )
    from .experiment.specfile import Mode

    p.add_argument(
        "--mode",
        choices=[m.value for m in Mode],
        default=None,
        help="kinematic or physics (default: the spec's mode)",
    )
    p.add_argument(
        "--solver", metavar="NAME", default=None, help="QP backend overriding the spec's"
    )
    p.add_argument("--paused", action="store_true", help="start paused (press Start or Step)")


@command(
    "serve",
    help="serve a spec to a web browser: drag targets, watch the task errors live",
    configure=_configure_serve,
)
def _cmd_serve(args: argparse.Namespace) -> int:
    from .viewer import serve

    if args.motion is not None or args.spec is None:
        return _playback.run(args)
    try:
        serve(
            args.spec,
            port=args.port,
            host=args.host,
            mode=args.mode,
            solver=args.solver,
            autostart=not args.paused,
            token=args.token,
            read_only=args.read_only,
        )
    except KeyboardInterrupt:  # the usual way to stop a server
        print("qpik serve: stopped", file=sys.stderr)
    return 0


def _configure_validate(p: argparse.ArgumentParser) -> None:
    p.description = (
        "Check spec files without running them: every key, type and range, the model and "
        "its frames, joints and keyframes, the solver and its settings, and that the "
        "controller (and the simulation, for physics mode) can be built. Prints one line "
        "per spec; exits with 2 if any spec is invalid."
    )
    p.add_argument("specs", metavar="SPEC", nargs="+", help="spec files or shipped spec names")


@command(
    "validate", help="check spec files strictly without running them", configure=_configure_validate
)
def _cmd_validate(args: argparse.Namespace) -> int:
    from .experiment.loop import validate

    status = 0
    for path in args.specs:
        try:
            spec = validate(path)
        except QpikError as err:
            print(shorten(f"qpik validate: error: {err}"), file=sys.stderr)
            status = 2
            continue
        modes = ", ".join(m.value for m in spec.modes)
        print(f"ok  {shorten(path, 120)}  ({len(spec.tasks)} tasks; modes: {modes})")
    return status


def _configure_specs(p: argparse.ArgumentParser) -> None:
    p.description = (
        "List the experiment specs shipped with qpik: name, one-line description, robot "
        "model and the modes each supports. Run one with 'qpik run NAME', check one with "
        "'qpik validate NAME'; copy a file from the list as a starting point for your own."
    )


@command("specs", help="list the shipped experiment specs", configure=_configure_specs)
def _cmd_specs(args: argparse.Namespace) -> int:
    from .experiment.specfile import load_spec, shipped_specs

    specs = shipped_specs()
    if not specs:
        print("no shipped specs found")
        return 0
    width = max(len(n) for n in specs)
    for name, path in specs.items():
        try:
            spec = load_spec(path, check_model=False)
            modes = "/".join(m.value for m in spec.modes)
            line = f"{spec.description} [{spec.model}; {modes}]"
        except QpikError as err:
            line = f"(invalid: {err})"
        print(f"{name:<{width}}  {line}")
    return 0


# ----------------------------------------------------------------------------------------
# qpik sweep (specs x a parameter grid)
# ----------------------------------------------------------------------------------------


def _configure_sweep(p: argparse.ArgumentParser) -> None:
    p.description = (
        "Run specs at every point of a parameter grid (the Cartesian product of the --grid "
        "options), each point a normal run directory DIR/runs/<id> with its resolved "
        "spec.toml, on a local process pool (default: one worker per core) or Ray. Writes "
        "DIR/sweep.csv (and sweep.parquet with pyarrow): a row per run with the grid "
        "values, every acceptance criterion, the headline metrics, wall time and host; "
        "DIR/plots/<key>.png. Every point is checked like a spec file before anything "
        "runs. The same command again resumes (finished runs are kept). Exit codes: 0 "
        "every run passed, 1 a run failed acceptance, 3 a run raised (its row has the "
        "message), 2 usage, spec or grid errors (nothing ran), 130 interrupted (the "
        "finished rows are written). See docs/sweeps.md."
    )
    p.add_argument(
        "specs", metavar="SPEC", nargs="+", help="spec files (tasks/*.toml) or shipped names"
    )
    p.add_argument(
        "--grid",
        metavar="KEY=V1,V2,...",
        action="append",
        default=[],
        help="a grid dimension: a dotted key of the spec (run.rate, solver.name, "
        "tasks.<name>.position_cost, limits.velocity.scale, ...) and its values as TOML "
        "(a bare word is a string); repeat for more dimensions",
    )
    p.add_argument("--repeat", metavar="N", type=int, default=1, help="runs per grid point")
    p.add_argument(
        "--workers",
        metavar="N",
        type=int,
        default=None,
        help="local worker processes (default: the cores; 0: in this process); with "
        "--ray local, the local cluster's CPUs",
    )
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        nargs="?",
        const="local",
        default=None,
        help="run on Ray (pip install 'qpik[ray]'): 'local' (the default when ADDRESS is "
        "omitted) starts a local cluster; HOST:PORT, ray://HOST:PORT or 'auto' joins one",
    )
    from .experiment.specfile import Mode

    p.add_argument(
        "--mode", choices=[m.value for m in Mode], default=None, help="mode of every run"
    )
    p.add_argument(
        "--duration", metavar="S", type=float, default=None, help="run length [s] of every run"
    )
    p.add_argument("--out", metavar="DIR", required=True, help="sweep directory")
    p.add_argument("--no-run-plots", action="store_true", help="no PNG plots per run (faster)")
    p.add_argument("--fresh", action="store_true", help="run every point again (do not resume)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary table")


@command(
    "sweep",
    help="run specs over a parameter grid on a process pool or Ray",
    configure=_configure_sweep,
)
def _cmd_sweep(args: argparse.Namespace) -> int:
    from .experiment.sweep import RunStatus, sweep

    result = sweep(
        args.specs,
        args.grid,
        out=args.out,
        repeat=args.repeat,
        workers=args.workers,
        ray=args.ray,
        mode=args.mode,
        duration=args.duration,
        run_plots=not args.no_run_plots,
        resume=not args.fresh,
        progress=not args.quiet,
    )
    if result.exit_code:
        bad = [r for r in result.rows if r.get("status") != RunStatus.PASSED.value]
        first = bad[0]
        failed = [k[5:] for k, v in first.items() if k.startswith("pass:") and v is False]
        why = first.get("error") or "acceptance failed: " + ", ".join(failed)
        print(
            shorten(
                f"qpik sweep: {len(bad)} of {len(result.rows)} runs did not pass; first: "
                f"{first['run_id']}: {why}"
            ),
            file=sys.stderr,
        )
    return result.exit_code


# ----------------------------------------------------------------------------------------
# qpik ik (one pose, to convergence)
# ----------------------------------------------------------------------------------------


def _configure_ik(p: argparse.ArgumentParser) -> None:
    p.description = (
        "Solve inverse kinematics for one pose to convergence (qpik.solve_pose): joint "
        "limits are hard bounds, random restarts when a search stalls. Prints the result "
        "and each joint's q; exits with 1 when the pose is not reached within the "
        "tolerances (the best configuration found is printed all the same) or the target "
        "is out of reach (farther from the arm's base than the sum of its link offsets: "
        "no search), 2 for usage errors."
    )
    p.add_argument("model", metavar="MODEL", help="a shipped model name or an MJCF path")
    p.add_argument(
        "--frame", required=True, metavar="F", help="site, body or geom to place (by name)"
    )
    p.add_argument(
        "--pose",
        required=True,
        metavar="x,y,z[,qw,qx,qy,qz]",
        help="world position [m], optionally with a unit quaternion (w first); three "
        "numbers: position only",
    )
    from .ik.solve.pose import Method

    p.add_argument(
        "--method",
        choices=[m.value for m in Method],
        default=Method.LM.value,
        help="lm: Levenberg-Marquardt (default), dls: damped least squares, nr: Newton-Raphson",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random restarts")
    p.add_argument(
        "--time-limit", metavar="S", type=float, default=1.0, help="time budget [s] (default 1)"
    )


def _parse_pose(text: str) -> list[float]:
    from ._errors import InvalidInput

    parts = [t.strip() for t in text.split(",")]
    try:
        values = [float(t) for t in parts]
    except ValueError:
        raise InvalidInput(f"--pose: expected numbers separated by commas, got {text!r}") from None
    if len(values) not in (3, 7):
        raise InvalidInput(
            f"--pose: expected 3 or 7 numbers (x,y,z[,qw,qx,qy,qz]), got {len(values)}"
        )
    return values


@command("ik", help="solve inverse kinematics for one frame pose", configure=_configure_ik)
def _cmd_ik(args: argparse.Namespace) -> int:
    import mink
    import numpy as np

    from .ik.solve.pose import solve_pose
    from .kinematics._reach import out_of_reach
    from .model._describe import joint_values
    from .model.robot import load_model

    values = _parse_pose(args.pose)
    model = load_model(args.model)
    reason = out_of_reach(model, args.frame, np.array(values[:3]))
    if reason is not None:
        print(shorten(f"qpik ik: {reason}"), file=sys.stderr)
        return 1
    if len(values) == 3:
        target: object = np.array(values)
    else:
        # wxyz_xyz: the quaternion's norm is checked (a zero one is an error) in solve_pose.
        target = mink.SE3(np.array(values[3:] + values[:3]))
    result = solve_pose(
        model,
        {args.frame: target},
        method=args.method,
        seed=args.seed,
        time_limit=args.time_limit,
    )
    print(
        f"success: {result.success}\n"
        f"position error: {result.position_error:.3g} m\n"
        f"orientation error: {result.orientation_error:.3g} rad\n"
        f"iterations: {result.iterations}  restarts: {result.restarts}  "
        f"time: {result.time * 1e3:.2f} ms\n"
        f"message: {result.message}"
    )
    print(joint_values(model, result.q))
    return 0 if result.success else 1


# ----------------------------------------------------------------------------------------
# qpik dh / workspace (kinematics)
# ----------------------------------------------------------------------------------------


def _configure_dh(p: argparse.ArgumentParser) -> None:
    p.description = (
        "Write the MJCF model of a DH table (TOML, layout in docs/kinematics.md): a body and "
        "joint per row with its limits, a site per DH frame (frame0..frameN) and a tool "
        "site, capsule links with inertias from their geometry, a position actuator per "
        "joint. The model compiles and qpik.Controller drives it directly."
    )
    p.add_argument(
        "table",
        metavar="TABLE",
        help="DH table file (.toml) or a shipped table's name (panda, ur5e)",
    )
    p.add_argument("--out", metavar="FILE", required=True, help="MJCF file to write")


@command("dh", help="write the MJCF model of a DH table", configure=_configure_dh)
def _cmd_dh(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .kinematics import dh_model, dh_to_mjcf, load_dh_table

    table = load_dh_table(args.table)
    xml = dh_to_mjcf(table)
    model = dh_model(table)  # compiles: what is written is a valid model
    out = Path(args.out)
    if out.is_dir():
        raise InvalidInput(f"--out {str(out)!r} is a directory, expected a file name")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(xml)
    except OSError as err:
        raise InvalidInput(f"cannot write {str(out)!r}: {err.strerror or err}") from err
    kinds = "".join("R" if link.revolute else "P" for link in table.links)
    print(
        f"wrote {out}: {table.name}, {table.n} joints ({kinds}), {table.convention.value} DH; "
        f"sites frame0..frame{table.n} and tool; nq = {model.nq}"
    )
    return 0


def _configure_workspace(p: argparse.ArgumentParser) -> None:
    p.description = (
        "Monte-Carlo workspace analysis: sample joint space uniformly within the joint "
        "limits, then estimate the reachable area (planar arms, m^2) or volume (m^3) on a "
        "voxel grid, the dexterous part (orientation coverage per voxel) and the "
        "manipulability over the workspace. Writes workspace.json, manipulability.png and "
        "dexterity.png into DIR."
    )
    p.add_argument(
        "model",
        metavar="MODEL",
        help="shipped model name, MJCF path, or a DH table (.toml, sampled vectorised)",
    )
    p.add_argument(
        "--frame",
        metavar="F",
        default=None,
        help="frame to sample (default: the model's first end effector; 'tool' for a table)",
    )
    from .model.frames import FRAME_KINDS, FrameKind

    p.add_argument(
        "--kind", choices=FRAME_KINDS, default=FrameKind.SITE.value, help="frame kind (MJCF)"
    )
    p.add_argument(
        "--samples", metavar="N", type=int, default=100_000, help="joint samples (default 100000)"
    )
    p.add_argument("--seed", metavar="S", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--full-range",
        action="store_true",
        help="sample revolute joints over [-pi, pi] instead of their limits",
    )
    p.add_argument("--out", metavar="DIR", required=True, help="output directory")
    p.add_argument("--no-plots", action="store_true", help="write workspace.json only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


_MAX_SAMPLES = 20_000_000
"""Largest ``qpik workspace --samples`` (the samples are kept in memory)."""


@command(
    "workspace", help="estimate a model's workspace by sampling", configure=_configure_workspace
)
def _cmd_workspace(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from .kinematics import (
        check_out_dir,
        estimate_workspace,
        load_dh_table,
        sample_dh_workspace,
        sample_model_workspace,
        write_workspace,
    )
    from .model.robot import load_robot

    if not 10 <= args.samples <= _MAX_SAMPLES:
        raise InvalidInput(
            f"--samples must be between 10 and {_MAX_SAMPLES} (about 150 bytes of memory "
            f"each), got {args.samples}"
        )
    check_out_dir(args.out)
    console = Console(stderr=True)
    with Progress(
        BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=console, disable=args.quiet
    ) as bar:
        job = bar.add_task("samples", total=args.samples)

        def progress(done: int, total: int) -> None:
            bar.update(job, completed=done)

        if str(args.model).lower().endswith(".toml"):
            samples = sample_dh_workspace(
                load_dh_table(args.model),
                samples=args.samples,
                frame=args.frame or "tool",
                full_range=args.full_range,
                seed=args.seed,
                progress=progress,
            )
        else:
            robot = load_robot(args.model)
            frame = args.frame or (robot.end_effectors[0] if robot.end_effectors else None)
            if frame is None:
                raise InvalidInput(
                    f"{robot.name} names no end effector; give --frame (sites: "
                    f"{', '.join(robot.sites) or 'none'})"
                )
            samples = sample_model_workspace(
                robot.model,
                frame,
                samples=args.samples,
                kind=args.kind,
                full_range=args.full_range,
                seed=args.seed,
                progress=progress,
                name=robot.name,
            )
    est = estimate_workspace(samples)
    files = write_workspace(args.out, samples, est, plots=not args.no_plots)
    what = "area" if est.planar else "volume"
    w = est.manipulability
    print(
        f"{samples.source} {samples.frame}: {len(samples.points)} samples in "
        f"{samples.seconds:.2f} s\n"
        f"{what} {est.measure:.6g} {est.unit} (2 M(h) - M(2h), voxel h {est.voxel_size:.4g} m)\n"
        f"  raw {est.measure_raw:.6g} {est.unit} = M(h): {est.voxels} occupied voxels counted "
        "whole, too much by those the boundary cuts\n"
        f"dexterous {what} {est.dexterous_measure:.6g} {est.unit}: where a "
        f"{est.dexterity_voxel_size:.4g} m voxel reaches >= {est.dexterity_threshold:.0%} of "
        f"{est.orientation_bins} orientation bins\n"
        f"manipulability min {w.min():.4g}, mean {w.mean():.4g}, max {w.max():.4g}\n"
        f"wrote {', '.join(str(f) for f in files.values())}"
    )
    return 0


def _configure_retarget(p: argparse.ArgumentParser) -> None:
    from .retarget._command import configure

    configure(p)


@command(
    "retarget",
    help="retarget a human motion (BVH or keypoints) onto a robot, contact-aware",
    configure=_configure_retarget,
)
def _cmd_retarget(args: argparse.Namespace) -> int:
    from .retarget._command import run

    return run(args)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (exit 2), like qpik's own."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, shorten(f"{self.prog}: error: {message} (see '{self.prog} --help')") + "\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="qpik",
        description=(
            "QP-based differential inverse kinematics on MuJoCo models. "
            "Run experiment specs (tasks/*.toml) headless, validate them, list shipped robots, "
            "solve one pose; DH tables to MJCF and workspace analysis."
        ),
    )
    from ._version import __version__

    parser.add_argument("--version", action="version", version=f"qpik {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, cmd in _COMMANDS.items():
        p = sub.add_parser(name, help=cmd.help, description=cmd.help)
        cmd.configure(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 0
    try:
        return _COMMANDS[args.command].run(args)
    except QpikError as err:
        print(shorten(f"qpik {args.command}: error: {err}"), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("qpik: interrupted", file=sys.stderr)
        return 130
