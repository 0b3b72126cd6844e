"""qpik: QP-based differential inverse kinematics for MuJoCo models.

Public API: only the names re-exported here (and listed in ``__all__``) are public.
"""

# MuJoCo picks its OpenGL backend when first imported: _gl chooses a headless one first.
from . import _gl as _gl  # isort: split

from ._backends import Backend as Backend
from ._backends import BackendName as BackendName
from ._backends import BackendOutcome as BackendOutcome
from ._backends import BackendResult as BackendResult
from ._backends import QPData as QPData
from ._backends import available_backends as available_backends
from ._backends import make_backend as make_backend
from ._backends import register_backend as register_backend
from ._backends import unregister_backend as unregister_backend
from ._controller import Controller as Controller
from ._controller import StepResult as StepResult
from ._controller import solve_ik as solve_ik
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
from ._limits import default_limits as default_limits
from ._models import FootInfo as FootInfo
from ._models import FrameKind as FrameKind
from ._models import FreeJoint as FreeJoint
from ._models import LimitedJoint as LimitedJoint
from ._models import Robot as Robot
from ._models import RobotMetadata as RobotMetadata
from ._models import load_model as load_model
from ._models import load_robot as load_robot
from ._models import model_fingerprint as model_fingerprint
from ._models import shipped_models as shipped_models
from ._report import RunResult as RunResult
from ._report import TimeSeries as TimeSeries
from ._runner import Experiment as Experiment
from ._runner import run as run
from ._runner import validate as validate_spec
from ._spec import Spec as Spec
from ._spec import load_spec as load_spec
from ._spec import loads_spec as loads_spec
from ._status import Status as Status
from ._tasks import ComTask as ComTask
from ._tasks import DampingTask as DampingTask
from ._tasks import FrameTask as FrameTask
from ._tasks import PostureTask as PostureTask
from ._tasks import RelativeFrameTask as RelativeFrameTask

__version__ = "0.1.0"

__all__ = [
    "Backend",
    "BackendConfigError",
    "BackendError",
    "BackendName",
    "BackendOutcome",
    "BackendResult",
    "BackendUnavailable",
    "ComTask",
    "Controller",
    "DampingTask",
    "Experiment",
    "FootInfo",
    "FrameKind",
    "FrameNotFound",
    "FrameTask",
    "FreeJoint",
    "InvalidInput",
    "InvalidState",
    "InvalidTarget",
    "LimitedJoint",
    "ModelError",
    "ModelMismatch",
    "NotWithinLimits",
    "PostureTask",
    "QPData",
    "QpikError",
    "RelativeFrameTask",
    "Robot",
    "RobotMetadata",
    "RunResult",
    "SolverError",
    "Spec",
    "SpecError",
    "Status",
    "StepFailed",
    "StepResult",
    "TimeSeries",
    "__version__",
    "available_backends",
    "default_limits",
    "load_model",
    "load_robot",
    "load_spec",
    "loads_spec",
    "make_backend",
    "model_fingerprint",
    "register_backend",
    "run",
    "shipped_models",
    "solve_ik",
    "unregister_backend",
    "validate_spec",
]
