"""The compiled inverse dynamics of one sample (numba): the momentum and angular momentum theorems
(6.1)-(6.2) of every body, solved as the decoupled subsystems of section 6.1.12, outermost first.

:func:`dynamics_one` is the one implementation of the Newton-Euler pass, behind
:func:`handarm_ros.core.dynamics.inverse_dynamics` and :func:`handarm_ros.core.dynamics.efforts` (through
:mod:`.fast`'s batches) and every compiled caller. It reads the kinematics of the sample from the workspace
(:func:`.kinematics_kernel.kinematics_one`, accelerations included).

Each 12 x 12 subsystem of section 6.1.12 (bodies U, P: a coupler carried by a universal joint, and the body
it reaches through the spherical loop cut, held by a free cylindrical joint) is solved by elimination: the
two outer joint forces are R_u = rf_U + R_c and R_f = rf_P - R_c, which leaves the two moment equations in
the cut force R_c, the universal joint's moment m_u x_U and the free joint's two moment components;
projecting them on n = O_u O_c and on the free joint's axis gives m_u, then R_c, then the moment components
in closed form (see :func:`dynamics_one`). That is the unique solution of the same linear system (nothing
assumes x_U parallel to n); it exists exactly when the subsystem is regular (n . x_U != 0 and the loop off
its dead centre). Bodies held by one controlled joint are solved in closed form.

The checks are other algorithms, in numpy (test/ and :mod:`.dynamics`): the dense 270 x 270 solve of the
same equations, the virtual powers of section 6.2, energy balance.
"""
from __future__ import annotations

from numba import njit

from . import springs
from .kinematics_kernel import cross3
from .packed import (  # noqa: F401 - the kernel reads these as compile-time constants
    CT_AXIS, CT_CHILD, CT_JOINT, CT_PRISM, SP_AXP, SP_AXU, SP_E1, SP_E2, SP_JC, SP_JF, SP_JU, SP_P, SP_PARF,
    SP_PARU, SP_PC, SP_PF, SP_PU, SP_U, ST_BODY, ST_JOINT, ST_KIND, ST_PARENT, ST_POINT, FastModel,
)
from .workspace import F64, Workspace

# Not cached on their own (plain njit): they inline code and constants of other modules (planar, packed,
# springs, workspace), so they are compiled into their cached callers, which are closures over
# workspace.kernel_salt() (the hash of every kernel source, part of numba's cache key).

# --------------------------------------------------------------------------- inverse dynamics of one sample


@njit(inline="always")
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

