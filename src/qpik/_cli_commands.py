"""Subcommands of the ``qpik`` CLI (registered with :func:`qpik.cli.command`)."""

from __future__ import annotations

import argparse

from .cli import command


def _table(header: list[str], rows: list[list[str]]) -> str:
    """Left-aligned plain-text table (stable for pipes and tests, unlike a rich table)."""
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(header), rule, *(line(r) for r in rows)])


@command("models", "List the shipped robot models (dimensions, frames, feet, keyframes).")
def _cmd_models(args: argparse.Namespace) -> int:
    from ._models import load_robot, shipped_models

    rows = []
    for name in shipped_models():
        robot = load_robot(name)
        keys = [f"{k}*" if k == robot.default_keyframe else k for k in robot.keyframes]
        rows.append(
            [
                name,
                str(robot.nq),
                str(robot.nv),
                str(robot.nu),
                ", ".join(robot.end_effectors) or "-",
                ", ".join(robot.feet) or "-",
                ", ".join(keys) or "-",
                robot.metadata.description,
            ]
        )
    header = ["model", "nq", "nv", "nu", "end effectors", "feet", "keyframes", "description"]
    print(_table(header, rows))
    print("\n* default keyframe. Load one with qpik.load_robot(name); frames are MuJoCo sites.")
    return 0
