"""Motion retargeting: a human motion (BVH or keypoints) onto a robot, contact-aware.

``qpik.retarget(motion, robot, mapping)`` reads the motion (:func:`load_motion`), the map
(:func:`load_mapping`), builds the per-frame targets (scale, heading, stance), and solves
each frame with one warm :class:`qpik.Controller` whose stance feet are exact contacts
(``_solve.py``); :func:`write_outputs` writes ``motion.npz``, a CSV, ``metrics.json`` and
plots. ``qpik retarget`` is the command line for it; :func:`retarget_many` (``qpik
retarget FOLDER``) runs many motions on the sweep executors, one table row per motion.
"""

from ._batch import BatchResult as BatchResult
from ._batch import retarget_many as retarget_many
from ._bvh import BvhSkeleton as BvhSkeleton
from ._bvh import forward_kinematics as forward_kinematics
from ._bvh import parse_bvh as parse_bvh
from ._mapping import FrameMap as FrameMap
from ._mapping import Mapping as Mapping
from ._mapping import load_mapping as load_mapping
from ._mapping import loads_mapping as loads_mapping
from ._metrics import compute_metrics as compute_metrics
from ._motion import Motion as Motion
from ._motion import load_bvh as load_bvh
from ._motion import load_keypoints as load_keypoints
from ._motion import load_motion as load_motion
from ._output import write_outputs as write_outputs
from ._solve import FloorLimit as FloorLimit
from ._solve import RetargetResult as RetargetResult
from ._solve import retarget as retarget
from ._targets import Targets as Targets
from ._targets import build_targets as build_targets

__all__ = [
    "BatchResult",
    "BvhSkeleton",
    "FloorLimit",
    "FrameMap",
    "Mapping",
    "Motion",
    "RetargetResult",
    "Targets",
    "build_targets",
    "compute_metrics",
    "forward_kinematics",
    "load_bvh",
    "load_keypoints",
    "load_mapping",
    "load_motion",
    "loads_mapping",
    "parse_bvh",
    "retarget",
    "retarget_many",
    "write_outputs",
]
