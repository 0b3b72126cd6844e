"""Write your own control loop around qpik.Controller (closed loop on a MuJoCo simulation).

qpik.run() already has this loop (see examples/physics_run.py); this script shows the
pieces, for when you need your own: every tick it reads the *measured* joint positions
from the simulated arm (qpik.PhysicsPlant, the same plant qpik.run() uses in physics
mode), syncs the controller, moves the task target, steps the controller and sends the
result to the arm's position actuators.

    python examples/closed_loop_arm.py --duration 2 --out runs/closed_loop_arm
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import mink
import numpy as np

import qpik


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    parser.add_argument("--out", type=Path, default=Path("runs/closed_loop_arm"))
    args = parser.parse_args()

    robot = qpik.load_robot("panda")
    q0 = robot.keyframes["home"]
    tcp = qpik.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
    posture = qpik.PostureTask(robot.model, cost=1e-2)
    ctrl = qpik.Controller(robot, tasks=[tcp, posture], solver="daqp", q0=q0)
    tcp.set_target_from_configuration(ctrl.configuration)
    posture.set_target_from_configuration(ctrl.configuration)
    start = tcp.transform_target_to_world.copy()

    # The simulated arm: the robot's scene (with a floor), a separate model and data,
    # driven through its position actuators. Gravity compensation on the actuated joints,
    # as the real arm's joint controller does; the velocity feedforward makes the
    # actuators' damping act on the velocity error instead of braking all motion.
    rate = 250.0  # requested control rate [Hz]
    plant = qpik.PhysicsPlant.from_robot(
        robot, q0, dt=1.0 / rate, gravity_compensation=True, velocity_feedforward=True
    )
    dt = plant.decimation * plant.model.opt.timestep  # a whole number of physics steps
    errors, tick_times = [], []
    for k in range(round(args.duration / dt)):
        t = k * dt
        ctrl.sync(plant.measure())  # closed loop: the controller starts from the measurement
        # Target: bob the tool point up and down by 5 cm (period 2 s).
        offset = np.array([0.0, 0.0, 0.05 * math.sin(math.pi * t)])
        target = mink.SE3.from_rotation_and_translation(
            start.rotation(), start.translation() + offset
        )
        tcp.set_target(target)
        errors.append(
            float(
                np.linalg.norm(
                    ctrl.configuration.get_transform_frame_to_world("tcp", "site").translation()
                    - target.translation()
                )
            )
        )
        result = ctrl.step(dt=dt)
        if not result.status.moves:
            print(f"t = {t:.3f} s: {result.status.name}: {result.message}")
        tick_times.append(result.tick_time)
        plant.command(result.q, result.velocity)  # position commands, then the physics steps

    summary = {
        "ticks": len(errors),
        "max_tcp_error_after_0.2s_m": max(errors[round(0.2 / dt) :]),
        "tick_time_median_s": float(np.median(tick_times)),
        "tick_time_p99_s": float(np.percentile(tick_times, 99)),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
