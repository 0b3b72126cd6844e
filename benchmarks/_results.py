"""Write one benchmark's section of ``benchmarks/RESULTS.md`` (between HTML markers)."""

from __future__ import annotations

from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"


def write_section(key: str, text: str) -> None:
    """Replace the section between ``<!-- key -->`` and ``<!-- /key -->`` (or append it)."""
    start, end = f"<!-- {key} -->", f"<!-- /{key} -->"
    body = RESULTS.read_text() if RESULTS.exists() else "# Benchmark results\n"
    block = f"{start}\n{text.rstrip()}\n{end}\n"
    if start in body and end in body:
        pre, rest = body.split(start, 1)
        _, post = rest.split(end, 1)
        body = pre + block + post.lstrip("\n")
    else:
        body = body.rstrip("\n") + "\n\n" + block
    RESULTS.write_text(body)


def version(package: str) -> str:
    """The installed version of ``package``, or ``"not installed"``."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as _version

    try:
        return _version(package)
    except PackageNotFoundError:
        return "not installed"


def versions(*packages: str) -> str:
    """``"Python 3.x; qpik v, mujoco v, numpy v, <package> v, ..."`` for a results header."""
    import platform

    import mujoco
    import numpy as np

    import qpik

    base = [f"qpik {qpik.__version__}", f"mujoco {mujoco.__version__}", f"numpy {np.__version__}"]
    return f"Python {platform.python_version()}; " + ", ".join(
        base + [f"{p} {version(p)}" for p in packages]
    )
