"""Does ``qpik serve`` keep the spec's control rate? Tick time vs the viewer's update time.

Run from the repository root (needs ``pip install '.[viewer]'``):

    python benchmarks/bench_viewer.py                     # panda_circle and humanoid_squat
    python benchmarks/bench_viewer.py --seconds 10 --clients 2 --specs panda_circle

For each spec: the bare tick time (``Experiment.tick`` in a plain loop, no server), the
control thread alone for ``--seconds`` (no server: what the machine gives), then a server
on a free loopback port with ``--clients`` stand-in browsers (websocket clients that report
a camera, as a page does, and read every message) for ``--seconds``; printed from the
server's own state (``ViewerServer.state()``): the achieved rate against the spec's, the
tick period's p99, late ticks (more than one period late), the mean tick time, the
viewer's mean update time, frames drawn and snapshots dropped.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from qpik.experiment.experiment import Experiment
from qpik.experiment.specfile import load_spec
from qpik.viewer import ControlSession, serve
from viewer_clients import connect_browser


def bare_tick_time(spec: str, n: int = 500) -> float:
    exp = Experiment(load_spec(spec))
    times = []
    for _ in range(n):
        t = time.perf_counter()
        exp.tick()
        times.append(time.perf_counter() - t)
    return float(np.mean(times[50:]))


def stand_in_browser(port: int, stop: threading.Event) -> threading.Thread:
    """A websocket client that says it is a viser page and reads everything it is sent."""
    ws = connect_browser(port)

    def read() -> None:
        with ws:
            while not stop.is_set():
                try:
                    ws.recv(timeout=0.1)
                except TimeoutError:
                    continue

    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    return thread


def measure_alone(spec: str, *, seconds: float) -> dict[str, Any]:
    """The same control thread with no server: what the machine gives without a viewer."""
    loaded = load_spec(spec)
    session = ControlSession(lambda: Experiment(loaded))
    session.start_thread()
    try:
        time.sleep(seconds)
        out = session.stats()
    finally:
        session.close()
    out.update(viewer_time_mean=0.0, frames=0, dropped=0, clients="no server")
    return out


def measure(spec: str, *, seconds: float, clients: int) -> dict[str, Any]:
    v = serve(spec, port=0, block=False, quiet=True)
    stop = threading.Event()
    readers = [stand_in_browser(v.port, stop) for _ in range(clients)]
    try:
        time.sleep(seconds)
        state = v.state()
    finally:
        stop.set()
        for r in readers:
            r.join(2.0)
        v.stop()
    return state


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--specs", nargs="+", default=["panda_circle", "humanoid_squat"])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--clients", type=int, default=1)
    args = ap.parse_args()
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(
        f"{platform.machine()}, {os.cpu_count()} cores, load average {load}, "
        f"Python {platform.python_version()}"
    )
    header = (
        f"{'spec':16} {'bare tick':>9} {'rate':>13} {'p99 period':>10} {'late':>5} "
        f"{'tick':>8} {'viewer':>8} {'frames':>6} {'dropped':>7} clients"
    )
    print(header)
    for spec in args.specs:
        bare = bare_tick_time(spec)
        for s in (
            measure_alone(spec, seconds=args.seconds),
            measure(spec, seconds=args.seconds, clients=args.clients),
        ):
            print(
                f"{spec:16} {1e3 * bare:7.3f}ms {s['rate']:6.1f}/{s['target_rate']:4.0f}Hz "
                f"{1e3 * s['period_p99']:8.2f}ms {int(s['late']):5d} "
                f"{1e3 * s['tick_time_mean']:6.3f}ms {1e3 * s['viewer_time_mean']:6.2f}ms "
                f"{s['frames']:6d} {s['dropped']:7d} {s['clients']}"
            )
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"load average at the end {load}")


if __name__ == "__main__":
    main()
