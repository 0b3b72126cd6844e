"""The ``qpik retarget`` verb: its arguments and its run (registered in ``qpik.cli``)."""

from __future__ import annotations

import argparse

from .._errors import InvalidInput


def configure(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``qpik retarget``."""
    p.add_argument("motion", metavar="MOTION", help="a .bvh file or a keypoint .npz file")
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


def run(args: argparse.Namespace) -> int:
    """Run ``qpik retarget``: retarget, write the files, print a summary; exit code."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from . import retarget, write_outputs

    if args.iterations is not None and args.iterations < 1:
        raise InvalidInput(f"--iterations must be at least 1, got {args.iterations}")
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
            args.motion,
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
