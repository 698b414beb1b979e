#!/usr/bin/env python3
"""Accuracy figures of the direct dynamics (chapter 7) over the thesis scenario: the errors that
test_direct.py and test_direct_endstops.py bound with their tolerances, printed as measured.

    .venv/bin/python bench/bench_accuracy_direct.py

* the round trip of section 7.4: the efforts of the inverse dynamics integrated back (DOP853), against
  the imposed motion, per parameter;
* the cubic and linear effort tables against the exact efforts, at the tables' mid-points and in the
  motion they drive;
* energy E = T + V with gravity only and zero efforts, relative to the kinetic energy exchanged;
* the sampled controller (1 kHz, zero-order hold) by RK4 at one step a tick against DOP853 at rtol 1e-9.
"""
from __future__ import annotations

import numpy as np

from handarm_ros.core import CONTROL_NAMES, kinematics, load_model, load_motion
from handarm_ros.core.coupling import coupled_efforts
from handarm_ros.core.direct_run import simulate
from handarm_ros.core.dynamics import efforts, energies
from handarm_ros.core.effort_inputs import EffortInput, round_trip_efforts

T_END = 0.8
T81 = np.linspace(0.0, T_END, 81)


def per_parameter(what: str, values: np.ndarray) -> None:
    print(f"  {what}")
    for name, v in zip(CONTROL_NAMES, values, strict=True):
        print(f"    {name:22s} {v:10.3e}")


def main() -> None:
    model = load_model()
    motion = load_motion()
    q, qd, _ = motion.evaluate(T81)

    sim = simulate(model, round_trip_efforts(model, motion), (0.0, T_END), q[0], qd[0], t_eval=T81)
    print(f"round trip over 0 ... {T_END} s (DOP853, {sim.nfev} right-hand sides)")
    per_parameter("max |q_sim - q| (rad, m)", np.abs(sim.q - q).max(axis=0))
    per_parameter("max |qd_sim - qd| (rad/s, m/s)", np.abs(sim.qd - qd).max(axis=0))

    ts = motion.sample_times(1e-3)
    table = efforts(model, *motion.evaluate(ts))
    tm = 0.5 * (ts[1:] + ts[:-1])
    exact_mid = efforts(model, *motion.evaluate(tm))
    print(f"effort tables of {ts.size} rows")
    # as test_direct integrates them: the cubic table by DOP853 (rtol 1e-10), the linear one (a kink at
    # every row) by RK45 at rtol 1e-7
    for kind, how in (("cubic", {}), ("linear", dict(method="RK45", rtol=1e-7, atol=1e-10))):
        inp = EffortInput.from_table(ts, table, kind)
        mid = np.abs(np.array([inp(x) for x in tm]) - exact_mid).max()
        run = simulate(model, inp, (0.0, T_END), q[0], qd[0], t_eval=T81, **how)
        dev = np.abs(run.q - q[: run.t.size]).max(axis=0)
        print(f"  {kind:6s} at the mid-points {mid:10.3e} N m (N); motion: servos {dev[:8].max():10.3e} rad, "
              f"rods {dev[8:].max():10.3e} m ({run.nfev} right-hand sides)")

    q0 = motion.evaluate(np.array([0.4]))[0][0]
    t = np.linspace(0.0, 0.1, 21)
    print("energy drift with gravity only, released at rest at the pose of t = 0.4 s, over 0.1 s")
    for rtol in (1e-10, 1e-8):
        run = simulate(model, EffortInput.constant(np.zeros(13)), (0.0, 0.1), q0, np.zeros(13), t_eval=t,
                       rtol=rtol, atol=rtol * 1e-2)
        kin_e, pot = energies(model, kinematics(model, run.q, run.qd, run.qdd))
        e = kin_e + pot
        print(f"  rtol {rtol:g}: max |E - E0| / max T = {np.abs(e - e[0]).max() / kin_e.max():10.3e} "
              f"(max T = {kin_e.max():.3g} J)")

    q0 = motion.evaluate(np.array([0.0]))[0][0]
    t = np.linspace(0.0, 0.3, 31)
    rk4 = simulate(model, coupled_efforts(model, motion, control_rate=1000.0), (0.0, 0.3), q0, np.zeros(13),
                   t_eval=t, method="RK4", step=1e-3)
    ref = simulate(model, coupled_efforts(model, motion, control_rate=1000.0), (0.0, 0.3), q0, np.zeros(13),
                   t_eval=t, method="DOP853", rtol=1e-9, atol=1e-12)
    dq = np.abs(rk4.q - ref.q).max(axis=0)
    print("sampled controller over 0.3 s: RK4 (1 ms) vs DOP853 (rtol 1e-9)")
    print(f"  servos {dq[:8].max():10.3e} rad, rods {dq[8:].max():10.3e} m; "
          f"right-hand sides {rk4.nfev} vs {ref.nfev}")


if __name__ == "__main__":
    main()
