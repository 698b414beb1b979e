#!/usr/bin/env python3
"""Kinematics and inverse dynamics of the core (the compiled kernels), as a user calls them.

Prints the first-call time of each compiled entry point in this process (compile, or load from numba's
cache), then the best of several repetitions (the least disturbed by the machine) of
``kinematics()``, ``inverse_dynamics()`` (all 61 reactions and the efforts) and ``efforts()``, for one
sample at a time (what a 1 kHz node does), for the 14-sample batch of one direct-dynamics right-hand side,
and batched over the thesis scenario, serial and threaded (``parallel=True``); the equations of motion of
one state (A, D, the solve: one direct-dynamics right-hand side, through core.eom and in one compiled
call), the kinematics without accelerations, the ratio of ``efforts()`` of one sample to Pinocchio's RNEA
on the project's URDF (when pinocchio is installed; interleaved rounds, the best of each) and
``fast.efforts_one`` (one sample at a time, the round trip's call). For scale it also times the two
independent numpy checks of the test suite, the virtual powers (6.28) and the dense 270 x 270 solve.

    .venv/bin/python bench/bench_core.py [--config FILE] [--repeat N] [--cold]

--cold also measures, in child processes, a compile into an empty cache directory and a second process
loading that cache.
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

from handarm_ros.core import eom, fast, kinematics, load_model, load_motion
from handarm_ros.core.eom_kernel import accelerations_fn
from handarm_ros.core.dynamics import efforts, efforts_virtual_power, inverse_dynamics, inverse_dynamics_dense

from _timing import best_time

# What a child process prints for --cold: the first call of each entry point.
_FIRST_CALLS = """
import time, numpy as np
t0 = time.perf_counter()
from handarm_ros.core import kinematics, load_model
from handarm_ros.core.dynamics import efforts, inverse_dynamics
m = load_model(); q = np.r_[np.zeros(8), 0.012, 0.01 * np.ones(4)]
t1 = time.perf_counter(); k = kinematics(m, q); t2 = time.perf_counter()
inverse_dynamics(m, q); t3 = time.perf_counter()
efforts(m, q); t4 = time.perf_counter()
kinematics(m, np.tile(q, (100, 1)), parallel=True); efforts(m, np.tile(q, (100, 1)), parallel=True)
t5 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f} {t3 - t2:.3f} {t4 - t3:.3f} {t5 - t4:.3f}")
"""


def first_calls(model, q1, qb):
    """Seconds of the first call of each compiled entry point in this process, and whether it was compiled."""
    out = []
    for name, fn, entry in (
        ("kinematics, serial", lambda: kinematics(model, q1), fast._kin_serial),
        ("inverse dynamics, serial", lambda: inverse_dynamics(model, q1), fast._dyn_serial),
        ("kinematics, threaded", lambda: kinematics(model, qb, parallel=True), fast._kin_parallel),
        ("efforts, threaded", lambda: efforts(model, qb, parallel=True), fast._dyn_parallel),
    ):
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        st = entry.stats
        how = "compiled" if sum(st.cache_misses.values()) else "cache load" if sum(st.cache_hits.values()) else "?"
        out.append((name, dt, how))
    return out


def cold_and_cached():
    """Compile into an empty cache directory in one child process, load it in a second."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        rows = []
        for label in ("cold (empty cache)", "cached (2nd process)"):
            r = subprocess.run([sys.executable, "-c", _FIRST_CALLS], env=env, capture_output=True, text=True,
                               check=True)
            rows.append((label, [float(x) for x in r.stdout.split()]))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None, help="model YAML (default: config/handarm.yaml)")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cold", action="store_true", help="also time a cold compile and a cache load (child processes)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()

    import numba

    model = load_model(args.config)
    motion = load_motion()
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"handarm core benchmark: numba {numba.__version__}, numpy {np.__version__}, "
          f"Python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} CPUs, "
          f"{numba.get_num_threads()} numba threads")
    t = motion.sample_times(1e-3)
    q, qd, qdd = motion.evaluate(t)
    i = len(t) // 2

    print("\nfirst calls in this process:")
    for name, dt, how in first_calls(model, q[i], q[:100]):
        print(f"  {name:24s}: {dt:8.3f} s  ({how})")
    print(f"  threading layer: {numba.threading_layer()}; 'threaded' below is parallel=True (opt-in)")
    if args.cold:
        print("first calls in child processes (import+load_model, kinematics 1, dynamics 1, efforts 1, "
              "threaded 100 + 100):")
        for label, secs in cold_and_cached():
            print(f"  {label:22s}: " + "  ".join(f"{s:7.3f}" for s in secs) + f"   total {sum(secs[1:]):7.3f} s")

    cases = [
        ("kinematics()", lambda x, par: kinematics(model, *x, parallel=par)),
        ("inverse_dynamics() (61 reactions + efforts)", lambda x, par: inverse_dynamics(model, *x, parallel=par)),
        ("efforts() (13 efforts only)", lambda x, par: efforts(model, *x, parallel=par)),
    ]
    print(f"\n{'per sample (us), best of ' + str(args.repeat):48s} {'serial':>9s} {'threaded':>9s} {'samples/s':>12s}")
    rep = (np.repeat(q[i:i + 1], 14, 0), np.repeat(qd[i:i + 1], 14, 0), np.vstack([np.zeros(13), np.eye(13)]))
    batches = [(1, "one sample", (q[i], qd[i], qdd[i])),
               (14, "batch of 14 (one direct-dynamics RHS: qdd = 0, e_1 .. e_13)", rep)]
    for dt in (1e-3, 1e-4):
        arrays = motion.evaluate(motion.sample_times(dt))
        batches.append((len(arrays[0]), f"scenario, dt = {dt:g} s: {len(arrays[0])} samples", arrays))
    for n, label, x in batches:
        print(f"{label}:")
        for name, fn in cases:
            t_ser = best_time(lambda fn=fn, x=x: fn(x, False), args.repeat)
            t_thr = best_time(lambda fn=fn, x=x: fn(x, True), args.repeat) if n >= fast.PARALLEL_MIN else float("nan")
            best = np.nanmin([t_ser, t_thr])
            print(f"  {name:46s} {t_ser / n * 1e6:9.2f} {t_thr / n * 1e6:9.2f} {n / best:12,.0f}")

    print("\nthe equations of motion of one state (7.12), one compiled call each (core.eom_kernel):")
    x1 = (q[i], qd[i])
    t_jac = best_time(lambda: eom.mass_matrix_and_bias(model, *x1), args.repeat)
    t_thesis = best_time(lambda: eom.mass_matrix_and_bias(model, *x1, method=eom.THESIS), args.repeat)
    A, D = eom.mass_matrix_and_bias(model, *x1)
    Q = efforts(model, q[i], qd[i], qdd[i])[0]
    t_solve = best_time(lambda: eom.solve_accelerations(A, D, Q), args.repeat)
    print(f"  A from the body Jacobians + D by one inverse dynamics    {t_jac * 1e6:9.2f} us")
    print(f"  A, D by the thesis' 14 inverse dynamics (7.21)-(7.24)   {t_thesis * 1e6:9.2f} us  (the check)")
    print(f"  qdd = A^-1 (Q - D), Cholesky (7.17)                       {t_solve * 1e6:9.2f} us")
    print(f"  one right-hand side: A, D and the solve                   {(t_jac + t_solve) * 1e6:9.2f} us")
    rhs = accelerations_fn(model)
    t_rhs = best_time(lambda: rhs(q[i], qd[i], Q), args.repeat)
    print(f"  one right-hand side in one compiled call (A, D, solve)    {t_rhs * 1e6:9.2f} us")
    t_vel = best_time(lambda: fast.velocity_kinematics(model, q[i], qd[i]), args.repeat)
    t_kin = best_time(lambda: kinematics(model, q[i], qd[i], qdd[i]), args.repeat)
    print(f"  kinematics() of one sample {t_kin * 1e6:9.2f} us; without accelerations (fast.velocity_kinematics) "
          f"{t_vel * 1e6:9.2f} us")

    print("\nagainst Pinocchio's RNEA on the project's URDF (a tree: no loops, no reactions):")
    try:
        import pinocchio as pin
    except ImportError:
        print("  pinocchio not installed (pip install pin, requirements-dev.txt): skipped")
    else:
        from handarm_ros.core.urdf import urdf_xml

        pm = pin.buildModelFromXML(urdf_xml(model))
        pdata = pm.createData()
        rng = np.random.default_rng(0)
        pq = pin.randomConfiguration(pm) if np.all(np.isfinite(pm.upperPositionLimit)) else pin.neutral(pm)
        pv, pa = rng.normal(size=pm.nv), rng.normal(size=pm.nv)
        x1 = (q[i], qd[i], qdd[i])
        one = fast.efforts_one(model)
        pins, effs, ones = [], [], []
        for _ in range(3):  # interleaved, so that both see the same load
            pins.append(best_time(lambda: pin.rnea(pm, pdata, pq, pv, pa), args.repeat))
            effs.append(best_time(lambda: efforts(model, *x1), args.repeat))
            ones.append(best_time(lambda: one(*x1), args.repeat))
        # the best of each over the rounds: a ratio per round would be lowest where rnea() was disturbed
        t_pin, t_eff = min(pins), min(effs)
        print(f"  pinocchio {pin.__version__}: rnea(), {pm.nv} joints             {t_pin * 1e6:9.2f} us")
        print(f"  efforts() of one sample, 45 bodies with the loops          {t_eff * 1e6:9.2f} us")
        print(f"  ratio efforts() / rnea()                                   {t_eff / t_pin:9.2f}  "
              "(best of 3 interleaved rounds each)")
        print(f"  fast.efforts_one() of one sample (the round trip's call)   {min(ones) * 1e6:9.2f} us")

    print("\nthe independent checks (numpy, test suite only), per sample over 81 scenario samples:")
    x = motion.evaluate(motion.sample_times(1e-2))
    k = kinematics(model, *x)
    t_vp = best_time(lambda: efforts_virtual_power(model, *x, kin=k), 3)
    t_dense = best_time(lambda: inverse_dynamics_dense(model, k), 3)
    print(f"  virtual powers (6.28), efforts only            {t_vp / 81 * 1e6:9.0f} us")
    print(f"  dense 270 x 270 solve (6.1.12), all reactions  {t_dense / 81 * 1e6:9.0f} us")
    print(f"\ntotal {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
