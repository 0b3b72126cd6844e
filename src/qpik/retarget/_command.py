"""The ``qpik retarget`` verb: its arguments and its run (registered in ``qpik.cli``).

One motion file: retarget it into ``--out``. Several files or a folder: a batch on the
sweep executors (:mod:`._batch`), one row per motion in ``--out/retarget.csv``; exit 0
when every motion was retargeted, 3 when one failed (its row has the message).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .._errors import InvalidInput


def configure(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``qpik retarget``."""
    p.add_argument(
        "motion",
        metavar="MOTION",
        nargs="+",
        help="a .bvh file or a keypoint .npz file; several files or folders: a batch",
    )
    p.add_argument("--robot", metavar="NAME|MJCF", required=True, help="shipped robot or MJCF")
    p.add_argument(
        "--map",
        metavar="MAP",
        required=True,
        help="retargeting map: a .toml file, or the name of one shipped with the robot "
        "(cmu_upleg, cmu_hipknee)",
    )
    p.add_argument("--out", metavar="DIR", required=True, help="output directory")
    p.add_argument("--up", choices=["auto", "y", "z"], default="auto", help="BVH up axis")
    p.add_argument(
        "--unit", choices=["auto", "m", "cm", "mm", "in"], default="auto", help="BVH length unit"
    )
    p.add_argument(
        "--iterations",
        metavar="N",
        type=int,
        default=None,
        help="controller ticks per frame (default: enough for at least 120 ticks/s)",
    )
    p.add_argument("--video", action="store_true", help="also write motion.mp4 (needs imageio)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    batch = p.add_argument_group("many motions (several files or a folder)")
    batch.add_argument(
        "--workers",
        metavar="N",
        type=int,
        default=None,
        help="local worker processes (default: the cores; 0: in this process); with "
        "--ray local, the local cluster's CPUs",
    )
    batch.add_argument(
        "--ray",
        metavar="ADDRESS",
        nargs="?",
        const="local",
        default=None,
        help="run on Ray (pip install 'qpik[ray]'): 'local' (the default) starts a local "
        "cluster; HOST:PORT, ray://HOST:PORT or 'auto' joins one",
    )
    batch.add_argument("--fresh", action="store_true", help="redo every motion (no resume)")
    batch.add_argument("--no-plots", action="store_true", help="no PNG plots per motion")


def run(args: argparse.Namespace) -> int:
    """Run ``qpik retarget``: retarget, write the files, print a summary; exit code."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from . import retarget, write_outputs

    if args.iterations is not None and args.iterations < 1:
        raise InvalidInput(f"--iterations must be at least 1, got {args.iterations}")
    if len(args.motion) > 1 or Path(args.motion[0]).is_dir():
        return _run_many(args)
    with Progress(
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        disable=args.quiet,
    ) as bar:
        job = bar.add_task("frames", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(job, completed=done, total=total)

        result = retarget(
            args.motion[0],
            args.robot,
            args.map,
            up=args.up,
            unit=args.unit,
            iterations=args.iterations,
            progress=progress,
        )
    files = write_outputs(result, args.out, video=args.video)
    m = result.metrics
    print(
        f"{m['frames']} frames at {m['fps']:.4g} Hz, {m['frames_per_second']:.0f} frames/s; "
        f"scale {m['scale']:.4g}; keypoint rms {100 * m['keypoint_rms_mean']:.2f} cm (mean); "
        f"stance skating max {100 * m['stance_skating']['max']:.3f} cm/s; floor penetration "
        f"{1000 * m['floor_penetration']['max']:.2f} mm; limit violations "
        f"{m['joint_limit_violations']['count']}; sign changes "
        f"{m['command_sign_changes_per_s']['max']:.2f}/s max\n"
        f"wrote {', '.join(str(f) for f in files)}"
    )
    return 0


def _run_many(args: argparse.Namespace) -> int:
    """``qpik retarget FILES|FOLDER...``: the batch, its progress, its summary."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from ._batch import OK, plan, retarget_many

    if args.video:
        raise InvalidInput("--video is for one motion (a batch writes no videos)")
    total = len(plan(args.motion, args.robot, args.map, out=Path(args.out)))
    with Progress(
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        disable=args.quiet,
    ) as bar:
        job = bar.add_task("motions", total=total)

        def on_row(row: dict[str, Any]) -> None:
            bar.advance(job)

        result = retarget_many(
            args.motion,
            args.robot,
            args.map,
            out=args.out,
            workers=args.workers,
            ray=args.ray,
            fresh=args.fresh,
            up=args.up,
            unit=args.unit,
            iterations=args.iterations,
            plots=not args.no_plots,
            on_row=on_row,
        )
    failed = [r for r in result.rows if r.get("status") != OK]
    resumed = f" ({result.resumed} from an earlier run)" if result.resumed else ""
    print(
        f"{len(result.rows)} motions{resumed}: {len(result.rows) - len(failed)} retargeted, "
        f"{len(failed)} failed; table {result.table}"
    )
    for r in failed[:10]:
        print(f"  {Path(str(r['motion'])).name}: {r['error']}")
    return 3 if failed else 0
