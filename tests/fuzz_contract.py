"""The contract every fuzzer of the command line checks (tests/experiment/test_fuzz_*.py):
a case answers within its time budget, ``qpik`` exits 0, 1 or 2 without a traceback, and an
exit 2 is one line of at most :data:`LINE_LIMIT` characters."""

from __future__ import annotations

import contextlib
import io
import signal
from collections.abc import Iterator
from typing import Any

from qpik import cli

LINE_LIMIT = 300
"""[characters] The longest line an error may print."""


class Hang(BaseException):
    """A case exceeded its time budget (BaseException: nothing in qpik may swallow it)."""


@contextlib.contextmanager
def time_budget(seconds: float) -> Iterator[None]:
    """Raise :class:`Hang` in the block after ``seconds`` [s] (SIGALRM, main thread)."""

    def on_alarm(signum: int, frame: Any) -> None:
        raise Hang(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def qpik_exit(argv: list[str], *, budget: float) -> tuple[int, str]:
    """``qpik argv`` in-process within ``budget`` [s]: its exit code and standard error,
    the contract checked (0, 1 or 2; no traceback; exit 2 one line; an error's lines
    not too long)."""
    err = io.StringIO()
    with (
        time_budget(budget),
        contextlib.redirect_stdout(io.StringIO()),
        contextlib.redirect_stderr(err),
    ):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse usage errors
            code = exc.code if isinstance(exc.code, int) else 2
    text = err.getvalue()
    lines = text.splitlines()
    assert code in (0, 1, 2), (code, text)
    assert "Traceback" not in text, text
    if code == 2:
        assert len(lines) == 1, text
    if code in (1, 2):
        assert all(len(line) <= LINE_LIMIT for line in lines), text[:400]
    return code, text
