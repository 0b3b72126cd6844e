"""Workspace analysis by Monte-Carlo sampling of joint space.

1. **Sampling** (:func:`sample_dh_workspace`, :func:`sample_model_workspace`): joint values
   uniform within the limits; per sample the frame's position, its x and z axes, and the
   singular values of its translational Jacobian. A DH chain is sampled in vectorised
   chunks (numpy); a MuJoCo model one sample at a time through ``mj_kinematics``,
   ``mj_comPos`` and ``mj_jacSite`` (or ``mj_jacBody``/``mj_jacGeom``) on one ``MjData``.
2. **Estimates** (:func:`estimate_workspace`): a workspace whose points lie in a plane is
   planar (area [m^2]), otherwise spatial (volume [m^3]). The measure is counted on a voxel
   grid whose size is chosen so an occupied voxel holds about ``per_voxel`` samples; voxels
   cut by the boundary count whole, an error proportional to the voxel size h, so the
   counts at h and 2h are extrapolated: ``M = 2 M(h) - M(2h)`` (Richardson).
   Dexterity: each sample's orientation falls into one of ``orientation_bins`` bins (the
   in-plane angle of the x axis for a planar arm; the direction of the z axis, the
   approach vector, on an equal-area sphere grid otherwise); a voxel's coverage is the
   share of bins its samples hit, and the dexterous measure counts the voxels whose
   coverage reaches ``dexterity_threshold``. Manipulability: Yoshikawa's w of the
   translational Jacobian (its in-plane rows for a planar arm) at every sample.
3. **Output** (:func:`write_workspace`): ``workspace.json`` and PNG plots (projections
   coloured by manipulability; dexterity per voxel), matplotlib's headless Agg backend.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from .._errors import InvalidInput
from ..model.frames import FrameKind, kind_info, resolve_frame
from ._dh import DHTable
from ._jacobian import pose_and_jacobian

Progress = Callable[[int, int], None]
"""``progress(done, total)``: called after each chunk of samples."""

CHUNK = 65536
"""Samples per vectorised chunk of a DH chain (bounded memory at any sample count)."""


@dataclass(frozen=True, eq=False)
class WorkspaceSamples:
    """The sampled frame poses (N samples) and what they came from."""

    points: np.ndarray
    """(N, 3) world positions of the frame [m]."""
    x_axis: np.ndarray
    """(N, 3) world direction of the frame's x axis."""
    z_axis: np.ndarray
    """(N, 3) world direction of the frame's z axis."""
    gram: np.ndarray
    """(N, 3, 3) ``Jp Jp^T`` of the (3, n) translational Jacobian Jp [m^2/rad^2]: its
    manipulability in any subspace B is ``sqrt(det(B^T G B))``."""
    ranges: np.ndarray
    """(n, 2) joint ranges sampled [rad] or [m]."""
    joint_names: tuple[str, ...]
    """The sampled joints."""
    frame: str
    """The frame sampled."""
    source: str
    """The model or table name."""
    seconds: float
    """Wall-clock time of the sampling [s]."""


def _ranges(given: Any, default: np.ndarray, revolute: np.ndarray, full_range: bool) -> np.ndarray:
    """The (n, 2) ranges to sample: ``given``, or the limits (revolute joints over
    [-pi, pi] with ``full_range``)."""
    if given is not None and full_range:
        raise InvalidInput("give ranges or full_range=True, not both")
    if given is None:
        if full_range:
            default = default.copy()
            default[revolute] = (-math.pi, math.pi)
        return default
    arr = np.asarray(given, dtype=float)
    if arr.shape != default.shape or not np.isfinite(arr).all() or (arr[:, 0] >= arr[:, 1]).any():
        raise InvalidInput(
            f"ranges must be finite (lower < upper) with shape {default.shape}, got {given!r}"
        )
    return arr


def _check_samples(samples: Any) -> int:
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise InvalidInput(f"samples must be a positive integer, got {samples!r}")
    return int(samples)


def _gram(Jp: np.ndarray) -> np.ndarray:
    """(N, 3, 3) ``Jp Jp^T`` of (N, 3, n) Jacobians."""
    return Jp @ np.swapaxes(Jp, 1, 2)


def sample_dh_workspace(
    table: DHTable,
    *,
    samples: int,
    frame: int | str = "tool",
    ranges: Any = None,
    full_range: bool = False,
    seed: int = 0,
    progress: Progress | None = None,
) -> WorkspaceSamples:
    """Sample a DH chain's workspace (vectorised, in chunks of :data:`CHUNK`).

    Args:
        table: The chain.
        samples: Number of joint-space samples N.
        frame: DH frame number or ``"tool"``.
        ranges: (n, 2) joint ranges [rad] or [m] to sample instead of the table's limits
            (an unlimited revolute joint is sampled over [-pi, pi]).
        full_range: Sample every revolute joint over [-pi, pi] instead of its limits.
        seed: Seed of the random generator.
        progress: Called as ``progress(done, total)`` after each chunk.

    Raises:
        InvalidInput: Bad arguments, or a prismatic joint without limits.
    """
    n = _check_samples(samples)
    k = table.frame_index(frame)
    lim = _ranges(ranges, table.limits(), table.revolute, full_range)
    rng = np.random.default_rng(seed)
    points, xs, zs = (np.empty((n, 3)) for _ in range(3))
    grams = np.empty((n, 3, 3))
    start = time.perf_counter()
    for lo in range(0, n, CHUNK):
        hi = min(n, lo + CHUNK)
        q = rng.uniform(lim[:, 0], lim[:, 1], size=(hi - lo, table.n))
        T, J = pose_and_jacobian(table, q, frame=k)
        points[lo:hi], xs[lo:hi], zs[lo:hi] = T[:, :3, 3], T[:, :3, 0], T[:, :3, 2]
        grams[lo:hi] = _gram(J[:, :3])
        if progress is not None:
            progress(hi, n)
    name = "tool" if k == table.n + 1 else f"frame{k}"
    return WorkspaceSamples(
        points, xs, zs, grams, lim, table.joint_names, name, table.name, time.perf_counter() - start
    )


def sample_model_workspace(
    model: mujoco.MjModel,
    frame: str,
    *,
    samples: int,
    kind: FrameKind | str = FrameKind.SITE,
    ranges: Any = None,
    full_range: bool = False,
    seed: int = 0,
    progress: Progress | None = None,
    name: str = "",
) -> WorkspaceSamples:
    """Sample a MuJoCo model's workspace through MuJoCo's own kinematics.

    Hinge and slide joints are sampled uniformly within their ranges (an unlimited hinge
    over [-pi, pi]); free and ball joints stay at ``qpos0``.

    Args:
        model: Any MuJoCo model.
        frame: Name of the frame (site, body or geom).
        samples: Number of samples N.
        kind: ``"site"``, ``"body"`` or ``"geom"``.
        ranges: (n, 2) ranges of the sampled joints (in joint order) instead of theirs.
        full_range: Sample every hinge over [-pi, pi] instead of its range.
        seed: Seed of the random generator.
        progress: Called as ``progress(done, total)`` every few thousand samples.
        name: Model name for the result (default the model's own).

    Raises:
        FrameNotFound: No such frame. InvalidInput: no hinge or slide joint, an unlimited
            slide joint, or bad arguments.
    """
    n = _check_samples(samples)
    info = kind_info(kind)
    fid = resolve_frame(model, frame, getattr(kind, "value", kind))
    joints = [
        j
        for j in range(model.njnt)
        if int(model.jnt_type[j])
        in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    ]
    if not joints:
        raise InvalidInput("the model has no hinge or slide joint to sample")
    default = np.empty((len(joints), 2))
    names = []
    for i, j in enumerate(joints):
        jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        names.append(jname)
        if model.jnt_limited[j]:
            default[i] = model.jnt_range[j]
        elif int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE):
            default[i] = (-math.pi, math.pi)
        else:
            raise InvalidInput(f"slide joint {jname!r} has no range to sample")
    hinge = np.array([int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE) for j in joints])
    lim = _ranges(ranges, default, hinge, full_range)
    qadr = np.array([model.jnt_qposadr[j] for j in joints])
    dadr = np.array([model.jnt_dofadr[j] for j in joints])
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    points, xs, zs = (np.empty((n, 3)) for _ in range(3))
    grams = np.empty((n, 3, 3))
    pos, mat = getattr(data, info.xpos), getattr(data, info.xmat)
    kinematics, com, jacobian = mujoco.mj_kinematics, mujoco.mj_comPos, info.jacobian
    step = 4096
    start = time.perf_counter()
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        Q = np.tile(model.qpos0, (hi - lo, 1))
        Q[:, qadr] = rng.uniform(lim[:, 0], lim[:, 1], size=(hi - lo, len(joints)))
        J = np.empty((hi - lo, 3, model.nv))
        P, M = np.empty((hi - lo, 3)), np.empty((hi - lo, 9))
        qpos = data.qpos
        # The one per-sample loop: MuJoCo's kinematics on one MjData (no Python arithmetic).
        for s in range(hi - lo):
            qpos[:] = Q[s]
            kinematics(model, data)
            com(model, data)
            jacobian(model, data, J[s], None, fid)
            P[s] = pos[fid]
            M[s] = mat[fid]
        points[lo:hi], xs[lo:hi], zs[lo:hi] = P, M[:, 0::3], M[:, 2::3]
        grams[lo:hi] = _gram(J[:, :, dadr])
        if progress is not None:
            progress(hi, n)
    return WorkspaceSamples(
        points,
        xs,
        zs,
        grams,
        lim,
        tuple(names),
        str(frame),
        name or "model",
        time.perf_counter() - start,
    )


# ------------------------------------------------------------------------------------------
# Estimates


@dataclass(frozen=True, eq=False)
class WorkspaceEstimate:
    """Area or volume, dexterity and manipulability of a sampled workspace."""

    planar: bool
    """True when the points lie in a plane (then measures are areas)."""
    basis: np.ndarray
    """(3, d) orthonormal axes of the coordinates used (d = 2 planar, 3 spatial)."""
    origin: np.ndarray
    """(3,) a point of the plane (the points' mean) or the world origin."""
    voxel_size: float
    """Edge of the counting voxels h [m]."""
    voxels: int
    """Occupied voxels at h."""
    measure: float
    """Extrapolated area [m^2] or volume [m^3] (module doc)."""
    measure_raw: float
    """Occupied voxels times h^d (an over-estimate by the cut boundary voxels)."""
    dexterity_voxel_size: float
    """Edge of the dexterity voxels [m]."""
    orientation_bins: int
    """Number of orientation bins."""
    dexterity_threshold: float
    """Coverage at which a voxel counts as dexterous."""
    dexterous_measure: float
    """Area [m^2] or volume [m^3] of the dexterous voxels: ``measure`` times the share of
    the occupied counting voxels that lie in a dexterous dexterity voxel."""
    dexterity_centres: np.ndarray
    """(V, d) centres of the occupied dexterity voxels, in the coordinates."""
    dexterity: np.ndarray
    """(V,) their orientation coverage in [0, 1]."""
    manipulability: np.ndarray
    """(N,) Yoshikawa w of the translational (planar: in-plane) Jacobian per sample
    [m^d/rad^d]."""

    @property
    def unit(self) -> str:
        """``"m^2"`` or ``"m^3"``."""
        return "m^2" if self.planar else "m^3"


def _plane(points: np.ndarray) -> tuple[bool, np.ndarray, np.ndarray]:
    """(planar, basis (3, d), origin) of a point cloud."""
    sub = points[:: max(1, len(points) // 100000)]
    origin = sub.mean(axis=0)
    ev, vec = np.linalg.eigh(np.cov((sub - origin).T) if len(sub) > 1 else np.zeros((3, 3)))
    spread = math.sqrt(max(ev[-1], 0.0))
    if math.sqrt(max(ev[0], 0.0)) > 1e-9 * max(1.0, spread):
        return False, np.eye(3), np.zeros(3)
    normal = vec[:, 0]
    axis = int(np.argmax(np.abs(normal)))
    if abs(normal[axis]) > 1 - 1e-9:
        basis = np.eye(3)[:, [i for i in range(3) if i != axis]]
    else:
        basis = vec[:, 1:]
    return True, basis, origin


def _linear(cells: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """Linear keys of (M, d) non-negative integer cells in a grid of ``dims`` cells."""
    key = cells[:, 0].copy()
    for i in range(1, cells.shape[1]):
        key = key * int(dims[i]) + cells[:, i]
    return key


def _count(cells: np.ndarray) -> int:
    """Number of distinct (M, d) integer cells."""
    return len(np.unique(_linear(cells, cells.max(axis=0) + 1)))


def _occupied(coords: np.ndarray, h: float, low: np.ndarray) -> int:
    """Number of occupied voxels of (N, d) coordinates at voxel size h."""
    return _count(np.floor((coords - low) / h).astype(np.int64))


def _orientation_bins(
    samples: WorkspaceSamples, planar: bool, basis: np.ndarray
) -> tuple[np.ndarray, int]:
    if planar:
        bins = 36
        angle = np.arctan2(samples.x_axis @ basis[:, 1], samples.x_axis @ basis[:, 0])
        b = np.floor((angle + math.pi) / (2 * math.pi) * bins).astype(np.int64)
        return np.clip(b, 0, bins - 1), bins
    bands, sectors = 6, 12  # equal-area: bands in cos(polar angle)
    z = samples.z_axis
    band = np.clip(np.floor((z[:, 2] + 1.0) / 2.0 * bands), 0, bands - 1).astype(np.int64)
    az = np.arctan2(z[:, 1], z[:, 0])
    sector = np.clip(np.floor((az + math.pi) / (2 * math.pi) * sectors), 0, sectors - 1)
    return band * sectors + sector.astype(np.int64), bands * sectors


def estimate_workspace(
    samples: WorkspaceSamples,
    *,
    voxel_size: float | None = None,
    per_voxel: float = 10.0,
    dexterity_threshold: float = 0.5,
) -> WorkspaceEstimate:
    """Area or volume, dexterity and manipulability of a sampled workspace (module doc).

    Args:
        samples: From :func:`sample_dh_workspace` or :func:`sample_model_workspace`.
        voxel_size: Counting voxel edge h [m]; default chosen so an occupied voxel holds
            about ``per_voxel`` samples.
        per_voxel: Target samples per occupied voxel for the default h.
        dexterity_threshold: Orientation coverage in (0, 1] at which a voxel is dexterous.

    Raises:
        InvalidInput: A non-positive voxel size or per-voxel count, a threshold outside
            (0, 1], or fewer than 10 samples.
    """
    pts = samples.points
    if len(pts) < 10:
        raise InvalidInput(f"need at least 10 samples for an estimate, got {len(pts)}")
    if voxel_size is not None and not (math.isfinite(voxel_size) and voxel_size > 0):
        raise InvalidInput(f"voxel_size must be > 0 [m], got {voxel_size!r}")
    if not (math.isfinite(per_voxel) and per_voxel > 0):
        raise InvalidInput(f"per_voxel must be > 0, got {per_voxel!r}")
    if not (0 < dexterity_threshold <= 1):
        raise InvalidInput(f"dexterity_threshold must be in (0, 1], got {dexterity_threshold!r}")
    planar, basis, origin = _plane(pts)
    coords = (pts - origin) @ basis
    d = coords.shape[1]
    low = coords.min(axis=0)
    extent = np.maximum(coords.max(axis=0) - low, 1e-9)
    N = len(coords)
    if voxel_size is None:
        h0 = (float(np.prod(extent)) * per_voxel / N) ** (1.0 / d)
        occ0 = _occupied(coords, h0, low)
        h = (occ0 * h0**d * per_voxel / N) ** (1.0 / d)
    else:
        h = float(voxel_size)
    idx = np.floor((coords - low) / h).astype(np.int64)
    dims = idx.max(axis=0) + 1
    fine = np.stack(np.unravel_index(np.unique(_linear(idx, dims)), tuple(dims)), axis=1)
    occ, occ2 = len(fine), _count(fine >> 1)  # the 2h grid, from the occupied h cells
    raw = occ * h**d
    measure = max(0.0, 2.0 * raw - occ2 * (2 * h) ** d)

    # Dexterity voxels of 2^k h: the smallest k giving 3 samples per orientation bin.
    bins, nbins = _orientation_bins(samples, planar, basis)
    k = 0
    while N / _count(fine >> k) < 3 * nbins and h * 2**k < float(extent.max()) / 4:
        k += 1
    hd = h * 2**k
    cdims = ((dims - 1) >> k) + 1
    voxel_keys, inverse = np.unique(_linear(idx >> k, cdims), return_inverse=True)
    pairs = np.unique(inverse.reshape(-1).astype(np.int64) * nbins + bins)
    coverage = np.bincount(pairs // nbins, minlength=len(voxel_keys)) / nbins
    cells = np.stack(np.unravel_index(voxel_keys, tuple(cdims)), axis=1)
    centres = low + (cells + 0.5) * hd
    # The dexterous share of the occupied fine voxels, applied to the extrapolated measure
    # (so it never exceeds it, whatever the size of the coarser dexterity voxels).
    good = np.isin(_linear(fine >> k, cdims), voxel_keys[coverage >= dexterity_threshold])
    dexterous = measure * float(good.mean())

    G = samples.gram if d == 3 else basis.T @ samples.gram @ basis
    w = np.sqrt(np.clip(np.linalg.det(G), 0.0, None))
    return WorkspaceEstimate(
        planar=planar,
        basis=basis,
        origin=origin,
        voxel_size=h,
        voxels=occ,
        measure=measure,
        measure_raw=raw,
        dexterity_voxel_size=hd,
        orientation_bins=nbins,
        dexterity_threshold=dexterity_threshold,
        dexterous_measure=dexterous,
        dexterity_centres=centres,
        dexterity=coverage,
        manipulability=w,
    )


# ------------------------------------------------------------------------------------------
# Output


def workspace_report(samples: WorkspaceSamples, est: WorkspaceEstimate) -> dict[str, Any]:
    """The JSON-ready summary written to ``workspace.json``."""
    w = est.manipulability
    key = "area_m2" if est.planar else "volume_m3"
    return {
        "model": samples.source,
        "frame": samples.frame,
        "samples": len(samples.points),
        "joints": list(samples.joint_names),
        "ranges": samples.ranges.tolist(),
        "planar": est.planar,
        key: est.measure,
        f"{key}_raw": est.measure_raw,
        "voxel_size_m": est.voxel_size,
        "voxels": est.voxels,
        f"dexterous_{key}": est.dexterous_measure,
        "dexterity_threshold": est.dexterity_threshold,
        "dexterity_voxel_size_m": est.dexterity_voxel_size,
        "orientation_bins": est.orientation_bins,
        "mean_orientation_coverage": float(est.dexterity.mean()),
        "manipulability": {
            "measure": "sqrt(det(Jp Jp^T)) of the "
            + ("in-plane" if est.planar else "3-D")
            + " translational Jacobian",
            "min": float(w.min()),
            "mean": float(w.mean()),
            "median": float(np.median(w)),
            "max": float(w.max()),
        },
        "bounds_m": {
            "min": samples.points.min(axis=0).tolist(),
            "max": samples.points.max(axis=0).tolist(),
        },
        "sampling_seconds": samples.seconds,
    }


def check_out_dir(out: str | Path) -> Path:
    """``out`` as a Path; :class:`InvalidInput` if it exists and is not a directory (check
    it before sampling, not after)."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise InvalidInput(f"output {str(path)!r} exists and is not a directory")
    return path


def write_workspace(
    out: str | Path, samples: WorkspaceSamples, est: WorkspaceEstimate, *, plots: bool = True
) -> dict[str, Path]:
    """Write ``workspace.json`` (and, with ``plots``, ``manipulability.png`` and
    ``dexterity.png``) into folder ``out`` (created); return the files by name."""
    out = check_out_dir(out)
    files = {"workspace": out / "workspace.json"}
    try:
        out.mkdir(parents=True, exist_ok=True)
        files["workspace"].write_text(json.dumps(workspace_report(samples, est), indent=2) + "\n")
        if plots:
            files.update(_plots(out, samples, est))
    except OSError as err:
        raise InvalidInput(f"cannot write into {str(out)!r}: {err.strerror or err}") from err
    return files


def _image(
    xy: np.ndarray, values: np.ndarray, *, size: float, reduce: str
) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """An image of ``values`` binned by (M, 2) positions ``xy`` in pixels of ``size`` [m]
    (a position at a pixel's centre when the positions are on a grid of that size): the
    mean or the max per pixel (NaN where empty), and its extent for ``imshow``."""
    lo = xy.min(axis=0) - size / 2
    shape = np.floor((xy.max(axis=0) - lo) / size).astype(np.int64) + 1
    ij = np.minimum(np.floor((xy - lo) / size).astype(np.int64), shape - 1)
    key = ij[:, 1] * shape[0] + ij[:, 0]
    img = np.full(int(shape[0] * shape[1]), np.nan)
    if reduce == "mean":
        count = np.bincount(key, minlength=img.size)
        total = np.bincount(key, weights=values, minlength=img.size)
        np.divide(total, count, out=img, where=count > 0)
    else:  # max: in ascending order, so the last (largest) value of a pixel stays
        order = np.argsort(values)
        img[key[order]] = values[order]
    hi = lo + shape * size
    extent = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    return img.reshape(int(shape[1]), int(shape[0])), extent


def _plots(out: Path, samples: WorkspaceSamples, est: WorkspaceEstimate) -> dict[str, Path]:
    """Projections of the workspace as images: the mean manipulability of the samples per
    pixel, and the best orientation coverage of the dexterity voxels per pixel."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    coords = (samples.points - est.origin) @ est.basis if est.planar else samples.points
    centres = est.dexterity_centres  # spatial: basis I and origin 0, world coordinates
    labels = ("u [m]", "v [m]") if est.planar else ("x [m]", "y [m]", "z [m]")
    views = [(0, 1)] if est.planar else [(0, 1), (0, 2), (1, 2)]
    files = {}
    # pixels no finer than the counting voxels (planar) or half of them (projections of a
    # volume gather more samples per pixel), so few pixels inside the workspace are empty
    fine = max(float(np.ptp(coords, axis=0).max()) / 200, est.voxel_size / (1 if est.planar else 2))
    for name, xy, values, reduce, size, clabel in (
        ("manipulability", coords, est.manipulability, "mean", fine, "mean manipulability w"),
        ("dexterity", centres, est.dexterity, "max", est.dexterity_voxel_size, "best coverage"),
    ):
        fig = Figure(figsize=(6 * len(views), 4.8))
        for k, (i, j) in enumerate(views):
            ax = fig.add_subplot(1, len(views), k + 1)
            img, extent = _image(xy[:, [i, j]], values, size=size, reduce=reduce)
            im = ax.imshow(
                img, origin="lower", extent=extent, cmap="viridis", interpolation="nearest"
            )
            ax.set_xlabel(labels[i])
            ax.set_ylabel(labels[j])
            fig.colorbar(im, ax=ax, label=clabel)
        fig.suptitle(
            f"{samples.source} {samples.frame}: {name} "
            f"({'area' if est.planar else 'volume'} {est.measure:.4g} {est.unit}, "
            f"{len(samples.points)} samples)",
            fontsize=10,
        )
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=90)
        files[name] = path
    return files
