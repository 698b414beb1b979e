"""The compiled kinematics of one sample (numba): relations (4.9)-(4.11) for positions, (5.1)-(5.10) for
rates and accelerations, the loop closures (4.11), (5.5), (5.10) by the two-bar solution of :mod:`.planar`.

:func:`kinematics_one` is the one implementation of the kinematics, behind
:func:`handarm_ros.core.kinematics.kinematics` (through :mod:`.fast`'s batches) and every compiled caller
(the inverse dynamics, the equations of motion, the nodes' per-sample step). It walks the bodies in compiled
loops with explicit 3-vector arithmetic (the small helpers below take and return scalars and tuples: no
array crosses a call in the hot loops). It takes the packed model (a FastModel), a workspace
(:class:`.workspace.Workspace`, the scratch and per-sample outputs) and the sample.

The checks are other algorithms, in numpy (test/ and :mod:`.kinematics`): finite differences of positions
and velocities, Poisson's relation, the URDF's forward kinematics, the loop-closure residuals.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .model import LINK8, N_FINGERS, PLATE
from .packed import (  # noqa: F401 - the kernels read these as compile-time constants
    FC_CGA, FC_CGB, FC_CGD, FC_O11, FC_O13, FC_O15, FC_O17, FC_U, FR_ALPHA, FR_BRA, FR_BRB, FR_BRD, FR_C12,
    FR_GA, FR_GB, FR_GD, FR_L15, FR_L17, FR_MID, FR_OFF, FR_PROX, FR_RA, FR_RB, FR_RD, FR_ROD, TC_CGF, TC_O10,
    TC_O8, TR_ANGF, TR_BRANCH, TR_COUPLER, TR_CRANK, TR_LF, TR_OFF, TR_PLANEZ, FastModel,
)
from .planar import DEAD_CENTRE_SIN
from .workspace import F64, Workspace

TwoBar = tuple[int, complex, complex, complex, complex, float, float, complex, float, float, float]
Vec = tuple[float, ...]

# Workspace.lg: the bars of each loop at the sample's positions, as planar vectors (re at k, im at k + 1), for
# the rates of the closures at unit input rate (the columns of A, eom_kernel.mass_matrix), which depend on
# the positions only: stored where the loops are solved so that they are not solved twice. Row 0, the
# thumb four-bar: its loop's ri, rj and the crank O8 O9; rows 1 + d, finger d: each loop's ri, rj and the
# levers on body 13 (O13 O14, O13 O17) and body 14 (O14 O16) that carry the next loops' pivots.
LG_RI1, LG_RJ1, LG_LEVER1 = 0, 2, 4  # the thumb's loop and crank; a finger's slider-crank and O13 O14
LG_R17, LG_RI2, LG_RJ2, LG_R16, LG_RI3, LG_RJ3 = 6, 8, 10, 12, 14, 16  # a finger's four-bars and levers

# Not cached on their own (plain njit): they inline code and constants of other modules (planar, packed,
# springs, workspace), so they are compiled into their cached callers, which are closures over
# workspace.kernel_salt() (the hash of every kernel source, part of numba's cache key).

# --------------------------------------------------------------------------- small helpers (scalars only: no
# arrays cross a call in the hot loops, which would cost an atomic reference count each)


@njit
def cross3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """a x b of two 3-vectors given by their components (no array in the hot loops)."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit
def _wrap(a: float) -> float:
    """Angle to (-pi, pi], as planar.wrap."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


@njit
def _dot2(a: complex, b: complex) -> float:
    return a.real * b.real + a.imag * b.imag


@njit
def unit_phasor(z: complex) -> complex:
    """z / |z|: the rotor exp(i angle(z))."""
    s = 1.0 / math.sqrt(z.real * z.real + z.imag * z.imag)
    return complex(z.real * s, z.imag * s)


@njit
def _angle(z: complex) -> float:
    return math.atan2(z.imag, z.real)


@njit
def two_bar_rates(ri: complex, rj: complex, dv: complex) -> tuple[float, float]:
    """The bars' rates (omega_i, omega_j) of a closed two-bar loop, (5.5): ri = P - Oi, rj = P - Oj, the pivots
    moving at dv = vj - vi (linear in dv: at unit input rate, the loop's velocity ratios). Off the dead
    centre only (loop_two_bar checks it)."""
    cr = ri.real * rj.imag - ri.imag * rj.real
    return _dot2(dv, rj) / cr, _dot2(dv, ri) / cr


@njit
def loop_two_bar(pi: complex, vi: complex, ai: complex, pj: complex, vj: complex, aj: complex, li: float,
                 lj: float, branch: float) -> TwoBar:
    """planar.two_bar for one loop: (status, p, v, a, ri, omega_i, eps_i, rj, omega_j, eps_j, dist) with
    ri = P - Oi, rj = P - Oj (their angles are the bars' angles); status 1: the bars cannot meet, 2: dead
    centre (then the rest is nan)."""
    nan = math.nan
    cnan = complex(nan, nan)
    d = pj - pi
    dist = math.sqrt(d.real * d.real + d.imag * d.imag)
    a_ = (li * li - lj * lj + dist * dist) / (2.0 * dist)
    h2 = li * li - a_ * a_
    if not (h2 >= 0.0):
        return 1, cnan, cnan, cnan, cnan, nan, nan, cnan, nan, nan, dist
    t = complex(a_ / dist, branch * math.sqrt(h2) / dist)
    p = pi + d * t
    ri = p - pi
    rj = p - pj
    cr = ri.real * rj.imag - ri.imag * rj.real
    if abs(cr) <= DEAD_CENTRE_SIN * li * lj:
        return 2, cnan, cnan, cnan, cnan, nan, nan, cnan, nan, nan, dist
    wi, wj = two_bar_rates(ri, rj, vj - vi)
    b = aj - ai + wi * wi * ri - wj * wj * rj
    ei = _dot2(b, rj) / cr
    ej = _dot2(b, ri) / cr
    v = vi + complex(-wi * ri.imag, wi * ri.real)  # vi + i wi ri
    a = ai + complex(-wi * wi, ei) * ri
    return 0, p, v, a, ri, wi, ei, rj, wj, ej, dist


@njit
def _carry(fR: Vec, fo: Vec, fv: Vec, fa: Vec, fw: Vec, fe: Vec, axis: int, iw: int, sw: float, z0: float,
           rot: complex, w: float, e: float, z: complex, zd: complex, zdd: complex
           ) -> tuple[Vec, Vec, Vec, Vec, Vec, Vec]:
    """kinematics._carry for one body moving in a plane of frame f: fR (9-tuple, by rows), origin, its velocity
    and acceleration, angular velocity and acceleration (3-tuples); the body turns by angle(rot) about
    fR[:, axis] at rate w, acceleration e; its origin is the plane point z (rates zd, zdd), u + i w being
    fR[:, 0] u + sw fR[:, iw] w + z0 fR[:, axis]. Returns the body's R (9-tuple), origin, velocity,
    acceleration, angular velocity and acceleration: (5.2), (5.7), (5.4), (5.9)."""
    ii = (axis + 1) % 3
    jj = (axis + 2) % 3
    c = rot.real
    s = rot.imag
    # turn: R = fR T_axis(phi), using the sparsity of the elementary rotation
    Ra0, Ri0, Rj0 = fR[axis], c * fR[ii] + s * fR[jj], c * fR[jj] - s * fR[ii]
    Ra1, Ri1, Rj1 = fR[3 + axis], c * fR[3 + ii] + s * fR[3 + jj], c * fR[3 + jj] - s * fR[3 + ii]
    Ra2, Ri2, Rj2 = fR[6 + axis], c * fR[6 + ii] + s * fR[6 + jj], c * fR[6 + jj] - s * fR[6 + ii]
    if axis == 1:  # columns (x, y, z) = (j, axis, i)
        Rb = (Rj0, Ra0, Ri0, Rj1, Ra1, Ri1, Rj2, Ra2, Ri2)
    elif axis == 2:  # (i, j, axis)
        Rb = (Ri0, Rj0, Ra0, Ri1, Rj1, Ra1, Ri2, Rj2, Ra2)
    else:  # (axis, i, j)
        Rb = (Ra0, Ri0, Rj0, Ra1, Ri1, Rj1, Ra2, Ri2, Rj2)
    k0, k1, k2 = fR[axis], fR[3 + axis], fR[6 + axis]
    wr0, wr1, wr2 = w * k0, w * k1, w * k2
    fw0, fw1, fw2 = fw
    fe0, fe1, fe2 = fe
    c0, c1, c2 = cross3(fw0, fw1, fw2, wr0, wr1, wr2)
    wb = (fw0 + wr0, fw1 + wr1, fw2 + wr2)
    eb = (fe0 + e * k0 + c0, fe1 + e * k1 + c1, fe2 + e * k2 + c2)
    zr, zi = z.real, z.imag
    u0, u1, u2 = fR[0], fR[3], fR[6]
    q0, q1, q2 = sw * fR[iw], sw * fR[3 + iw], sw * fR[6 + iw]
    r0 = u0 * zr + q0 * zi + z0 * k0
    r1 = u1 * zr + q1 * zi + z0 * k1
    r2 = u2 * zr + q2 * zi + z0 * k2
    vr0 = u0 * zd.real + q0 * zd.imag
    vr1 = u1 * zd.real + q1 * zd.imag
    vr2 = u2 * zd.real + q2 * zd.imag
    ar0 = u0 * zdd.real + q0 * zdd.imag
    ar1 = u1 * zdd.real + q1 * zdd.imag
    ar2 = u2 * zdd.real + q2 * zdd.imag
    x0, x1, x2 = cross3(fw0, fw1, fw2, r0, r1, r2)  # wf x r
    ob = (fo[0] + r0, fo[1] + r1, fo[2] + r2)
    vb = (fv[0] + x0 + vr0, fv[1] + x1 + vr1, fv[2] + x2 + vr2)
    t0, t1, t2 = cross3(fe0, fe1, fe2, r0, r1, r2)
    y0, y1, y2 = cross3(fw0, fw1, fw2, x0, x1, x2)
    h0, h1, h2 = cross3(fw0, fw1, fw2, vr0, vr1, vr2)
    ab = (fa[0] + t0 + y0 + 2.0 * h0 + ar0, fa[1] + t1 + y1 + 2.0 * h1 + ar1, fa[2] + t2 + y2 + 2.0 * h2 + ar2)
    return Rb, ob, vb, ab, wb, eb


@njit
def finite(x: F64) -> bool:
    for i in range(x.shape[0]):  # noqa: SIM110 - numba compiles no generator expression
        if not math.isfinite(x[i]):
            return False
    return True

# --------------------------------------------------------------------------- kinematics of one sample


@njit(inline="always")
def kinematics_one(fm: FastModel, ws: Workspace, q: F64, qd: F64, qdd: F64, full: bool, accel: bool) -> int:
    """Kinematics of one sample into the workspace ws: R (45, 3, 3), o, vo, ao, om, ep (45, 3), jq, jqd, jqdd
    (61,), p, v, a (P, 3), lg (6, N_LG) the loops' bars (LG_*, read by the equations of motion's A).

    full=False skips what the dynamics does not use: vo, v, jq, jqd, jqdd and the accelerations a of the points
    other than the centres of mass are left untouched. accel=False skips the accelerations (ao, ep, jqdd, a
    untouched; qdd is not read): positions and velocities only. ws.st (6,) gets the loop failure code of the
    thumb and of each finger (0: assembled), ws.sd (6, 3) the failing pivots' distance and bar lengths.
    Returns 0, or 1 when a loop failed.
    """
    R, o, vo, ao, om, ep = ws.R, ws.o, ws.vo, ws.ao, ws.om, ws.ep
    jq, jqd, jqdd, p, v, a, st, sd, lg = ws.jq, ws.jqd, ws.jqdd, ws.p, ws.v, ws.a, ws.st, ws.sd, ws.lg
    if not accel:
        qdd = qd  # read only where the accelerations are written (never)
    for i in range(6):
        st[i] = 0
    # ---- arm, serial chain O1..O7: R_i = R_{i-1} T_axis(q_i), (4.4)-(4.9); (5.2), (5.7); (5.3), (5.8)
    base = fm.base
    arm_axes = fm.arm_axes
    arm_len = fm.arm_len
    w0 = w1 = w2 = 0.0
    e0 = e1 = e2 = 0.0
    p0, p1, p2 = base[0, 0], base[0, 1], base[0, 2]
    v0 = v1 = v2 = 0.0
    a0 = a1 = a2 = 0.0
    for i in range(7):
        ax = arm_axes[i]
        ii = (ax + 1) % 3
        jj = (ax + 2) % 3
        c = math.cos(q[i])
        s = math.sin(q[i])
        for r in range(3):
            if i == 0:
                pa, pi_, pj = base[1 + r, ax], base[1 + r, ii], base[1 + r, jj]
            else:
                pa, pi_, pj = R[i - 1, r, ax], R[i - 1, r, ii], R[i - 1, r, jj]
            R[i, r, ax] = pa
            R[i, r, ii] = c * pi_ + s * pj
            R[i, r, jj] = c * pj - s * pi_
        k0, k1, k2 = R[i, 0, ax], R[i, 1, ax], R[i, 2, ax]
        wr0, wr1, wr2 = qd[i] * k0, qd[i] * k1, qd[i] * k2
        c0, c1, c2 = cross3(w0, w1, w2, wr0, wr1, wr2)
        e0 += qdd[i] * k0 + c0
        e1 += qdd[i] * k1 + c1
        e2 += qdd[i] * k2 + c2
        w0 += wr0
        w1 += wr1
        w2 += wr2
        om[i, 0], om[i, 1], om[i, 2] = w0, w1, w2
        o[i, 0], o[i, 1], o[i, 2] = p0, p1, p2
        if full:
            vo[i, 0], vo[i, 1], vo[i, 2] = v0, v1, v2
        if accel:
            ep[i, 0], ep[i, 1], ep[i, 2] = e0, e1, e2
            ao[i, 0], ao[i, 1], ao[i, 2] = a0, a1, a2
        if i < 6:
            L = arm_len[i]
            r0, r1, r2 = L * R[i, 0, 0], L * R[i, 1, 0], L * R[i, 2, 0]
            x0, x1, x2 = cross3(w0, w1, w2, r0, r1, r2)
            t0, t1, t2 = cross3(e0, e1, e2, r0, r1, r2)
            u0, u1, u2 = cross3(w0, w1, w2, x0, x1, x2)
            p0 += r0
            p1 += r1
            p2 += r2
            v0 += x0
            v1 += x1
            v2 += x2
            a0 += t0 + u0
            a1 += t1 + u1
            a2 += t2 + u2
    # the plate, frame 7, which carries the thumb four-bar and the frames 10 of fingers 2-5
    P = PLATE
    R7 = (R[P, 0, 0], R[P, 0, 1], R[P, 0, 2], R[P, 1, 0], R[P, 1, 1], R[P, 1, 2], R[P, 2, 0], R[P, 2, 1], R[P, 2, 2])
    o7 = (o[P, 0], o[P, 1], o[P, 2])
    v7 = (v0, v1, v2)
    a7 = (a0, a1, a2)
    w7 = (w0, w1, w2)
    e7 = (e0, e1, e2)

    # ---- thumb four-bar O8 O9 F O10 in the plate plane, carried by the plate
    tc, tr = fm.thumb_c, fm.thumb_r
    psi, psid, psidd = q[7], qd[7], qdd[7]
    x8 = complex(math.cos(psi), math.sin(psi))
    r9 = tr[TR_CRANK] * x8
    p9 = tc[TC_O8] + r9
    v9 = complex(-psid * r9.imag, psid * r9.real)
    a9 = complex(-psid * psid, psidd) * r9
    zero = 0j
    res = loop_two_bar(p9, v9, a9, tc[TC_O10], zero, zero, tr[TR_COUPLER], tr[TR_LF], tr[TR_BRANCH])
    if res[0] != 0:
        st[0] = res[0]
        sd[0, 0], sd[0, 1], sd[0, 2] = res[10], tr[TR_COUPLER], tr[TR_LF]
    w9, e9 = res[5], res[6]
    w10, e10 = res[8], res[9]
    lg[0, LG_RI1], lg[0, LG_RI1 + 1], lg[0, LG_RJ1], lg[0, LG_RJ1 + 1] = (
        res[4].real, res[4].imag, res[7].real, res[7].imag)
    lg[0, LG_LEVER1], lg[0, LG_LEVER1 + 1] = r9.real, r9.imag
    rots = (x8, unit_phasor(res[4]), unit_phasor(res[7]) * tc[TC_CGF])  # phi10 = angle(F - O10) - angle(F)
    rates = (psid, w9, w10)
    es = (psidd, e9, e10)
    zs = (tc[TC_O8], p9, tc[TC_O10])
    zds = (zero, v9, zero)
    zdds = (zero, a9, zero)
    zc = tr[TR_PLANEZ]
    for k in range(3):
        b = LINK8 + k  # bodies 8, 9, 10
        Rb, ob, vb, ab, wb, eb = _carry(R7, o7, v7, a7, w7, e7, 2, 1, 1.0, zc, rots[k], rates[k], es[k], zs[k],
                                        zds[k], zdds[k])
        for r in range(3):
            R[b, r, 0], R[b, r, 1], R[b, r, 2] = Rb[3 * r], Rb[3 * r + 1], Rb[3 * r + 2]
            o[b, r], om[b, r] = ob[r], wb[r]
            if accel:
                ao[b, r], ep[b, r] = ab[r], eb[r]
            if full:
                vo[b, r] = vb[r]
        if k == 2:
            R10_1, o10_1, v10_1, a10_1, w10_1, e10_1 = Rb, ob, vb, ab, wb, eb
    if full:
        phi9 = _angle(res[4])
        phi10 = _angle(res[7]) - tr[TR_ANGF]
        jq[7] = _wrap(psi - tr[TR_OFF])
        jq[8] = _wrap((phi9 - psi) - tr[TR_OFF + 1])
        jq[9] = _wrap(phi10 - tr[TR_OFF + 2])
        jq[10] = _wrap((phi10 - phi9) - tr[TR_OFF + 3])
        jqd[7], jqd[8], jqd[9], jqd[10] = psid, w9 - psid, w10, w10 - w9
        for i in range(7):
            jq[i], jqd[i] = q[i], qd[i]
        if accel:
            jqdd[7], jqdd[8], jqdd[9], jqdd[10] = psidd, e9 - psidd, e10, e10 - e9
            for i in range(7):
                jqdd[i] = qdd[i]

    # ---- the five fingers: frame 10, then the linkage in its x10-z10 plane
    fc, fr = fm.finger_c, fm.finger_r
    mt = fm.mount
    w70, w71, w72 = w7
    e70, e71, e72 = e7
    for d in range(N_FINGERS):
        if d == 0:  # the thumb plate
            fR, fo, fv, fa, fw, fe = R10_1, o10_1, v10_1, a10_1, w10_1, e10_1
        else:
            # fixed on the plate: R10 = R7 T_z(psi), origin by (5.3), (5.8)
            fR = (R7[0] * mt[d, 1, 0] + R7[1] * mt[d, 2, 0] + R7[2] * mt[d, 3, 0],
                  R7[0] * mt[d, 1, 1] + R7[1] * mt[d, 2, 1] + R7[2] * mt[d, 3, 1],
                  R7[0] * mt[d, 1, 2] + R7[1] * mt[d, 2, 2] + R7[2] * mt[d, 3, 2],
                  R7[3] * mt[d, 1, 0] + R7[4] * mt[d, 2, 0] + R7[5] * mt[d, 3, 0],
                  R7[3] * mt[d, 1, 1] + R7[4] * mt[d, 2, 1] + R7[5] * mt[d, 3, 1],
                  R7[3] * mt[d, 1, 2] + R7[4] * mt[d, 2, 2] + R7[5] * mt[d, 3, 2],
                  R7[6] * mt[d, 1, 0] + R7[7] * mt[d, 2, 0] + R7[8] * mt[d, 3, 0],
                  R7[6] * mt[d, 1, 1] + R7[7] * mt[d, 2, 1] + R7[8] * mt[d, 3, 1],
                  R7[6] * mt[d, 1, 2] + R7[7] * mt[d, 2, 2] + R7[8] * mt[d, 3, 2])
            r0 = R7[0] * mt[d, 0, 0] + R7[1] * mt[d, 0, 1] + R7[2] * mt[d, 0, 2]
            r1 = R7[3] * mt[d, 0, 0] + R7[4] * mt[d, 0, 1] + R7[5] * mt[d, 0, 2]
            r2 = R7[6] * mt[d, 0, 0] + R7[7] * mt[d, 0, 1] + R7[8] * mt[d, 0, 2]
            x0, x1, x2 = cross3(w70, w71, w72, r0, r1, r2)
            t0, t1, t2 = cross3(e70, e71, e72, r0, r1, r2)
            u0, u1, u2 = cross3(w70, w71, w72, x0, x1, x2)
            fo = (o7[0] + r0, o7[1] + r1, o7[2] + r2)
            fv = (v7[0] + x0, v7[1] + x1, v7[2] + x2)
            fa = (a7[0] + (t0 + u0), a7[1] + (t1 + u1), a7[2] + (t2 + u2))
            fw, fe = w7, e7

        # slider-crank O11 O12 A O13, four-bars O13 O14 B O15 and O14 O16 D O17 (finger_planar)
        s, sd_, sdd = q[8 + d], qd[8 + d], qdd[8 + d]
        u = fc[d, FC_U]
        p11 = fc[d, FC_O11] + s * u
        v11 = sd_ * u
        a11 = sdd * u
        p12 = p11 + fr[d, FR_ROD] * u
        o13 = fc[d, FC_O13]
        sc = loop_two_bar(p12, v11, a11, o13, zero, zero, fr[d, FR_C12], fr[d, FR_RA], fr[d, FR_BRA])
        if sc[0] != 0:
            st[1 + d] = 2 + sc[0]
            sd[1 + d, 0], sd[1 + d, 1], sd[1 + d, 2] = sc[10], fr[d, FR_C12], fr[d, FR_RA]
            continue
        w12, e12 = sc[5], sc[6]
        w13, e13 = sc[8], sc[9]
        x13 = unit_phasor(sc[7]) * fc[d, FC_CGA]  # phi13 = angle(A - O13) - angle(A in body 13)
        ce13 = complex(-w13 * w13, e13)
        r14 = fr[d, FR_PROX] * x13
        p14 = o13 + r14
        v14 = complex(-w13 * r14.imag, w13 * r14.real)
        a14 = ce13 * r14
        r17 = fc[d, FC_O17] * x13
        p17 = o13 + r17
        v17 = complex(-w13 * r17.imag, w13 * r17.real)
        a17 = ce13 * r17
        lg[1 + d, LG_RI1], lg[1 + d, LG_RI1 + 1], lg[1 + d, LG_RJ1], lg[1 + d, LG_RJ1 + 1] = (
            sc[4].real, sc[4].imag, sc[7].real, sc[7].imag)
        lg[1 + d, LG_LEVER1], lg[1 + d, LG_LEVER1 + 1], lg[1 + d, LG_R17], lg[1 + d, LG_R17 + 1] = (
            r14.real, r14.imag, r17.real, r17.imag)
        o15 = fc[d, FC_O15]
        fb1 = loop_two_bar(p14, v14, a14, o15, zero, zero, fr[d, FR_RB], fr[d, FR_L15], fr[d, FR_BRB])
        if fb1[0] != 0:
            st[1 + d] = 4 + fb1[0]
            sd[1 + d, 0], sd[1 + d, 1], sd[1 + d, 2] = fb1[10], fr[d, FR_RB], fr[d, FR_L15]
            continue
        w14, e14 = fb1[5], fb1[6]
        w15, e15 = fb1[8], fb1[9]
        x14 = unit_phasor(fb1[4]) * fc[d, FC_CGB]
        r16 = fr[d, FR_MID] * x14
        p16 = p14 + r16
        v16 = v14 + complex(-w14 * r16.imag, w14 * r16.real)
        a16 = a14 + complex(-w14 * w14, e14) * r16
        lg[1 + d, LG_RI2], lg[1 + d, LG_RI2 + 1], lg[1 + d, LG_RJ2], lg[1 + d, LG_RJ2 + 1] = (
            fb1[4].real, fb1[4].imag, fb1[7].real, fb1[7].imag)
        lg[1 + d, LG_R16], lg[1 + d, LG_R16 + 1] = r16.real, r16.imag
        fb2 = loop_two_bar(p16, v16, a16, p17, v17, a17, fr[d, FR_RD], fr[d, FR_L17], fr[d, FR_BRD])
        if fb2[0] != 0:
            st[1 + d] = 6 + fb2[0]
            sd[1 + d, 0], sd[1 + d, 1], sd[1 + d, 2] = fb2[10], fr[d, FR_RD], fr[d, FR_L17]
            continue
        w16, e16 = fb2[5], fb2[6]
        w17, e17 = fb2[8], fb2[9]
        lg[1 + d, LG_RI3], lg[1 + d, LG_RI3 + 1], lg[1 + d, LG_RJ3], lg[1 + d, LG_RJ3 + 1] = (
            fb2[4].real, fb2[4].imag, fb2[7].real, fb2[7].imag)
        # bodies 11 .. 17; the plane point u + i w is x10 u - z10 w
        f_rots = (u, unit_phasor(sc[4]), x13, x14, unit_phasor(fb1[7]), unit_phasor(fb2[4]) * fc[d, FC_CGD],
                  unit_phasor(fb2[7]))
        f_ws = (0.0, w12, w13, w14, w15, w16, w17)
        f_es = (0.0, e12, e13, e14, e15, e16, e17)
        f_zs = (p11, p12, o13, p14, o15, p16, p17)
        f_zds = (v11, v11, zero, v14, zero, v16, v17)
        f_zdds = (a11, a11, zero, a14, zero, a16, a17)
        b0 = 10 + 7 * d
        for k in range(7):
            b = b0 + k
            Rb, ob, vb, ab, wb, eb = _carry(fR, fo, fv, fa, fw, fe, 1, 2, -1.0, 0.0, f_rots[k], f_ws[k], f_es[k],
                                            f_zs[k], f_zds[k], f_zdds[k])
            for r in range(3):
                R[b, r, 0], R[b, r, 1], R[b, r, 2] = Rb[3 * r], Rb[3 * r + 1], Rb[3 * r + 2]
                o[b, r], om[b, r] = ob[r], wb[r]
                if accel:
                    ao[b, r], ep[b, r] = ab[r], eb[r]
                if full:
                    vo[b, r] = vb[r]
        if full:
            # joints actuator, O12, O13, O14, O15, O16, O17, A, B, D: differences of the planar angles
            alpha = fr[d, FR_ALPHA]
            phi12 = _angle(sc[4])
            phi13 = _angle(sc[7]) - fr[d, FR_GA]
            phi14 = _angle(fb1[4]) - fr[d, FR_GB]
            phi15 = _angle(fb1[7])
            phi16 = _angle(fb2[4]) - fr[d, FR_GD]
            phi17 = _angle(fb2[7])
            j0 = 11 + 10 * d
            off = FR_OFF
            jq[j0], jqd[j0] = s, sd_
            jq[j0 + 1] = _wrap((phi12 - alpha) - fr[d, off])
            jq[j0 + 2] = _wrap(phi13 - fr[d, off + 1])
            jq[j0 + 3] = _wrap((phi14 - phi13) - fr[d, off + 2])
            jq[j0 + 4] = _wrap(phi15 - fr[d, off + 3])
            jq[j0 + 5] = _wrap((phi16 - phi14) - fr[d, off + 4])
            jq[j0 + 6] = _wrap((phi17 - phi13) - fr[d, off + 5])
            jq[j0 + 7] = _wrap((phi13 - phi12) - fr[d, off + 6])
            jq[j0 + 8] = _wrap((phi14 - phi15) - fr[d, off + 7])
            jq[j0 + 9] = _wrap((phi16 - phi17) - fr[d, off + 8])
            jqd[j0 + 1] = w12
            jqd[j0 + 2] = w13
            jqd[j0 + 3] = w14 - w13
            jqd[j0 + 4] = w15
            jqd[j0 + 5] = w16 - w14
            jqd[j0 + 6] = w17 - w13
            jqd[j0 + 7] = w13 - w12
            jqd[j0 + 8] = w14 - w15
            jqd[j0 + 9] = w16 - w17
            if accel:
                jqdd[j0], jqdd[j0 + 1], jqdd[j0 + 2], jqdd[j0 + 3] = sdd, e12, e13, e14 - e13
                jqdd[j0 + 4], jqdd[j0 + 5], jqdd[j0 + 6] = e15, e16 - e14, e17 - e13
                jqdd[j0 + 7], jqdd[j0 + 8], jqdd[j0 + 9] = e13 - e12, e14 - e15, e16 - e17

    # ---- every point, fixed on its body: (5.3), (5.8); for the dynamics, accelerations of the centres of
    # mass only (the last points)
    pb, pl = fm.point_body, fm.point_local
    first_com = pb.shape[0] - fm.mass.shape[0]
    for k in range(pb.shape[0]):
        b = pb[k]
        l0, l1, l2 = pl[k, 0], pl[k, 1], pl[k, 2]
        r0 = R[b, 0, 0] * l0 + R[b, 0, 1] * l1 + R[b, 0, 2] * l2
        r1 = R[b, 1, 0] * l0 + R[b, 1, 1] * l1 + R[b, 1, 2] * l2
        r2 = R[b, 2, 0] * l0 + R[b, 2, 1] * l1 + R[b, 2, 2] * l2
        bw0, bw1, bw2 = om[b, 0], om[b, 1], om[b, 2]
        x0, x1, x2 = cross3(bw0, bw1, bw2, r0, r1, r2)
        p[k, 0], p[k, 1], p[k, 2] = o[b, 0] + r0, o[b, 1] + r1, o[b, 2] + r2
        if full:
            v[k, 0], v[k, 1], v[k, 2] = vo[b, 0] + x0, vo[b, 1] + x1, vo[b, 2] + x2
        if not accel or (k < first_com and not full):
            continue
        t0, t1, t2 = cross3(ep[b, 0], ep[b, 1], ep[b, 2], r0, r1, r2)
        u0, u1, u2 = cross3(bw0, bw1, bw2, x0, x1, x2)
        a[k, 0], a[k, 1], a[k, 2] = ao[b, 0] + t0 + u0, ao[b, 1] + t1 + u1, ao[b, 2] + t2 + u2
    for i in range(6):
        if st[i] != 0:
            return 1
    return 0

