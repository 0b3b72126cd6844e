"""Experiment sweeps: specs x a parameter grid on a local process pool or Ray
(``docs/sweeps.md``).

- :mod:`._grid`: ``KEY=V1,V2`` parsing, overrides on the spec's TOML, every point re-read
  by the spec reader before anything runs, the resolved spec written back as TOML;
- :mod:`._runner`: one run (the one run loop) -> one row; a run that raises is a row;
- :mod:`._executors`: this process, a spawned process pool, Ray tasks;
- :mod:`._results`: ``sweep.csv`` / ``sweep.parquet``, plots, the summary table;
- :mod:`._sweep`: :func:`sweep`, :class:`SweepResult`, the exit codes.
"""

from ._grid import GridAxis as GridAxis
from ._grid import RunPoint as RunPoint
from ._grid import dumps_toml as dumps_toml
from ._grid import parse_grid as parse_grid
from ._grid import parse_value as parse_value
from ._results import CSV_FILE as CSV_FILE
from ._results import PARQUET_FILE as PARQUET_FILE
from ._results import PLOTS_DIR as PLOTS_DIR
from ._runner import ROW_FILE as ROW_FILE
from ._runner import RunStatus as RunStatus
from ._sweep import EXIT_ERROR as EXIT_ERROR
from ._sweep import EXIT_FAILED as EXIT_FAILED
from ._sweep import EXIT_OK as EXIT_OK
from ._sweep import SweepResult as SweepResult
from ._sweep import sweep as sweep

__all__ = [
    "CSV_FILE",
    "EXIT_ERROR",
    "EXIT_FAILED",
    "EXIT_OK",
    "PARQUET_FILE",
    "PLOTS_DIR",
    "ROW_FILE",
    "GridAxis",
    "RunPoint",
    "RunStatus",
    "SweepResult",
    "dumps_toml",
    "parse_grid",
    "parse_value",
    "sweep",
]
