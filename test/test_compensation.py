"""Gravity-compensation elements in the model (core.compensation, core.springs).

Each check is independent of the code under test: closed forms (a torsion spring's moment, the spring
balancer's k a b = m g r), another route to the same model (a counterweight against with_payload), the
other inverse-dynamics method (virtual powers, with the springs through their potential, finite differences
of spring_energy), and the power balance d(KE + PE + V_springs)/dt = sum Q qd along the thesis scenario.
"""
import copy
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from handarm_ros.core import kinematics, load_motion
from handarm_ros.core.compensation import (
    WORLD, bare_mass_properties, parse, spring_energy, to_yaml, with_compensation,
)
from handarm_ros.core.dynamics import (
    efforts, efforts_virtual_power, energies, inverse_dynamics, inverse_dynamics_dense, with_payload,
)
from handarm_ros.core.errors import ConfigError
from handarm_ros.core.loader import build_model
from handarm_ros.core.urdf import urdf_xml

from _states import random_states

SEED = 20261216
# Two solutions of the same equations, rounding only (as test_dynamics.EXACT_REL): measured <= 1e-14.
EXACT_REL = 1e-12
# Finite differences of the spring energy: central, h = 1e-6 rad: h^2 V''' / 6 ~ 1e-12 and rounding
# eps V / h ~ 1e-10; 1e-7 relative to the largest generalised force keeps a margin, a wrong lever arm or a
# missing end is >= 1e-2.
GRADIENT_REL = 1e-7
H_Q = 1e-6
H_T = 1e-5  # s: as test_dynamics' power balance
POWER_REL = 1e-7  # as test_dynamics.POWER_REL


def comp(model, section):
    return with_compensation(model, parse(section, model))


MIXED = {
    "counterweights": [{"body": "arm_link_2", "mass": 0.3, "position": [-0.05, 0.01, 0.02],
                        "inertia": [1e-4, 2e-4, 2.5e-4, 0.0, 1e-5, 0.0]},
                       {"body": "arm_link_4", "mass": 0.1, "position": [-0.03, 0.0, 0.0]}],
    "torsion_springs": [{"joint": "arm_joint_4", "stiffness": 0.4, "neutral": 0.3},
                        {"joint": "thumb_rotation_joint", "stiffness": 0.05, "neutral": 0.1}],
    "linear_springs": [
        {"a": {"body": "world", "position": [0.0, 0.1, 0.3]}, "b": {"body": "arm_link_3", "position": [0.05, 0.01, 0]},
         "stiffness": 50.0, "arrangement": "zero_free_length"},
        {"a": {"body": "arm_link_2", "position": [0.02, 0.03, 0.01]},
         "b": {"body": "arm_link_4", "position": [0.05, 0.01, 0.01]}, "stiffness": 30.0, "free_length": 0.1,
         "preload": 2.0},
        {"a": {"point": "finger_2_O10"}, "b": {"body": "finger_2_link_14", "position": [0.005, 0.0, 0.002]},
         "stiffness": 20.0, "free_length": 0.005},
    ],
}


@pytest.fixture(scope="module")
def mixed(model):
    return comp(model, MIXED)


# --------------------------------------------------------------------------- closed forms


def test_torsion_spring_on_each_servo_joint_is_its_closed_form(model):
    """A torsion spring k, q0 at servo joint i changes that servo's effort by k (q_i - q0) and no other."""
    rng = np.random.default_rng(SEED)
    q, qd, qdd = random_states(model, rng, 20)
    base = efforts(model, q, qd, qdd)
    for i, name in enumerate(["arm_joint_1", "arm_joint_2", "arm_joint_3", "arm_joint_4", "arm_joint_5",
                              "arm_joint_6", "arm_joint_7", "thumb_rotation_joint"]):
        k, q0 = 0.7 + 0.1 * i, 0.25 - 0.05 * i
        mt = comp(model, {"torsion_springs": [{"joint": name, "stiffness": k, "neutral": q0}]})
        delta = efforts(mt, q, qd, qdd) - base
        expected = np.zeros_like(delta)
        expected[:, i] = k * (q[:, i] - q0)
        scale = np.abs(base).max()
        assert np.abs(delta - expected).max() <= EXACT_REL * scale, name
        vp = efforts_virtual_power(mt, q, qd, qdd)
        assert np.abs(vp - base - expected).max() <= EXACT_REL * scale, name


def test_counterweight_equals_a_payload_of_the_same_mass_and_position(model):
    rng = np.random.default_rng(SEED + 1)
    q, qd, qdd = random_states(model, rng, 30)
    mass, pos = 0.25, np.array([0.01, -0.02, 0.015])
    jc = np.array([[2e-5, 1e-6, 0.0], [1e-6, 3e-5, 0.0], [0.0, 0.0, 4e-5]])
    mc = comp(model, {"counterweights": [{"body": "arm_link_7", "mass": mass, "position": pos.tolist(),
                                          "inertia": [2e-5, 3e-5, 4e-5, 1e-6, 0.0, 0.0]}]})
    mp = with_payload(model, mass, pos, jc)
    for name in ("mass", "com", "inertia", "point_local"):
        a, b = getattr(mc, name), getattr(mp, name)
        assert np.abs(a - b).max() <= 1e-15 * max(1.0, np.abs(b).max()), name
    ic, ip = inverse_dynamics(mc, q, qd, qdd), inverse_dynamics(mp, q, qd, qdd)
    scale = np.abs(ip.efforts).max()
    assert np.abs(ic.efforts - ip.efforts).max() <= EXACT_REL * scale
    for a, b in ((ic.R, ip.R), (ic.M, ip.M)):
        assert np.abs(a - b).max() <= EXACT_REL * np.abs(b).max()
    kc, kp = kinematics(mc, q, qd, qdd), kinematics(mp, q, qd, qdd)
    assert np.abs(kc.p - kp.p).max() <= 1e-15  # the centre of mass point of the plate moved alike
    # and a counterweight anywhere else is more mass on that body: the total mass grows by it
    mo = comp(model, {"counterweights": [{"body": "arm_link_3", "mass": 0.4, "position": [0.1, 0, 0]}]})
    assert mo.mass.sum() == pytest.approx(model.mass.sum() + 0.4, rel=1e-15)
    assert len(mo.body_names) == 45


def balancer(model, pose, a=0.08, b=0.05):
    """The zero-free-length balancer of joint 2 for the distal arm held at ``pose`` (q1, q3 ... fixed):
    one end a above O2, the other b from O2 towards the distal centre of mass, k a b = m g r."""
    kin = kinematics(model, pose)
    R2 = kin.R[0, 1]
    o2 = kin.origin[0, 1]
    distal = [i for i in range(len(model.body_names)) if i >= 1]  # every body carried by joint 2
    m = model.mass[distal].sum()
    c = (model.mass[distal, None] * kin.p[0, -45:][distal]).sum(0) / m
    axis = R2 @ model.joints[model.joint_index("arm_joint_2")].axis
    g = np.linalg.norm(model.gravity)
    up = -model.gravity / g
    assert abs(axis @ up) < 1e-12  # joint 2 turns about a horizontal axis
    rc = R2.T @ (c - o2)  # link-2 frame
    ax_local = R2.T @ axis
    perp = rc - (rc @ ax_local) * ax_local
    r = np.linalg.norm(perp)
    k = m * g * r / (a * b)
    section = {"linear_springs": [{"a": {"body": "world", "position": (o2 + a * up).tolist()},
                                   "b": {"body": "arm_link_2", "position": (b * perp / r).tolist()},
                                   "stiffness": k, "arrangement": "zero_free_length"}]}
    return section, m, r, k


def test_spring_balancer_compensates_gravity_of_a_link_exactly(model):
    """Textbook (e.g. Herder's zero-free-length balancer): a spring k from a point a above the pivot to a
    point b along the link balances a link of mass m, centre of mass at r, at every angle when
    k a b = m g r; the spring's moment about the pivot is k a b sin(angle from the vertical)."""
    pose = load_motion().evaluate(np.array([0.3]))[0][0]
    pose[[0, 2, 3, 4, 5, 6]] = (0.3, -0.4, 0.9, 0.2, -0.3, 0.5)
    section, m, r, k = balancer(model, pose)
    mb = comp(model, section)
    lo, hi = model.admissible_ranges[1]
    q = np.tile(pose, (50, 1))
    q[:, 1] = np.linspace(lo, hi, 50)
    bare = efforts(model, q)
    held = efforts(mb, q)
    assert np.abs(bare[:, 1]).max() > 1.0  # servo 2 carries a real load without the spring
    assert np.abs(held[:, 1]).max() <= EXACT_REL * np.abs(bare[:, 1]).max()
    # the spring's own moment is the textbook k a b sin(phi), phi the link's angle from the upward vertical
    kin = kinematics(model, q)
    up = -model.gravity / np.linalg.norm(model.gravity)
    axis = np.einsum("nij,j->ni", kin.R[:, 1], model.joints[1].axis)
    u = np.einsum("nij,j->ni", kin.R[:, 1], np.array(section["linear_springs"][0]["b"]["position"]) / 0.05)
    sin_phi = np.einsum("ni,ni->n", np.cross(u, up), axis)
    spring_moment = held[:, 1] - bare[:, 1]
    assert np.abs(spring_moment - (-k * 0.08 * 0.05 * sin_phi)).max() <= 1e-12 * np.abs(bare[:, 1]).max()
    assert np.abs(bare[:, 1] - k * 0.08 * 0.05 * sin_phi).max() <= 1e-12 * np.abs(bare[:, 1]).max()
    # the other servos still carry their loads (the spring acts on link 2 only)
    assert np.abs(held[:, 2:] - bare[:, 2:]).max() <= EXACT_REL * np.abs(bare).max()


# --------------------------------------------------------------------------- the two methods, energy


def test_newton_euler_equals_virtual_powers_and_the_dense_solve_with_every_element(mixed):
    """Two counterweights, torsion springs (an arm servo's and the thumb's), springs from the world, between
    links and from the plate to a finger's phalanx: the compiled decoupled solve, the virtual powers and the
    dense numpy solve agree."""
    rng = np.random.default_rng(SEED + 2)
    q, qd, qdd = random_states(mixed, rng, 40)
    ne = inverse_dynamics(mixed, q, qd, qdd)
    kin = kinematics(mixed, q, qd, qdd)
    vp = efforts_virtual_power(mixed, q, qd, qdd, kin=kin)
    scale = np.abs(ne.efforts).max()
    assert np.abs(ne.efforts - vp).max() <= EXACT_REL * scale
    dense = inverse_dynamics_dense(mixed, kin)  # the same balances, the springs assembled in numpy
    for a, b in ((ne.R, dense.R), (ne.M, dense.M), (ne.efforts, dense.efforts)):
        assert np.abs(a - b).max() <= EXACT_REL * np.abs(b).max()


def test_springs_generalised_forces_are_minus_the_gradient_of_their_energy(model, mixed):
    """The springs' share of the efforts (NE with springs less NE with the counterweights only) equals
    dV/dq by central differences of spring_energy: their potential is the one the virtual powers use."""
    only_cw = comp(model, {"counterweights": MIXED["counterweights"]})
    rng = np.random.default_rng(SEED + 3)
    q, _, _ = random_states(model, rng, 10)
    share = efforts(mixed, q) - efforts(only_cw, q)
    grad = np.empty_like(share)
    for i in range(13):
        dq = np.zeros(13)
        dq[i] = H_Q * (1.0 if i < 8 else 0.1)  # rad; m (a 0.1 um step of a rod)
        vp_, vm_ = (spring_energy(mixed, kinematics(mixed, q + s * dq)) for s in (1, -1))
        grad[:, i] = (vp_ - vm_) / (2 * dq[i])
    assert np.abs(share).max() > 1.0
    assert np.abs(share - grad).max() <= GRADIENT_REL * np.abs(share).max()


def test_power_balance_with_springs_over_the_scenario(mixed):
    """d(KE + PE + V_springs)/dt = sum Q qd, the efforts of the compensated model, along the thesis scenario."""
    mo = load_motion()
    t = mo.sample_times(1e-3)[1:-1]
    q, qd, qdd = mo.evaluate(t)
    kp, km = (kinematics(mixed, *mo.evaluate(x)) for x in (t + H_T, t - H_T))

    def energy(k):
        return sum(energies(mixed, k)) + spring_energy(mixed, k)

    dE = (energy(kp) - energy(km)) / (2 * H_T)
    p_motor = np.einsum("nk,nk->n", efforts(mixed, q, qd, qdd), qd)
    p_spring = (spring_energy(mixed, kp) - spring_energy(mixed, km)) / (2 * H_T)
    scale = np.max(np.abs(p_motor))
    err = np.max(np.abs(p_motor - dE))
    assert err <= POWER_REL * scale
    assert np.max(np.abs(p_spring)) > 1e3 * POWER_REL * scale  # the springs' power is really tested


# --------------------------------------------------------------------------- the file, the URDF


def test_section_round_trips_through_the_model_file(model, raw, mixed):
    data = copy.deepcopy(raw)
    data["compensation"] = to_yaml(model, mixed.compensation)
    again = build_model(data)
    for name in ("mass", "com", "inertia"):
        assert np.array_equal(getattr(again, name), getattr(mixed, name))
    rng = np.random.default_rng(SEED + 4)
    q, qd, qdd = random_states(model, rng, 5)
    assert np.array_equal(efforts(again, q, qd, qdd), efforts(mixed, q, qd, qdd))
    assert again.compensation.linear_springs[0].body_a == WORLD


def test_urdf_shows_each_counterweight_as_a_fixed_link(model, mixed):
    root = ET.fromstring(urdf_xml(mixed).split("-->", 1)[1])
    links = {ln.get("name"): ln for ln in root.findall("link")}
    assert len(links) == 1 + 45 + 2
    mount = {j.get("name"): j for j in root.findall("joint")}["counterweight_1_mount"]
    assert mount.get("type") == "fixed" and mount.find("parent").get("link") == "arm_link_2"
    # the body's own link has its original inertials; with its counterweight it is the model's again
    m_link = float(links["arm_link_2"].find("inertial/mass").get("value"))
    m_cw = float(links["counterweight_1"].find("inertial/mass").get("value"))
    assert m_link == pytest.approx(model.mass[1], rel=1e-12)
    assert m_link + m_cw == pytest.approx(mixed.mass[1], rel=1e-12)
    mb, cb, ib = bare_mass_properties(mixed)
    assert np.abs(ib - model.inertia).max() <= 1e-15 and np.abs(cb - model.com).max() <= 1e-15


# --------------------------------------------------------------------------- refusals


@pytest.mark.parametrize("section, key, words", [
    ({"counterweights": [{"body": "arm_link_2", "mass": -0.1, "position": [0, 0, 0]}]},
     "compensation.counterweights[0].mass", "must be positive"),
    ({"counterweights": [{"body": "arm_link_9", "mass": 0.1, "position": [0, 0, 0]}]},
     "compensation.counterweights[0].body", "unknown body"),
    ({"torsion_springs": [{"joint": "arm_joint_2", "stiffness": -1.0, "neutral": 0}]},
     "compensation.torsion_springs[0].stiffness", "must be positive"),
    ({"torsion_springs": [{"joint": "finger_1_joint_O13", "stiffness": 1.0, "neutral": 0}]},
     "compensation.torsion_springs[0].joint", "unknown servo joint"),
    ({"linear_springs": [{"a": {"point": "O99"}, "b": {"body": "arm_link_2", "position": [0.05, 0, 0]},
                          "stiffness": 10}]}, "compensation.linear_springs[0].a.point", "unknown point"),
    ({"linear_springs": [{"a": {"body": "world", "position": [0, 0, 0.3]}, "b": {"body": "arm_link_2",
                          "position": [0.05, 0, 0]}, "stiffness": -10}]},
     "compensation.linear_springs[0].stiffness", "must be positive"),
    ({"linear_springs": [{"a": {"body": "world", "position": [0, 0, 0.3]}, "b": {"point": "O2"},
                          "stiffness": 10}]}, "compensation.linear_springs[0].b", "own joint arm_joint_2"),
    ({"linear_springs": [{"a": {"body": "arm_link_3", "position": [0, 0.01, 0]},
                          "b": {"body": "arm_link_3", "position": [0.05, 0, 0]}, "stiffness": 10}]},
     "compensation.linear_springs[0]", "both ends are on arm_link_3"),
    ({"linear_springs": [{"a": {"body": "world", "position": [0, 0, 0.3]},
                          "b": {"body": "arm_link_2", "position": [0.05, 0, 0]}, "stiffness": 10,
                          "arrangement": "zero_free_length", "free_length": 0.1}]},
     "compensation.linear_springs[0]", "zero free length"),
    ({"springs": []}, "compensation.springs", "unknown key"),
])
def test_bad_elements_are_refused_with_their_key(model, section, key, words):
    with pytest.raises(ConfigError) as exc:
        parse(section, model)
    assert exc.value.key == key
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_direct_dynamics_conserve_energy_with_the_springs(mixed):
    """Zero efforts, the arm free (the hand's parameters locked): the direct dynamics (7.21)-(7.26), whose bias
    is the inverse dynamics at qdd = 0 with the springs, keep KE + PE + V_springs constant. DOP853 at rtol
    1e-10: the drift relative to the kinetic energy exchanged is a small multiple of rtol (as test_direct's
    test_energy_is_conserved, asserted <= 10 rtol); without the springs' energy it is not constant at all."""
    from handarm_ros.core.direct_run import simulate
    from handarm_ros.core.effort_inputs import EffortInput

    rtol = 1e-10
    q0 = load_motion().evaluate(np.array([0.4]))[0][0]
    free = np.r_[np.ones(7, bool), np.zeros(6, bool)]
    t = np.linspace(0.0, 0.1, 21)
    sim = simulate(mixed, EffortInput.constant(np.zeros(13)), (0.0, 0.1), q0, np.zeros(13), free=free, t_eval=t,
                   rtol=rtol, atol=rtol * 1e-2)
    assert sim.success, sim.message
    kin = kinematics(mixed, sim.q, sim.qd, sim.qdd)
    ke, pe = energies(mixed, kin)
    v = spring_energy(mixed, kin)
    e = ke + pe + v
    drift = np.abs(e - e[0]).max() / ke.max()
    assert ke.max() > 0.01
    assert drift <= 10 * rtol
    assert np.abs((ke + pe) - (ke + pe)[0]).max() > 1e3 * drift * ke.max()  # the springs' energy does move
