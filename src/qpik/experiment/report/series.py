"""The recorded run: :class:`TimeSeries` (per-tick arrays, saved as ``timeseries.npz``)
and the :class:`JointTable` of the robot (limits the metrics check against)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from ..._errors import InvalidInput
from ..._files import atomic_file
from ..._status import Status
from .balance import BalanceSeries

STATUS_NAMES: tuple[str, ...] = tuple(s.value for s in Status)
"""Status names in the order of the integer codes stored in ``timeseries.npz``."""

POSITION_TOLERANCE = 1e-8
"""A joint counts as outside its range beyond this distance [rad] or [m]."""
VELOCITY_TOLERANCE = 1e-6
"""A joint velocity counts as over its limit beyond this relative excess (plus 1e-9)."""

TIMESERIES_FILE = "timeseries.npz"
METRICS_FILE = "metrics.json"


@dataclass(frozen=True)
class JointTable:
    """The 1-dof (hinge and slide) joints of a robot, with their limits.

    Attributes:
        names: Joint names, (J,).
        qadr: Index of each joint in ``q``, (J,).
        vadr: Index of each joint in the velocity vector, (J,).
        lower: Lower position limit [rad] or [m] (-inf when unlimited), (J,).
        upper: Upper position limit (+inf when unlimited), (J,).
        vmax: Velocity limit [rad/s] or [m/s] (inf when none), (J,).
        amax: Acceleration limit [rad/s^2] or [m/s^2] (inf when none), (J,), or None
            when the run had no acceleration limit.
    """

    names: tuple[str, ...]
    qadr: np.ndarray
    vadr: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    vmax: np.ndarray
    amax: np.ndarray | None = None

    @classmethod
    def from_model(
        cls,
        model: mujoco.MjModel,
        vmax: Mapping[str, float] | None = None,
        amax: Mapping[str, float] | None = None,
    ) -> JointTable:
        """Collect the hinge and slide joints of ``model``.

        Args:
            model: The model.
            vmax: Joint name -> velocity limit; joints left out have none.
            amax: Joint name -> acceleration limit; None: the run has none.
        """
        names, qadr, vadr, lo, hi, vm = [], [], [], [], [], []
        vmax = vmax or {}
        for j in range(model.njnt):
            if int(model.jnt_type[j]) not in (
                int(mujoco.mjtJoint.mjJNT_HINGE),
                int(mujoco.mjtJoint.mjJNT_SLIDE),
            ):
                continue
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
            names.append(name)
            qadr.append(int(model.jnt_qposadr[j]))
            vadr.append(int(model.jnt_dofadr[j]))
            if model.jnt_limited[j]:
                lo.append(float(model.jnt_range[j, 0]))
                hi.append(float(model.jnt_range[j, 1]))
            else:
                lo.append(-math.inf)
                hi.append(math.inf)
            vm.append(float(vmax.get(name, math.inf)))
        return cls(
            tuple(names),
            np.asarray(qadr, dtype=int),
            np.asarray(vadr, dtype=int),
            np.asarray(lo, dtype=float),
            np.asarray(hi, dtype=float),
            np.asarray(vm, dtype=float),
            None
            if amax is None
            else np.asarray([float(amax.get(n, math.inf)) for n in names], dtype=float),
        )


@dataclass
class TimeSeries:
    """Per-tick log of a run (N ticks).

    Attributes:
        t: Tick times [s], (N,).
        q: Configuration measured at the start of each tick, (N, nq).
        velocity: Commanded velocity [rad/s] or [m/s], (N, nv).
        qvel: Measured velocity (physics mode; the command in kinematic mode), (N, nv).
        errors: Task errors at the start of each tick, (N, C), in the units of
            :data:`qpik.experiment.specfile.CHANNEL_UNITS`.
        error_names: Channel names ``"<task>.<channel>"``, (C,).
        status: Status codes (indices into :data:`STATUS_NAMES`), (N,).
        solve_time: QP solve time [s], (N,).
        tick_time: Controller tick time [s], (N,).
        sigma_min: Smallest singular value of the weighted task Jacobian, (N,).
        iterations: Backend iterations, (N,).
        joints: The robot's 1-dof joints and their limits.
        level_residuals: Norm of each strict priority level's weighted residual after the
            command [1/s], (N, L); NaN on held ticks; None for one weighted level.
        channel_levels: Priority level of each error channel's task (-1: an exact
            constraint), (C,); empty for one weighted level.
        balance: The balance samples of a run with contacts (support margin, contact
            positions, base height), or None.
    """

    t: np.ndarray
    q: np.ndarray
    velocity: np.ndarray
    qvel: np.ndarray
    errors: np.ndarray
    error_names: tuple[str, ...]
    status: np.ndarray
    solve_time: np.ndarray
    tick_time: np.ndarray
    sigma_min: np.ndarray
    iterations: np.ndarray
    joints: JointTable
    level_residuals: np.ndarray | None = None
    channel_levels: tuple[int, ...] = ()
    balance: BalanceSeries | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def error(self, channel: str) -> np.ndarray:
        """The (N,) error of one channel, e.g. ``"ee.position"``."""
        try:
            return np.asarray(self.errors[:, self.error_names.index(channel)])
        except ValueError:
            raise InvalidInput(
                f"no error channel {channel!r}; channels: {', '.join(self.error_names)}"
            ) from None

    def statuses(self) -> list[Status]:
        """The status of every tick."""
        return [Status(STATUS_NAMES[int(c)]) for c in self.status]

    def save(self, path: str | Path) -> None:
        """Write the series to an ``.npz`` file (no pickles), atomically."""
        j = self.joints
        arrays: dict[str, Any] = {
            "t": self.t,
            "q": self.q,
            "velocity": self.velocity,
            "qvel": self.qvel,
            "errors": self.errors,
            "error_names": np.asarray(self.error_names, dtype=str),
            "status": self.status,
            "status_names": np.asarray(STATUS_NAMES, dtype=str),
            "solve_time": self.solve_time,
            "tick_time": self.tick_time,
            "sigma_min": self.sigma_min,
            "iterations": self.iterations,
            "joint_names": np.asarray(j.names, dtype=str),
            "joint_qadr": j.qadr,
            "joint_vadr": j.vadr,
            "joint_lower": j.lower,
            "joint_upper": j.upper,
            "joint_vmax": j.vmax,
        }
        if self.level_residuals is not None:
            arrays["level_residuals"] = self.level_residuals
            arrays["channel_levels"] = np.asarray(self.channel_levels, dtype=np.int64)
        if j.amax is not None:
            arrays["joint_amax"] = j.amax
        if self.balance is not None:
            arrays.update(self.balance.arrays())
        with atomic_file(Path(path)) as f:
            np.savez_compressed(f, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> TimeSeries:
        """Read a series written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as z:
            names = tuple(str(s) for s in z["status_names"])
            codes = np.asarray(z["status"])
            # Map stored codes onto this version's status order (robust to reordering).
            remap = np.asarray([STATUS_NAMES.index(n) for n in names], dtype=np.int8)
            return cls(
                t=z["t"],
                q=z["q"],
                velocity=z["velocity"],
                qvel=z["qvel"],
                errors=z["errors"],
                error_names=tuple(str(s) for s in z["error_names"]),
                status=remap[codes] if len(codes) else codes,
                solve_time=z["solve_time"],
                tick_time=z["tick_time"],
                sigma_min=z["sigma_min"],
                iterations=z["iterations"],
                joints=JointTable(
                    tuple(str(s) for s in z["joint_names"]),
                    z["joint_qadr"],
                    z["joint_vadr"],
                    z["joint_lower"],
                    z["joint_upper"],
                    z["joint_vmax"],
                    z["joint_amax"] if "joint_amax" in z.files else None,
                ),
                level_residuals=z.get("level_residuals"),
                channel_levels=(
                    tuple(int(k) for k in z["channel_levels"]) if "channel_levels" in z else ()
                ),
                balance=BalanceSeries.from_arrays(z),
            )
