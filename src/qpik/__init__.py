"""qpik: QP-based differential inverse kinematics for MuJoCo models.

Public API: only the names re-exported here (and listed in ``__all__``) are public.
"""

# MuJoCo picks its OpenGL backend when first imported: _gl chooses a headless one first.
from . import _gl as _gl  # isort: split

from ._errors import BackendConfigError as BackendConfigError
from ._errors import BackendError as BackendError
from ._errors import BackendUnavailable as BackendUnavailable
from ._errors import FrameNotFound as FrameNotFound
from ._errors import InvalidInput as InvalidInput
from ._errors import InvalidLimit as InvalidLimit
from ._errors import InvalidState as InvalidState
from ._errors import InvalidTarget as InvalidTarget
from ._errors import ModelError as ModelError
from ._errors import ModelMismatch as ModelMismatch
from ._errors import MotionError as MotionError
from ._errors import NotWithinLimits as NotWithinLimits
from ._errors import QpikError as QpikError
from ._errors import SolverError as SolverError
from ._errors import SpecError as SpecError
from ._errors import StepFailed as StepFailed
from ._status import Status as Status
from ._version import __version__ as __version__
from .experiment.experiment import Experiment as Experiment
from .experiment.loop import run as run
from .experiment.loop import validate as validate_spec
from .experiment.report import RunResult as RunResult
from .experiment.report import TimeSeries as TimeSeries
from .experiment.sim.plant import KinematicPlant as KinematicPlant
from .experiment.sim.plant import PhysicsPlant as PhysicsPlant
from .experiment.specfile import Spec as Spec
from .experiment.specfile import load_spec as load_spec
from .experiment.specfile import loads_spec as loads_spec
from .experiment.sweep import SweepResult as SweepResult
from .experiment.sweep import sweep as sweep
from .ik.backends.base import Backend as Backend
from .ik.backends.base import BackendName as BackendName
from .ik.backends.base import BackendOutcome as BackendOutcome
from .ik.backends.base import BackendResult as BackendResult
from .ik.backends.base import QPData as QPData
from .ik.backends.registry import available_backends as available_backends
from .ik.backends.registry import make_backend as make_backend
from .ik.backends.registry import register_backend as register_backend
from .ik.backends.registry import unregister_backend as unregister_backend
from .ik.control.batch import BatchController as BatchController
from .ik.control.batch import BatchResult as BatchResult
from .ik.control.controller import Controller as Controller
from .ik.control.result import StepResult as StepResult
from .ik.problem.acceleration import AccelerationLimit as AccelerationLimit
from .ik.problem.acceleration import AccelerationTask as AccelerationTask
from .ik.problem.collision import CollisionAvoidanceLimit as CollisionAvoidanceLimit
from .ik.problem.contacts import Contact as Contact
from .ik.problem.limits import default_limits as default_limits
from .ik.problem.support import SupportPolygonLimit as SupportPolygonLimit
from .ik.problem.tasks import ComTask as ComTask
from .ik.problem.tasks import DampingTask as DampingTask
from .ik.problem.tasks import FrameTask as FrameTask
from .ik.problem.tasks import PostureTask as PostureTask
from .ik.problem.tasks import RelativeFrameTask as RelativeFrameTask
from .ik.solve.oneshot import solve_ik as solve_ik
from .ik.solve.pose import Method as IKMethod
from .ik.solve.pose import PoseResult as PoseResult
from .ik.solve.pose import solve_pose as solve_pose
from .ik.solve.pose import solve_poses as solve_poses
from .kinematics import DHLink as DHLink
from .kinematics import DHTable as DHTable
from .kinematics import JacobianAnalysis as JacobianAnalysis
from .kinematics import analyze_frame as analyze_frame
from .kinematics import analyze_jacobian as analyze_jacobian
from .kinematics import dh_model as dh_model
from .kinematics import load_dh_table as load_dh_table
from .model.frames import FrameKind as FrameKind
from .model.metadata import FootInfo as FootInfo
from .model.metadata import RobotMetadata as RobotMetadata
from .model.robot import FreeJoint as FreeJoint
from .model.robot import LimitedJoint as LimitedJoint
from .model.robot import Robot as Robot
from .model.robot import load_model as load_model
from .model.robot import load_robot as load_robot
from .model.robot import model_fingerprint as model_fingerprint
from .model.robot import shipped_models as shipped_models
from .retarget import Motion as Motion
from .retarget import RetargetResult as RetargetResult
from .retarget import load_motion as load_motion
from .retarget import retarget as retarget
from .viewer import ViewerServer as ViewerServer
from .viewer import serve as serve

__all__ = [
    "AccelerationLimit",
    "AccelerationTask",
    "Backend",
    "BackendConfigError",
    "BackendError",
    "BackendName",
    "BackendOutcome",
    "BackendResult",
    "BackendUnavailable",
    "BatchController",
    "BatchResult",
    "CollisionAvoidanceLimit",
    "ComTask",
    "Contact",
    "Controller",
    "DHLink",
    "DHTable",
    "DampingTask",
    "Experiment",
    "FootInfo",
    "FrameKind",
    "FrameNotFound",
    "FrameTask",
    "FreeJoint",
    "IKMethod",
    "InvalidInput",
    "InvalidLimit",
    "InvalidState",
    "InvalidTarget",
    "JacobianAnalysis",
    "KinematicPlant",
    "LimitedJoint",
    "ModelError",
    "ModelMismatch",
    "Motion",
    "MotionError",
    "NotWithinLimits",
    "PhysicsPlant",
    "PoseResult",
    "PostureTask",
    "QPData",
    "QpikError",
    "RelativeFrameTask",
    "RetargetResult",
    "Robot",
    "RobotMetadata",
    "RunResult",
    "SolverError",
    "Spec",
    "SpecError",
    "Status",
    "StepFailed",
    "StepResult",
    "SupportPolygonLimit",
    "SweepResult",
    "TimeSeries",
    "ViewerServer",
    "__version__",
    "analyze_frame",
    "analyze_jacobian",
    "available_backends",
    "default_limits",
    "dh_model",
    "load_dh_table",
    "load_model",
    "load_motion",
    "load_robot",
    "load_spec",
    "loads_spec",
    "make_backend",
    "model_fingerprint",
    "register_backend",
    "retarget",
    "run",
    "serve",
    "shipped_models",
    "solve_ik",
    "solve_pose",
    "solve_poses",
    "sweep",
    "unregister_backend",
    "validate_spec",
]
