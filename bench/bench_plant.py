#!/usr/bin/env python3
"""The simulated hardware's plant (handarm_ros.core.plant): accuracy of each
fixed-step method against the reference integrator, and microseconds per step.

Accuracy: the thesis scenario as the position command of the 13 actuator
models from rest (what ``handarm simulate --coupled`` runs), integrated by
core.direct.simulate with coupled_efforts (LSODA at rtol 1e-9 as the
reference; the CLI's rtol 1e-6 is printed against it), and by the plant at
each method and step, with the command

* ``exact``: evaluated at every stage time (the integrator's own error);
* ``held``: sampled every 1 ms and held (the node's set-points at 1 kHz).

Compared over t = 0 ... 0.56 s: the reference, which has no hard stops, takes
servo 2 beyond its mechanical range (pi) at 0.565 s, where the plant stops it.

Cost: best time of one step (coupled: each method, by the compiled step of
core.plant_kernel, the plant's only step, and by the Python oracle of the
tests, test/_plant_oracle.py, for scale; kinematic) at a mid-motion state, and
of one statuses() call; then the mean and median over the scenario's steps as
the node runs them. The "exact" command (evaluated at every stage) needs a
Python command, so it runs on the oracle.

    .venv/bin/python bench/bench_plant.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from _timing import best_time
from handarm_ros.core import load_model, load_motion
from handarm_ros.core.coupling import coupled_efforts
from handarm_ros.core.direct_run import simulate
from handarm_ros.core.plant import DT, METHOD, METHODS, Plant

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "test"))
from _plant_oracle import ReferencePlant  # noqa: E402 - the tests' Python step

T_COMPARE = 0.56
SAMPLE = 1e-3


def reference(model, motion, rtol, efforts_fn):
    t = np.round(np.arange(0.0, T_COMPARE + 1e-9, SAMPLE), 12)
    q0 = motion.evaluate(t[:1])[0][0]
    t0 = time.perf_counter()
    sim = simulate(model, coupled_efforts(model, motion), (0.0, T_COMPARE), q0, np.zeros(13), t_eval=t,
                   method="LSODA", rtol=rtol, atol=1e-12, efforts_fn=efforts_fn)
    assert sim.success, sim.message
    return sim.q, sim.nfev, time.perf_counter() - t0


def run_plant(model, motion, method, dt, held):
    tt = np.round(np.arange(0.0, T_COMPARE + 1e-9, SAMPLE), 12)
    commands = motion.evaluate(tt)[0]
    p = Plant(model, q0=commands[0], dt=dt, method=method) if held else \
        ReferencePlant(model, q0=commands[0], dt=dt, method=method)
    if not held:
        p.command_fn = lambda t: motion.evaluate(np.array([t]))[0][0]
    n = int(round(T_COMPARE / dt))
    qs, ts = [p.q.copy()], [0.0]
    for _ in range(n):
        if held:
            p.command_position(commands[int(np.floor(p.t / SAMPLE + 1e-9))])
        p.step()
        qs.append(p.q.copy())
        ts.append(p.t)
    ts = np.array(ts)
    k = np.round(ts / SAMPLE).astype(int)
    on_grid = np.abs(ts / SAMPLE - k) < 1e-6
    return np.array(qs)[on_grid], k[on_grid]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="timings only")
    args = ap.parse_args(argv)
    model = load_model()
    motion = load_motion()
    from handarm_ros.core.dynamics import efforts

    efforts_fn = efforts
    q0 = motion.evaluate(np.array([0.3]))[0][0]
    step_cmd = q0 + np.r_[0.05 * np.ones(8), np.zeros(5)]
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"plant default: {METHOD} at dt = {DT * 1e3:g} ms")
    print("\ncost per step (best of 7, mid-motion state of the thesis scenario):")
    for dyn, methods in (("coupled", METHODS), ("kinematic", (METHOD,))):
        for m in methods:
            cost = {}
            for compiled in ((True, False) if dyn == "coupled" else (False,)):
                p = (Plant if compiled or dyn == "kinematic" else ReferencePlant)(model, dynamics=dyn, q0=q0, method=m)
                p.command_position(step_cmd)

                def one(p=p):
                    p.q, p.qd = q0.copy(), np.zeros(13)
                    p.step()

                us = cost[compiled] = best_time(one, 7) * 1e6
                path = ("compiled" if compiled else "oracle") if dyn == "coupled" else "python"
                print(f"  {dyn:9s} {m if dyn == 'coupled' else '-':6s} {path:8s} {us:7.0f} us/step   "
                      f"{us / (DT * 1e6) * 100:5.1f} % of one core at real time (dt {DT * 1e3:g} ms)")
            if len(cost) == 2:
                print(f"  {'':9s} {'':6s} {'':8s} compiled {cost[False] / cost[True]:.2f} x faster")
    p = Plant(model, q0=q0)
    print(f"  statuses() {best_time(p.statuses, 7) * 1e6:.0f} us;  measure() {best_time(p.measure, 7) * 1e6:.0f} us")
    commands = motion.evaluate(motion.sample_times(DT))[0]
    print(f"sustained (mean over the {commands.shape[0]} steps of the thesis scenario, commands applied, as the "
          "node runs it; best of 3 runs):")
    for dyn in ("coupled", "kinematic"):
        best, med = float("inf"), float("inf")
        for _ in range(3):
            p = Plant(model, dynamics=dyn, q0=commands[0])
            each = np.empty(commands.shape[0])
            t0 = time.perf_counter()
            for k, c in enumerate(commands):
                t1 = time.perf_counter()
                p.command_position(c)
                p.step()
                each[k] = time.perf_counter() - t1
            best = min(best, (time.perf_counter() - t0) / commands.shape[0])
            med = min(med, float(np.median(each)))
        path = "compiled" if dyn == "coupled" else "python"
        print(f"  {dyn:9s} {METHOD if dyn == 'coupled' else '-':6s} {path:8s} {best * 1e6:7.0f} us/step mean, "
              f"{med * 1e6:5.0f} us median")
    if args.quick:
        return 0

    print(f"\naccuracy over t = 0 ... {T_COMPARE} s of the thesis scenario (coupled, from rest):")
    q_ref, nfev, wall = reference(model, motion, 1e-9, efforts_fn)
    q_cli, nfev_cli, wall_cli = reference(model, motion, 1e-6, efforts_fn)
    e = np.abs(q_cli - q_ref).max(axis=0)
    print(f"  reference LSODA rtol 1e-9: {nfev} right-hand sides, {wall:.1f} s; the CLI's rtol 1e-6 "
          f"({nfev_cli} RHS, {wall_cli:.1f} s) is within {e[:8].max():.2e} rad, {e[8:].max():.2e} m of it")
    print(f"  {'method':6s} {'step':>7s} {'command':8s} {'max |q - q_ref| servos':>24s} {'rods':>10s}")
    for m in METHODS:
        for dt in (0.5e-3, 1e-3, 2e-3):
            for held in (False, True):
                q, k = run_plant(model, motion, m, dt, held)
                err = np.abs(q - q_ref[k]).max(axis=0)
                j = int(err[:8].argmax())
                print(f"  {m:6s} {dt * 1e3:5.2f}ms {'held' if held else 'exact':8s} {err[:8].max():13.2e} rad "
                      f"(joint {j + 1}) {err[8:].max():9.2e} m", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
