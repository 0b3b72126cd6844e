"""Workspace analysis by Monte-Carlo sampling of joint space.

1. **Sampling** (:mod:`._sampling`: :func:`sample_dh_workspace`,
   :func:`sample_model_workspace`): joint values uniform within the limits; per sample the
   frame's position, its x and z axes, and the Gram matrix of its translational Jacobian.
2. **Estimates** (:func:`estimate_workspace`): a workspace whose points lie in a plane is
   planar (area [m^2]), otherwise spatial (volume [m^3]). The measure is counted on a voxel
   grid whose size is chosen so an occupied voxel holds about ``per_voxel`` samples; voxels
   cut by the boundary count whole, an error proportional to the voxel size h, so the
   counts at h and 2h are extrapolated: ``M = 2 M(h) - M(2h)`` (Richardson).
   Dexterity: each sample's orientation falls into one of ``orientation_bins`` bins (the
   in-plane angle of the x axis for a planar arm; the direction of the z axis, the
   approach vector, on an equal-area sphere grid otherwise); a voxel's coverage is the
   share of bins its samples hit, and the dexterous measure is the measure times the share
   of occupied counting voxels inside voxels whose coverage reaches
   ``dexterity_threshold``. Manipulability: Yoshikawa's w of the
   translational Jacobian (its in-plane rows for a planar arm) at every sample.
3. **Output** (:mod:`._workspace_output`: :func:`write_workspace`): ``workspace.json`` and
   PNG plots (projections coloured by manipulability; dexterity per voxel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._errors import InvalidInput
from ._sampling import WorkspaceSamples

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
