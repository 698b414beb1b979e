#!/usr/bin/env python3
"""Direct dynamics speed: simulated seconds per wall-clock second.

Runs the thesis scenario through the direct dynamics the way `handarm simulate` does (outputs every
1 ms, end stops, the accelerations at the outputs):

* the round trip (the inverse-dynamics efforts of the imposed motion fed back, DOP853 at the accuracy
  that reproduces the motion to better than 1e-6 rad), the efforts at each time and from a 1 ms table;
* the coupled mode (the actuator models driven by the scenario, controllers at 1 kHz, RK4 at 1 ms).

Prints the machine's load average at the start, the right-hand sides, the best wall time of
``--repeat`` runs, the real-time factor and the deviation from the imposed (or commanded) motion.

    .venv/bin/python bench/bench_direct.py [--rtol 1e-10] [--repeat 3]
"""
from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

from handarm_ros.core import Model, load_model, load_motion
from handarm_ros.core.coupling import coupled_efforts
from handarm_ros.core.direct_run import Simulation, simulate
from handarm_ros.core.dynamics import efforts
from handarm_ros.core.effort_inputs import EffortInput, round_trip_efforts
from handarm_ros.core.timegrid import TimeGrid


def run(model: Model, motion: Any, inputs: EffortInput, repeat: int, **kw: Any) -> tuple[Simulation, float, float]:
    q0, qd0, _ = motion.evaluate(np.array([motion.t_start]))
    if kw.get("method") == "RK4":
        qd0 = np.zeros_like(qd0)
    grid = TimeGrid.spanning(motion.t_start, motion.t_end, 1e-3)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        sim = simulate(model, inputs, (motion.t_start, motion.t_end), q0[0], qd0[0], t_eval=grid, **kw)
        best = min(best, time.perf_counter() - t0)
    q, _, _ = motion.evaluate(sim.t)
    return sim, best, float(np.abs(sim.q - q).max())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--rtol", type=float, default=1e-10)
    ap.add_argument("--atol", type=float, default=1e-12)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"load average at the start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} cores)")
    model = load_model()
    motion = load_motion()
    span = motion.t_end - motion.t_start
    tt = motion.sample_times(1e-3)
    q, qd, qdd = motion.evaluate(tt)
    t0 = time.perf_counter()
    table = EffortInput.from_table(tt, efforts(model, q, qd, qdd))
    cases = [
        ("round trip, inverse dynamics at each time", round_trip_efforts(model, motion),
         dict(rtol=args.rtol, atol=args.atol)),
        ("round trip, 1 ms table, cubic spline", table, dict(rtol=args.rtol, atol=args.atol)),
        ("coupled, controllers at 1 kHz, RK4 1 ms", coupled_efforts(model, motion, control_rate=1000.0),
         dict(method="RK4", step=1e-3)),
    ]
    for _label, inputs, kw in cases:  # compile or load the kernels, not timed
        run(model, motion, inputs, 1, **kw)
    print(f"(kernels ready in {time.perf_counter() - t0:.2f} s: compile or cache load)")
    print(f"thesis scenario ({span:g} s), outputs every 1 ms; round trip DOP853 rtol {args.rtol:g} atol "
          f"{args.atol:g}; best of {args.repeat}")
    print(f"{'case':44s} {'RHS':>6s} {'wall s':>8s} {'sim s / wall s':>15s} {'max |dq|':>10s}")
    for label, inputs, kw in cases:
        sim, wall, dev = run(model, motion, inputs, args.repeat, **kw)
        print(f"{label:44s} {sim.nfev:6d} {wall:8.3f} {span / wall:15.2f} {dev:10.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
