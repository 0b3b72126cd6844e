"""The one value a tick's QP is made of: :class:`Problem`.

A controller, the one-shot solver, the graded fallback and the strict-priority solve all
read the same things: the configuration the tasks read, the tasks (and their priority
levels), the limits, the exact constraints, the Hessian damping, the singularity-robust
damping and the tolerances. :meth:`Problem.build` validates them once, from what a caller
passes; every part of ``ik/`` below the entry points takes the validated value.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Sequence
from typing import Any

import mink
import mujoco
import numpy as np
from mink.tasks import BaseTask

from ..._errors import ModelError, ModelMismatch
from ...model.robot import model_fingerprint
from .. import inputs
from .limits import default_limits, robot_limit_facts

_log = logging.getLogger("qpik")


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """Tasks, levels, limits and exact constraints on one configuration, validated.

    Attributes:
        configuration: The ``mink.Configuration`` the tasks and limits read.
        tasks: The objectives in order (a flat tuple; ``priorities`` gives their levels).
        priorities: Priority level of each task (0 highest; all 0: one weighted level).
        limits: ``mink.Limit`` objects (qpik's default set when the caller gave None).
        constraints: Tasks enforced exactly (``J v = -gain e / dt``), above every level.
        damping: Levenberg-Marquardt damping on the Hessian's diagonal (mink's meaning).
        singularity_damping: ``(lambda_max, epsilon)`` of the frame tasks'
            singularity-robust damping, or None (off).
        bound_tol: Tolerance on bound and constraint residuals of a solution [rad/s].
        relax: Relax infeasible exact constraints into objectives (``RELAXED``).
        relax_cost: Cost [1/m or 1/rad] of relaxed constraints.
    """

    configuration: mink.Configuration
    tasks: tuple[BaseTask, ...]
    limits: tuple[Any, ...]
    constraints: tuple[Any, ...] = ()
    priorities: tuple[int, ...] = ()
    damping: float = 1e-12
    singularity_damping: tuple[float, float] | None = None
    bound_tol: float = 1e-6
    relax: bool = False
    relax_cost: float = 0.0

    def __post_init__(self) -> None:
        # Sequences as tuples (the value is immutable); no priorities: one weighted level.
        for name in ("tasks", "limits", "constraints", "priorities"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if not self.priorities:
            object.__setattr__(self, "priorities", (0,) * len(self.tasks))

    @classmethod
    def build(
        cls,
        configuration: mink.Configuration,
        *,
        tasks: Sequence[BaseTask] | Sequence[Sequence[BaseTask]],
        limits: Sequence[Any] | None,
        robot: Any = None,
        constraints: Sequence[Any] = (),
        damping: float = 1e-12,
        singularity_damping: tuple[float, float] | None = None,
        bound_tol: float = 1e-6,
        relax: bool = False,
        relax_cost: float = 0.0,
    ) -> Problem:
        """Validate what a caller passed, once.

        Args:
            configuration: The configuration the tasks read (its model is checked: some
                degree of freedom, finite joint ranges).
            tasks: A flat sequence of tasks (one weighted level) or a sequence of levels.
            limits: Limits; None: qpik's default set (``default_limits``), with the
                velocity metadata of ``robot`` when it is a ``qpik.Robot``.
            robot: What the caller built from (a ``qpik.Robot`` supplies velocity limits).
            constraints, damping, singularity_damping, bound_tol, relax, relax_cost: See
                the attributes.

        Raises:
            InvalidInput: A malformed argument (named).
            ModelError: A model without degrees of freedom or with a non-finite range.
            ModelMismatch: A limit built for another model.
        """
        model = configuration.model
        if model.nv == 0:
            raise ModelError("the model has no degrees of freedom: nothing to control")
        check_model_ranges(model)
        flat, priorities = inputs.priority_levels(tasks)
        damping = inputs.nonnegative("damping", damping)
        relax_cost = inputs.nonnegative("relax_cost", relax_cost)
        bound_tol = inputs.nonnegative("bound_tol", bound_tol)
        singularity_damping = inputs.singularity_damping(singularity_damping)
        if limits is None:
            vel, free = robot_limit_facts(robot)
            limits = default_limits(model, velocity_limits=vel, free_joint_velocity_limit=free)
        limits = tuple(limits)
        check_limit_models(model, limits)
        return cls(
            configuration,
            flat,
            limits,
            tuple(constraints),
            priorities,
            damping=damping,
            singularity_damping=singularity_damping,
            bound_tol=bound_tol,
            relax=bool(relax),
            relax_cost=relax_cost,
        )

    @property
    def model(self) -> mujoco.MjModel:
        """The configuration's model."""
        return self.configuration.model

    @property
    def n_levels(self) -> int:
        """Number of priority levels."""
        return max(self.priorities, default=0) + 1

    def replace(self, **changes: Any) -> Problem:
        """The same problem with some fields changed (already validated values)."""
        return dataclasses.replace(self, **changes)


def check_model_ranges(model: mujoco.MjModel) -> None:
    """Raise ModelError for a joint with a non-finite range. Limited, it would have no
    limit at all (daqp, proxqp and quadprog silently drop a NaN bound); unlimited (MuJoCo's
    autolimits turns a NaN range off), the model file is still wrong."""
    for j in range(model.njnt):
        lo, hi = model.jnt_range[j]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ModelError(f"joint {model.joint(j).name!r} has non-finite range [{lo}, {hi}]")


def check_limit_models(model: mujoco.MjModel, limits: Sequence[Any]) -> None:
    """A limit that keeps its model must have been built for this one (nq, nv, names)."""
    mine = model_fingerprint(model)
    for i, limit in enumerate(limits):
        other = getattr(limit, "model", None)
        if isinstance(other, mujoco.MjModel) and other is not model:
            theirs = model_fingerprint(other)
            if theirs != mine:
                raise ModelMismatch(
                    f"limits[{i}] ({type(limit).__name__}) was built for another model "
                    f"(nq={theirs[0]}, nv={theirs[1]}, joints {list(theirs[2][:5])}...); the "
                    f"controller's has nq={mine[0]}, nv={mine[1]}, joints {list(mine[2][:5])}..."
                )


_COST_RATIO_WARN = 1e10


def log_construction_facts(
    model: mujoco.MjModel, tasks: Sequence[Any], limits: Sequence[Any]
) -> None:
    """One-time notes: joints without a position range, ill-conditioned task weights."""
    hinge_slide = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    unbounded = [
        model.joint(j).name or f"#{j}"
        for j in range(model.njnt)
        if int(model.jnt_type[j]) in hinge_slide and not model.jnt_limited[j]
    ]
    if unbounded and any(isinstance(lim, mink.ConfigurationLimit) for lim in limits):
        _log.info(
            "%d joint(s) have no position range (velocity limits still apply): %s",
            len(unbounded),
            ", ".join(unbounded[:10]) + (" ..." if len(unbounded) > 10 else ""),
        )
    costs: list[float] = []
    for task in tasks:
        cost = np.asarray(getattr(task, "cost", ()), dtype=float).ravel()
        costs.extend(float(c) for c in cost if c > 0.0)
    if costs and max(costs) / min(costs) > _COST_RATIO_WARN:
        _log.warning(
            "task costs span %.3g (from %.3g to %.3g): the QP is ill-conditioned; backends "
            "may lose accuracy (keep the ratio below %.0e)",
            max(costs) / min(costs),
            min(costs),
            max(costs),
            _COST_RATIO_WARN,
        )
