"""Model half of the vibration study (section 8.1): rigid bodies on elastic joints.

Checks independent of the assembly: closed forms (one degree of freedom, a two-mass chain, compound
pendulums under gravity), invariance to the coordinates and to the global frame, the rigid-joint limit
against the mechanism's own generalised mass computed from kinematics(), and the fit's round trip.
"""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from handarm_ros.core import build_model, kinematics, load_model, modal, modal_beams
from handarm_ros.core import modal_assembly as asm
from handarm_ros.core.errors import ModalError
from handarm_ros.core.model import CONTROL_NAMES, default_model_path
from handarm_ros.core.rotations import tx, ty, tz

G = 9.81


@pytest.fixture(scope="module")
def model():
    return load_model()


def spring(parent, child, point, k, frame=None, force=(0.0, 0.0, 0.0)):
    return asm.Spring(parent, child, np.asarray(point, float), np.eye(3) if frame is None else np.asarray(frame),
                        np.asarray(k, float), force=np.asarray(force, float))


def test_one_degree_of_freedom():
    # a body on a spring that only resists x: one mode at sqrt(k/m), five at zero
    m, k = 0.37, 1234.0
    M, K = asm.assemble([m], [[0.1, 0.2, 0.3]], [np.diag([1e-4, 2e-4, 3e-4])],
                          [spring(-1, 0, [0.1, 0.2, 0.3], [k, 0, 0, 0, 0, 0])])
    f, _ = asm.modes(M, K)
    np.testing.assert_allclose(np.sort(f)[-1], math.sqrt(k / m) / (2 * math.pi), rtol=1e-12)
    np.testing.assert_allclose(np.sort(f)[:-1], 0.0, atol=1e-6)
    # a torsion spring about a tilted axis through the centre of mass: sqrt(k / J_axis)
    R = tz(0.4) @ tx(0.9)
    J = R @ np.diag([1e-4, 2e-4, 3e-4]) @ R.T
    M, K = asm.assemble([m], [[0, 0, 0]], [J], [spring(-1, 0, [0, 0, 0], [0, 0, 0, 0, 0, 5.0], frame=R)])
    np.testing.assert_allclose(asm.modes(M, K)[0].max(), math.sqrt(5.0 / 3e-4) / (2 * math.pi), rtol=1e-12)


@pytest.mark.parametrize("turn", [np.eye(3), tz(0.7) @ ty(-1.1) @ tx(2.0)])
def test_two_mass_chain(turn):
    # ground -k1- m1 -k2- m2 along an axis a; closed form m1 m2 w^4 - (k1 m2 + k2 (m1 + m2)) w^2 + k1 k2 = 0.
    # The chain in any orientation (turn): the same two frequencies.
    m1, m2, k1, k2 = 0.2, 0.05, 3.0e4, 1.0e4
    a = turn[:, 0]
    big = 1e12  # every other direction locked hard, far above (decoupled from the axis anyway)
    M, K = asm.assemble([m1, m2], [0.1 * a, 0.2 * a], [np.eye(3) * 1e-5] * 2,
                          [spring(-1, 0, 0.05 * a, [k1] + [big] * 5, turn),
                           spring(0, 1, 0.15 * a, [k2] + [big] * 5, turn)])
    f = asm.modes(M, K)[0][:2]
    b = k1 * m2 + k2 * (m1 + m2)
    w2 = np.array([b - math.sqrt(b * b - 4 * m1 * m2 * k1 * k2), b + math.sqrt(b * b - 4 * m1 * m2 * k1 * k2)])
    np.testing.assert_allclose(f, np.sqrt(w2 / (2 * m1 * m2)) / (2 * math.pi), rtol=1e-8)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_compound_pendulum_geometric_stiffness(sign):
    # a body hanging (sign +1) or standing (-1) at a distance l from a pin with torsion spring k about y:
    # w^2 = (k + sign m g l) / (I_c + m l^2); the pin carries m g up: the gravity stiffness is its preload
    m, arm, Ic, k = 0.3, 0.12, 4e-4, 2.0
    com = np.array([0, 0, -sign * arm])
    big = 1e10  # the pin's translational compliance shifts w^2 by ~ m w^2 / big; 1e12 meets rounding instead
    M, K = asm.assemble([m], [com], [np.diag([Ic, Ic, Ic])],
                          [spring(-1, 0, [0, 0, 0], [big, big, big, big, k, big], force=[0, 0, m * G])])
    f = asm.modes(M, K)[0][0]
    w2 = (k + sign * m * G * arm) / (Ic + m * arm * arm)
    assert f == pytest.approx(math.sqrt(w2) / (2 * math.pi), rel=1e-7)


def test_double_pendulum_under_gravity_alone():
    # two bodies hanging on free hinges about y: the Lagrangian's 2 x 2 eigenproblem
    m1, m2, L1, a1, a2, I1, I2 = 0.4, 0.2, 0.3, 0.14, 0.1, 3e-3, 8e-4
    big = 1e10
    k = [big, big, big, big, 0.0, big]
    M, K = asm.assemble([m1, m2], [[0, 0, -a1], [0, 0, -L1 - a2]], [np.eye(3) * I1, np.eye(3) * I2],
                          [spring(-1, 0, [0, 0, 0], k, force=[0, 0, (m1 + m2) * G]),
                           spring(0, 1, [0, 0, -L1], k, force=[0, 0, m2 * G])])
    f = np.sort(asm.modes(M, K)[0])[:2]
    Mq = np.array([[I1 + m1 * a1**2 + m2 * L1**2, m2 * L1 * a2], [m2 * L1 * a2, I2 + m2 * a2**2]])
    Kq = np.diag([(m1 * a1 + m2 * L1) * G, m2 * a2 * G])
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(Mq, Kq)).real)
    np.testing.assert_allclose(f, np.sqrt(w2) / (2 * math.pi), rtol=1e-7)


def test_finger_stroke_round_trip_and_range(model):
    for d, th in ((1, math.radians(37.0)), (3, math.radians(21.5)), (5, 0.0)):
        q = modal.pose(model, {d: th})
        got = kinematics(model, q[None]).jq[0, model.joint_index(f"finger_{d}_joint_O13")]
        assert got == pytest.approx(th, abs=1e-10)
    with pytest.raises(ModalError, match="outside what its usable stroke reaches"):
        modal.pose(model, {3: math.radians(80.0)})


def test_finger_on_its_base_has_no_mechanism_mode(model):
    # every loop closed by elastic joints and the drive elastic: K is positive definite (rank 42)
    for d in (1, 3):
        r = modal.analyse_finger(model, d, 0.0, gravity=False, count=None)
        assert r.M.shape == (42, 42)
        assert np.linalg.eigvalsh(r.K).min() > 0
        assert r.frequencies.min() > 10.0


@pytest.mark.parametrize("scope,finger,flexed", [("finger", 1, True), ("finger", 4, False), ("hand", None, True)])
def test_frequencies_do_not_depend_on_the_coordinates(model, scope, finger, flexed):
    # coordinates at the centres of mass or at the body frames' origins: the same frequencies
    q = modal.hand_pose(model, flexed)
    a = modal.analyse_pose(model, q, scope, finger, reference="com", count=8).frequencies
    b = modal.analyse_pose(model, q, scope, finger, reference="origin", count=8).frequencies
    np.testing.assert_allclose(a, b, rtol=1e-8)


def test_frequencies_do_not_depend_on_the_global_frame(model):
    # the whole robot moved and turned (base position, base pitch) with gravity turned alike
    data = yaml.safe_load(Path(default_model_path()).read_text())
    alpha = 0.3
    data["arm"]["base_position"] = [0.4, -1.2, 2.5]
    data["arm"]["base_pitch"] = -math.pi / 2 + alpha
    data["gravity"] = (ty(alpha) @ np.asarray(model.gravity)).tolist()
    moved = build_model(data)
    np.testing.assert_allclose(moved.base_rotation, ty(alpha) @ model.base_rotation, atol=1e-15)
    q = modal.hand_pose(model, True)
    for scope, d in (("finger", 1), ("finger", 2), ("hand", None), ("arm", None)):
        a = modal.analyse_pose(model, q, scope, d, count=8).frequencies
        b = modal.analyse_pose(moved, q, scope, d, count=8).frequencies
        np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-9)


def test_rigid_joint_limit_is_the_mechanism_on_its_drive(model):
    # stiffening every locked direction without bound, the finger tends to the 1-DOF mechanism held by
    # its actuator: w^2 = k_rod / m_gen, m_gen = sum m |dc/ds|^2 + w^T J w, from kinematics at unit rod speed
    d, th = 2, math.radians(20.0)
    q = modal.pose(model, {d: th})
    col = CONTROL_NAMES.index(f"finger_{d}_actuator")
    qd = np.zeros(13)
    qd[col] = 1.0
    kin = kinematics(model, q[None], qd[None])
    nb = len(model.body_names)
    bodies = modal.scope_bodies(model, "finger", d)
    v = kin.v[0, -nb:][bodies]
    w = kin.omega[0, bodies]
    R = kin.R[0, bodies]
    J = np.einsum("bij,bjk,blk->bil", R, model.inertia[bodies], R)
    m_gen = float(np.sum(model.mass[bodies] * np.sum(v * v, axis=1)) + np.einsum("bi,bij,bj->", w, J, w))
    base = modal.Stiffness()
    k_rod = modal.drive_stiffness(model, base)[col]
    limit = math.sqrt(k_rod / m_gen) / (2 * math.pi)
    errs = []
    for s in (1e2, 1e4, 1e6):
        st = modal.Stiffness(per_type={t: (kt * s, kr * s) for t, (kt, kr) in base.per_type.items()})
        f1 = modal.analyse_finger(model, d, th, st, gravity=False, count=1).frequencies[0]
        errs.append(abs(f1 / limit - 1))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-5


def test_frequencies_scale_with_the_square_root_of_the_stiffness(model):
    a = modal.analyse_finger(model, 1, 0.0, gravity=False, count=4).frequencies
    b = modal.analyse_finger(model, 1, 0.0, modal.Stiffness(scale=0.01), gravity=False, count=4).frequencies
    np.testing.assert_allclose(b, 0.1 * a, rtol=1e-10)


def test_fit_recovers_the_stiffness_of_a_synthetic_measurement(model):
    # measure with a known scale (gravity on: not a pure square law), fit from the defaults
    truth = 0.0173
    measured = modal.analyse_finger(model, 1, 0.0, modal.Stiffness(scale=truth), count=1).frequencies[0]
    assert modal.fit_scale(model, measured) == pytest.approx(truth, rel=1e-8)
    with pytest.raises(ModalError, match="no stiffness scale"):
        modal.fit_scale(model, 1e9)
    with pytest.raises(ModalError, match="positive"):
        modal.fit_scale(model, -1.0)


def test_section_8_1_on_the_default_model(model):
    # What holds, what does not and why (docs/vibrations.md): finger 1's second frequency is above the
    # other fingers', extended and flexed, and so is the first when flexed; extended, finger 1's first is
    # below, 58.6 against 97.0 Hz: extended, finger 1's slider-crank turns theta_13 by 190 rad per m of rod
    # (finger 3: 43), so the rod's stiffness reaches the joint divided by 190^2 against 43^2.
    # The mode order is the other way round: with rigid bodies on pin joints the first mode flexes the
    # finger in its own plane (perpendicular to the plate; the actuator and the four-bars' short cranks are
    # the soft part), the second bends it parallel to the plate, at O13. The thesis' FEM, rigid joints and
    # elastic bodies, bends the flat phalanges sideways first.
    f = {(d, fl): modal.analyse_finger(model, d, modal.FLEXED[d] if fl else 0.0, count=2) for d in (1, 3)
         for fl in (False, True)}
    for fl in (False, True):
        assert f[1, fl].frequencies[1] > f[3, fl].frequencies[1]
        for d in (1, 3):
            first, second = f[d, fl].modes
            assert "perpendicular to the plate" in first.description and first.lateral_share < 0.05
            assert "parallel to the plate" in second.description and second.lateral_share > 0.95
            assert next(iter(second.strain)) == f"finger_{d}_joint_O13"
    assert f[1, True].frequencies[0] > f[3, True].frequencies[0]
    assert f[1, False].frequencies[0] == pytest.approx(58.6, abs=0.1)
    assert f[3, False].frequencies[0] == pytest.approx(97.0, abs=0.1)


# --------------------------------------------------------------------------- elastic phalanges (PyNite beams)


@pytest.mark.parametrize("plane", ["y", "z"])
def test_beam_cantilever_against_euler_bernoulli(plane):
    # PyNite's elements through our assembly: a cantilever's first bending frequency in each plane,
    # (1.8751^2 / 2 pi L^2) sqrt(E I / rho A); 10 elements: within 0.1 %
    L, E, G, rho, w, h = 0.04, 2.1e9, 0.8e9, 744.0, 0.018, 0.012
    A, Iy, Iz = w * h, w * h**3 / 12, h * w**3 / 12
    K, M = modal_beams.beam_matrices(L, 10, E, G, A, Iy, Iz, 1e-9, rho)
    free = slice(6, None)  # node 0 clamped
    f, V = asm.modes(M[free, free], K[free, free], count=6)
    second = Iy if plane == "z" else Iz  # bending towards z turns about y: Iy
    expect = 1.8751**2 / (2 * math.pi * L**2) * math.sqrt(E * second / (rho * A))
    axis = {"y": 1, "z": 2}[plane]
    i = next(k for k in range(6) if np.argmax([np.sum(V[a::6, k] ** 2) for a in range(3)]) == axis)
    assert f[i] == pytest.approx(expect, rel=1e-3)


def test_beam_phalanx_has_the_bodys_mass_and_inertia(model):
    # a rigid motion of the beam's nodes carries exactly the body's mass and inertia about its centre of mass
    b = modal.finger_body(3, 13)
    x, Kb, Mb, sec = modal_beams.body_beam(float(model.mass[b]), float(model.com[b][0]), model.inertia[b],
                                      modal.ElasticPhalanges(), "p")
    c = np.array([sec["L"] / 2, 0, 0])
    rig = np.zeros((Mb.shape[0], 6))
    for i in range(x.shape[0]):
        rig[6 * i:6 * i + 3, :3] = np.eye(3)
        rig[6 * i:6 * i + 3, 3:] = -np.array([[0, -(x[i] - c)[2], (x[i] - c)[1]], [(x[i] - c)[2], 0, -(x[i] - c)[0]],
                                               [-(x[i] - c)[1], (x[i] - c)[0], 0]])
        rig[6 * i + 3:6 * i + 6, 3:] = np.eye(3)
    m6 = rig.T @ Mb @ rig
    np.testing.assert_allclose(m6[:3, :3], model.mass[b] * np.eye(3), rtol=1e-12)
    np.testing.assert_allclose(m6[3:, 3:], model.inertia[b], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(m6[:3, 3:], 0.0, atol=1e-12 * model.mass[b])
    np.testing.assert_allclose(Kb @ rig, 0.0, atol=1e-6 * np.abs(Kb).max())  # rigid motions cost nothing
    assert sec["L"] == pytest.approx(model.linkages[2].proximal)  # the box spans O13 ... O14


def test_elastic_phalanges_limits(model):
    # stiff bodies: the rigid-body model (without gravity, which the beam mode leaves out); stiff joints and
    # drives: the frequencies tend to a finite limit, the bodies' own (the FEM's rigidly bound elastic solids)
    q = modal.pose(model, {3: math.radians(16.0)})
    rigid = modal.analyse_pose(model, q, "finger", 3, gravity=False, count=3).frequencies
    errs = [np.max(np.abs(modal.analyse_pose(model, q, "finger", 3, count=3,
                                             elastic=modal.ElasticPhalanges(modulus=3.5e9 * s))
                          .frequencies / rigid - 1)) for s in (1e2, 1e4)]
    assert errs[1] < errs[0] / 50 and errs[1] < 1e-4
    lim = [modal.analyse_pose(model, q, "finger", 3, modal.Stiffness(scale=s), count=3,
                              elastic=modal.ElasticPhalanges()).frequencies for s in (1e4, 1e6, 1e8)]
    assert np.max(np.abs(lim[2] / lim[1] - 1)) < 1e-4 < np.max(np.abs(lim[0] / lim[2] - 1))
    assert 100 < lim[2][0] < 1e4  # finite: the phalanges' bending


def test_elastic_frequencies_do_not_depend_on_the_global_frame(model, raw):
    data = yaml.safe_load(yaml.safe_dump(raw))
    data["arm"]["base_position"] = [0.4, -1.2, 2.5]
    data["arm"]["base_pitch"] = -math.pi / 2 + 0.7
    moved = build_model(data)
    q = modal.hand_pose(model, True)
    el = modal.ElasticPhalanges()
    a = modal.analyse_pose(model, q, "finger", 1, count=5, elastic=el).frequencies
    b = modal.analyse_pose(moved, q, "finger", 1, count=5, elastic=el).frequencies
    np.testing.assert_allclose(a, b, rtol=1e-8)


def test_geometric_stiffness_is_the_hessian_of_the_exact_potential():
    # Two bodies in a general 3-D pose, each joint isotropic: 1/2 k_t |x_c - x_p - d0|^2 and a rotation spring
    # 1/2 k_r |log(R_p^T R_c C^-1) - theta0|^2 in the parent's frame, pre-stressed (d0, theta0) by the static
    # reactions under gravity so that the pose is an equilibrium. The Hessian of that nonlinear potential,
    # by finite differences (scipy's rotations, nothing of the assembly), is K: force and moment terms
    # included (without the moment term the error is 0.11 N m/rad, with it the differencing's 1e-6).
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    g = np.array([0.1, -0.3, -9.81])
    m = np.array([0.4, 0.25])
    c0 = np.array([[0.12, 0.02, 0.01], [0.33, -0.05, 0.04]])
    R0 = [Rotation.from_rotvec(rng.normal(size=3)).as_matrix() for _ in range(2)]
    J = [np.diag([1e-3, 2e-3, 2.5e-3]), np.diag([5e-4, 7e-4, 9e-4])]
    x1, x2 = np.zeros(3), np.array([0.24, -0.01, 0.02])
    kt, kr = 2e5, 40.0
    W = m[:, None] * g
    F2 = -W[1]
    M2 = -np.cross(c0[1] - x2, W[1])  # joint 2 holds body 2: its moment about x2 balances the weight's
    F1 = -(W[0] + W[1])
    M1 = M2 - np.cross(x2 - x1, -F2) - np.cross(c0[0] - x1, W[0])

    def V(z):
        u = z.reshape(2, 6)
        turn = [Rotation.from_rotvec(u[b, 3:]).as_matrix() for b in range(2)]
        R = [turn[b] @ R0[b] for b in range(2)]

        def pt(b, x):
            return c0[b] + u[b, :3] + turn[b] @ (x - c0[b])

        e = 0.5 * kt * np.sum((pt(0, x1) - x1 - F1 / kt) ** 2)
        e += 0.5 * kr * np.sum((Rotation.from_matrix(R[0] @ R0[0].T).as_rotvec() - M1 / kr) ** 2)
        e += 0.5 * kt * np.sum((pt(1, x2) - pt(0, x2) - F2 / kt) ** 2)
        rel = Rotation.from_matrix(R[0].T @ R[1] @ (R0[0].T @ R0[1]).T).as_rotvec()
        e += 0.5 * kr * np.sum((rel - R0[0].T @ M2 / kr) ** 2)
        return e - float(np.sum(m * ((c0 + u[:, :3]) @ g)))

    h, n = 1e-5, 12
    E = np.eye(n) * h
    grad = np.array([(V(E[i]) - V(-E[i])) / (2 * h) for i in range(n)])
    assert np.abs(grad).max() < 1e-9  # the pre-stress makes the pose an equilibrium
    H = np.array([[(V(E[i] + E[j]) - V(E[i] - E[j]) - V(-E[i] + E[j]) + V(-E[i] - E[j])) / (4 * h * h)
                   for j in range(n)] for i in range(n)])
    k6 = np.array([kt] * 3 + [kr] * 3)
    springs = [asm.Spring(-1, 0, x1, np.eye(3), k6, force=F1, moment=M1),
               asm.Spring(0, 1, x2, np.eye(3), k6, force=F2, moment=M2)]
    _, K = asm.assemble(m, c0, [R0[b] @ J[b] @ R0[b].T for b in range(2)], springs, weight=W)
    np.testing.assert_allclose(K, H, atol=5e-6)
    without = [dataclasses.replace(s, moment=np.zeros(3)) for s in springs]
    _, K0 = asm.assemble(m, c0, [R0[b] @ J[b] @ R0[b].T for b in range(2)], without, weight=W)
    assert np.abs(K0 - H).max() > 0.05  # the moment term is needed, and this test sees it


def test_horizontal_two_link_arm_gravity_adds_no_pitch_stiffness():
    # V = m g z is stationary to second order in the pitch of a horizontal link (z ~ l sin(theta)): the two
    # pitch frequencies are those of the springs alone, Lagrange's 2 x 2 problem with K = [[k1 + k2, -k2],
    # [-k2, k2]], though every joint carries gravity's force and moment
    m1, m2, L1, a1, a2, I1, I2, k1, k2 = 0.4, 0.2, 0.3, 0.14, 0.1, 3e-3, 8e-4, 3.0, 1.0
    big = 1e10
    F1, F2 = np.array([0, 0, (m1 + m2) * G]), np.array([0, 0, m2 * G])
    M1, M2 = np.array([0, -(m1 * a1 + m2 * L1) * G, 0]), np.array([0, -a2 * m2 * G, 0])
    springs = [asm.Spring(-1, 0, np.zeros(3), np.eye(3), np.array([big] * 4 + [k1, big]), force=F1, moment=M1),
               asm.Spring(0, 1, np.array([L1, 0, 0]), np.eye(3), np.array([big] * 4 + [k2, big]), force=F2,
                            moment=M2)]
    M, K = asm.assemble([m1, m2], [[a1, 0, 0], [L1 + a2, 0, 0]], [np.eye(3) * I1, np.eye(3) * I2], springs,
                          weight=[[0, 0, -m1 * G], [0, 0, -m2 * G]])
    f = np.sort(asm.modes(M, K)[0])[:2]
    Mq = np.array([[I1 + m1 * a1**2 + m2 * L1**2, m2 * L1 * a2], [m2 * L1 * a2, I2 + m2 * a2**2]])
    Kq = np.array([[k1 + k2, -k2], [-k2, k2]])
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(Mq, Kq)).real)
    np.testing.assert_allclose(f, np.sqrt(w2) / (2 * math.pi), rtol=1e-7)
