"""The equations of motion (7.12), A(q) qdd + D(q, qd) = Q, compiled (numba): their one assembly and
solve, for :func:`.direct.simulate` (through :func:`.direct.mass_matrix_and_bias` and
:func:`.direct.solve_accelerations`) and for the plant's compiled step (:mod:`.plant_kernel`).

* D (7.22): one inverse dynamics at qdd = 0 (:func:`.fast.kinematics_one`, :func:`.fast.dynamics_one`),
  with the loads: whatever the inverse dynamics includes (gravity, tip wrenches, any further load it is
  given) enters the direct dynamics with it.
* A: from the Jacobians of the 45 bodies with respect to the 13 control parameters,
  A = sum_b m_b J_v,b^T J_v,b + J_w,b^T I_b J_w,b + armature, the kinetic energy 1/2 qd^T A qd of
  (7.11) written body by body; J_v,b is the Jacobian of the centre of mass, J_w,b of the angular
  velocity, both in frame 0, and the loop closures (4.11), (5.5) are inside them (the two-bar rates of
  (5.5) at unit input rate). The masses and inertias are the model's (``fm.mass``, ``fm.inertia``), so
  whatever the model folds into a body's mass properties enters A. The columns are geometric: an arm
  joint j moves every body it carries as a rigid rotation about its axis k_j through O_j,
  (J_w, J_v) = (k_j, k_j x (C - O_j)); the thumb rotation psi moves bodies 8, 9, 10 in the plate plane
  (and finger 1 with body 10); a rod s_d moves the seven bodies of its finger in its plane. Each body
  has at most 9 non-zero columns (7 arm joints, psi for the thumb's bodies, its finger's rod), which
  A's sum exploits.
* The solve: qdd = A^-1 (Q - D) on the free parameters, (7.17)-(7.20), by Cholesky after the checks
  (finite, symmetric).

The thesis' method, (7.23)-(7.24), column l of A = Q(q, qd, e_l) - D by 13 more inverse dynamics, stays
as a check (:func:`mass_and_bias_thesis`, and :func:`.direct.mass_matrix_and_bias` with another
``efforts_fn``); test_direct holds the two equal to 1e-12 over the scenario.
"""
from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
from numba import njit

from . import fast, packed, planar, springs
from .fast import _cross, _two_bar, _unit, dynamics_one, kinematics_one, unpack
from .model import LINK8, N_FINGERS, PLATE, THUMB10
from .packed import (
    FC_CGA, FC_CGB, FC_O11, FC_O13, FC_O15, FC_O17, FC_U, FR_BRA, FR_BRB, FR_BRD, FR_C12, FR_L15, FR_L17,
    FR_MID, FR_PROX, FR_RA, FR_RB, FR_RD, FR_ROD, N_JOINTS, TC_O8, TC_O10, TR_BRANCH, TR_COUPLER, TR_CRANK,
    TR_LF,
)

# solve's status codes (the Python wrapper names them): 0 solved
NOT_FINITE, NOT_SYMMETRIC, NOT_POSITIVE = 1, 2, 3
LOOP = 4  # mass_and_bias: a loop cannot close at q (fast's st, sd say which)
MAX_COLS = 9  # non-zero Jacobian columns of one body


@njit  # not cached on its own: it inlines fast.py's code (see _SALT); its cached callers hold it
def _arm_columns(fm, R, o, b, cx, cy, cz, jv, jw, cols):
    """The arm joints' columns of body b (centre of mass C): rigid rotations about k_j through O_j."""
    n = b + 1 if b < 7 else 7
    ax = fm.arm_axes
    for j in range(n):
        k0, k1, k2 = R[j, 0, ax[j]], R[j, 1, ax[j]], R[j, 2, ax[j]]
        jw[0, j], jw[1, j], jw[2, j] = k0, k1, k2
        jv[0, j], jv[1, j], jv[2, j] = _cross(k0, k1, k2, cx - o[j, 0], cy - o[j, 1], cz - o[j, 2])
        cols[j] = j
    return n


@njit
def _planar_column(m, w, n0, n1, n2, e0, e1, e2, f0, f1, f2, zd, ox, oy, oz, cx, cy, cz, jv, jw):
    """Column m of a body turning at rate w about n, its origin O moving in the plane at the planar velocity
    zd (the point u + i w of the plane is e u + f w): J_w = w n, J_v = v_O + w n x (C - O)."""
    w0, w1, w2 = w * n0, w * n1, w * n2
    x0, x1, x2 = _cross(w0, w1, w2, cx - ox, cy - oy, cz - oz)
    jw[0, m], jw[1, m], jw[2, m] = w0, w1, w2
    jv[0, m] = e0 * zd.real + f0 * zd.imag + x0
    jv[1, m] = e1 * zd.real + f1 * zd.imag + x1
    jv[2, m] = e2 * zd.real + f2 * zd.imag + x2


@njit
def _accumulate(m, J, R, first, ncol, cols, jv, jw, iw, A):
    """A += m J_v^T J_v + J_w^T (R J R^T) J_w of one body (mass m, inertia J about its centre in the frame R)
    over its ncol non-zero columns, the pairs whose later column is at or after ``first`` (upper triangle)."""
    for c in range(first, ncol):
        # J R^T J_w in the body frame, then back: R J R^T J_w
        b0 = R[0, 0] * jw[0, c] + R[1, 0] * jw[1, c] + R[2, 0] * jw[2, c]
        b1 = R[0, 1] * jw[0, c] + R[1, 1] * jw[1, c] + R[2, 1] * jw[2, c]
        b2 = R[0, 2] * jw[0, c] + R[1, 2] * jw[1, c] + R[2, 2] * jw[2, c]
        t0 = J[0, 0] * b0 + J[0, 1] * b1 + J[0, 2] * b2
        t1 = J[1, 0] * b0 + J[1, 1] * b1 + J[1, 2] * b2
        t2 = J[2, 0] * b0 + J[2, 1] * b1 + J[2, 2] * b2
        iw[0, c] = R[0, 0] * t0 + R[0, 1] * t1 + R[0, 2] * t2
        iw[1, c] = R[1, 0] * t0 + R[1, 1] * t1 + R[1, 2] * t2
        iw[2, c] = R[2, 0] * t0 + R[2, 1] * t1 + R[2, 2] * t2
    for c in range(first, ncol):
        kc = cols[c]
        for r in range(c + 1):
            kr = cols[r]
            A[kr, kc] += (m * (jv[0, r] * jv[0, c] + jv[1, r] * jv[1, c] + jv[2, r] * jv[2, c])
                          + jw[0, r] * iw[0, c] + jw[1, r] * iw[1, c] + jw[2, r] * iw[2, c])


@njit
def _add_to_composite(m, J, R, cx, cy, cz, hand):
    """hand = (mass, first moments (3), inertia about the origin of frame 0 (3 x 3, by rows)) += the body's:
    R J R^T + m (|C|^2 E - C C^T) by the parallel-axis theorem."""
    hand[0] += m
    hand[1] += m * cx
    hand[2] += m * cy
    hand[3] += m * cz
    c = (cx, cy, cz)
    cc = cx * cx + cy * cy + cz * cz
    for i in range(3):
        for k in range(3):
            s = 0.0
            for p in range(3):
                s += R[i, p] * (J[p, 0] * R[k, 0] + J[p, 1] * R[k, 1] + J[p, 2] * R[k, 2])
            hand[4 + 3 * i + k] += s + m * ((cc if i == k else 0.0) - c[i] * c[k])


@njit
def mass_matrix(fm, q, R, o, p, A, jv, jw, iw, cols):
    """A(q) (13, 13) from the body Jacobians (module docstring), given the positions of the kinematics at q:
    R (45, 3, 3), o (45, 3) the bodies' origins, p (P, 3) the points (centres of mass last)."""
    nb = fm.mass.shape[0]
    c0 = p.shape[0] - nb
    n = A.shape[0]
    for i in range(n):
        for k in range(n):
            A[i, k] = 0.0
    zero = 0j
    # plate frame 7: the thumb four-bar's plane, normal z7
    P = PLATE
    e0, e1, e2 = R[P, 0, 0], R[P, 1, 0], R[P, 2, 0]
    f0, f1, f2 = R[P, 0, 1], R[P, 1, 1], R[P, 2, 1]
    n0, n1, n2 = R[P, 0, 2], R[P, 1, 2], R[P, 2, 2]
    # thumb rotation at unit rate: crank 8, coupler 9 (pin O9 moving at i r9), body 10 about O10, (5.5)
    tc, tr = fm.thumb_c, fm.thumb_r
    psi = q[7]
    r9 = tr[TR_CRANK] * complex(math.cos(psi), math.sin(psi))
    v9 = complex(-r9.imag, r9.real)
    res = _two_bar(tc[TC_O8] + r9, v9, zero, tc[TC_O10], zero, zero, tr[TR_COUPLER], tr[TR_LF], tr[TR_BRANCH])
    w9, w10 = res[5], res[8]
    # The arm joints move the plate and everything it carries as one rigid body: their block of A is that of
    # the composite body (its mass, centre and inertia), the bodies' own columns (psi, the rods) are added
    # body by body with their cross terms.
    hand = np.zeros(13)
    for b in range(PLATE, nb):
        _add_to_composite(fm.mass[b], fm.inertia[b], R[b], p[c0 + b, 0], p[c0 + b, 1], p[c0 + b, 2], hand)
    for b in range(PLATE):  # the arm bodies 1 ... 6: arm joints only
        cx, cy, cz = p[c0 + b, 0], p[c0 + b, 1], p[c0 + b, 2]
        ncol = _arm_columns(fm, R, o, b, cx, cy, cz, jv, jw, cols)
        _accumulate(fm.mass[b], fm.inertia[b], R[b], 0, ncol, cols, jv, jw, iw, A)
    mh = hand[0]
    hx, hy, hz = hand[1] / mh, hand[2] / mh, hand[3] / mh
    hc = (hx, hy, hz)
    hh = hx * hx + hy * hy + hz * hz
    Jh = np.empty((3, 3))  # about the composite's centre, frame 0
    for i in range(3):
        for k in range(3):
            Jh[i, k] = hand[4 + 3 * i + k] - mh * ((hh if i == k else 0.0) - hc[i] * hc[k])
    ncol = _arm_columns(fm, R, o, PLATE, hx, hy, hz, jv, jw, cols)
    _accumulate(mh, Jh, np.eye(3), 0, ncol, cols, jv, jw, iw, A)
    for k in range(3):  # bodies 8, 9, 10
        b = LINK8 + k
        cx, cy, cz = p[c0 + b, 0], p[c0 + b, 1], p[c0 + b, 2]
        ncol = _arm_columns(fm, R, o, b, cx, cy, cz, jv, jw, cols)
        w = 1.0 if k == 0 else (w9 if k == 1 else w10)
        zd = v9 if k == 1 else zero
        _planar_column(ncol, w, n0, n1, n2, e0, e1, e2, f0, f1, f2, zd, o[b, 0], o[b, 1], o[b, 2], cx, cy, cz,
                       jv, jw)
        cols[ncol] = 7
        _accumulate(fm.mass[b], fm.inertia[b], R[b], ncol, ncol + 1, cols, jv, jw, iw, A)
    fc, fr = fm.finger_c, fm.finger_r
    for d in range(N_FINGERS):
        # frame 10 of the finger: body 10 for the thumb, fixed on the plate for the others
        if d == 0:
            g00, g01, g02 = R[THUMB10, 0, 0], R[THUMB10, 0, 1], R[THUMB10, 0, 2]
            g10, g11, g12 = R[THUMB10, 1, 0], R[THUMB10, 1, 1], R[THUMB10, 1, 2]
            g20, g21, g22 = R[THUMB10, 2, 0], R[THUMB10, 2, 1], R[THUMB10, 2, 2]
        else:
            mt = fm.mount[d]
            g00 = R[P, 0, 0] * mt[1, 0] + R[P, 0, 1] * mt[2, 0] + R[P, 0, 2] * mt[3, 0]
            g01 = R[P, 0, 0] * mt[1, 1] + R[P, 0, 1] * mt[2, 1] + R[P, 0, 2] * mt[3, 1]
            g02 = R[P, 0, 0] * mt[1, 2] + R[P, 0, 1] * mt[2, 2] + R[P, 0, 2] * mt[3, 2]
            g10 = R[P, 1, 0] * mt[1, 0] + R[P, 1, 1] * mt[2, 0] + R[P, 1, 2] * mt[3, 0]
            g11 = R[P, 1, 0] * mt[1, 1] + R[P, 1, 1] * mt[2, 1] + R[P, 1, 2] * mt[3, 1]
            g12 = R[P, 1, 0] * mt[1, 2] + R[P, 1, 1] * mt[2, 2] + R[P, 1, 2] * mt[3, 2]
            g20 = R[P, 2, 0] * mt[1, 0] + R[P, 2, 1] * mt[2, 0] + R[P, 2, 2] * mt[3, 0]
            g21 = R[P, 2, 0] * mt[1, 1] + R[P, 2, 1] * mt[2, 1] + R[P, 2, 2] * mt[3, 1]
            g22 = R[P, 2, 0] * mt[1, 2] + R[P, 2, 1] * mt[2, 2] + R[P, 2, 2] * mt[3, 2]
        # the rod at unit rate through the slider-crank and the two four-bars, (5.5); the plane point u + i w
        # is x10 u - z10 w, the bodies turn about y10
        s = q[8 + d]
        u = fc[d, FC_U]
        p12 = fc[d, FC_O11] + s * u + fr[d, FR_ROD] * u
        o13 = fc[d, FC_O13]
        sc = _two_bar(p12, u, zero, o13, zero, zero, fr[d, FR_C12], fr[d, FR_RA], fr[d, FR_BRA])
        w12, w13 = sc[5], sc[8]
        x13 = _unit(sc[7]) * fc[d, FC_CGA]
        r14 = fr[d, FR_PROX] * x13
        p14 = o13 + r14
        v14 = complex(-w13 * r14.imag, w13 * r14.real)
        r17 = fc[d, FC_O17] * x13
        p17 = o13 + r17
        v17 = complex(-w13 * r17.imag, w13 * r17.real)
        fb1 = _two_bar(p14, v14, zero, fc[d, FC_O15], zero, zero, fr[d, FR_RB], fr[d, FR_L15], fr[d, FR_BRB])
        w14, w15 = fb1[5], fb1[8]
        x14 = _unit(fb1[4]) * fc[d, FC_CGB]
        r16 = fr[d, FR_MID] * x14
        p16 = p14 + r16
        v16 = v14 + complex(-w14 * r16.imag, w14 * r16.real)
        fb2 = _two_bar(p16, v16, zero, p17, v17, zero, fr[d, FR_RD], fr[d, FR_L17], fr[d, FR_BRD])
        w16, w17 = fb2[5], fb2[8]
        b0 = 10 + 7 * d
        for k in range(7):
            b = b0 + k
            cx, cy, cz = p[c0 + b, 0], p[c0 + b, 1], p[c0 + b, 2]
            ncol = _arm_columns(fm, R, o, b, cx, cy, cz, jv, jw, cols)
            first = ncol
            if d == 0:  # carried by body 10 when the thumb turns
                _planar_column(ncol, w10, n0, n1, n2, e0, e1, e2, f0, f1, f2, zero, o[THUMB10, 0],
                               o[THUMB10, 1], o[THUMB10, 2], cx, cy, cz, jv, jw)
                cols[ncol] = 7
                ncol += 1
            if k == 0:
                w, zd = 0.0, u
            elif k == 1:
                w, zd = w12, u
            elif k == 2:
                w, zd = w13, zero
            elif k == 3:
                w, zd = w14, v14
            elif k == 4:
                w, zd = w15, zero
            elif k == 5:
                w, zd = w16, v16
            else:
                w, zd = w17, v17
            _planar_column(ncol, w, g01, g11, g21, g00, g10, g20, -g02, -g12, -g22, zd, o[b, 0], o[b, 1],
                           o[b, 2], cx, cy, cz, jv, jw)
            cols[ncol] = 8 + d
            _accumulate(fm.mass[b], fm.inertia[b], R[b], first, ncol + 1, cols, jv, jw, iw, A)
    arm = fm.armature
    for i in range(n):
        A[i, i] += arm[i]
        for k in range(i):
            A[i, k] = A[k, i]


@njit(cache=True)
def solve(A, D, Q, free, L, rhs, x):
    """qdd = A^-1 (Q - D) on the free parameters, 0 on the others, (7.17)-(7.20), by Cholesky (lower, as
    LAPACK's potrf). Returns 0; NOT_FINITE, NOT_SYMMETRIC; or NOT_POSITIVE + 16 j when the j-th leading
    minor of A on the free parameters is not positive (j from 1)."""
    n = D.shape[0]
    asym = 0.0
    scale = 0.0
    for i in range(n):
        if not (math.isfinite(D[i]) and math.isfinite(Q[i])):
            return NOT_FINITE
        for j in range(n):
            if not math.isfinite(A[i, j]):
                return NOT_FINITE
            asym = max(asym, abs(A[i, j] - A[j, i]))
            scale = max(scale, abs(A[i, j]))
    if not asym <= 1e-9 * scale:
        return NOT_SYMMETRIC
    idx = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        x[i] = 0.0
        if free[i]:
            idx[m] = i
            rhs[m] = Q[i] - D[i]
            m += 1
    for j in range(m):
        s = A[idx[j], idx[j]]
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not s > 0.0:
            return NOT_POSITIVE + 16 * (j + 1)
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, m):
            s = A[idx[i], idx[j]]
            for p in range(j):
                s -= L[i, p] * L[j, p]
            L[i, j] = s / d
    for i in range(m):  # L y = rhs
        s = rhs[i]
        for p in range(i):
            s -= L[i, p] * rhs[p]
        rhs[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):  # L^T x = y
        s = rhs[i]
        for p in range(i + 1, m):
            s -= L[p, i] * rhs[p]
        rhs[i] = s / L[i, i]
    for i in range(m):
        x[idx[i]] = rhs[i]
    return 0


# numba keys its on-disk cache by this module's file and by the kernel's own bytecode only: the mechanics it
# inlines from fast.py (and the constants of packed.py and planar.py) would not invalidate it. The kernels
# below are closures over a hash of those sources, and a closure's contents are part of numba's cache key
# (as in core.stream); each is a closure over the salt only (another dispatcher among its contents would
# enter the key by its pickle, which differs from process to process), and they call each other as module
# globals.
_SALT = hashlib.sha256(b"".join(Path(str(m.__file__)).read_bytes()
                                for m in (fast, packed, planar, springs))).hexdigest()


def _make_mass_and_bias(salt: str):
    @njit(cache=True)
    def mass_and_bias(fm, q, qd, g, tf, tm, A, D, qdd, R, w, pts, jq, rm, st, sd, jac):
        """A, D of (7.12) at (q, qd) (module docstring): one inverse dynamics at qdd = 0 with the loads (g (3,),
        tf, tm (5, 3)) for D, the body Jacobians for A. Scratch: qdd (13,), R (45, 3, 3), w (7, 45, 3),
        pts (3, P, 3), jq (61,), rm (2, 61, 3), jac (3, 3, MAX_COLS) and (st (6,), sd (6, 3)) the loop
        status of fast.kinematics_one. Returns 0, or LOOP."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        o, vo, ao, om, ep, rf, rt = w[0], w[1], w[2], w[3], w[4], w[5], w[6]
        p, v, a = pts[0], pts[1], pts[2]
        for k in range(qdd.shape[0]):
            qdd[k] = 0.0
        if kinematics_one(fm, q, qd, qdd, False, R, o, vo, ao, om, ep, jq, jq, jq, p, v, a, st, sd):
            return LOOP
        dynamics_one(fm, qdd, g, tf, tm, R, om, ep, p, a, rf, rt, rm[0], rm[1], D)  # (7.22)
        cols = np.empty(MAX_COLS, np.int64)
        mass_matrix(fm, q, R, o, p, A, jac[0], jac[1], jac[2], cols)
        return 0

    return mass_and_bias


mass_and_bias = _make_mass_and_bias(_SALT)


def _make_thesis(salt: str):
    @njit(cache=True)
    def mass_and_bias_thesis(fm, q, qd, g, tf, tm, A, D, qdd, es, R, w, pts, jq, rm, st, sd):
        """A, D by (7.21)-(7.24): 14 inverse dynamics, qdd = 0 then e_1 ... e_13 (the thesis' method, kept as
        the check of mass_and_bias). Returns 0, or LOOP."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        o, vo, ao, om, ep, rf, rt = w[0], w[1], w[2], w[3], w[4], w[5], w[6]
        p, v, a = pts[0], pts[1], pts[2]
        n = q.shape[0]
        for s in range(n + 1):
            for k in range(n):
                qdd[k] = 0.0
            if s > 0:
                qdd[s - 1] = 1.0
            if kinematics_one(fm, q, qd, qdd, False, R, o, vo, ao, om, ep, jq, jq, jq, p, v, a, st, sd):
                return LOOP
            dynamics_one(fm, qdd, g, tf, tm, R, om, ep, p, a, rf, rt, rm[0], rm[1], es)
            if s == 0:
                for k in range(n):
                    D[k] = es[k]  # (7.22)
            else:
                for k in range(n):
                    A[k, s - 1] = es[k] - D[k]  # (7.24): column l from qdd = e_l
        return 0

    return mass_and_bias_thesis


mass_and_bias_thesis = _make_thesis(_SALT)


def _make_batch(salt: str, thesis: bool):
    # one entry point per method, so that a process compiles only the one it uses
    @njit(cache=True)
    def eom_batch(fb, ib, cb, q, qd, g, tf, tm, A, D, st, sd):
        """A (K, 13, 13), D (K, 13) at K states (tf, tm: (1 or K, 5, 3)); st (K, 6), sd (K, 6, 3) the loop
        status of each. Returns the number of states whose loops closed (stops at the first that fails)."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        fm = unpack(fb, ib, cb)
        nb = fm.mass.shape[0]
        npt = fm.point_body.shape[0]
        n = q.shape[1]
        R = np.empty((nb, 3, 3))
        w = np.empty((7, nb, 3))
        pts = np.empty((3, npt, 3))
        jq = np.empty(N_JOINTS)
        rm = np.empty((2, N_JOINTS, 3))
        qdd = np.empty(n)
        es = np.empty(n)
        jac = np.empty((3, 3, MAX_COLS))
        for i in range(q.shape[0]):
            ti = i if tf.shape[0] > 1 else 0
            mi = i if tm.shape[0] > 1 else 0
            if thesis:
                status = mass_and_bias_thesis(fm, q[i], qd[i], g, tf[ti], tm[mi], A[i], D[i], qdd, es, R, w, pts,
                                              jq, rm, st[i], sd[i])
            else:
                status = mass_and_bias(fm, q[i], qd[i], g, tf[ti], tm[mi], A[i], D[i], qdd, R, w, pts, jq, rm,
                                       st[i], sd[i], jac)
            if status:
                return i
        return q.shape[0]

    return eom_batch


eom_batch = _make_batch(_SALT, False)
eom_batch_thesis = _make_batch(_SALT, True)
