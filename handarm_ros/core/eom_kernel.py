"""The equations of motion (7.12), A(q) qdd + D(q, qd) = Q, compiled (numba): their one assembly and
solve, for :func:`.direct.simulate` (through :func:`.direct.mass_matrix_and_bias` and
:func:`.direct.solve_accelerations`) and for the plant's compiled step (:mod:`.plant_kernel`).

* D (7.22): one inverse dynamics at qdd = 0 (:func:`.kinematics_kernel.kinematics_one`,
  :func:`.dynamics_kernel.dynamics_one`), with the loads: whatever the inverse dynamics includes (gravity,
  tip wrenches, any further load it is given) enters the direct dynamics with it.
* A: from the Jacobians of the 45 bodies with respect to the 13 control parameters,
  A = sum_b m_b J_v,b^T J_v,b + J_w,b^T I_b J_w,b + armature, the kinetic energy 1/2 qd^T A qd of
  (7.11) written body by body; J_v,b is the Jacobian of the centre of mass, J_w,b of the angular
  velocity, both in frame 0, and the loop closures (4.11), (5.5) are inside them (the two-bar rates of
  (5.5) at unit input rate, from the bars the kinematics of the same state closed: ws.lg, not a second
  solution of the loops). The masses and inertias are the model's (``fm.mass``, ``fm.inertia``), so
  whatever the model folds into a body's mass properties enters A. The columns are geometric: an arm
  joint j moves every body it carries as a rigid rotation about its axis k_j through O_j,
  (J_w, J_v) = (k_j, k_j x (C - O_j)); the thumb rotation psi moves bodies 8, 9, 10 in the plate plane
  (and finger 1 with body 10); a rod s_d moves the seven bodies of its finger in its plane. The arm
  joints' block is that of the six arm bodies and of the hand (the plate and all it carries) as one
  composite rigid body; the hand's own columns (psi, the rods) are summed body by body, and their
  cross terms with the arm joints follow from what each column moves at unit rate, its momentum P_s
  and angular momentum H_s about the origin: A[j, s] = k_j . (H_s - O_j x P_s).
* The solve: qdd = A^-1 (Q - D) on the free parameters, (7.17)-(7.20), by Cholesky after the checks
  (finite, symmetric).

The thesis' method, (7.23)-(7.24), column l of A = Q(q, qd, e_l) - D by 13 more inverse dynamics, stays
as a check (:func:`mass_and_bias_thesis`, and :func:`.direct.mass_matrix_and_bias` with another
``efforts_fn``); test_direct holds the two equal to 1e-12 over the scenario.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit

from . import packed
from .data import Loads
from .dynamics_kernel import dynamics_one
from .fast import efforts_batch, load_arrays, unpack
from .kinematics_kernel import (
    LG_LEVER1, LG_R16, LG_R17, LG_RI1, LG_RI2, LG_RI3, LG_RJ1, LG_RJ2, LG_RJ3, cross3, kinematics_one, two_bar_rates,
)
from .model import LINK8, N_CONTROL, N_FINGERS, PLATE, THUMB10, Model
from .packed import (
    FC_U,
)
from .packed import FastModel
from .workspace import BOOL, C128, F64, I64, Workspace, for_fm, kernel_salt, with_status

# solve's status codes (the Python wrapper names them): 0 solved
NOT_FINITE, NOT_SYMMETRIC, NOT_POSITIVE = 1, 2, 3
LOOP = 4  # mass_and_bias: a loop cannot close at q (the workspace's st, sd say which)


# The helpers of mass_matrix are inlined into it (it loops over the 45 bodies: a call passing arrays costs a
# reference count per array) and, like it, not cached on their own: it inlines fast.py's code (see
# kernel_salt); its cached callers hold it.


@njit(inline="always")
def _arm_columns(fm: FastModel, R: F64, o: F64, b: int, cx: float, cy: float, cz: float, jv: F64, jw: F64,
                 cols: I64) -> int:
    """The arm joints' columns of body b (centre of mass C): rigid rotations about k_j through O_j."""
    n = b + 1 if b < 7 else 7
    ax = fm.arm_axes
    for j in range(n):
        k0, k1, k2 = R[j, 0, ax[j]], R[j, 1, ax[j]], R[j, 2, ax[j]]
        jw[0, j], jw[1, j], jw[2, j] = k0, k1, k2
        jv[0, j], jv[1, j], jv[2, j] = cross3(k0, k1, k2, cx - o[j, 0], cy - o[j, 1], cz - o[j, 2])
        cols[j] = j
    return n


@njit(inline="always")
def _planar_column(m: int, w: float, n0: float, n1: float, n2: float, e0: float, e1: float, e2: float, f0: float,
                   f1: float, f2: float, zd: complex, ox: float, oy: float, oz: float, cx: float, cy: float, cz: float,
                   jv: F64, jw: F64) -> None:
    """Column m of a body turning at rate w about n, its origin O moving in the plane at the planar velocity
    zd (the point u + i w of the plane is e u + f w): J_w = w n, J_v = v_O + w n x (C - O)."""
    w0, w1, w2 = w * n0, w * n1, w * n2
    x0, x1, x2 = cross3(w0, w1, w2, cx - ox, cy - oy, cz - oz)
    jw[0, m], jw[1, m], jw[2, m] = w0, w1, w2
    jv[0, m] = e0 * zd.real + f0 * zd.imag + x0
    jv[1, m] = e1 * zd.real + f1 * zd.imag + x1
    jv[2, m] = e2 * zd.real + f2 * zd.imag + x2


@njit(inline="always")
def _world_inertia(R: F64, J: F64, b: int) -> tuple[float, float, float, float, float, float]:
    """Body b's inertia about its centre in frame 0, R J R^T (symmetric: its upper triangle, by rows)."""
    m00 = R[b, 0, 0] * J[b, 0, 0] + R[b, 0, 1] * J[b, 1, 0] + R[b, 0, 2] * J[b, 2, 0]
    m01 = R[b, 0, 0] * J[b, 0, 1] + R[b, 0, 1] * J[b, 1, 1] + R[b, 0, 2] * J[b, 2, 1]
    m02 = R[b, 0, 0] * J[b, 0, 2] + R[b, 0, 1] * J[b, 1, 2] + R[b, 0, 2] * J[b, 2, 2]
    m10 = R[b, 1, 0] * J[b, 0, 0] + R[b, 1, 1] * J[b, 1, 0] + R[b, 1, 2] * J[b, 2, 0]
    m11 = R[b, 1, 0] * J[b, 0, 1] + R[b, 1, 1] * J[b, 1, 1] + R[b, 1, 2] * J[b, 2, 1]
    m12 = R[b, 1, 0] * J[b, 0, 2] + R[b, 1, 1] * J[b, 1, 2] + R[b, 1, 2] * J[b, 2, 2]
    m20 = R[b, 2, 0] * J[b, 0, 0] + R[b, 2, 1] * J[b, 1, 0] + R[b, 2, 2] * J[b, 2, 0]
    m21 = R[b, 2, 0] * J[b, 0, 1] + R[b, 2, 1] * J[b, 1, 1] + R[b, 2, 2] * J[b, 2, 1]
    m22 = R[b, 2, 0] * J[b, 0, 2] + R[b, 2, 1] * J[b, 1, 2] + R[b, 2, 2] * J[b, 2, 2]
    return (m00 * R[b, 0, 0] + m01 * R[b, 0, 1] + m02 * R[b, 0, 2],
            m00 * R[b, 1, 0] + m01 * R[b, 1, 1] + m02 * R[b, 1, 2],
            m00 * R[b, 2, 0] + m01 * R[b, 2, 1] + m02 * R[b, 2, 2],
            m10 * R[b, 1, 0] + m11 * R[b, 1, 1] + m12 * R[b, 1, 2],
            m10 * R[b, 2, 0] + m11 * R[b, 2, 1] + m12 * R[b, 2, 2],
            m20 * R[b, 2, 0] + m21 * R[b, 2, 1] + m22 * R[b, 2, 2])


@njit(inline="always")
def _accumulate(m: float, I6: tuple[float, float, float, float, float, float], ncol: int, cols: I64, jv: F64,
                jw: F64, iw: F64, A: F64) -> None:
    """A += m J_v^T J_v + J_w^T I J_w of one body (mass m, inertia I6 about its centre in frame 0,
    :func:`_world_inertia`) over its ncol non-zero columns (upper triangle)."""
    i00, i01, i02, i11, i12, i22 = I6
    for c in range(ncol):
        w0, w1, w2 = jw[0, c], jw[1, c], jw[2, c]
        iw[0, c] = i00 * w0 + i01 * w1 + i02 * w2
        iw[1, c] = i01 * w0 + i11 * w1 + i12 * w2
        iw[2, c] = i02 * w0 + i12 * w1 + i22 * w2
    for c in range(ncol):
        kc = cols[c]
        for r in range(c + 1):
            kr = cols[r]
            A[kr, kc] += (m * (jv[0, r] * jv[0, c] + jv[1, r] * jv[1, c] + jv[2, r] * jv[2, c])
                          + jw[0, r] * iw[0, c] + jw[1, r] * iw[1, c] + jw[2, r] * iw[2, c])


@njit(inline="always")
def _own(m: float, I6: tuple[float, float, float, float, float, float], cx: float, cy: float, cz: float, ncol: int,
         cols: I64, jv: F64, jw: F64, A: F64, P: F64, H: F64) -> None:
    """A += m J_v^T J_v + J_w^T I J_w of one body of the hand over its own columns (psi, its rod: the
    ncol columns of jv, jw, in increasing order), and their momenta at unit rate: P[col] += m J_v,
    H[col] += C x m J_v + I J_w (about the origin of frame 0), from which the arm columns' cross terms
    follow (mass_matrix)."""
    i00, i01, i02, i11, i12, i22 = I6
    for c in range(ncol):
        w0, w1, w2 = jw[0, c], jw[1, c], jw[2, c]
        j0 = i00 * w0 + i01 * w1 + i02 * w2
        j1 = i01 * w0 + i11 * w1 + i12 * w2
        j2 = i02 * w0 + i12 * w1 + i22 * w2
        kc = cols[c]
        mv0, mv1, mv2 = m * jv[0, c], m * jv[1, c], m * jv[2, c]
        x0, x1, x2 = cross3(cx, cy, cz, mv0, mv1, mv2)
        P[kc, 0] += mv0
        P[kc, 1] += mv1
        P[kc, 2] += mv2
        H[kc, 0] += x0 + j0
        H[kc, 1] += x1 + j1
        H[kc, 2] += x2 + j2
        for r in range(c + 1):
            A[cols[r], kc] += (jv[0, r] * mv0 + jv[1, r] * mv1 + jv[2, r] * mv2
                               + jw[0, r] * j0 + jw[1, r] * j1 + jw[2, r] * j2)


@njit(inline="always")
def _add_to_composite(m: float, I6: tuple[float, float, float, float, float, float], cx: float, cy: float,
                      cz: float, hand: F64) -> None:
    """hand = (mass, first moments (3), inertia about the origin of frame 0 (its upper triangle, by rows,
    6)) += the body's: I + m (|C|^2 E - C C^T) by the parallel-axis theorem."""
    hand[0] += m
    hand[1] += m * cx
    hand[2] += m * cy
    hand[3] += m * cz
    i00, i01, i02, i11, i12, i22 = I6
    hand[4] += i00 + m * (cy * cy + cz * cz)
    hand[5] += i01 - m * cx * cy
    hand[6] += i02 - m * cx * cz
    hand[7] += i11 + m * (cx * cx + cz * cz)
    hand[8] += i12 - m * cy * cz
    hand[9] += i22 + m * (cx * cx + cy * cy)


@njit(inline="always")
def _planar(lg: F64, row: int, k: int) -> complex:
    """The planar vector at k of row of Workspace.lg (kinematics_kernel's LG_*)."""
    return complex(lg[row, k], lg[row, k + 1])


@njit(inline="always")  # into assemble, its one caller: no call passing the workspace
def mass_matrix(fm: FastModel, ws: Workspace) -> None:
    """A(q) (13, 13) into ws.A from the body Jacobians (module docstring), given the positions of the
    kinematics at q in ws: R (45, 3, 3), o (45, 3) the bodies' origins, p (P, 3) the points (centres of mass
    last), lg the loops' bars. Scratch: ws.jv, jw, iw, cols, hand, mom."""
    R, o, p, A, lg = ws.R, ws.o, ws.p, ws.A, ws.lg
    jv, jw, iw, cols = ws.jv, ws.jw, ws.iw, ws.cols
    Pm, Hm = ws.mom[0], ws.mom[1]
    nb = fm.mass.shape[0]
    c0 = p.shape[0] - nb
    n = A.shape[0]
    for i in range(n):
        for k in range(n):
            A[i, k] = 0.0
        for k in range(3):
            Pm[i, k] = 0.0
            Hm[i, k] = 0.0
    zero = 0j
    # plate frame 7: the thumb four-bar's plane, normal z7
    P = PLATE
    e0, e1, e2 = R[P, 0, 0], R[P, 1, 0], R[P, 2, 0]
    f0, f1, f2 = R[P, 0, 1], R[P, 1, 1], R[P, 2, 1]
    n0, n1, n2 = R[P, 0, 2], R[P, 1, 2], R[P, 2, 2]
    # thumb rotation at unit rate: crank 8, coupler 9 (pin O9 moving at i r9), body 10 about O10 fixed, (5.5)
    r9 = _planar(lg, 0, LG_LEVER1)
    v9 = complex(-r9.imag, r9.real)
    w9, w10 = two_bar_rates(_planar(lg, 0, LG_RI1), _planar(lg, 0, LG_RJ1), zero - v9)
    # The arm joints move the plate and everything it carries as one rigid body: their block of A is that of
    # the composite body (its mass, centre and inertia), gathered from the plate and from each body of the
    # hand as its own columns (psi, its rod) are added, with their cross terms. Each body's inertia in frame 0
    # is formed once, for both.
    hand = ws.hand
    for i in range(hand.shape[0]):
        hand[i] = 0.0
    J = fm.inertia
    mass = fm.mass
    _add_to_composite(mass[PLATE], _world_inertia(R, J, PLATE), p[c0 + PLATE, 0], p[c0 + PLATE, 1],
                      p[c0 + PLATE, 2], hand)
    for b in range(PLATE):  # the arm bodies 1 ... 6: arm joints only
        cx, cy, cz = p[c0 + b, 0], p[c0 + b, 1], p[c0 + b, 2]
        ncol = _arm_columns(fm, R, o, b, cx, cy, cz, jv, jw, cols)
        _accumulate(mass[b], _world_inertia(R, J, b), ncol, cols, jv, jw, iw, A)
    # The bodies of the hand: their own columns (psi, their rod) body by body; the arm columns' cross terms
    # with them from their momenta at unit rate, A[j, s] = k_j . (H_s - O_j x P_s) (the moment about O_j of
    # what column s moves, along the arm joint's axis).
    for k in range(3):  # bodies 8, 9, 10
        b = LINK8 + k
        cx, cy, cz = p[c0 + b, 0], p[c0 + b, 1], p[c0 + b, 2]
        w = 1.0 if k == 0 else (w9 if k == 1 else w10)
        zd = v9 if k == 1 else zero
        _planar_column(0, w, n0, n1, n2, e0, e1, e2, f0, f1, f2, zd, o[b, 0], o[b, 1], o[b, 2], cx, cy, cz,
                       jv, jw)
        cols[0] = 7
        I6 = _world_inertia(R, J, b)
        _add_to_composite(mass[b], I6, cx, cy, cz, hand)
        _own(mass[b], I6, cx, cy, cz, 1, cols, jv, jw, A, Pm, Hm)
    fc = fm.finger_c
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
        # the rod at unit rate through the slider-crank (O13 fixed), the four-bar O14 B O15 (O15 fixed) and
        # O16 D O17 (both pivots moving), (5.5); the plane point u + i w is x10 u - z10 w, the bodies turn
        # about y10
        u = fc[d, FC_U]
        lr = 1 + d
        w12, w13 = two_bar_rates(_planar(lg, lr, LG_RI1), _planar(lg, lr, LG_RJ1), zero - u)
        r14 = _planar(lg, lr, LG_LEVER1)
        v14 = complex(-w13 * r14.imag, w13 * r14.real)
        r17 = _planar(lg, lr, LG_R17)
        v17 = complex(-w13 * r17.imag, w13 * r17.real)
        w14, w15 = two_bar_rates(_planar(lg, lr, LG_RI2), _planar(lg, lr, LG_RJ2), zero - v14)
        r16 = _planar(lg, lr, LG_R16)
        v16 = v14 + complex(-w14 * r16.imag, w14 * r16.real)
        w16, w17 = two_bar_rates(_planar(lg, lr, LG_RI3), _planar(lg, lr, LG_RJ3), v17 - v16)
        b0 = 10 + 7 * d
        for k in range(7):
            b = b0 + k
            cx, cy, cz = p[c0 + b, 0], p[c0 + b, 1], p[c0 + b, 2]
            ncol = 0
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
            I6 = _world_inertia(R, J, b)
            _add_to_composite(mass[b], I6, cx, cy, cz, hand)
            _own(mass[b], I6, cx, cy, cz, ncol + 1, cols, jv, jw, A, Pm, Hm)
    # the composite's arm block, its inertia about its centre (the parallel-axis theorem back)
    mh = hand[0]
    hx, hy, hz = hand[1] / mh, hand[2] / mh, hand[3] / mh
    ih = (hand[4] - mh * (hy * hy + hz * hz), hand[5] + mh * hx * hy, hand[6] + mh * hx * hz,
          hand[7] - mh * (hx * hx + hz * hz), hand[8] + mh * hy * hz, hand[9] - mh * (hx * hx + hy * hy))
    ncol = _arm_columns(fm, R, o, PLATE, hx, hy, hz, jv, jw, cols)
    _accumulate(mh, ih, ncol, cols, jv, jw, iw, A)
    ax = fm.arm_axes
    for j in range(7):
        k0, k1, k2 = R[j, 0, ax[j]], R[j, 1, ax[j]], R[j, 2, ax[j]]
        oj0, oj1, oj2 = o[j, 0], o[j, 1], o[j, 2]
        for s in range(7, n):
            x0, x1, x2 = cross3(oj0, oj1, oj2, Pm[s, 0], Pm[s, 1], Pm[s, 2])
            A[j, s] += k0 * (Hm[s, 0] - x0) + k1 * (Hm[s, 1] - x1) + k2 * (Hm[s, 2] - x2)
    arm = fm.armature
    for i in range(n):
        A[i, i] += arm[i]
        for k in range(i):
            A[i, k] = A[k, i]


@njit(inline="always")  # into the compiled callers of every right-hand side: no call passing seven arrays
def solve_inline(A: F64, D: F64, Q: F64, free: BOOL, L: F64, rhs: F64, x: F64) -> int:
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


@njit(cache=True)
def solve(A: F64, D: F64, Q: F64, free: BOOL, L: F64, rhs: F64, x: F64) -> int:
    """:func:`solve_inline` as a function of its own, for the callers that solve once per call."""
    return solve_inline(A, D, Q, free, L, rhs, x)


# The kernels below inline fast.py's mechanics: each is a closure over workspace.kernel_salt() (the hash of
# the kernel sources, part of numba's cache key), and they call each other as module globals.


@njit(inline="always")  # into every compiled caller: a call passing the model and the workspace costs ~0.7 us
def assemble(fm: FastModel, ws: Workspace, q: F64, qd: F64, g: F64, tf: F64, tm: F64) -> int:
    """A, D of (7.12) at (q, qd) into ws.A, ws.D (module docstring): one inverse dynamics at qdd = 0 with the
    loads (g (3,), tf, tm (5, 3)) for D, the body Jacobians for A from the positions of the same kinematics.
    Returns 0, or LOOP (ws.st, ws.sd say which loop). Not cached on its own (it inlines fast.py's code):
    :func:`mass_and_bias` is it as a function, and the right-hand sides of :mod:`.direct_kernel` inline it."""
    qdd = ws.qdd
    for k in range(qdd.shape[0]):
        qdd[k] = 0.0
    if kinematics_one(fm, ws, q, qd, qdd, False, True):
        return LOOP
    dynamics_one(fm, ws, qdd, g, tf, tm, ws.D)  # (7.22)
    mass_matrix(fm, ws)
    return 0


def _make_mass_and_bias(salt: str) -> Callable[..., int]:
    @njit(cache=True)
    def mass_and_bias(fm: FastModel, ws: Workspace, q: F64, qd: F64, g: F64, tf: F64, tm: F64) -> int:
        """:func:`assemble` as a function of its own (the plant's step and the batches call it)."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        return assemble(fm, ws, q, qd, g, tf, tm)

    return mass_and_bias


mass_and_bias = _make_mass_and_bias(kernel_salt())


def _make_thesis(salt: str) -> Callable[..., int]:
    @njit(cache=True)
    def mass_and_bias_thesis(fm: FastModel, ws: Workspace, q: F64, qd: F64, g: F64, tf: F64, tm: F64) -> int:
        """A, D into ws.A, ws.D by (7.21)-(7.24): 14 inverse dynamics, qdd = 0 then e_1 ... e_13 (the thesis'
        method, kept as the check of mass_and_bias). Returns 0, or LOOP."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        qdd, es, A, D = ws.qdd, ws.es, ws.A, ws.D
        n = q.shape[0]
        for s in range(n + 1):
            for k in range(n):
                qdd[k] = 0.0
            if s > 0:
                qdd[s - 1] = 1.0
            if kinematics_one(fm, ws, q, qd, qdd, False, True):
                return LOOP
            dynamics_one(fm, ws, qdd, g, tf, tm, es)
            if s == 0:
                for k in range(n):
                    D[k] = es[k]  # (7.22)
            else:
                for k in range(n):
                    A[k, s - 1] = es[k] - D[k]  # (7.24): column l from qdd = e_l
        return 0

    return mass_and_bias_thesis


mass_and_bias_thesis = _make_thesis(kernel_salt())


def _make_batch(salt: str, thesis: bool) -> Callable[..., int]:
    # one entry point per method, so that a process compiles only the one it uses
    @njit(cache=True)
    def eom_batch(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, g: F64, tf: F64, tm: F64, A: F64, D: F64, st: I64,
                  sd: F64) -> int:
        """A (K, 13, 13), D (K, 13) at K states (tf, tm: (1 or K, 5, 3)); st (K, 6), sd (K, 6, 3) the loop
        status of each. Returns the number of states whose loops closed (stops at the first that fails)."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        fm = unpack(fb, ib, cb)
        ws0 = for_fm(fm)
        n = q.shape[1]
        for i in range(q.shape[0]):
            ti = i if tf.shape[0] > 1 else 0
            mi = i if tm.shape[0] > 1 else 0
            ws = with_status(ws0, st[i], sd[i])
            if thesis:
                status = mass_and_bias_thesis(fm, ws, q[i], qd[i], g, tf[ti], tm[mi])
            else:
                status = assemble(fm, ws, q[i], qd[i], g, tf[ti], tm[mi])
            if status:
                return i
            for r in range(n):
                D[i, r] = ws.D[r]
                for c in range(n):
                    A[i, r, c] = ws.A[r, c]
        return q.shape[0]

    return eom_batch


eom_batch = _make_batch(kernel_salt(), False)
eom_batch_thesis = _make_batch(kernel_salt(), True)


def _make_rhs(salt: str) -> Callable[..., int]:
    @njit(cache=True)
    def accelerations_one(fb: F64, ib: I64, cb: C128, x: F64, lb: F64, free: BOOL, out: F64) -> int:
        """One right-hand side of (7.17) in one call of few arguments: qdd = A^-1 (Q - D) into out (13,) at
        x (3, 13) = q, qd, Q (the generalised efforts), on the free parameters (the others have qdd = 0), with
        the loads lb (33,): gravity, the tip forces (5, 3) and moments (5, 3). Returns 0; LOOP (a loop cannot
        close at q); or solve's status."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        fm = unpack(fb, ib, cb)
        ws = for_fm(fm)
        q, qd, Q = x[0], x[1], x[2]
        for k in range(q.shape[0]):
            if not (math.isfinite(q[k]) and math.isfinite(qd[k])):
                return NOT_FINITE
        if assemble(fm, ws, q, qd, lb[0:3], lb[3:18].reshape((5, 3)), lb[18:33].reshape((5, 3))):
            return LOOP
        return solve_inline(ws.A, ws.D, Q, free, ws.L, ws.rhs, out)

    return accelerations_one


accelerations_one = _make_rhs(kernel_salt())


def accelerations_fn(model: Model, loads: Loads | None = None) -> Callable[[np.ndarray, np.ndarray, np.ndarray],
                                                                           np.ndarray]:
    """A function (q, qd, Q) -> qdd (13,) of (7.17) at these loads (checked once, a ValueError here), every
    parameter free: one compiled call (:func:`accelerations_one`) per right-hand side. A state it refuses
    raises the error naming the cause: AssemblyError (a loop), ValueError (a non-finite input),
    DynamicsError (A not positive definite)."""
    g, tf, tm = load_arrays(model, loads, 1)
    lb = np.concatenate([np.ravel(g), np.ravel(tf), np.ravel(tm)])
    blobs = packed.of(model).blobs
    free = np.ones(N_CONTROL, dtype=np.bool_)

    def rhs(q: np.ndarray, qd: np.ndarray, Q: np.ndarray) -> np.ndarray:
        x = np.empty((3, N_CONTROL))
        x[0], x[1], x[2] = q, qd, Q
        out = np.empty(N_CONTROL)
        status = accelerations_one(*blobs, x, lb, free, out)
        if status == 0:
            return out
        efforts_batch(model, x[0:1], x[1:2], None, loads)  # raises, naming a loop or a non-finite input
        from .errors import DynamicsError

        raise DynamicsError(f"the equations of motion at this state cannot be solved (status {status}: "
                            "not finite, not symmetric or not positive definite)")

    return rhs
