#!/usr/bin/env python3
"""Direct dynamics speed: simulated seconds per wall-clock second.

Runs the round trip of the thesis scenario (the inverse-dynamics efforts of
the imposed motion fed back to the direct dynamics, DOP853) at the accuracy
that reproduces the motion to better than 1e-6 rad (the efforts at each
time, or from a 1 ms table); prints the number of right-hand sides, the wall
time, the real-time factor and the deviation.

    .venv/bin/python bench/bench_direct.py [--rtol 1e-10]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from handarm_ros.core import load_model, load_motion
from handarm_ros.core.direct_run import simulate
from handarm_ros.core.effort_inputs import EffortInput, round_trip_efforts
from handarm_ros.core.dynamics import efforts


def run(model, motion, inputs, efforts_fn, rtol, atol, t_eval):
    q0, qd0, _ = motion.evaluate(np.array([motion.t_start]))
    t0 = time.perf_counter()
    sim = simulate(model, inputs, (motion.t_start, motion.t_end), q0[0], qd0[0], t_eval=t_eval, rtol=rtol,
                   atol=atol, efforts_fn=efforts_fn)
    wall = time.perf_counter() - t0
    q, _, _ = motion.evaluate(sim.t)
    return sim, wall, float(np.abs(sim.q - q).max())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rtol", type=float, default=1e-10)
    ap.add_argument("--atol", type=float, default=1e-12)
    args = ap.parse_args(argv)
    model = load_model()
    motion = load_motion()
    span = motion.t_end - motion.t_start
    t_eval = motion.sample_times(1e-2)
    q, qd, qdd = motion.evaluate(t_eval[:2])
    t0 = time.perf_counter()
    efforts(model, q, qd, qdd)
    print(f"(kernels ready in {time.perf_counter() - t0:.2f} s: compile or cache load)")
    backends = [("compiled", efforts)]
    print(f"round trip of the thesis scenario ({span:g} s), DOP853 rtol {args.rtol:g} atol {args.atol:g}")
    print(f"{'backend':8s} {'efforts input':34s} {'RHS':>6s} {'wall s':>8s} {'sim s / wall s':>15s} {'max |dq|':>10s}")
    for name, fn in backends:
        tt = motion.sample_times(1e-3)
        q, qd, qdd = motion.evaluate(tt)
        inputs = [("inverse dynamics at each time", round_trip_efforts(model, motion, efforts_fn=fn)),
                  ("1 ms table, cubic spline", EffortInput.from_table(tt, fn(model, q, qd, qdd)))]
        for label, effort_input in inputs:
            sim, wall, dev = run(model, motion, effort_input, fn, args.rtol, args.atol, t_eval)
            print(f"{name:8s} {label:34s} {sim.nfev:6d} {wall:8.2f} {span / wall:15.2f} {dev:10.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
