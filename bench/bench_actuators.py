#!/usr/bin/env python3
"""The speeds a step command reaches, as fractions of the actuators' no-load speeds: the figures that
test_node_hardware_sim.py's rated-speed test bounds (within [0.97, 1], a coupled servo a little past 1
where its load helps), printed as measured.

    .venv/bin/python bench/bench_actuators.py

The plant hardware_sim steps (core.plant.Plant, the node's defaults: start at the scenario's first pose),
commanded as the test commands it: the thumb servo from 0.314 to -0.7 rad and finger 2's rod to the end
of its stroke. The no-load speed scales with the bus voltage, w_0 V / V_n (LFD-06: 6.54 rad/s at 6 V; rod
15 mm/s at 12 V), so each figure is printed at the rated and at a lower supply, kinematic and coupled.
No rclpy: the node only forwards these commands to this plant.
"""
from __future__ import annotations

import numpy as np

from handarm_ros.core import load_model, load_motion
from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.core.plant import Plant

THUMB, ROD2 = CONTROL_NAMES.index("thumb_rotation_joint"), CONTROL_NAMES.index("finger_2_actuator")
T_RUN = 2.0  # s of simulated time: the rod's 21 mm at 15 mm/s and a little more


def fractions(model, q0: np.ndarray, dynamics: str, servo_v: float, linear_v: float) -> tuple[float, float]:
    """The thumb's and the rod's largest speed over the run, as fractions of w_0 V / V_n and v_0 V / V_n."""
    plant = Plant(model, dynamics=dynamics, q0=q0, servo_voltage=servo_v, linear_voltage=linear_v)
    mask = np.zeros(len(CONTROL_NAMES), dtype=bool)
    mask[[THUMB, ROD2]] = True
    target = plant.q.copy()
    target[THUMB], target[ROD2] = -0.7, plant.range[ROD2, 1]
    plant.command_position(target, mask)
    w = v = 0.0
    for _ in range(int(round(T_RUN / plant.dt))):
        plant.step()
        _, qd, _ = plant.measure()
        w, v = max(w, abs(qd[THUMB])), max(v, qd[ROD2])
    return w / (6.54 * servo_v / 6.0), v / (0.015 * linear_v / 12.0)


def main() -> None:
    model = load_model()
    q0 = load_motion().evaluate(np.array([0.0]))[0][0]
    print(f"step command from rest, {T_RUN} s: largest speed / no-load speed at the bus voltage")
    print(f"  {'dynamics':<10} {'servo V':>8} {'rod V':>6} {'thumb':>9} {'rod':>9}")
    for dynamics in ("kinematic", "coupled"):
        for servo_v, linear_v in ((6.0, 12.0), (4.8, 6.0)):
            thumb, rod = fractions(model, q0, dynamics, servo_v, linear_v)
            print(f"  {dynamics:<10} {servo_v:8.1f} {linear_v:6.1f} {thumb:9.5f} {rod:9.5f}")


if __name__ == "__main__":
    main()
