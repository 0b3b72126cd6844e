"""Read a finished run back from its directory and make a plot of your own.

Every run directory holds metrics.json and timeseries.npz; qpik.RunResult.load reads both.
Without --run, a short run of the planar_3link_redundancy spec is made first.

    qpik run panda_waypoints --out runs/panda_waypoints
    python examples/plot_run.py --run runs/panda_waypoints --out runs/plot_example
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import qpik


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, default=None, help="a finished run directory")
    parser.add_argument("--out", type=Path, default=Path("runs/plot_example"))
    args = parser.parse_args()

    run_dir = args.run
    if run_dir is None:
        run_dir = args.out / "run"
        qpik.run("planar_3link_redundancy", out=run_dir, progress=False)
    result = qpik.RunResult.load(run_dir)
    m, ts = result.metrics, result.timeseries
    print(
        f"{m['spec']} ({m['mode']}, {m['solver']}): {m['ticks']} ticks at {m['rate']:g} Hz,"
        f" acceptance {'passed' if result.passed else 'FAILED'}"
    )
    for c in result.criteria:
        print(f"  {'ok ' if c.passed else 'BAD'} {c.name}: {c.value:.3g} <= {c.limit:.3g} {c.unit}")

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name in ts.error_names:
        if name.endswith(".position"):
            ax1.plot(ts.t, ts.error(name) * 1e3, label=name)
    ax1.set_ylabel("position error [mm]")
    ax1.legend()
    speed = np.linalg.norm(ts.velocity[:, ts.joints.vadr], axis=1)
    ax2.plot(ts.t, speed, label="|v| commanded")
    ax2.set_ylabel("joint speed norm [rad/s]")
    ax2.set_xlabel("time [s]")
    ax2.legend()
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "custom_plot.png"
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
