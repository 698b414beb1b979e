#!/usr/bin/env python3
"""Accuracy figures of the kinematics and the inverse dynamics over the thesis scenario: the errors the
tests bound with their tolerances (test_kinematics.py, test_dynamics.py), printed as measured.

    .venv/bin/python bench/bench_accuracy.py

* kinematics (chapters 4, 5) against central finite differences of itself in time (step H), and the
  loop closures' residuals and the frames' orthonormality (rounding only);
* the inverse dynamics (chapter 6): the decoupled solve against the dense 270 x 270 one, the virtual
  powers (6.25)-(6.28) against Newton-Euler, and the power balance sum Q qd = dE/dt - P_ext with a tip
  force on finger 2.

Each figure is printed with the largest magnitude of its quantity, so that it reads as a relative error.
"""
from __future__ import annotations

import numpy as np

from handarm_ros.core import kinematics, load_model, load_motion, loop_residuals
from handarm_ros.core.dynamics import Loads, efforts_virtual_power, energies, inverse_dynamics, inverse_dynamics_dense

DT = 1e-3  # the scenario sampling: 801 samples over 0 ... 0.8 s
H = 1e-5  # the finite-difference step in time (s)


def row(what: str, err: float, scale: float) -> None:
    print(f"  {what:<48} {err:10.3e}   of {scale:10.3e}   relative {err / scale if scale else float('nan'):.2e}")


def main() -> None:
    model = load_model()
    motion = load_motion()
    t = motion.sample_times(DT)
    inner = t[(t - H > 0.0) & (t + H < 0.8)]  # where every law is smooth
    q, qd, qdd = motion.evaluate(inner)
    k0 = kinematics(model, q, qd, qdd)
    kp, km = (kinematics(model, *motion.evaluate(x)) for x in (inner + H, inner - H))

    print(f"kinematics over the scenario ({inner.size} samples), against central differences, h = {H:g} s")
    for pos, vel in (("p", "v"), ("v", "a"), ("omega", "eps"), ("origin", "v_origin")):
        fd = (getattr(kp, pos) - getattr(km, pos)) / (2 * H)
        ref = getattr(k0, vel)
        row(f"{vel} vs FD of {pos}", float(np.max(np.abs(fd - ref))), float(np.max(np.abs(ref))))
    d = kp.jq - km.jq
    revolute = np.array([not j.prismatic for j in model.joints])
    d[:, revolute] = (d[:, revolute] + np.pi) % (2 * np.pi) - np.pi  # unwrap across +-pi
    row("jqd vs FD of jq", float(np.max(np.abs(d / (2 * H) - k0.jqd))), float(np.max(np.abs(k0.jqd))))
    res = loop_residuals(model, k0)
    row("loop residual (m)", max(float(np.max(r)) for r in res.values()), 1.0)
    rtr = np.swapaxes(k0.R, -1, -2) @ k0.R
    row("|R^T R - I|", float(np.max(np.abs(rtr - np.eye(3)))), 1.0)

    qa, qda, qdda = motion.evaluate(t)
    kin = kinematics(model, qa, qda, qdda)
    ne = inverse_dynamics(model, qa, qda, qdda)
    print(f"inverse dynamics over the scenario ({t.size} samples)")
    dense = inverse_dynamics_dense(model, kinematics(model, qa[::40], qda[::40], qdda[::40]))
    for name in ("efforts", "R", "M"):
        a, b = getattr(ne, name)[::40], getattr(dense, name)
        row(f"decoupled vs dense solve: {name} (every 40th)", float(np.max(np.abs(a - b))),
            float(np.max(np.abs(b))))
    vp = efforts_virtual_power(model, qa, qda, qdda, kin=kin)
    row("virtual powers vs Newton-Euler: efforts", float(np.max(np.abs(vp - ne.efforts))),
        float(np.max(np.abs(ne.efforts))))

    force = np.zeros((5, 3))
    force[1] = [0.8, -0.5, 1.2]  # N on the tip of finger 2
    e_p, e_m = (sum(energies(model, k)) for k in (kp, km))
    p_ext = k0.v[:, model.point_index("finger_2_E")] @ force[1]
    eff = inverse_dynamics(model, q, qd, qdd, Loads(tip_force=force)).efforts
    p_motor = np.einsum("nk,nk->n", eff, qd)
    balance = p_motor - ((e_p - e_m) / (2 * H) - p_ext)
    row("power balance: sum Q qd - (dE/dt - P_ext) (W)", float(np.max(np.abs(balance))),
        float(np.max(np.abs(p_motor))))


if __name__ == "__main__":
    main()
