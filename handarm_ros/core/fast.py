"""The compiled kinematics and inverse dynamics (numba): the one implementation
of both, behind :func:`handarm_ros.core.kinematics.kinematics`,
:func:`handarm_ros.core.dynamics.inverse_dynamics` and
:func:`handarm_ros.core.dynamics.efforts` (call those; this module is their
engine).

Each sample is evaluated by per-sample kernels in compiled loops over bodies
with explicit 3-vector arithmetic: :func:`kinematics_one` (relations
(4.9)-(4.11) for positions, (5.1)-(5.10) for rates, the loop closures (4.11),
(5.5), (5.10) by the two-bar solution) and :func:`dynamics_one` (the momentum
and angular momentum theorems (6.1)-(6.2) of every body, solved as the
decoupled subsystems of section 6.1.12, outermost first). A batch runs the same
kernel per row, serially or (opt-in) on numba's threads: the results are the
same bits either way.

Each 12 x 12 subsystem of section 6.1.12 (bodies U, P: a coupler carried by
a universal joint, and the body it reaches through the spherical loop cut,
held by a free cylindrical joint) is solved by elimination: the two outer
joint forces are R_u = rf_U + R_c and R_f = rf_P - R_c, which leaves the two
moment equations in the cut force R_c, the universal joint's moment m_u x_U
and the free joint's two moment components; projecting them on n = O_u O_c
and on the free joint's axis gives m_u, then R_c, then the moment components
in closed form (see :func:`dynamics_one`). That is the unique solution of the
same linear system (nothing assumes x_U parallel to n); it exists exactly
when the subsystem is regular (n . x_U != 0 and the loop off its dead
centre). Bodies held by one controlled joint are solved in closed form.

The checks are other algorithms, in numpy (test/ and :mod:`.dynamics`): the
dense 270 x 270 solve of the same equations, the virtual powers of section
6.2, finite differences of positions and velocities, Poisson's relation, the
URDF's forward kinematics, the loop-closure residuals, energy balance.

The kernels of one sample take the packed model (a FastModel), a workspace
(:class:`.workspace.Workspace`, the scratch and per-sample outputs) and the
sample. The entry points take the packed model as three flat read-only arrays
(``packed.of(model).blobs``) and rebuild the FastModel inside with
``unpack(fb, ib, cb)``, so other compiled code (the direct dynamics'
right-hand side, the nodes' per-sample step) calls them without going through
Python. :func:`velocity_kinematics` is the kinematics without accelerations,
for a caller that needs only positions and velocities. Everything is compiled
with ``cache=True``: the first call in a fresh environment compiles
(``python -m handarm_ros.core.warmup``), later processes load the cache.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, NoReturn

import numpy as np
import numpy.typing as npt

try:
    import numba
    from numba import njit, prange
except ImportError as exc:  # pragma: no cover - numba is a required dependency
    raise ImportError("handarm_ros needs numba (pip install numba==0.68.1)") from exc

from .data import InverseDynamics, Kinematics, Loads, check_inputs, check_loads
from . import packed, springs
from .errors import AssemblyError
from .model import LINK8, N_CONTROL, N_FINGERS, PLATE, Model
from .packed import (  # noqa: F401 - the kernels read these as compile-time constants
    CT_AXIS, CT_CHILD, CT_JOINT, CT_PRISM, FC_CGA, FC_CGB, FC_CGD, FC_O11, FC_O13, FC_O15, FC_O17, FC_U,
    FR_ALPHA, FR_BRA, FR_BRB, FR_BRD, FR_C12, FR_GA, FR_GB, FR_GD, FR_L15, FR_L17, FR_MID, FR_OFF, FR_PROX,
    FR_RA, FR_RB, FR_RD, FR_ROD, LOOP_NAMES, N_BODIES, N_HEADER, N_JOINTS, NONFINITE, SP_AXP, SP_AXU, SP_E1,
    SP_E2, SP_JC, SP_JF, SP_JU, SP_P, SP_PARF, SP_PARU, SP_PC, SP_PF, SP_PU, SP_U, ST_BODY, ST_JOINT, ST_KIND,
    ST_PARENT, ST_POINT, TC_CGF, TC_O10, TC_O8, TR_ANGF, TR_BRANCH, TR_COUPLER, TR_CRANK, TR_LF, TR_OFF,
    TR_PLANEZ, FastModel,
)
from .planar import DEAD_CENTRE_SIN
from .workspace import C128, F64, I64, Workspace, for_fm, with_kinematics, with_reactions, with_status

TwoBar = tuple[int, complex, complex, complex, complex, float, float, complex, float, float, float]
Vec = tuple[float, ...]

# --------------------------------------------------------------------------- small helpers (scalars only: no
# arrays cross a call in the hot loops, which would cost an atomic reference count each)


@njit(cache=True)
def cross3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """a x b of two 3-vectors given by their components (no array in the hot loops)."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def _wrap(a: float) -> float:
    """Angle to (-pi, pi], as planar.wrap."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


@njit(cache=True)
def _dot2(a: complex, b: complex) -> float:
    return a.real * b.real + a.imag * b.imag


@njit(cache=True)
def unit_phasor(z: complex) -> complex:
    """z / |z|: the rotor exp(i angle(z))."""
    s = 1.0 / math.sqrt(z.real * z.real + z.imag * z.imag)
    return complex(z.real * s, z.imag * s)


@njit(cache=True)
def _angle(z: complex) -> float:
    return math.atan2(z.imag, z.real)


@njit(cache=True)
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
    dv = vj - vi
    wi = _dot2(dv, rj) / cr
    wj = _dot2(dv, ri) / cr
    b = aj - ai + wi * wi * ri - wj * wj * rj
    ei = _dot2(b, rj) / cr
    ej = _dot2(b, ri) / cr
    v = vi + complex(-wi * ri.imag, wi * ri.real)  # vi + i wi ri
    a = ai + complex(-wi * wi, ei) * ri
    return 0, p, v, a, ri, wi, ei, rj, wj, ej, dist


@njit(cache=True)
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


@njit(cache=True)
def _finite(x: F64) -> bool:
    for i in range(x.shape[0]):  # noqa: SIM110 - numba compiles no generator expression
        if not math.isfinite(x[i]):
            return False
    return True


# --------------------------------------------------------------------------- kinematics of one sample


@njit(cache=True)
def kinematics_one(fm: FastModel, ws: Workspace, q: F64, qd: F64, qdd: F64, full: bool, accel: bool) -> int:
    """Kinematics of one sample into the workspace ws: R (45, 3, 3), o, vo, ao, om, ep (45, 3), jq, jqd, jqdd
    (61,), p, v, a (P, 3).

    full=False skips what the dynamics does not use: vo, v, jq, jqd, jqdd and the accelerations a of the points
    other than the centres of mass are left untouched. accel=False skips the accelerations (ao, ep, jqdd, a
    untouched; qdd is not read): positions and velocities only. ws.st (6,) gets the loop failure code of the
    thumb and of each finger (0: assembled), ws.sd (6, 3) the failing pivots' distance and bar lengths.
    Returns 0, or 1 when a loop failed.
    """
    R, o, vo, ao, om, ep = ws.R, ws.o, ws.vo, ws.ao, ws.om, ws.ep
    jq, jqd, jqdd, p, v, a, st, sd = ws.jq, ws.jqd, ws.jqdd, ws.p, ws.v, ws.a, ws.st, ws.sd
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
        fb2 = loop_two_bar(p16, v16, a16, p17, v17, a17, fr[d, FR_RD], fr[d, FR_L17], fr[d, FR_BRD])
        if fb2[0] != 0:
            st[1 + d] = 6 + fb2[0]
            sd[1 + d, 0], sd[1 + d, 1], sd[1 + d, 2] = fb2[10], fr[d, FR_RD], fr[d, FR_L17]
            continue
        w16, e16 = fb2[5], fb2[6]
        w17, e17 = fb2[8], fb2[9]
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


# --------------------------------------------------------------------------- inverse dynamics of one sample


@njit(cache=True)
def dynamics_one(fm: FastModel, ws: Workspace, qdd: F64, g: F64, tf: F64, tm: F64, eff: F64) -> None:
    """Reactions ws.Rj, ws.Mj (61, 3) on each joint's child and the 13 efforts eff of one sample, from its
    kinematics in ws (kinematics_one, accelerations included) and qdd (13,), for the actuators' armature.

    g (3,) gravity, tf, tm (5, 3) tip force and moment at each E; ws.rf, ws.rt (45, 3) are scratch.
    """
    R, om, ep, p, a, rf, rt, Rj, Mj = ws.R, ws.om, ws.ep, ws.p, ws.a, ws.rf, ws.rt, ws.Rj, ws.Mj
    nb = fm.mass.shape[0]
    c0 = p.shape[0] - nb  # centres of mass are the last points
    J0 = fm.inertia
    # (6.1)-(6.2) less the applied loads: f = m (a_C - g), tau = J eps + omega x J omega, J = R J_b R^T,
    # evaluated as R (J_b eps_b + omega_b x J_b omega_b) with eps_b = R^T eps, omega_b = R^T omega
    for b in range(nb):
        m = fm.mass[b]
        rf[b, 0] = m * (a[c0 + b, 0] - g[0])
        rf[b, 1] = m * (a[c0 + b, 1] - g[1])
        rf[b, 2] = m * (a[c0 + b, 2] - g[2])
        w0, w1, w2 = om[b, 0], om[b, 1], om[b, 2]
        e0, e1, e2 = ep[b, 0], ep[b, 1], ep[b, 2]
        # to the body frame
        bw0 = R[b, 0, 0] * w0 + R[b, 1, 0] * w1 + R[b, 2, 0] * w2
        bw1 = R[b, 0, 1] * w0 + R[b, 1, 1] * w1 + R[b, 2, 1] * w2
        bw2 = R[b, 0, 2] * w0 + R[b, 1, 2] * w1 + R[b, 2, 2] * w2
        be0 = R[b, 0, 0] * e0 + R[b, 1, 0] * e1 + R[b, 2, 0] * e2
        be1 = R[b, 0, 1] * e0 + R[b, 1, 1] * e1 + R[b, 2, 1] * e2
        be2 = R[b, 0, 2] * e0 + R[b, 1, 2] * e1 + R[b, 2, 2] * e2
        jw0 = J0[b, 0, 0] * bw0 + J0[b, 0, 1] * bw1 + J0[b, 0, 2] * bw2
        jw1 = J0[b, 1, 0] * bw0 + J0[b, 1, 1] * bw1 + J0[b, 1, 2] * bw2
        jw2 = J0[b, 2, 0] * bw0 + J0[b, 2, 1] * bw1 + J0[b, 2, 2] * bw2
        je0 = J0[b, 0, 0] * be0 + J0[b, 0, 1] * be1 + J0[b, 0, 2] * be2
        je1 = J0[b, 1, 0] * be0 + J0[b, 1, 1] * be1 + J0[b, 1, 2] * be2
        je2 = J0[b, 2, 0] * be0 + J0[b, 2, 1] * be1 + J0[b, 2, 2] * be2
        # omega x J omega = R (omega_b x J_b omega_b): sum in the body frame, then turn back
        x0, x1, x2 = cross3(bw0, bw1, bw2, jw0, jw1, jw2)
        t0, t1, t2 = je0 + x0, je1 + x1, je2 + x2
        rt[b, 0] = R[b, 0, 0] * t0 + R[b, 0, 1] * t1 + R[b, 0, 2] * t2
        rt[b, 1] = R[b, 1, 0] * t0 + R[b, 1, 1] * t1 + R[b, 1, 2] * t2
        rt[b, 2] = R[b, 2, 0] * t0 + R[b, 2, 1] * t1 + R[b, 2, 2] * t2
    # (6.21)-(6.22): the tip loads act on each distal phalanx 16 at E
    for d in range(fm.tips.shape[0]):
        b = fm.tips[d, 0]
        e = fm.tips[d, 1]
        f0, f1, f2 = tf[d, 0], tf[d, 1], tf[d, 2]
        x0, x1, x2 = cross3(p[e, 0] - p[c0 + b, 0], p[e, 1] - p[c0 + b, 1], p[e, 2] - p[c0 + b, 2], f0, f1, f2)
        rf[b, 0] -= f0
        rf[b, 1] -= f1
        rf[b, 2] -= f2
        rt[b, 0] -= tm[d, 0] + x0
        rt[b, 1] -= tm[d, 1] + x1
        rt[b, 2] -= tm[d, 2] + x2
    # the springs, applied loads on the bodies they join (core.springs)
    springs.apply(fm.spring_i, fm.spring_r, R, p, c0, rf, rt)

    steps = fm.steps
    for si in range(steps.shape[0]):
        if steps[si, ST_KIND] == 0:
            # one body on a controlled joint: [I 0; [C O x] I] [R; M] = [f; tau]
            b, j, k, par = steps[si, ST_BODY], steps[si, ST_JOINT], steps[si, ST_POINT], steps[si, ST_PARENT]
            R0, R1, R2 = rf[b, 0], rf[b, 1], rf[b, 2]
            x0, x1, x2 = cross3(p[k, 0] - p[c0 + b, 0], p[k, 1] - p[c0 + b, 1], p[k, 2] - p[c0 + b, 2], R0, R1, R2)
            M0, M1, M2 = rt[b, 0] - x0, rt[b, 1] - x1, rt[b, 2] - x2
            Rj[j, 0], Rj[j, 1], Rj[j, 2] = R0, R1, R2
            Mj[j, 0], Mj[j, 1], Mj[j, 2] = M0, M1, M2
            if par >= 0:
                # action and reaction: the parent, solved later, carries -R, -M
                x0, x1, x2 = cross3(p[k, 0] - p[c0 + par, 0], p[k, 1] - p[c0 + par, 1], p[k, 2] - p[c0 + par, 2],
                                    R0, R1, R2)
                rf[par, 0] += R0
                rf[par, 1] += R1
                rf[par, 2] += R2
                rt[par, 0] += M0 + x0
                rt[par, 1] += M1 + x1
                rt[par, 2] += M2 + x2
            continue
        U, Pb = steps[si, SP_U], steps[si, SP_P]
        ju, jc, jf = steps[si, SP_JU], steps[si, SP_JC], steps[si, SP_JF]
        ku, kc, kf = steps[si, SP_PU], steps[si, SP_PC], steps[si, SP_PF]
        axu, a1, a2, ap = steps[si, SP_AXU], steps[si, SP_E1], steps[si, SP_E2], steps[si, SP_AXP]
        # Body U: R_u - R_c = rf_U; (O_u - C_U) x R_u + m_u x_U - (O_c - C_U) x R_c = rt_U. With R_u = rf_U + R_c:
        #   (1) n x R_c + m_u x_U = b_U,  n = O_u - O_c,  b_U = rt_U - (O_u - C_U) x rf_U.
        # Body P: R_c + R_f = rf_P; (O_c - C_P) x R_c + (O_f - C_P) x R_f + M_f = rt_P. With R_f = rf_P - R_c:
        #   (2) d x R_c + alpha e1 + beta e2 = b_P,  d = O_c - O_f,  b_P = rt_P - (O_f - C_P) x rf_P,
        # e1, e2 the axes of P normal to the joint axis a_P. Solved exactly (no use of x_U // n):
        #   (1) . n:   m_u = n . b_U / n . x_U;  then n x R_c = c = b_U - m_u x_U (c . n = 0), so
        #   R_c = c x n / |n|^2 + lambda n;  (2) . a_P: (a_P x d) . R_c = a_P . b_P fixes lambda;
        #   alpha, beta: (2) . e1, (2) . e2.
        n0, n1, n2 = p[ku, 0] - p[kc, 0], p[ku, 1] - p[kc, 1], p[ku, 2] - p[kc, 2]
        d0, d1, d2 = p[kc, 0] - p[kf, 0], p[kc, 1] - p[kf, 1], p[kc, 2] - p[kf, 2]
        x0, x1, x2 = cross3(p[ku, 0] - p[c0 + U, 0], p[ku, 1] - p[c0 + U, 1], p[ku, 2] - p[c0 + U, 2],
                            rf[U, 0], rf[U, 1], rf[U, 2])
        bu0, bu1, bu2 = rt[U, 0] - x0, rt[U, 1] - x1, rt[U, 2] - x2
        y0, y1, y2 = cross3(p[kf, 0] - p[c0 + Pb, 0], p[kf, 1] - p[c0 + Pb, 1], p[kf, 2] - p[c0 + Pb, 2],
                            rf[Pb, 0], rf[Pb, 1], rf[Pb, 2])
        bp0, bp1, bp2 = rt[Pb, 0] - y0, rt[Pb, 1] - y1, rt[Pb, 2] - y2
        xu0, xu1, xu2 = R[U, 0, axu], R[U, 1, axu], R[U, 2, axu]
        mu = (n0 * bu0 + n1 * bu1 + n2 * bu2) / (n0 * xu0 + n1 * xu1 + n2 * xu2)
        cn0, cn1, cn2 = cross3(bu0 - mu * xu0, bu1 - mu * xu1, bu2 - mu * xu2, n0, n1, n2)
        nn = n0 * n0 + n1 * n1 + n2 * n2
        r0, r1, r2 = cn0 / nn, cn1 / nn, cn2 / nn
        ap0, ap1, ap2 = R[Pb, 0, ap], R[Pb, 1, ap], R[Pb, 2, ap]
        g0, g1, g2 = cross3(ap0, ap1, ap2, d0, d1, d2)
        lam = ((ap0 * bp0 + ap1 * bp1 + ap2 * bp2) - (g0 * r0 + g1 * r1 + g2 * r2)) / (g0 * n0 + g1 * n1 + g2 * n2)
        Rc0, Rc1, Rc2 = r0 + lam * n0, r1 + lam * n1, r2 + lam * n2
        z0, z1, z2 = cross3(d0, d1, d2, Rc0, Rc1, Rc2)
        m0, m1, m2 = bp0 - z0, bp1 - z1, bp2 - z2
        al = m0 * R[Pb, 0, a1] + m1 * R[Pb, 1, a1] + m2 * R[Pb, 2, a1]
        be = m0 * R[Pb, 0, a2] + m1 * R[Pb, 1, a2] + m2 * R[Pb, 2, a2]
        Rj[jc, 0], Rj[jc, 1], Rj[jc, 2] = Rc0, Rc1, Rc2
        Mj[jc, 0] = Mj[jc, 1] = Mj[jc, 2] = 0.0
        Rj[ju, 0], Rj[ju, 1], Rj[ju, 2] = rf[U, 0] + Rc0, rf[U, 1] + Rc1, rf[U, 2] + Rc2
        Mj[ju, 0], Mj[ju, 1], Mj[ju, 2] = mu * xu0, mu * xu1, mu * xu2
        Rj[jf, 0], Rj[jf, 1], Rj[jf, 2] = rf[Pb, 0] - Rc0, rf[Pb, 1] - Rc1, rf[Pb, 2] - Rc2
        for r in range(3):
            Mj[jf, r] = al * R[Pb, r, a1] + be * R[Pb, r, a2]
        for jj, kk, par in ((ju, ku, steps[si, SP_PARU]), (jf, kf, steps[si, SP_PARF])):
            if par >= 0:
                x0, x1, x2 = cross3(p[kk, 0] - p[c0 + par, 0], p[kk, 1] - p[c0 + par, 1],
                                    p[kk, 2] - p[c0 + par, 2], Rj[jj, 0], Rj[jj, 1], Rj[jj, 2])
                rf[par, 0] += Rj[jj, 0]
                rf[par, 1] += Rj[jj, 1]
                rf[par, 2] += Rj[jj, 2]
                rt[par, 0] += Mj[jj, 0] + x0
                rt[par, 1] += Mj[jj, 1] + x1
                rt[par, 2] += Mj[jj, 2] + x2
    # the drive components: M . (servo axis), R . x11 for the linear actuators; plus armature x acceleration
    # (the control joints' accelerations are qdd)
    ct = fm.control
    arm = fm.armature
    for i in range(ct.shape[0]):
        j, ch, ax = ct[i, CT_JOINT], ct[i, CT_CHILD], ct[i, CT_AXIS]
        if ct[i, CT_PRISM]:
            e = Rj[j, 0] * R[ch, 0, ax] + Rj[j, 1] * R[ch, 1, ax] + Rj[j, 2] * R[ch, 2, ax]
        else:
            e = Mj[j, 0] * R[ch, 0, ax] + Mj[j, 1] * R[ch, 1, ax] + Mj[j, 2] * R[ch, 2, ax]
        eff[i] = e + arm[i] * qdd[i]


# --------------------------------------------------------------------------- batches


@njit(cache=True)
def _status(st: I64) -> int:
    """1: a loop failed in some sample; 2: some sample has a non-finite input."""
    out = 0
    for i in range(st.shape[0]):
        for k in range(st.shape[1]):
            if st[i, k] == NONFINITE:
                out |= 2
            elif st[i, k] != 0:
                out |= 1
    return out


@njit(cache=True)
def _inputs_finite(q: F64, qd: F64, qdd: F64, i: int) -> bool:
    return _finite(q[i]) and _finite(qd[i]) and _finite(qdd[i])


@njit(cache=True)
def _kin_range(fm: FastModel, q: F64, qd: F64, qdd: F64, R: F64, o: F64, vo: F64, ao: F64, om: F64, ep: F64, jq: F64,
               jqd: F64, jqdd: F64, p: F64, v: F64, a: F64, st: I64, sd: F64, lo: int, hi: int) -> None:
    ws = for_fm(fm)
    for i in range(lo, hi):
        if not _inputs_finite(q, qd, qdd, i):
            st[i, :] = 0
            st[i, 0] = NONFINITE
            continue
        wsi = with_kinematics(ws, R[i], o[i], vo[i], ao[i], om[i], ep[i], jq[i], jqd[i], jqdd[i], p[i], v[i], a[i],
                              st[i], sd[i])
        kinematics_one(fm, wsi, q[i], qd[i], qdd[i], True, True)


@njit(cache=True)
def _dyn_range(fm: FastModel, q: F64, qd: F64, qdd: F64, g: F64, tf: F64, tm: F64, Rout: F64, Mout: F64, eff: F64,
               st: I64, sd: F64, store: bool, lo: int, hi: int) -> None:
    ws = for_fm(fm)
    per_sample = tf.shape[0] > 1
    per_sample_m = tm.shape[0] > 1
    for i in range(lo, hi):
        if not _inputs_finite(q, qd, qdd, i):
            st[i, :] = 0
            st[i, 0] = NONFINITE
            continue
        wsi = with_status(ws, st[i], sd[i])
        if store:
            wsi = with_reactions(wsi, Rout[i], Mout[i])
        if kinematics_one(fm, wsi, q[i], qd[i], qdd[i], False, True):
            continue
        dynamics_one(fm, wsi, qdd[i], g, tf[i if per_sample else 0], tm[i if per_sample_m else 0], eff[i])


@njit(cache=True)
def _view1(blob: np.ndarray, h: I64, k: int) -> np.ndarray:
    off = h[k, 1]
    return blob[off:off + h[k, 2]]


@njit(cache=True)
def _view2(blob: np.ndarray, h: I64, k: int) -> np.ndarray:
    off = h[k, 1]
    return blob[off:off + h[k, 2] * h[k, 3]].reshape((h[k, 2], h[k, 3]))


@njit(cache=True)
def _view3(blob: np.ndarray, h: I64, k: int) -> np.ndarray:
    off = h[k, 1]
    return blob[off:off + h[k, 2] * h[k, 3] * h[k, 4]].reshape((h[k, 2], h[k, 3], h[k, 4]))


@njit(cache=True)
def unpack(fb: F64, ib: I64, cb: C128) -> FastModel:
    """The FastModel whose fields are views into the three blobs of packed.of(model).blobs (field order of
    FastModel): what a compiled entry point does first with the packed model it is given."""
    h = ib[:N_HEADER].reshape((N_HEADER // 5, 5))
    return FastModel(_view1(ib, h, 0), _view1(fb, h, 1), _view2(fb, h, 2), _view1(cb, h, 3), _view1(fb, h, 4),
                     _view2(cb, h, 5), _view2(fb, h, 6), _view3(fb, h, 7), _view1(ib, h, 8), _view2(fb, h, 9),
                     _view1(fb, h, 10), _view3(fb, h, 11), _view2(ib, h, 12), _view2(ib, h, 13), _view2(ib, h, 14),
                     _view1(fb, h, 15), _view1(fb, h, 16), _view2(ib, h, 17), _view2(fb, h, 18))


@njit(cache=True)
def _kin_serial(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, qdd: F64, R: F64, o: F64, vo: F64, ao: F64, om: F64,
                ep: F64, jq: F64, jqd: F64, jqdd: F64, p: F64, v: F64, a: F64, st: I64, sd: F64) -> int:
    _kin_range(unpack(fb, ib, cb), q, qd, qdd, R, o, vo, ao, om, ep, jq, jqd, jqdd, p, v, a, st, sd, 0, q.shape[0])
    return _status(st)


@njit(cache=True, parallel=True)
def _kin_parallel(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, qdd: F64, R: F64, o: F64, vo: F64, ao: F64, om: F64,
                  ep: F64, jq: F64, jqd: F64, jqdd: F64, p: F64, v: F64, a: F64, st: I64, sd: F64, chunks: int) -> int:
    n = q.shape[0]
    for c in prange(chunks):  # (a FastModel cannot cross into a parfor body: unpacked per chunk)
        _kin_range(unpack(fb, ib, cb), q, qd, qdd, R, o, vo, ao, om, ep, jq, jqd, jqdd, p, v, a, st, sd,
                   c * n // chunks, (c + 1) * n // chunks)
    return _status(st)


@njit(cache=True)
def _dyn_serial(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, qdd: F64, g: F64, tf: F64, tm: F64, Rout: F64, Mout: F64,
                eff: F64, st: I64, sd: F64, store: bool) -> int:
    _dyn_range(unpack(fb, ib, cb), q, qd, qdd, g, tf, tm, Rout, Mout, eff, st, sd, store, 0, q.shape[0])
    return _status(st)


@njit(cache=True, parallel=True)
def _dyn_parallel(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, qdd: F64, g: F64, tf: F64, tm: F64, Rout: F64,
                  Mout: F64, eff: F64, st: I64, sd: F64, store: bool, chunks: int) -> int:
    n = q.shape[0]
    for c in prange(chunks):
        _dyn_range(unpack(fb, ib, cb), q, qd, qdd, g, tf, tm, Rout, Mout, eff, st, sd, store,
                   c * n // chunks, (c + 1) * n // chunks)
    return _status(st)


@njit(cache=True)
def _dyn_one(fb: F64, ib: I64, cb: C128, x: F64, lb: F64, out: F64) -> int:
    """The efforts of one sample in a call of few arguments (numba's dispatcher checks each argument's type on
    every call, a cost comparable to the kernels' for one sample): x (3, 13) q, qd, qdd; lb (33,) gravity, the
    tip forces (5, 3) and moments (5, 3); out (13,) the efforts. Returns 0, or non-zero (a non-finite input,
    a loop that cannot close) for the batch path to raise the error."""
    fm = unpack(fb, ib, cb)
    q, qd, qdd = x[0], x[1], x[2]
    if not (_finite(q) and _finite(qd) and _finite(qdd)):
        return 2
    ws = for_fm(fm)
    if kinematics_one(fm, ws, q, qd, qdd, False, True):
        return 1
    dynamics_one(fm, ws, qdd, lb[0:3], lb[3:18].reshape((5, 3)), lb[18:33].reshape((5, 3)), out)
    return 0


@njit(cache=True)
def _vel_serial(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, R: F64, o: F64, vo: F64, om: F64, jq: F64, jqd: F64,
                p: F64, v: F64, st: I64, sd: F64) -> int:
    """Positions and velocities of a batch, no accelerations (kinematics_one with accel=False)."""
    fm = unpack(fb, ib, cb)
    ws = for_fm(fm)
    for i in range(q.shape[0]):
        if not _inputs_finite(q, qd, qd, i):
            st[i, :] = 0
            st[i, 0] = NONFINITE
            continue
        wsi = with_kinematics(ws, R[i], o[i], vo[i], ws.ao, om[i], ws.ep, jq[i], jqd[i], ws.jqdd, p[i], v[i], ws.a,
                              st[i], sd[i])
        kinematics_one(fm, wsi, q[i], qd[i], qd[i], True, False)
    return _status(st)


# --------------------------------------------------------------------------- Python drivers

# With parallel=True, below this many samples the serial loop is used anyway: starting the threads costs more
# than it saves. Threads are opt-in: on a machine whose cores are busy (a ROS node, other processes) numba's
# OpenMP threads wait on each other at the end of every call, and a threaded batch can be far slower than
# the serial loop (bench/bench_core.py prints both).
PARALLEL_MIN = 64


def as_f64(x: object) -> np.ndarray:
    """x as a C-contiguous, writeable float64 array: the one array type the compiled entry points are
    specialised for (a read-only or strided argument would compile a second specialisation)."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


def _inputs(q: npt.ArrayLike, qd: npt.ArrayLike | None, qdd: npt.ArrayLike | None) -> tuple[F64, F64, F64]:
    """(N, 13) q, qd, qdd for the kernels. The shapes are checked here; the values (non-finite) by the
    kernels, which flag such samples, and then data.check_inputs names the culprit."""
    qa = as_f64(q)
    sh = qa.shape
    qda = np.zeros(sh) if qd is None else as_f64(qd)
    qdda = np.zeros(sh) if qdd is None else as_f64(qdd)
    if not (sh == (N_CONTROL,) or (len(sh) == 2 and sh[1] == N_CONTROL)) or qda.shape != sh or qdda.shape != sh:
        check_inputs(q, qd, qdd)
        raise AssertionError("check_inputs accepted inputs of the wrong shape")  # pragma: no cover
    if len(sh) == 1:
        return qa[None], qda[None], qdda[None]
    return qa, qda, qdda


def _ro(x: npt.ArrayLike) -> F64:
    """x as a C-contiguous, read-only float64 array: the one type the kernels take for the loads, which they
    only read (so the model's own read-only defaults go in without a copy)."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.flags.writeable:
        a = a.view()
        a.setflags(write=False)
    return a


def _tip(zero: F64, x: np.ndarray | None, n: int) -> F64:
    if x is None:
        return zero
    rows = n if (x.ndim == 3 and x.shape[0] != 1) else 1  # per sample, or one for all
    return _ro(np.broadcast_to(x, (rows, N_FINGERS, 3)))


def load_arrays(model: Model, loads: Loads | None, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gravity (3,) and tip force and moment (1 or N, 5, 3) for n samples as the kernels take them:
    C-contiguous, read-only float64, checked by data.check_loads (its ValueError)."""
    pk = packed.of(model)
    if loads is None:
        return pk.gravity, pk.zero_tips, pk.zero_tips
    g, tf, tm = check_loads(pk.gravity, loads, n)
    return _ro(g), _tip(pk.zero_tips, tf, n), _tip(pk.zero_tips, tm, n)


def _raise_assembly(st: I64, sd: F64) -> NoReturn:
    """AssemblyError for the first loop in the order of the kinematics, then the first sample and finger."""
    codes = np.where(st == NONFINITE, 0, st)
    worst = codes[codes > 0].min()
    i, chain = (int(x) for x in np.argwhere(codes == worst)[0])
    stage, dead = divmod(int(worst) - 1, 2)
    where = f"sample {i}" if chain == 0 else f"sample {i}, finger {chain}"
    if dead:
        reason = "the bars are at a dead centre"
        detail = f"bars at a dead centre at {where}"
    else:
        dd, li, lj = sd[i, chain]
        reason = f"the pivots are {dd:.6g} m apart and bars of {li:.6g} m and {lj:.6g} m cannot meet"
        detail = f"at {where} {reason}"
    raise AssemblyError(LOOP_NAMES[stage], detail, sample=i, finger=chain or None, reason=reason)


def _check(status: int, st: I64, sd: F64, q: npt.ArrayLike, qd: npt.ArrayLike | None,
           qdd: npt.ArrayLike | None) -> None:
    if status & 2:
        check_inputs(q, qd, qdd)
        raise AssertionError("a sample was flagged non-finite but check_inputs accepted it")  # pragma: no cover
    if status & 1:
        _raise_assembly(st, sd)


def _chunks(n: int, parallel: bool) -> int:
    """Number of chunks for the threaded loop, 0 for the serial one."""
    return min(n, 8 * numba.get_num_threads()) if parallel and n >= PARALLEL_MIN else 0


def kinematics_batch(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None = None, qdd: npt.ArrayLike | None = None,
                     parallel: bool = False) -> Kinematics:
    """The engine of core.kinematics.kinematics (see there)."""
    blobs = packed.of(model).blobs
    qa, qda, qdda = _inputs(q, qd, qdd)
    n = qa.shape[0]
    nb, nj, npt = N_BODIES, N_JOINTS, len(model.point_names)
    R = np.empty((n, nb, 3, 3))
    o = np.empty((n, nb, 3))
    vo = np.empty((n, nb, 3))
    ao = np.empty((n, nb, 3))
    om = np.empty((n, nb, 3))
    ep = np.empty((n, nb, 3))
    jq = np.empty((n, nj))
    jqd = np.empty((n, nj))
    jqdd = np.empty((n, nj))
    p = np.empty((n, npt, 3))
    v = np.empty((n, npt, 3))
    a = np.empty((n, npt, 3))
    st = np.empty((n, 6), dtype=np.int64)  # every sample writes its row
    sd = np.empty((n, 6, 3))  # read only where st reports a failure
    chunks = _chunks(n, parallel)
    if chunks:
        status = _kin_parallel(*blobs, qa, qda, qdda, R, o, vo, ao, om, ep, jq, jqd, jqdd, p, v, a, st, sd,
                               chunks)
    else:
        status = _kin_serial(*blobs, qa, qda, qdda, R, o, vo, ao, om, ep, jq, jqd, jqdd, p, v, a, st, sd)
    if status:
        _check(status, st, sd, q, qd, qdd)
    return Kinematics(R, o, vo, ao, om, ep, jq, jqd, jqdd, p, v, a)


class Velocities(NamedTuple):
    """Positions and velocities of N samples (the fields of data.Kinematics less the accelerations)."""

    R: np.ndarray  # (N, 45, 3, 3)
    o: np.ndarray  # (N, 45, 3) body origins
    vo: np.ndarray  # (N, 45, 3) their velocities
    om: np.ndarray  # (N, 45, 3) angular velocities
    jq: np.ndarray  # (N, 61) joint values
    jqd: np.ndarray  # (N, 61) rates
    p: np.ndarray  # (N, P, 3) points
    v: np.ndarray  # (N, P, 3) their velocities


def velocity_kinematics(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None = None) -> Velocities:
    """The kinematics of chapters 4 and 5 without accelerations: positions and velocities of the bodies,
    joints and points at (q, qd) (each (13,) or (N, 13)), the same numbers as :func:`kinematics_batch`'s;
    the errors are its errors."""
    qa, qda, _ = _inputs(q, qd, None)
    n = qa.shape[0]
    nb, nj, npt = N_BODIES, N_JOINTS, len(model.point_names)
    R = np.empty((n, nb, 3, 3))
    body = np.empty((3, n, nb, 3))
    js = np.empty((2, n, nj))
    pts = np.empty((2, n, npt, 3))
    st = np.empty((n, 6), dtype=np.int64)
    sd = np.empty((n, 6, 3))
    status = _vel_serial(*packed.of(model).blobs, qa, qda, R, body[0], body[1], body[2], js[0], js[1], pts[0],
                         pts[1], st, sd)
    if status:
        _check(status, st, sd, q, qd, None)
    return Velocities(R, body[0], body[1], body[2], js[0], js[1], pts[0], pts[1])


_EMPTY_RM = np.empty((0, N_JOINTS, 3))  # efforts only: no reactions stored


def inverse_dynamics_batch(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None = None,
                           qdd: npt.ArrayLike | None = None, loads: Loads | None = None,
                           parallel: bool = False) -> InverseDynamics:
    """The engine of core.dynamics.inverse_dynamics (see there)."""
    R, M, eff = _dynamics(model, q, qd, qdd, loads, True, parallel)
    return InverseDynamics(R, M, eff)


def efforts_batch(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None = None, qdd: npt.ArrayLike | None = None,
                  loads: Loads | None = None, parallel: bool = False) -> np.ndarray:
    """The engine of core.dynamics.efforts (see there): the 13 efforts only."""
    if loads is None and _one_sample(q, qd, qdd):
        # one sample, the model's loads: one compiled call of few arguments (_dyn_one)
        pk = packed.of(model)
        x = np.zeros((3, N_CONTROL))
        x[0] = q
        if qd is not None:
            x[1] = qd
        if qdd is not None:
            x[2] = qdd
        lb = np.zeros(33)
        lb[:3] = pk.gravity
        out = np.empty((1, N_CONTROL))
        if _dyn_one(*pk.blobs, x, lb, out[0]) == 0:
            return out
    return _dynamics(model, q, qd, qdd, loads, False, parallel)[2]


def efforts_one(model: Model, loads: Loads | None = None) -> Callable[[npt.ArrayLike, npt.ArrayLike, npt.ArrayLike],
                                                                   np.ndarray]:
    """A function (q, qd, qdd) -> the 13 efforts (13,) of one sample at these loads, checked once (a
    ValueError here): one compiled call of few arguments (_dyn_one) per sample, for a caller asking one
    sample at a time (the round trip's integrator). A sample the kernel refuses raises efforts_batch's
    error."""
    g, tf, tm = load_arrays(model, loads, 1)
    lb = np.concatenate([np.ravel(g), np.ravel(tf), np.ravel(tm)])
    blobs = packed.of(model).blobs

    def one(q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> np.ndarray:
        x = np.empty((3, N_CONTROL))
        x[0], x[1], x[2] = q, qd, qdd
        out = np.empty(N_CONTROL)
        if _dyn_one(*blobs, x, lb, out) == 0:
            return out
        return efforts_batch(model, x[0:1], x[1:2], x[2:3], loads)[0]  # raises, naming the cause

    return one


def _one_sample(q: object, qd: object, qdd: object) -> bool:
    """q, qd, qdd (or None) each one sample of 13 numbers as numpy arrays."""
    return (type(q) is np.ndarray and q.shape == (N_CONTROL,)
            and (qd is None or (type(qd) is np.ndarray and qd.shape == (N_CONTROL,)))
            and (qdd is None or (type(qdd) is np.ndarray and qdd.shape == (N_CONTROL,))))


def _dynamics(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None, qdd: npt.ArrayLike | None,
              loads: Loads | None, store: bool, parallel: bool) -> tuple[F64, F64, F64]:
    """Kinematics and Newton-Euler fused per sample: (R, M) of the joints (when ``store``) and the efforts."""
    blobs = packed.of(model).blobs
    qa, qda, qdda = _inputs(q, qd, qdd)
    n = qa.shape[0]
    try:
        g, tf, tm = load_arrays(model, loads, n)
    except ValueError:
        if not all(np.all(np.isfinite(x)) for x in (qa, qda, qdda)):
            check_inputs(q, qd, qdd)  # q, qd, qdd are named before the loads
        raise
    if store:
        Rout = np.empty((n, N_JOINTS, 3))
        Mout = np.empty((n, N_JOINTS, 3))
    else:
        Rout = Mout = _EMPTY_RM
    eff = np.empty((n, N_CONTROL))
    st = np.empty((n, 6), dtype=np.int64)  # every sample writes its row
    sd = np.empty((n, 6, 3))  # read only where st reports a failure
    chunks = _chunks(n, parallel)
    if chunks:
        status = _dyn_parallel(*blobs, qa, qda, qdda, g, tf, tm, Rout, Mout, eff, st, sd, store, chunks)
    else:
        status = _dyn_serial(*blobs, qa, qda, qdda, g, tf, tm, Rout, Mout, eff, st, sd, store)
    if status:
        _check(status, st, sd, q, qd, qdd)
    return Rout, Mout, eff
