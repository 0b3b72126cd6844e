"""Benchmark: Monte-Carlo workspace sampling on the Panda, numpy (DH table) vs MuJoCo (MJCF).

Samples ``--samples`` configurations within the joint limits through
``qpik.kinematics.sample_dh_workspace`` (the shipped DH table, vectorised in chunks) and
``sample_model_workspace`` (the shipped MJCF, ``mj_kinematics`` + ``mj_comPos`` +
``mj_jacSite`` per sample), then runs ``estimate_workspace`` on each. Prints a markdown
table with the machine, the library versions and the times; the numbers quoted in
``docs/kinematics.md`` came from ``qpik workspace``, which does the same plus the plots.

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_workspace.py [--samples 1000000]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import mujoco
import numpy as np

import qpik
from qpik.kinematics import (
    estimate_workspace,
    load_dh_table,
    sample_dh_workspace,
    sample_model_workspace,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    args = parser.parse_args()
    n = args.samples
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load "
        f"{os.getloadavg()[0]:.2f}; python {platform.python_version()}, numpy "
        f"{np.__version__}, mujoco {mujoco.__version__}, qpik {qpik.__version__}\n"
    )
    rows = []
    table = load_dh_table("panda")
    for label, sample in (
        ("DH table, numpy (flange)", lambda: sample_dh_workspace(table, samples=n)),
        (
            "MJCF, MuJoCo (site flange)",
            lambda: sample_model_workspace(qpik.load_model("panda"), "flange", samples=n),
        ),
    ):
        samples = sample()
        start = time.perf_counter()
        est = estimate_workspace(samples)
        rows.append(
            f"| {label} | {n} | {samples.seconds:.2f} | {1e6 * samples.seconds / n:.2f} "
            f"| {time.perf_counter() - start:.2f} | {est.measure:.4f} |"
        )
    print("| path | samples | sampling [s] | per sample [us] | estimate [s] | volume [m^3] |")
    print("| --- | --- | --- | --- | --- | --- |")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
