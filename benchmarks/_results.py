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
