"""Experiment specs (``tasks/*.toml``): the schema, the strict TOML reader and the checks
against the model.

- :mod:`.schema`: the frozen dataclasses and enums a spec is read into;
- :mod:`.reader`: TOML -> :class:`Spec`, with one-line :class:`qpik.SpecError` messages
  naming the file and the key path;
- :mod:`.checks`: the names a spec uses, checked against its model.
"""

from .checks import check_against_model as check_against_model
from .checks import load_spec_robot as load_spec_robot
from .reader import load_spec as load_spec
from .reader import loads_spec as loads_spec
from .reader import resolve_solver as resolve_solver
from .reader import resolve_spec_path as resolve_spec_path
from .reader import shipped_specs as shipped_specs
from .schema import CHANNEL_UNITS as CHANNEL_UNITS
from .schema import AccelerationLimitSpec as AccelerationLimitSpec
from .schema import CollisionLimitSpec as CollisionLimitSpec
from .schema import ConfigurationLimitSpec as ConfigurationLimitSpec
from .schema import Cost as Cost
from .schema import Criteria as Criteria
from .schema import FreeJointLimitSpec as FreeJointLimitSpec
from .schema import LimitsSpec as LimitsSpec
from .schema import Mode as Mode
from .schema import PhysicsSpec as PhysicsSpec
from .schema import Spec as Spec
from .schema import TaskSpec as TaskSpec
from .schema import TaskType as TaskType
from .schema import VelocityLimitSpec as VelocityLimitSpec
from .schema import VideoSpec as VideoSpec
from .schema import spec_error as spec_error

__all__ = [
    "CHANNEL_UNITS",
    "AccelerationLimitSpec",
    "CollisionLimitSpec",
    "ConfigurationLimitSpec",
    "Cost",
    "Criteria",
    "FreeJointLimitSpec",
    "LimitsSpec",
    "Mode",
    "PhysicsSpec",
    "Spec",
    "TaskSpec",
    "TaskType",
    "VelocityLimitSpec",
    "VideoSpec",
    "check_against_model",
    "load_spec",
    "load_spec_robot",
    "loads_spec",
    "resolve_solver",
    "resolve_spec_path",
    "shipped_specs",
    "spec_error",
]
