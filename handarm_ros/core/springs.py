"""The springs' wrenches in the compiled Newton-Euler pass (:func:`.dynamics_kernel.dynamics_one`).

:func:`apply` adds each spring's force and moment to the bodies it joins, as the tip loads (6.21)-(6.22) are
added: an applied load on the right-hand side of (6.1)-(6.2), so the joint reactions and the motor efforts
balance the springs with the inertia and gravity. It reads only what the kinematics already gives the kernel:
each body's R and centre of mass. The spring tables are packed once per model (:func:`.packed.spring_tables`); the
numpy counterpart (energy, virtual powers) is :mod:`.compensation`. Not cached on its own: it is compiled into
the salted entry points (workspace.kernel_salt hashes this file), so a change here recompiles them.
"""
from __future__ import annotations

import math

from numba import njit

from .workspace import F64, I64

from .packed import (  # noqa: F401 - the kernel reads these as compile-time constants
    LINEAR, SI_A, SI_B, SI_FLAG, SI_KIND, SR_A, SR_B, SR_F0, SR_FRAME, SR_K, SR_L0, SR_T0, SR_TC, SR_TK,
)


@njit
def _at(R: F64, p: F64, c0: int, b: int, sr: F64, col: int) -> tuple[float, float, float, float, float, float]:
    """Global position of a spring end and its arm from the body's centre of mass (zero arm on frame 0)."""
    x0, x1, x2 = sr[col], sr[col + 1], sr[col + 2]
    if b < 0:
        return x0, x1, x2, 0.0, 0.0, 0.0
    r0 = R[b, 0, 0] * x0 + R[b, 0, 1] * x1 + R[b, 0, 2] * x2
    r1 = R[b, 1, 0] * x0 + R[b, 1, 1] * x1 + R[b, 1, 2] * x2
    r2 = R[b, 2, 0] * x0 + R[b, 2, 1] * x1 + R[b, 2, 2] * x2
    return p[c0 + b, 0] + r0, p[c0 + b, 1] + r1, p[c0 + b, 2] + r2, r0, r1, r2


@njit
def _push(rf: F64, rt: F64, b: int, f0: float, f1: float, f2: float, r0: float, r1: float, r2: float) -> None:
    """An applied force f at arm r from body b's centre of mass, moved to the right-hand side."""
    if b < 0:
        return
    rf[b, 0] -= f0
    rf[b, 1] -= f1
    rf[b, 2] -= f2
    rt[b, 0] -= r1 * f2 - r2 * f1
    rt[b, 1] -= r2 * f0 - r0 * f2
    rt[b, 2] -= r0 * f1 - r1 * f0


@njit
def apply(spring_i: I64, spring_r: F64, R: F64, p: F64, c0: int, rf: F64, rt: F64) -> None:
    """Subtract every spring's wrench from rf, rt (45, 3), the forces and moments about the centres of mass
    that the joints must balance (c0: index of the first centre of mass among the points p)."""
    for s in range(spring_i.shape[0]):
        sr = spring_r[s]
        if spring_i[s, SI_KIND] == LINEAR:
            ba, bb = spring_i[s, SI_A], spring_i[s, SI_B]
            xa0, xa1, xa2, ra0, ra1, ra2 = _at(R, p, c0, ba, sr, SR_A)
            xb0, xb1, xb2, rb0, rb1, rb2 = _at(R, p, c0, bb, sr, SR_B)
            d0, d1, d2 = xb0 - xa0, xb1 - xa1, xb2 - xa2
            if spring_i[s, SI_FLAG]:
                t = sr[SR_K]  # tension per unit length: T / L = k
            else:
                length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                if length == 0.0:
                    continue  # no direction: the loader refuses such a design at its reference pose
                t = (sr[SR_F0] + sr[SR_K] * (length - sr[SR_L0])) / length
            # the spring pulls b towards a and a towards b
            _push(rf, rt, bb, -t * d0, -t * d1, -t * d2, rb0, rb1, rb2)
            _push(rf, rt, ba, t * d0, t * d1, t * d2, ra0, ra1, ra2)
        else:
            ch, par, ax = spring_i[s, SI_A], spring_i[s, SI_B], spring_i[s, SI_FLAG]
            ii = (ax + 1) % 3
            jj = (ax + 2) % 3
            # M = F^T Rp^T Rc = T_axis(q): its (jj, ii) and (ii, ii) entries are sin q and cos q
            mji = 0.0
            mii = 0.0
            for r in range(3):
                for c in (ii, jj):
                    pf = 0.0  # (Rp F)[r, c]
                    for k in range(3):
                        rpk = (1.0 if r == k else 0.0) if par < 0 else R[par, r, k]
                        pf += rpk * sr[SR_FRAME + 3 * k + c]
                    if c == jj:
                        mji += pf * R[ch, r, ii]
                    else:
                        mii += pf * R[ch, r, ii]
            q = math.atan2(mji, mii)
            q += 2.0 * math.pi * round((sr[SR_TC] - q) / (2.0 * math.pi))  # the servo's range is under a turn
            m = -sr[SR_TK] * (q - sr[SR_T0])
            a0, a1, a2 = R[ch, 0, ax], R[ch, 1, ax], R[ch, 2, ax]
            rt[ch, 0] -= m * a0
            rt[ch, 1] -= m * a1
            rt[ch, 2] -= m * a2
            if par >= 0:
                rt[par, 0] += m * a0
                rt[par, 1] += m * a1
                rt[par, 2] += m * a2
