"""What a run leaves behind: time series, metrics, acceptance, plots and a summary table.

Everything here works from a :class:`TimeSeries` (and the :class:`JointTable` of the
robot), so a finished run can be re-analysed from its files alone::

    result = qpik.RunResult.load("runs/panda_circle")
    result.metrics["errors"]["ee.position"]["max"]

- :mod:`.series`: :class:`TimeSeries`, :class:`JointTable` (the recorded run);
- :mod:`.metrics`: :func:`compute_metrics`, acceptance, :class:`RunResult`;
- :mod:`.plots`: the PNG plots (:data:`PLOTS`);
- :mod:`.summary`: the summary table.
"""

from .metrics import CriterionResult as CriterionResult
from .metrics import RunResult as RunResult
from .metrics import compute_metrics as compute_metrics
from .metrics import evaluate as evaluate
from .metrics import joint_limit_stats as joint_limit_stats
from .metrics import velocity_limit_stats as velocity_limit_stats
from .metrics import write_metrics as write_metrics
from .plots import PLOTS as PLOTS
from .plots import write_plots as write_plots
from .series import METRICS_FILE as METRICS_FILE
from .series import POSITION_TOLERANCE as POSITION_TOLERANCE
from .series import STATUS_NAMES as STATUS_NAMES
from .series import TIMESERIES_FILE as TIMESERIES_FILE
from .series import VELOCITY_TOLERANCE as VELOCITY_TOLERANCE
from .series import JointTable as JointTable
from .series import TimeSeries as TimeSeries
from .summary import summary_table as summary_table

__all__ = [
    "METRICS_FILE",
    "PLOTS",
    "POSITION_TOLERANCE",
    "STATUS_NAMES",
    "TIMESERIES_FILE",
    "VELOCITY_TOLERANCE",
    "CriterionResult",
    "JointTable",
    "RunResult",
    "TimeSeries",
    "compute_metrics",
    "evaluate",
    "joint_limit_stats",
    "summary_table",
    "velocity_limit_stats",
    "write_metrics",
    "write_plots",
]
