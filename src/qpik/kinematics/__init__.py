"""Classic kinematics: DH models, forward kinematics, the geometric Jacobian, closed-form
IK, singularity and manipulability analysis, workspace analysis (docs/kinematics.md).

Sits beside :mod:`qpik.ik` above :mod:`qpik.model`: it imports only from the model layer
(frame lookup) and the base (errors).
"""

from ._analytic import IKSolutions as IKSolutions
from ._analytic import check_ur_family as check_ur_family
from ._analytic import planar_2link_ik as planar_2link_ik
from ._analytic import ur_ik as ur_ik
from ._dh import Convention as Convention
from ._dh import DHLink as DHLink
from ._dh import DHTable as DHTable
from ._dh import JointType as JointType
from ._dh import rot_x as rot_x
from ._dh import rot_z as rot_z
from ._dh import transform_from_xyz_rpy as transform_from_xyz_rpy
from ._dh import translation as translation
from ._jacobian import dh_jacobian as dh_jacobian
from ._jacobian import frame_jacobian as frame_jacobian
from ._jacobian import frame_velocity as frame_velocity
from ._jacobian import joint_torques as joint_torques
from ._mjcf import dh_model as dh_model
from ._mjcf import dh_to_mjcf as dh_to_mjcf
from ._sampling import WorkspaceSamples as WorkspaceSamples
from ._sampling import sample_dh_workspace as sample_dh_workspace
from ._sampling import sample_model_workspace as sample_model_workspace
from ._singularity import DirectionKind as DirectionKind
from ._singularity import JacobianAnalysis as JacobianAnalysis
from ._singularity import LostDirection as LostDirection
from ._singularity import TaskLayout as TaskLayout
from ._singularity import analyze_dh as analyze_dh
from ._singularity import analyze_frame as analyze_frame
from ._singularity import analyze_jacobian as analyze_jacobian
from ._singularity import manipulability as manipulability
from ._singularity import singularity_damping as singularity_damping
from ._toml import dh_table_from_dict as dh_table_from_dict
from ._toml import load_dh_table as load_dh_table
from ._toml import loads_dh_table as loads_dh_table
from ._toml import shipped_dh_tables as shipped_dh_tables
from ._workspace import WorkspaceEstimate as WorkspaceEstimate
from ._workspace import estimate_workspace as estimate_workspace
from ._workspace_output import check_out_dir as check_out_dir
from ._workspace_output import workspace_report as workspace_report
from ._workspace_output import write_workspace as write_workspace

__all__ = [
    "Convention",
    "DHLink",
    "DHTable",
    "DirectionKind",
    "IKSolutions",
    "JacobianAnalysis",
    "JointType",
    "LostDirection",
    "TaskLayout",
    "WorkspaceEstimate",
    "WorkspaceSamples",
    "analyze_dh",
    "analyze_frame",
    "analyze_jacobian",
    "check_out_dir",
    "check_ur_family",
    "dh_jacobian",
    "dh_model",
    "dh_table_from_dict",
    "dh_to_mjcf",
    "estimate_workspace",
    "frame_jacobian",
    "frame_velocity",
    "joint_torques",
    "load_dh_table",
    "loads_dh_table",
    "manipulability",
    "planar_2link_ik",
    "rot_x",
    "rot_z",
    "sample_dh_workspace",
    "sample_model_workspace",
    "shipped_dh_tables",
    "singularity_damping",
    "transform_from_xyz_rpy",
    "translation",
    "ur_ik",
    "workspace_report",
    "write_workspace",
]
