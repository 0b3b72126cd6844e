"""qpik: QP-based differential inverse kinematics for MuJoCo models.

Public API: only the names re-exported here (and listed in ``__all__``) are public.
"""

from ._errors import BackendConfigError as BackendConfigError
from ._errors import BackendError as BackendError
from ._errors import BackendUnavailable as BackendUnavailable
from ._errors import FrameNotFound as FrameNotFound
from ._errors import InvalidInput as InvalidInput
from ._errors import InvalidState as InvalidState
from ._errors import InvalidTarget as InvalidTarget
from ._errors import ModelError as ModelError
from ._errors import ModelMismatch as ModelMismatch
from ._errors import NotWithinLimits as NotWithinLimits
from ._errors import QpikError as QpikError
from ._errors import SolverError as SolverError
from ._errors import SpecError as SpecError
from ._errors import StepFailed as StepFailed
from ._status import Status as Status
from ._controller import Controller as Controller
from ._controller import StepResult as StepResult
from ._controller import solve_ik as solve_ik
from ._limits import default_limits as default_limits

__version__ = "0.1.0"

__all__ = [
    "BackendConfigError",
    "BackendError",
    "BackendUnavailable",
    "Controller",
    "FrameNotFound",
    "InvalidInput",
    "InvalidState",
    "InvalidTarget",
    "ModelError",
    "ModelMismatch",
    "NotWithinLimits",
    "QpikError",
    "SolverError",
    "SpecError",
    "StepFailed",
    "StepResult",
    "Status",
    "__version__",
    "default_limits",
    "solve_ik",
]
