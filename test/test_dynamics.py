"""Verification of the inverse dynamics of chapter 6.

Every check here is independent of the code under test: the balances of
(6.1)-(6.2) are written from the joint table (j.parent, j.child, j.point)
with inertia terms computed here from model.mass, model.inertia and the
kinematics; statics and the payload are checked against finite differences
of a potential energy computed here from the kinematic positions; the power
balance against finite differences of an energy whose kinetic part is also
computed here. Only the public functions of handarm_ros.core.dynamics are
used: inverse_dynamics, inverse_dynamics_dense, efforts_virtual_power,
energies, with_payload, Loads.

"""
import numpy as np
import pytest

from handarm_ros.core import kinematics, load_motion
from handarm_ros.core.dynamics import (
    Loads,
    efforts_virtual_power,
    energies,
    inverse_dynamics,
    inverse_dynamics_dense,
    with_payload,
)

from _states import random_states

DT = 1e-3  # s, the scenario sampling (801 samples over 0 ... 0.8 s)
N_BODIES = 45
N_FINGERS = 5
SEED = 20240613

# Tolerance of every comparison that is exact in exact arithmetic (two
# solutions of the same linear equations, a balance rebuilt from the solved
# reactions), relative to the largest magnitude involved. Rounding gives
# ~1e-16 per operation, summed over at most a few hundred terms and amplified
# by the conditioning of the 270 x 270 system (measured errors 1e-16 ..
# 8e-15 relative); 1e-12 keeps a 100x margin while any missing or wrong term
# (a dropped gyroscopic term, a sign, a wrong lever arm) is >= 1e-8 relative
# even on the lightest finger links.
EXACT_REL = 1e-12


# --------------------------------------------------------------------------- fixtures and helpers


@pytest.fixture(scope="module")
def scen(model):
    """The default scenario: t, q, qd, qdd, kinematics, decoupled inverse dynamics."""
    mo = load_motion()
    t = mo.sample_times(DT)
    assert t.shape == (801,)
    q, qd, qdd = mo.evaluate(t)
    kin = kinematics(model, q, qd, qdd)
    return t, q, qd, qdd, kin, inverse_dynamics(model, q, qd, qdd)


@pytest.fixture(scope="module")
def vp_default(model, scen):
    _, q, qd, qdd, kin, _ = scen
    return efforts_virtual_power(model, q, qd, qdd, kin=kin)




def random_tip_loads(rng, n=None):
    """Tip forces ~1 N and tip moments ~0.01 N m, constant (5, 3) or per sample (n, 5, 3)."""
    shape = (N_FINGERS, 3) if n is None else (n, N_FINGERS, 3)
    return rng.normal(size=shape), 0.01 * rng.normal(size=shape)


def com_points(model):
    """Indices of the centres of mass in the point table, checked to be the
    last 45 points, one per body in body order."""
    idx = np.arange(len(model.point_names) - N_BODIES, len(model.point_names))
    for i, b in zip(idx, model.body_names, strict=True):
        assert model.point_names[i] == f"{b}_com"
    return idx


def inertia_terms(model, kin):
    """Computed here: m a_C (N, 45, 3), and J eps + omega x J omega about C in
    the global frame, with J = R J_body R^T."""
    ic = com_points(model)
    m_a = model.mass[None, :, None] * kin.a[:, ic]
    jg = np.einsum("nbij,bjk,nblk->nbil", kin.R, model.inertia, kin.R)
    jw = np.einsum("nbij,nbj->nbi", jg, kin.omega)
    tau = np.einsum("nbij,nbj->nbi", jg, kin.eps) + np.cross(kin.omega, jw)
    return m_a, tau, jg


def tip_arrays(n, tip_force, tip_moment):
    f = np.zeros((n, N_FINGERS, 3)) if tip_force is None else np.broadcast_to(tip_force, (n, N_FINGERS, 3))
    mm = np.zeros((n, N_FINGERS, 3)) if tip_moment is None else np.broadcast_to(tip_moment, (n, N_FINGERS, 3))
    return f, mm


def rel_err(a, b):
    scale = max(np.max(np.abs(a)), np.max(np.abs(b)))
    return np.max(np.abs(a - b)) / scale, np.max(np.abs(a - b))


# --------------------------------------------------------------------------- 1: decoupled vs dense


@pytest.mark.parametrize("case", ["scenario", "scenario_tip_const", "random", "random_tip_per_sample"])
def test_decoupled_equals_dense(model, scen, case):
    """Section 6.1.12: the decoupled subsystems solve the same 270 x 270 system."""
    rng = np.random.default_rng(SEED + 1)
    if case.startswith("scenario"):
        _, q, qd, qdd, _, _ = scen
        sel = np.linspace(0, 800, 20).astype(int)
        q, qd, qdd = q[sel], qd[sel], qdd[sel]
    else:
        q, qd, qdd = random_states(model, rng, 20)
    loads = None
    if case.endswith("tip_const"):
        f, mm = random_tip_loads(rng)
        loads = Loads(tip_force=f, tip_moment=mm)
    elif case.endswith("tip_per_sample"):
        f, mm = random_tip_loads(rng, q.shape[0])
        loads = Loads(tip_force=f, tip_moment=mm)
    kin = kinematics(model, q, qd, qdd)
    a = inverse_dynamics(model, q, qd, qdd, loads)
    b = inverse_dynamics_dense(model, kin, loads)
    for name in ("R", "M", "efforts"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape == ((20, 61, 3) if name != "efforts" else (20, 13))
        rel, ab = rel_err(x, y)
        assert rel <= EXACT_REL, name


# --------------------------------------------------------------------------- 2: two methods


@pytest.mark.parametrize("case", ["default", "tip_loads", "gravity"])
def test_virtual_powers_equal_newton_euler_over_scenario(model, scen, vp_default, case):
    """(6.25)-(6.28) against the reactions of 6.1 over all 801 samples."""
    _, q, qd, qdd, kin, idyn = scen
    n = q.shape[0]
    if case == "default":
        ne, vp = idyn.efforts, vp_default
    else:
        rng = np.random.default_rng(SEED + 2)
        if case == "tip_loads":  # per-sample tip loads, default gravity
            f, mm = random_tip_loads(rng, n)
            loads = Loads(tip_force=f, tip_moment=mm)
        else:  # a tilted, stronger gravity and constant tip loads
            f, mm = random_tip_loads(rng)
            loads = Loads(gravity=np.array([1.3, -2.1, -9.4]), tip_force=f, tip_moment=mm)
        ne = inverse_dynamics(model, q, qd, qdd, loads).efforts
        vp = efforts_virtual_power(model, q, qd, qdd, loads, kin=kin)
    assert ne.shape == vp.shape == (801, 13)
    rel, ab = rel_err(ne, vp)
    assert rel <= EXACT_REL


# --------------------------------------------------------------------------- 3: each finger as one subsystem


def finger_bodies(model, d):
    return [model.body_index(f"finger_{d}_link_{k}") for k in range(11, 18)]


def boundary_joints(model, bodies):
    """Joints with exactly one end in ``bodies``, from the joint table."""
    s = set(bodies)
    return [i for i, j in enumerate(model.joints) if (j.parent in s) != (j.child in s)]


def test_finger_boundary_from_joint_table(model):
    """Only the actuator, O13 and O15 join a finger's bodies 11-17 to the rest,
    each with the finger body as child (section 6.1.4: plus sign on 11, 13, 15)."""
    for d in range(1, N_FINGERS + 1):
        bodies = finger_bodies(model, d)
        b = boundary_joints(model, bodies)
        names = sorted(model.joints[i].name for i in b)
        assert names == sorted([f"finger_{d}_actuator", f"finger_{d}_joint_O13", f"finger_{d}_joint_O15"])
        parent = {model.joints[i].parent for i in b}
        assert len(parent) == 1  # all three on the same frame-10 body
        expect_parent = "finger_1_link_10" if d == 1 else "arm_link_7"
        assert model.body_names[parent.pop()] == expect_parent
        for i in b:
            assert model.joints[i].child in bodies


def finger_balance(model, kin, idyn, d, tip_force, tip_moment):
    """Residuals of the momentum and angular momentum theorems (about the global
    origin) for the whole finger d, and the scale of the terms."""
    n = kin.R.shape[0]
    bodies = finger_bodies(model, d)
    g = model.gravity
    m_a, tau, _ = inertia_terms(model, kin)
    ic = com_points(model)
    rc = kin.p[:, ic[bodies]]
    mb = model.mass[bodies][None, :, None]
    F, Mt = tip_arrays(n, tip_force, tip_moment)
    F, Mt = F[:, d - 1], Mt[:, d - 1]
    rE = kin.p[:, model.point_index(f"finger_{d}_E")]
    # momentum: sum m (a - g) = sum of boundary reactions + tip force
    lhs_f = np.sum(m_a[:, bodies] - mb * g, axis=1)
    rhs_f = F.copy()
    # angular momentum about O: sum [tau + r_C x m a_C] = sum [M + r_P x R] + sum r_C x m g + M_E + r_E x F
    lhs_m = np.sum(tau[:, bodies] + np.cross(rc, m_a[:, bodies]), axis=1)
    grav = np.cross(rc, mb * g)
    rhs_m = np.sum(grav, axis=1) + Mt + np.cross(rE, F)
    terms = [lhs_f, rhs_f, lhs_m, grav, Mt, np.cross(rE, F), np.cross(rc, m_a[:, bodies])]
    for ji in boundary_joints(model, bodies):
        j = model.joints[ji]
        assert j.child in bodies
        rp = kin.p[:, model.point_index(j.point)]
        Rj, Mj = idyn.R[:, ji], idyn.M[:, ji]
        rhs_f = rhs_f + Rj
        rhs_m = rhs_m + Mj + np.cross(rp, Rj)
        terms += [Rj, Mj, np.cross(rp, Rj)]
    scale_f = max(np.max(np.abs(x)) for x in terms[:2] + terms[7::3])
    scale_m = max(np.max(np.abs(x)) for x in terms)
    return lhs_f - rhs_f, lhs_m - rhs_m, scale_f, scale_m


@pytest.mark.parametrize("case", ["scenario", "scenario_tip", "random_tip"])
def test_each_finger_balances_as_one_subsystem(model, scen, case):
    """Section 6.4: momentum and angular momentum theorems on each finger."""
    rng = np.random.default_rng(SEED + 3)
    if case == "random_tip":
        q, qd, qdd = random_states(model, rng, 50)
        kin = kinematics(model, q, qd, qdd)
    else:
        q, qd, qdd, kin = scen[1:5]
    tf = tm = None
    if case.endswith("tip"):
        tf, tm = random_tip_loads(rng, kin.R.shape[0])
    idyn = scen[5] if case == "scenario" else inverse_dynamics(model, q, qd, qdd, Loads(tip_force=tf, tip_moment=tm))
    worst_f = worst_m = 0.0
    for d in range(1, N_FINGERS + 1):
        ef, em, sf, sm = finger_balance(model, kin, idyn, d, tf, tm)
        worst_f = max(worst_f, np.max(np.abs(ef)) / sf)
        worst_m = max(worst_m, np.max(np.abs(em)) / sm)
        assert np.max(np.abs(ef)) <= EXACT_REL * sf, f"finger {d} momentum"
        assert np.max(np.abs(em)) <= EXACT_REL * sm, f"finger {d} angular momentum"


# --------------------------------------------------------------------------- 4: every body balances


def body_residuals(model, kin, idyn, gravity, tip_force, tip_moment):
    """(6.1) and (6.2) for each of the 45 bodies, written from the joint table:
    a joint's R, M act with + on its child and - on its parent; moments about
    each body's centre of mass."""
    n = kin.R.shape[0]
    ic = com_points(model)
    c = kin.p[:, ic]
    m_a, tau, _ = inertia_terms(model, kin)
    force = np.zeros((n, N_BODIES, 3))
    moment = np.zeros((n, N_BODIES, 3))
    mag_f = np.max(np.abs(m_a)) + np.max(model.mass) * np.max(np.abs(gravity))
    mag_m = np.max(np.abs(tau))
    for ji, j in enumerate(model.joints):
        p = kin.p[:, model.point_index(j.point)]
        Rj, Mj = idyn.R[:, ji], idyn.M[:, ji]
        for sign, b in ((1.0, j.child), (-1.0, j.parent)):
            if b < 0:
                continue  # the base: frame 0
            lever = np.cross(p - c[:, b], Rj)
            force[:, b] += sign * Rj
            moment[:, b] += sign * (Mj + lever)
            mag_f = max(mag_f, np.max(np.abs(Rj)))
            mag_m = max(mag_m, np.max(np.abs(Mj)), np.max(np.abs(lever)))
    F, Mt = tip_arrays(n, tip_force, tip_moment)
    for d in range(1, N_FINGERS + 1):
        b = model.body_index(f"finger_{d}_link_16")  # (6.21)-(6.22): R_E, M_E act on body 16 at E
        e = kin.p[:, model.point_index(f"finger_{d}_E")]
        force[:, b] += F[:, d - 1]
        moment[:, b] += Mt[:, d - 1] + np.cross(e - c[:, b], F[:, d - 1])
    res_f = m_a - (force + model.mass[None, :, None] * gravity)  # (6.1)
    res_m = tau - moment  # (6.2)
    return res_f, res_m, mag_f, mag_m


@pytest.mark.parametrize("case", ["scenario", "random_tip_gravity"])
def test_every_body_balances(model, scen, case):
    rng = np.random.default_rng(SEED + 4)
    if case == "scenario":
        kin, idyn, g, tf, tm = scen[4], scen[5], model.gravity, None, None
    else:
        q, qd, qdd = random_states(model, rng, 50)
        kin = kinematics(model, q, qd, qdd)
        tf, tm = random_tip_loads(rng, 50)
        g = np.array([0.4, 3.0, -8.0])
        idyn = inverse_dynamics(model, q, qd, qdd, Loads(gravity=g, tip_force=tf, tip_moment=tm))
    res_f, res_m, mag_f, mag_m = body_residuals(model, kin, idyn, g, tf, tm)
    assert np.max(np.abs(res_f)) <= EXACT_REL * mag_f
    assert np.max(np.abs(res_m)) <= EXACT_REL * mag_m


# --------------------------------------------------------------------------- 5: joint-type structure


def test_moment_structure_by_joint_type(model, scen):
    """Section 6.1: no moment at spherical joints (A, B, D, F); at universal
    joints (O9, O12, O15, O17) only along x of the body carried; at free
    cylindrical joints (O10, O13, O14, O16) none about the joint axis. Each
    to EXACT_REL of that joint's own largest |M|."""
    rng = np.random.default_rng(SEED + 5)
    q, qd, qdd = random_states(model, rng, 50)
    kin_r = kinematics(model, q, qd, qdd)
    tf, tm = random_tip_loads(rng, 50)
    cases = [(scen[4], scen[5]), (kin_r, inverse_dynamics(model, q, qd, qdd, Loads(tip_force=tf, tip_moment=tm)))]
    types = {j.thesis_type for j in model.joints}
    assert types == {"controlled_cylindrical", "controlled_prismatic", "free_cylindrical", "universal", "spherical"}
    count = {t: sum(j.thesis_type == t for j in model.joints) for t in types}
    assert count["spherical"] == count["universal"] == count["free_cylindrical"] == 16
    worst_u = worst_c = 0.0
    for kin, idyn in cases:
        for ji, j in enumerate(model.joints):
            M = idyn.M[:, ji]
            scale = np.max(np.linalg.norm(M, axis=-1))
            if j.thesis_type == "spherical":
                assert np.all(M == 0.0), j.name
            elif j.thesis_type == "universal":
                assert scale > 0.0, j.name
                x_child = kin.R[:, j.child, :, 0]
                off = np.max(np.linalg.norm(np.cross(M, x_child), axis=-1))
                worst_u = max(worst_u, off / scale)
                assert off <= EXACT_REL * scale, j.name
            elif j.thesis_type == "free_cylindrical":
                assert scale > 0.0, j.name
                axis = np.einsum("nij,j->ni", kin.R[:, j.child], j.axis)
                along = np.max(np.abs(np.einsum("ni,ni->n", M, axis)))
                worst_c = max(worst_c, along / scale)
                assert along <= EXACT_REL * scale, j.name


def test_universal_moment_is_the_couplers_torsion(model, scen):
    """Why the universal moments are tiny (~1e-8 N m): each coupler (9, 12, 15,
    17) is held only by its universal joint U and a spherical joint S on its x
    axis, so about that axis nothing but M_U acts, and M_U . x equals the
    coupler's own torsional inertia term (tau + (C - U) x m (a_C - g)) . x."""
    kin, idyn = scen[4], scen[5]
    m_a, tau, _ = inertia_terms(model, kin)
    c = kin.p[:, com_points(model)]
    worst, peak = 0.0, 0.0
    for ji, j in enumerate(model.joints):
        if j.thesis_type != "universal":
            continue
        b = j.child
        touching = [i for i, jj in enumerate(model.joints) if b in (jj.parent, jj.child)]
        assert len(touching) == 2, j.name
        (si,) = [i for i in touching if i != ji]
        assert model.joints[si].thesis_type == "spherical" and model.joints[si].parent == b
        x = kin.R[:, b, :, 0]
        u = kin.p[:, model.point_index(j.point)]
        sp = kin.p[:, model.point_index(model.joints[si].point)]
        assert np.max(np.linalg.norm(np.cross(sp - u, x), axis=-1)) <= 1e-12  # m: S on the x axis
        f = m_a[:, b] - model.mass[b] * model.gravity
        expect = np.einsum("ni,ni->n", tau[:, b] + np.cross(c[:, b] - u, f), x)
        got = np.einsum("ni,ni->n", idyn.M[:, ji], x)
        # the balance's other terms are ~|R_S| |US|; rounding in them bounds the error
        scale = np.max(np.linalg.norm(idyn.R[:, si], axis=-1) * np.linalg.norm(sp - u, axis=-1))
        worst = max(worst, np.max(np.abs(got - expect)) / scale)
        peak = max(peak, np.max(np.abs(got)))
        assert np.max(np.abs(got - expect)) <= EXACT_REL * scale, j.name


# --------------------------------------------------------------------------- 6: statics


# Central-difference steps in q: 1e-6 rad for the servos, 1e-7 m for the
# strokes (the finger bars are ~1e-2 m, so this is a ~1e-5 relative step like
# 1e-6 rad; a 1e-6 m step gave a truncation error of 1.5e-8 N near finger 1's
# dead centre, falling as h^2, measured).
H_Q = np.r_[np.full(8, 1e-6), np.full(5, 1e-7)]
# Statics FD tolerance, relative to the largest value of the same kind
# (servos in N m, linear actuators in N): truncation h^2 |V'''| / 6 and
# rounding eps |V_i| / h (differences are taken per body before summing, so
# the arm's large potential does not swamp the fingers'). Measured errors are
# <= ~5e-10 relative; 1e-7 keeps a >= 100x margin while a wrong term (O(1)
# relative, ~1e-3 even for the lightest link's weight) fails.
FD_REL = 1e-7
SERVOS, LINEAR = slice(0, 8), slice(8, 13)


def potential_per_body(model, kin, gravity=None):
    """-m_i g . r_Ci per body, (N, 45), computed here from the kinematic positions."""
    g = model.gravity if gravity is None else gravity
    return -model.mass[None, :] * (kin.p[:, com_points(model)] @ g)


def potential(model, kin, gravity=None):
    """V = -sum m_i g . r_Ci."""
    return potential_per_body(model, kin, gravity).sum(-1)


def fd_gradient(model, q0, fun):
    """Central differences of fun(kin) (-> (N, ...)) with respect to the 13
    parameters at the poses q0 (P, 13): returns (P, 13, ...)."""
    P = q0.shape[0]
    steps = np.diag(H_Q)
    qp = (q0[:, None, :] + steps).reshape(-1, 13)
    qm = (q0[:, None, :] - steps).reshape(-1, 13)
    fp, fm = fun(kinematics(model, qp)), fun(kinematics(model, qm))
    d = (fp - fm).reshape((P, 13) + fp.shape[1:])
    return d / (2 * H_Q).reshape((1, 13) + (1,) * (fp.ndim - 1))


def check_against(what, eff, expect, rel=FD_REL):
    """Servos and linear actuators, each against rel times its own largest value."""
    for kind, sl in (("servos", SERVOS), ("actuators", LINEAR)):
        err = np.max(np.abs(eff[:, sl] - expect[:, sl]))
        scale = np.max(np.abs(expect[:, sl]))
        assert err <= rel * scale, f"{what} {kind}"


def static_poses(model, n=6):
    return random_states(model, np.random.default_rng(SEED + 6), n)[0]


def test_statics_is_gradient_of_potential(model):
    q = static_poses(model)
    z = np.zeros_like(q)
    grad = fd_gradient(model, q, lambda k: potential_per_body(model, k)).sum(-1)
    ne = inverse_dynamics(model, q).efforts
    vp = efforts_virtual_power(model, q, z, z)
    check_against("statics NE vs dV/dq", ne, grad)
    check_against("statics VP vs dV/dq", vp, grad)
    # gravity is along z0 and axis x1 is z0: servo 1 carries no static torque
    assert np.max(np.abs(ne[:, 0])) <= EXACT_REL * np.max(np.abs(ne[:, SERVOS]))


def test_statics_with_tip_force(model):
    q = static_poses(model)
    z = np.zeros_like(q)
    F = np.random.default_rng(SEED + 7).normal(size=(N_FINGERS, 3))  # ~1 N per fingertip
    e_idx = [model.point_index(f"finger_{d}_E") for d in range(1, N_FINGERS + 1)]
    dV = fd_gradient(model, q, lambda k: potential_per_body(model, k)).sum(-1)
    JE = fd_gradient(model, q, lambda k: k.p[:, e_idx])  # (P, 13, 5, 3): dr_E/dq_k
    expect = dV - np.einsum("pkdi,di->pk", JE, F)
    loads = Loads(tip_force=F)
    ne = inverse_dynamics(model, q, loads=loads).efforts
    vp = efforts_virtual_power(model, q, z, z, loads)
    check_against("statics with tip force NE vs dV/dq - J_E^T F", ne, expect)
    check_against("statics with tip force VP vs dV/dq - J_E^T F", vp, expect)
    # the load matters: it changes every group far beyond the tolerance
    for sl in (SERVOS, LINEAR):
        assert np.max(np.abs((expect - dV)[:, sl])) > 1e3 * FD_REL * np.max(np.abs(expect[:, sl]))


# --------------------------------------------------------------------------- 7: power balance


H_T = 1e-5  # s: central-difference step in time
# Power tolerance, relative to max |motor power| (4.2 W): truncation
# h^2 |E'''| / 6 (~1e-10 |E'''|) and rounding eps |E| / h ~ 2e-16 * 8 J / 1e-5
# ~ 2e-10 W; measured 6e-9 W, i.e. 1.4e-9 relative; 1e-7 keeps a 70x margin,
# while a missing term (e.g. the gyroscopic one, or the tip power) is >= 1e-4.
POWER_REL = 1e-7


def test_power_balance_over_scenario(model):
    mo = load_motion()
    t = mo.sample_times(DT)[1:-1]
    assert t[0] - H_T > 0.0 and t[-1] + H_T < 0.8  # every law is smooth there
    F = np.zeros((N_FINGERS, 3))
    F[1] = [0.8, -0.5, 1.2]  # constant force (N) on the tip of finger 2
    q, qd, qdd = mo.evaluate(t)
    k0 = kinematics(model, q, qd, qdd)
    kp, km = (kinematics(model, *mo.evaluate(x)) for x in (t + H_T, t - H_T))

    # T computed here, and checked against energies()
    ic = com_points(model)
    _, _, jg = inertia_terms(model, k0)
    v_c = k0.v[:, ic]
    # bodies, plus each actuator's rotor turning with its own parameter (armature)
    t_own = 0.5 * (np.einsum("b,nbi,nbi->n", model.mass, v_c, v_c)
                   + np.einsum("nbi,nbij,nbj->n", k0.omega, jg, k0.omega)
                   + np.einsum("k,nk,nk->n", [a.params["armature"] for a in model.actuators], qd, qd))
    t_lib, v_lib = energies(model, k0)
    assert np.max(np.abs(t_lib - t_own)) <= EXACT_REL * np.max(t_own)
    assert np.max(np.abs(v_lib - potential(model, k0))) <= EXACT_REL * np.max(np.abs(v_lib))

    e_p, e_m = (sum(energies(model, k)) for k in (kp, km))
    dE = (e_p - e_m) / (2 * H_T)
    p_ext = k0.v[:, model.point_index("finger_2_E")] @ F[1]
    eff = inverse_dynamics(model, q, qd, qdd, Loads(tip_force=F)).efforts
    p_motor = np.einsum("nk,nk->n", eff, qd)
    scale = np.max(np.abs(p_motor))
    err = np.max(np.abs(p_motor - (dE - p_ext)))
    assert err <= POWER_REL * scale
    assert np.max(np.abs(p_ext)) > 1e3 * POWER_REL * scale  # the tip load is really tested


# --------------------------------------------------------------------------- 8: findings of section 6.4


def test_findings_of_section_6_4(model, scen):
    _, _, _, _, kin, idyn = scen
    eff = np.max(np.abs(idyn.efforts), axis=0)
    M_peak, M_bearing, R_peak = [], [], []
    for i in range(1, 8):
        ji = model.joint_index(f"arm_joint_{i}")
        j = model.joints[ji]
        M = idyn.M[:, ji]
        axis = np.einsum("nij,j->ni", kin.R[:, j.child], j.axis)
        normal = M - np.einsum("ni,ni->n", M, axis)[:, None] * axis  # the reaction couple on the bearing
        M_peak.append(np.max(np.linalg.norm(M, axis=-1)))
        M_bearing.append(np.max(np.linalg.norm(normal, axis=-1)))
        R_peak.append(np.max(np.linalg.norm(idyn.R[:, ji], axis=-1)))
    M_peak, M_bearing = np.array(M_peak), np.array(M_bearing)

    # Servo 2 needs the largest torque of the eight servos (by a factor > 2 over servo 4, the next).
    servos = eff[:8]
    assert np.argmax(servos) == 1
    assert servos[1] > 2.0 * np.max(np.delete(servos, 1))

    # Reaction couples at joints 1 and 3: the part of M normal to the servo axis
    # (carried by the joint's bearing, not by the servo) is largest at joints 1
    # and 3, each more than twice that of any other arm joint (the next is joint
    # 5, 1.76 N m, against 4.41 and 4.16).
    others = np.delete(M_bearing, [0, 2])
    assert set(np.argsort(M_bearing)[-2:]) == {0, 2}
    assert min(M_bearing[0], M_bearing[2]) > 2.0 * np.max(others)
    # The whole moment |M| (drive component included) at joints 1 and 3 exceeds
    # that of joints 4-7 by a factor > 1.5; joint 2's |M|, dominated by servo
    # 2's drive torque, is as large as theirs (the model does not make 1 and 3
    # larger than 2 in |M|: 4.49, 4.56, 4.17 N m).
    assert min(M_peak[0], M_peak[2]) > 1.5 * np.max(M_peak[3:])
    assert M_peak[1] > max(M_peak[0], M_peak[2])

    # M8z is small: below 1 % of servo 2's peak.
    ratio = eff[7] / eff[1]
    assert ratio < 0.01


# --------------------------------------------------------------------------- 9: payload


PAYLOAD_M = 0.2  # kg
PAYLOAD_C = np.array([0.06, 0.0, -0.02])  # m, frame 7


def payload_position(model, kin):
    """The payload's position from the plate's frame 7, computed here."""
    plate = model.body_index("arm_link_7")
    return kin.origin[:, plate] + np.einsum("nij,j->ni", kin.R[:, plate], PAYLOAD_C)


def test_payload_adds_its_potential_gradient_in_statics(model):
    mp = with_payload(model, PAYLOAD_M, PAYLOAD_C)
    assert mp.mass.sum() == pytest.approx(model.mass.sum() + PAYLOAD_M, rel=1e-15)
    plate = model.body_index("arm_link_7")
    # first moment of the plate: m c = m0 c0 + m_p c_p
    np.testing.assert_allclose(mp.mass[plate] * mp.com[plate],
                               model.mass[plate] * model.com[plate] + PAYLOAD_M * PAYLOAD_C, rtol=0, atol=1e-15)
    q = static_poses(model)
    z = np.zeros_like(q)
    g = model.gravity
    grad = fd_gradient(model, q, lambda k: -PAYLOAD_M * payload_position(model, k) @ g)
    base = inverse_dynamics(model, q).efforts
    ne = inverse_dynamics(mp, q).efforts
    vp = efforts_virtual_power(mp, q, z, z)
    scale = np.max(np.abs(grad[:, SERVOS]))  # N m; the payload's gradient is zero for the strokes
    assert np.all(grad[:, 7:] == 0.0)  # the plate's pose depends on servos 1-7 only
    for name, eff in (("NE", ne), ("VP", vp)):
        err = np.max(np.abs(eff - base - grad))
        assert err <= FD_REL * scale, name
    # the payload never loads the finger actuators nor the thumb servo
    assert np.max(np.abs((ne - base)[:, 7:])) <= EXACT_REL * np.max(np.abs(ne))


def test_payload_dynamics(model, scen):
    """Moving: the plate + payload body behaves as the plate plus a point mass
    at the payload position (tests the parallel-axis combination), and VP still
    equals NE."""
    _, q, qd, qdd, kin, idyn = scen
    sel = slice(0, 801, 10)
    q, qd, qdd = q[sel], qd[sel], qdd[sel]
    mp = with_payload(model, PAYLOAD_M, PAYLOAD_C)
    kin_p = kinematics(mp, q, qd, qdd)
    ne = inverse_dynamics(mp, q, qd, qdd).efforts
    vp = efforts_virtual_power(mp, q, qd, qdd, kin=kin_p)
    rel, ab = rel_err(ne, vp)
    assert rel <= EXACT_REL
    # point mass: delta Q_k = m_p (a_p - g) . dr_p/dq_k, a_p computed here
    plate = model.body_index("arm_link_7")
    k = kinematics(model, q, qd, qdd)
    r = np.einsum("nij,j->ni", k.R[:, plate], PAYLOAD_C)
    w, e = k.omega[:, plate], k.eps[:, plate]
    a_p = k.a_origin[:, plate] + np.cross(e, r) + np.cross(w, np.cross(w, r))
    J = fd_gradient(model, q, lambda kk: payload_position(model, kk))  # (N, 13, 3)
    expect = np.einsum("nki,ni->nk", J, PAYLOAD_M * (a_p - model.gravity))
    delta = ne - idyn.efforts[sel]
    err = np.max(np.abs(delta - expect))
    assert err <= FD_REL * np.max(np.abs(expect))


@pytest.mark.parametrize("mass", [-0.2, 0.0, float("nan")])
def test_bad_payload_mass(model, mass):
    with pytest.raises(ValueError, match="mass"):
        with_payload(model, mass, PAYLOAD_C)


# --------------------------------------------------------------------------- 10: bad input


@pytest.mark.parametrize("fn", ["decoupled", "dense", "vp"])
def test_bad_loads_refused(model, fn):
    q = static_poses(model, 2)
    z = np.zeros_like(q)
    kin = kinematics(model, q)

    def run(loads):
        if fn == "decoupled":
            return inverse_dynamics(model, q, loads=loads)
        if fn == "dense":
            return inverse_dynamics_dense(model, kin, loads)
        return efforts_virtual_power(model, q, z, z, loads)

    with pytest.raises(ValueError, match="tip_force"):
        run(Loads(tip_force=np.zeros((4, 3))))
    with pytest.raises(ValueError, match="tip_moment"):
        run(Loads(tip_moment=np.zeros((3, 5, 3))))  # 3 samples for 2
    with pytest.raises(ValueError, match="tip_force"):
        run(Loads(tip_force=np.full((5, 3), np.nan)))
    with pytest.raises(ValueError, match="gravity"):
        run(Loads(gravity=np.array([0.0, np.nan, -9.81])))
    with pytest.raises(ValueError, match="gravity"):
        run(Loads(gravity=np.array([0.0, -9.81])))
