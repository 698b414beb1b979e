"""Inverse dynamics (chapter 6): joint reactions and motor efforts.

Two methods that must agree:

* classical mechanics, section 6.1: every one of the 45 bodies isolated, the
  momentum theorem (6.1) and the angular momentum theorem about its centre of
  mass (6.2), with the unknowns of each joint set by its type, solved as the
  decoupled subsystems of section 6.1.12, outermost bodies first, by the
  compiled kernel of :mod:`.fast` (:func:`inverse_dynamics`, :func:`efforts`);
  and, in numpy, as one dense 270 x 270 system (:func:`inverse_dynamics_dense`,
  an independent check: the same equations, another solution method);
* analytical mechanics, section 6.2: D'Alembert's principle with virtual
  powers (6.25)-(6.28), one virtual motion per control parameter, without
  the reactions (:func:`efforts_virtual_power`, numpy: the other check).

Sign convention of the thesis: the force and moment of a joint act with a
plus sign on its child body (the one the thesis numbers next) and with a
minus sign on its parent; the joint table of the model carries both.
Everything here is in the global frame; the equations (6.3)-(6.4) written in
a body's frame are the same equations rotated by that body's R, which is
invertible, so the solution is the same.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import numpy.typing as npt

from . import fast
from .compensation import spring_energy, spring_forces, spring_virtual_power
from .data import InverseDynamics, Kinematics, Loads, check_loads
from .kinematics import cross, kinematics
from .model import N_CONTROL, N_FINGERS, PLATE, Model, finger_body
from .packed import MOMENT_UNKNOWNS
from .rotations import skew

__all__ = ["Loads", "InverseDynamics", "check_loads", "inverse_dynamics", "efforts", "inverse_dynamics_dense",
           "efforts_virtual_power", "jacobians", "body_terms", "energies", "spring_energy", "with_payload",
           "MOMENT_UNKNOWNS"]

# --------------------------------------------------------------------------- per-body terms


def _loads(model: Model, loads: Loads | None, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    g, tf, tm = check_loads(model.gravity, loads, n)
    full = [np.zeros((n, N_FINGERS, 3)) if x is None else np.broadcast_to(x, (n, N_FINGERS, 3)) for x in (tf, tm)]
    return g, full[0], full[1]


def body_terms(model: Model, kin: Kinematics, gravity: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Left-hand sides of (6.1)-(6.2) less gravity, for every body, global frame.

    f = m (a_C - g); tau = J eps + omega x J omega is formed in the body's own
    frame, where the inertia matrix [J_Ci]_i is constant, (6.3)-(6.4), and
    turned to the global frame, where the joint unknowns are solved.
    """
    nb = len(model.body_names)
    a_c = kin.a[:, -nb:]
    f = model.mass[:, None] * (a_c - gravity)
    w_b = np.einsum("nbji,nbj->nbi", kin.R, kin.omega)  # {omega_i}_i
    e_b = np.einsum("nbji,nbj->nbi", kin.R, kin.eps)  # {eps_i}_i
    jw = np.einsum("bij,nbj->nbi", model.inertia, w_b)
    tau_b = np.einsum("bij,nbj->nbi", model.inertia, e_b) + cross(w_b, jw)  # (6.4), left-hand side
    return f, np.einsum("nbij,nbj->nbi", kin.R, tau_b)


def _moment_basis(model: Model, kin: Kinematics, joint_idx: np.ndarray) -> np.ndarray:
    """Global directions (N, F, 3, k) of the moment unknowns of joints joint_idx
    (F joints of one type)."""
    j = model.joints[int(joint_idx[0])]
    n = kin.R.shape[0]
    k = MOMENT_UNKNOWNS[j.thesis_type]
    if k == 3:
        return np.broadcast_to(np.eye(3), (n, len(joint_idx), 3, 3))
    if k == 0:
        return np.zeros((n, len(joint_idx), 3, 0))
    child = np.array([model.joints[int(i)].child for i in joint_idx])
    rc = kin.R[:, child]  # (N, F, 3, 3)
    if k == 1:  # universal: along x of the body it carries
        return rc[..., :, :1]
    axis = int(np.argmax(np.abs(j.axis)))
    others = [a for a in range(3) if a != axis]
    return rc[..., :, others]


def _external(model: Model, kin: Kinematics, tip_force: np.ndarray,
              tip_moment: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Applied force and moment about each centre of mass from the tip loads."""
    nb = len(model.body_names)
    n = kin.R.shape[0]
    fe = np.zeros((n, nb, 3))
    me = np.zeros((n, nb, 3))
    b16 = np.array([finger_body(d, 16) for d in range(1, N_FINGERS + 1)])
    e_idx = np.array([model.point_index(f"finger_{d}_E") for d in range(1, N_FINGERS + 1)])
    c16 = kin.p[:, -nb:][:, b16]
    fe[:, b16] = tip_force
    # (6.21)-(6.22): R_E and M_E act on the distal phalanx 16 at E
    me[:, b16] = tip_moment + cross(kin.p[:, e_idx] - c16, tip_force)
    return fe, me


def _to_balance(model: Model, kin: Kinematics, loads: Loads | None) -> tuple[np.ndarray, np.ndarray]:
    """What the joints of each body must balance, force and moment about its
    centre of mass: the left-hand sides of (6.1)-(6.2) less gravity, less
    the applied tip loads and springs."""
    g, tip_f, tip_m = _loads(model, loads, kin.R.shape[0])
    f, tau = body_terms(model, kin, g)
    fe, me = _external(model, kin, tip_f, tip_m)
    c = kin.p[:, -len(model.body_names):]
    for b, x, force in spring_forces(model, kin):  # the springs: applied loads on the bodies they join
        if b < 0:
            continue
        if x is None:
            me[:, b] += force
        else:
            fe[:, b] += force
            me[:, b] += cross(x - c[:, b], force)
    return f - fe, tau - me


def inverse_dynamics(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None = None,
                     qdd: npt.ArrayLike | None = None, loads: Loads | None = None,
                     parallel: bool = False) -> InverseDynamics:
    """Reactions of the 61 joints and the 13 motor efforts for q, qd, qdd of
    shape (13,) or (N, 13) (qd, qdd default to zero) under ``loads``:
    (6.1)-(6.24) solved as the decoupled subsystems of section 6.1.12, outermost
    first, each sample's kinematics and Newton-Euler fused in one compiled
    pass (:mod:`.fast`); the cost grows linearly with the bodies and the
    samples. The kinematics are those of :func:`~.kinematics.kinematics` for the
    same input, bit for bit. Bad inputs and loads are ValueErrors naming them;
    a pose where a loop cannot close, an AssemblyError. parallel: as for
    kinematics()."""
    return fast.inverse_dynamics_batch(model, q, qd, qdd, loads, parallel)


def efforts(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None = None, qdd: npt.ArrayLike | None = None,
            loads: Loads | None = None, parallel: bool = False) -> np.ndarray:
    """The 13 motor efforts (N, 13) of :func:`inverse_dynamics` for q, qd, qdd of shape (13,) or (N, 13):
    kinematics and Newton-Euler fused per sample, without the velocities, joint values and reactions the
    efforts do not need (the right-hand side of the direct dynamics). parallel: as for kinematics()."""
    return fast.efforts_batch(model, q, qd, qdd, loads, parallel)


def _efforts_from_reactions(model: Model, kin: Kinematics, R: np.ndarray, M: np.ndarray) -> np.ndarray:
    """The drive components (section 6.1.12): M1x ... M7y and M8z about each
    servo's axis, F11dx along each rod's x11, plus what the actuator spends
    on its own rotor, armature x acceleration (zero in the thesis' model)."""
    n = R.shape[0]
    out = np.empty((n, N_CONTROL))
    for i, ji in enumerate(model.control_joint_indices):
        j = model.joints[ji]
        axis = kin.R[:, j.child] @ j.axis
        vec = R if j.prismatic else M
        out[:, i] = np.einsum("ni,ni->n", vec[:, ji], axis)
    return out + model.armature * kin.jqdd[:, model.control_joint_indices]


# --------------------------------------------------------------------------- dense reference


def inverse_dynamics_dense(model: Model, kin: Kinematics, loads: Loads | None = None) -> InverseDynamics:
    """The same equations as one dense 270 x 270 system per sample (6.1.12),
    solved by LU: slow, an independent check of the decoupled solution of
    :func:`inverse_dynamics` (another assembly, another solution method)."""
    n = kin.R.shape[0]
    nb = len(model.body_names)
    nj = len(model.joints)
    rf, rt = _to_balance(model, kin, loads)
    c = kin.p[:, -nb:]
    joint_point = np.array([model.point_index(j.point) for j in model.joints])
    ks = [MOMENT_UNKNOWNS[j.thesis_type] for j in model.joints]
    starts = np.concatenate([[0], np.cumsum([3 + k for k in ks])])
    size = int(starts[-1])
    A = np.zeros((n, 6 * nb, size))
    rhs = np.concatenate([rf, rt], -1).reshape(n, 6 * nb)
    eye = np.eye(3)
    bases = []
    for ji, j in enumerate(model.joints):
        basis = _moment_basis(model, kin, np.array([ji]))[:, 0]
        bases.append(basis)
        p = kin.p[:, joint_point[ji]]
        c0 = starts[ji]
        for sign, b in ((1.0, j.child), (-1.0, j.parent)):
            if b < 0:
                continue
            r0 = 6 * b
            A[:, r0:r0 + 3, c0:c0 + 3] = sign * eye
            A[:, r0 + 3:r0 + 6, c0:c0 + 3] = sign * skew(p - c[:, b])
            if ks[ji]:
                A[:, r0 + 3:r0 + 6, c0 + 3:c0 + 3 + ks[ji]] = sign * basis
    if A.shape[1] != A.shape[2]:
        raise AssertionError(f"dense system is {A.shape[1]} x {A.shape[2]}")
    x = np.linalg.solve(A, rhs[..., None])[..., 0]
    R = np.zeros((n, nj, 3))
    M = np.zeros((n, nj, 3))
    for ji in range(nj):
        c0 = starts[ji]
        R[:, ji] = x[:, c0:c0 + 3]
        if ks[ji]:
            M[:, ji] = (bases[ji] @ x[:, c0 + 3:c0 + 3 + ks[ji], None])[..., 0]
    return InverseDynamics(R, M, _efforts_from_reactions(model, kin, R, M))


# --------------------------------------------------------------------------- virtual powers


def jacobians(model: Model, q: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Virtual velocities (section 6.2.4): for each control parameter k, the
    velocity of every point and the angular velocity of every body when q_k
    moves at unit rate and the others are held. Shapes (N, 13, P, 3) and
    (N, 13, 45, 3). Velocity kinematics is linear in the rates, so these are
    exact, from (5.1)-(5.5) with qd = e_k."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[0]
    qr = np.repeat(q, N_CONTROL, axis=0)
    qdr = np.tile(np.eye(N_CONTROL), (n, 1))
    k = kinematics(model, qr, qdr, np.zeros_like(qr))
    return (k.v.reshape(n, N_CONTROL, *k.v.shape[1:]), k.omega.reshape(n, N_CONTROL, *k.omega.shape[1:]))


def efforts_virtual_power(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None, qdd: npt.ArrayLike | None,
                          loads: Loads | None = None, kin: Kinematics | None = None) -> np.ndarray:
    """The 13 motor efforts by D'Alembert and virtual powers, (6.25)-(6.28).

    For the virtual motion of parameter k the virtual power of the inertia
    forces, gravity, the tip loads and the motor effort Q_k vanishes:
    Q_k = sum_i [m_i (a_Ci - g) . v'_Ci + (J_i eps_i + omega_i x J_i omega_i) . omega'_i]
          - sum_d [R_E . v'_E + M_E . omega'_16] - (the springs' virtual power), no reaction appearing.
    q, qd, qdd: (13,) or (N, 13); returns (N, 13), N m (servos) and N (linear actuators).
    """
    kin = kinematics(model, q, qd, qdd) if kin is None else kin
    n = kin.R.shape[0]
    nb = len(model.body_names)
    g, tip_f, tip_m = _loads(model, loads, n)
    f, tau = body_terms(model, kin, g)
    v, w = jacobians(model, np.atleast_2d(q))
    q_eff = np.einsum("nkbi,nbi->nk", v[:, :, -nb:], f) + np.einsum("nkbi,nbi->nk", w, tau)
    e_idx = np.array([model.point_index(f"finger_{d}_E") for d in range(1, N_FINGERS + 1)])
    b16 = np.array([finger_body(d, 16) for d in range(1, N_FINGERS + 1)])
    q_eff -= np.einsum("nkdi,ndi->nk", v[:, :, e_idx], tip_f) + np.einsum("nkdi,ndi->nk", w[:, :, b16], tip_m)
    if model.compensation.springs:  # the springs' virtual power, minus the gradient of their potential
        q_eff -= spring_virtual_power(model, kin, v, w)
    # each rotor, turning with its own parameter only, adds armature x qdd_k
    return q_eff + model.armature * kin.jqdd[:, model.control_joint_indices]


# --------------------------------------------------------------------------- energy (for checks and users)


def energies(model: Model, kin: Kinematics, gravity: npt.ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Kinetic and potential energy of the whole system per sample, (N,) each
    (J); the kinetic energy includes the actuators' rotors (armature)."""
    g = model.gravity if gravity is None else np.asarray(gravity, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ValueError(f"gravity must be 3 finite numbers, got {gravity!r}")
    nb = len(model.body_names)
    v_c = kin.v[:, -nb:]
    jg = kin.R @ model.inertia @ np.swapaxes(kin.R, -1, -2)
    rot = np.einsum("nbi,nbij,nbj->n", kin.omega, jg, kin.omega)
    qd = kin.jqd[:, model.control_joint_indices]
    rotors = np.einsum("k,nk,nk->n", model.armature, qd, qd)
    kinetic = 0.5 * (np.einsum("b,nbi,nbi->n", model.mass, v_c, v_c) + rot + rotors)
    potential = -np.einsum("b,nbi,i->n", model.mass, kin.p[:, -nb:], g)
    return kinetic, potential


def with_payload(model: Model, mass: float, com: npt.ArrayLike, inertia: npt.ArrayLike | None = None) -> Model:
    """A model whose hand plate carries a rigid payload: mass (kg) at com
    (frame 7, m), with inertia (3x3 about its own centre, frame 7; default a
    point mass). Combined with the plate by the parallel-axis theorem."""
    if not (np.isfinite(mass) and mass > 0):
        raise ValueError(f"payload mass must be positive, got {mass!r}")
    com = np.asarray(com, dtype=float)
    jp = np.zeros((3, 3)) if inertia is None else np.asarray(inertia, dtype=float)
    if com.shape != (3,) or jp.shape != (3, 3):
        raise ValueError("payload com must be 3 numbers and inertia 3 x 3")
    if not (np.all(np.isfinite(com)) and np.all(np.isfinite(jp))):
        raise ValueError("payload com and inertia must be finite")
    if inertia is not None:
        ev = np.linalg.eigvalsh(0.5 * (jp + jp.T))
        asymmetric = np.abs(jp - jp.T).max() > 1e-12 * max(1.0, np.abs(jp).max())
        if asymmetric or ev[0] < 0.0 or ev[0] + ev[1] < ev[2] * (1 - 1e-9):
            raise ValueError(f"payload inertia must be symmetric, positive semi-definite and satisfy the triangle "
                             f"inequality; principal moments {ev.tolist()}")
    m0, c0, j0 = model.mass[PLATE], model.com[PLATE], model.inertia[PLATE]
    m = m0 + mass
    c = (m0 * c0 + mass * com) / m

    def shift(mi: float, ci: np.ndarray, ji: np.ndarray) -> np.ndarray:
        d = ci - c
        return ji + mi * (d @ d * np.eye(3) - np.outer(d, d))

    j = shift(m0, c0, j0) + shift(mass, com, jp)
    masses, coms, inertias = model.mass.copy(), model.com.copy(), model.inertia.copy()
    masses[PLATE], coms[PLATE], inertias[PLATE] = m, c, j
    local = model.point_local.copy()
    local[model.point_index("arm_link_7_com")] = c
    return replace(model, mass=masses, com=coms, inertia=inertias, point_local=local)
