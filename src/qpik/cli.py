"""The ``qpik`` command line.

Each subcommand lives in a small ``_cmd_<name>`` function registered in ``_COMMANDS``;
``main`` parses arguments, runs the command and maps qpik errors to exit code 2 with a
one-line message (never a traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from ._errors import QpikError

# name -> (help, configure(parser), run(args) -> exit code)
_COMMANDS: dict[
    str, tuple[str, Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]]
] = {}


def command(
    name: str, help: str
) -> Callable[[Callable[[argparse.Namespace], int]], Callable[[argparse.Namespace], int]]:
    """Register ``fn`` as subcommand ``name``; ``fn.configure`` (optional) adds arguments."""

    def deco(fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
        configure = getattr(fn, "configure", lambda p: None)
        _COMMANDS[name] = (help, configure, fn)
        return fn

    return deco


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="qpik",
        description=(
            "QP-based differential inverse kinematics on MuJoCo models. "
            "Run experiment specs (tasks/*.toml) headless, validate them, list shipped robots."
        ),
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"qpik {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (help_text, configure, _) in _COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        configure(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    _load_commands()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 0
    _, _, run = _COMMANDS[args.command]
    try:
        return run(args)
    except QpikError as err:
        print(f"qpik {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("qpik: interrupted", file=sys.stderr)
        return 130


def _load_commands() -> None:
    """Import the modules that register subcommands."""
    from . import _cli_commands  # noqa: F401
