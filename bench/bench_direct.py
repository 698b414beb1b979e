#!/usr/bin/env python3
"""Direct dynamics speed: simulated seconds per wall-clock second.

Runs the thesis scenario through the direct dynamics the way `handarm simulate` does (outputs every
1 ms, end stops, the accelerations at the outputs):

* the round trip (the inverse-dynamics efforts of the imposed motion fed back, DOP853 at the accuracy
  that reproduces the motion to better than 1e-6 rad), the efforts at each time and from a 1 ms table;
* the coupled mode (the actuator models driven by the scenario, controllers at 1 kHz, RK4 at 1 ms).

Prints the machine's load average at the start, the right-hand sides, the best wall time of
``--repeat`` runs, the real-time factor and the deviation from the imposed (or commanded) motion.

``--cli N`` instead runs ``handarm simulate --out DIR --no-plots`` (the round trip) and the same with
``--coupled`` N times each, as separate processes the way a user runs them, and reports the integration
time the CLI prints (best and range of N); ``--against DIR`` interleaves each run with the same command
on another checkout of the project (its package first on PYTHONPATH, the same interpreter), so that a
before/after comparison sees the same phases of a noisy machine.

    .venv/bin/python bench/bench_direct.py [--rtol 1e-10] [--repeat 3]
    .venv/bin/python bench/bench_direct.py --cli 7 [--against /path/to/other/checkout]
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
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


CLI_MODES = (("round trip", ()), ("--coupled", ("--coupled",)))
# its integration time (3 decimals) and, finer, the simulated seconds per wall second (3 digits)
_INTEGRATION = re.compile(r"^integration wall time: ([0-9.]+) s \(([0-9.e+]+) simulated s per wall s\)",
                          re.MULTILINE)
HERE = str(Path(__file__).resolve().parents[1])  # this checkout


def _cli_once(checkout: str, extra: tuple[str, ...], span: float) -> float:
    """The integration time `handarm simulate --out DIR --no-plots` prints (from its rate, the finer figure),
    in a process of its own whose package is ``checkout``'s (first on the path; run from the output
    directory, so that the working directory's package does not come first)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([checkout] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    with tempfile.TemporaryDirectory() as out:
        code = "import sys; from handarm_ros.cli import main; sys.exit(main())"
        done = subprocess.run([sys.executable, "-c", code, "simulate", "--out", out, "--no-plots", *extra],
                              env=env, cwd=out, capture_output=True, text=True, check=False)
    m = _INTEGRATION.search(done.stdout)
    if done.returncode != 0 or m is None or checkout not in done.stdout:  # its model line names the checkout
        raise SystemExit(f"handarm simulate {' '.join(extra)} in {checkout} failed ({done.returncode}): "
                         f"{done.stderr.strip()}")
    return span / float(m.group(2))


def cli(n: int, against: str | None) -> int:
    """--cli: the CLI's own integration figures, N runs of each mode, interleaved with --against."""
    span = load_motion().t_end - load_motion().t_start
    sides = [("this checkout", HERE)] + ([(f"against {against}", str(Path(against).resolve()))] if against else [])
    for _label, extra in CLI_MODES:  # compile or load the kernels of each side, not counted
        for _side, checkout in sides:
            _cli_once(checkout, extra, span)
    times: dict[tuple[str, str], list[float]] = {(m, s): [] for m, _ in CLI_MODES for s, _ in sides}
    for _ in range(n):
        for mode, extra in CLI_MODES:
            for side, checkout in sides:
                times[mode, side].append(_cli_once(checkout, extra, span))
    print(f"handarm simulate --out DIR --no-plots [--coupled], {n} runs each, interleaved; the integration "
          f"time it prints ({span:g} s simulated / its rate)")
    print(f"{'mode':12s} {'checkout':40s} {'best s':>7s} {'range s':>13s} {'best x real time':>17s}")
    for mode, _ in CLI_MODES:
        for side, _ in sides:
            t = times[mode, side]
            print(f"{mode:12s} {side[:40]:40s} {min(t):7.4f} {min(t):6.4f}-{max(t):.4f} {span / min(t):17.1f}")
        if against:
            ratio = min(times[mode, sides[0][0]]) / min(times[mode, sides[1][0]])
            print(f"{mode:12s} {'best this / best against':40s} {ratio:7.2f}")
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--rtol", type=float, default=1e-10)
    ap.add_argument("--atol", type=float, default=1e-12)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cli", type=int, metavar="N", help="time `handarm simulate` itself, N runs of each mode")
    ap.add_argument("--against", metavar="DIR", help="with --cli: interleave with this other checkout")
    args = ap.parse_args(argv)
    print(f"load average at the start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} cores)")
    if args.cli:
        return cli(args.cli, args.against)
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
