"""Workspace output: ``workspace.json`` and the PNG plots (projections as images;
matplotlib's headless Agg backend)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import InvalidInput
from ._sampling import WorkspaceSamples
from ._workspace import WorkspaceEstimate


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


_VIEWS = {
    (0, 1): "top view: x-y",
    (0, 2): "side view: x-z",
    (1, 2): "front view: y-z",
}
"""Titles of the projections of a spatial workspace."""


def workspace_figures(samples: WorkspaceSamples, est: WorkspaceEstimate) -> dict[str, Any]:
    """The figures of ``manipulability.png`` and ``dexterity.png`` (matplotlib ``Figure``):
    projections of the workspace as images, the mean manipulability of the samples per
    pixel, and the best orientation coverage of the dexterity voxels along the projection
    per pixel; every panel shows the samples' bounding box."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    coords = (samples.points - est.origin) @ est.basis if est.planar else samples.points
    centres = est.dexterity_centres  # spatial: basis I and origin 0, world coordinates
    labels = ("u [m]", "v [m]") if est.planar else ("x [m]", "y [m]", "z [m]")
    views = [(0, 1)] if est.planar else [(0, 1), (0, 2), (1, 2)]
    low, high = coords.min(axis=0), coords.max(axis=0)
    pad = 0.02 * float(np.max(high - low))
    # pixels no finer than the counting voxels (planar) or half of them (projections of a
    # volume gather more samples per pixel), so few pixels inside the workspace are empty
    fine = max(float(np.ptp(coords, axis=0).max()) / 200, est.voxel_size / (1 if est.planar else 2))
    what = "x-axis angles" if est.planar else "approach directions"
    coverage = (
        f"orientation coverage [-]: share of {est.orientation_bins} {what}\n"
        f"reached in a {est.dexterity_voxel_size:.3g} m voxel"
        + ("" if est.planar else " (best along the view)")
    )
    d = 2 if est.planar else 3
    manip = f"mean manipulability w [m^{d}/rad^{d}]" + ("" if est.planar else "\n(along the view)")
    figures = {}
    for name, xy, values, reduce, size, clabel in (
        ("manipulability", coords, est.manipulability, "mean", fine, manip),
        ("dexterity", centres, est.dexterity, "max", est.dexterity_voxel_size, coverage),
    ):
        fig = Figure(figsize=(5.6 * len(views), 5.0), layout="constrained")
        for k, (i, j) in enumerate(views):
            ax = fig.add_subplot(1, len(views), k + 1)
            img, extent = _image(xy[:, [i, j]], values, size=size, reduce=reduce)
            im = ax.imshow(
                img, origin="lower", extent=extent, cmap="viridis", interpolation="nearest"
            )
            # The voxels of a coarse grid reach past the samples: show where samples are.
            ax.set_xlim(low[i] - pad, high[i] + pad)
            ax.set_ylim(low[j] - pad, high[j] + pad)
            ax.set_xlabel(labels[i])
            ax.set_ylabel(labels[j])
            if not est.planar:
                ax.set_title(_VIEWS[(i, j)], fontsize=10)
            fig.colorbar(im, ax=ax, label=clabel, shrink=0.85)
        fig.suptitle(
            f"{samples.source} {samples.frame}: {name} "
            f"({'area' if est.planar else 'volume'} {est.measure:.4g} {est.unit}, "
            f"{len(samples.points)} samples)",
            fontsize=10,
        )
        figures[name] = fig
    return figures


def _plots(out: Path, samples: WorkspaceSamples, est: WorkspaceEstimate) -> dict[str, Path]:
    files = {}
    for name, fig in workspace_figures(samples, est).items():
        path = out / f"{name}.png"
        fig.savefig(path, dpi=90)
        files[name] = path
    return files
