"""Verification of the direct dynamics of chapter 7 (handarm_ros.core.direct_run and the modules it draws on).

Checks, each independent of the code path under test where it can be:

1. the round trip of section 7.4: the efforts of the inverse dynamics along
   the thesis scenario, fed to the integrator, reproduce the imposed motion
   over the whole 0 ... 0.8 s (the thesis reached ~88 %);
2. the same efforts as a sampled table (cubic and linear interpolation);
3. conservation of energy under gravity alone (energies() counts the rotors);
4. the mass matrix A of (7.24) against an independent construction from the
   virtual velocities (jacobians), and D of (7.22);
5. solve_accelerations and the input validation;
6. the coupled mode (servo envelopes): a weak servo visibly lags;
7. the thesis' own model (armature 0): the open-loop replay diverges.

The efforts inside the integrator are those of the compiled inverse dynamics
(dynamics.efforts, the one implementation); the last test builds A and D from
the virtual powers of (6.28) instead, an independent method.
"""
import copy

import numpy as np
import pytest
import yaml

from handarm_ros.core import CONTROL_NAMES, kinematics, load_motion
from handarm_ros.core.coupling import actuator_states, coupled_efforts
from handarm_ros.core.direct_run import simulate
from handarm_ros.core.effort_inputs import EffortInput, round_trip_efforts
from handarm_ros.core.eom import THESIS, mass_matrix_and_bias, mass_matrix_and_bias_batch, solve_accelerations
from handarm_ros.core.errors import DynamicsError
from handarm_ros.core.dynamics import Loads, efforts, efforts_virtual_power, energies, jacobians
from handarm_ros.core.loader import build_model
from handarm_ros.core.model import default_model_path
from _states import random_states

RTOL, ATOL = 1e-10, 1e-12  # DOP853 defaults of simulate
T_END = 0.8
T81 = np.linspace(0.0, T_END, 81)
N_BODIES = 45
SEED = 20240614
ANGULAR = slice(0, 8)  # rad
LINEAR = slice(8, 13)  # m


# --------------------------------------------------------------------------- fixtures and helpers


@pytest.fixture(scope="module")
def motion():
    return load_motion()


@pytest.fixture(scope="module")
def config():
    return yaml.safe_load(default_model_path().read_text())


@pytest.fixture(scope="module")
def thesis_model(config):
    """The thesis' model: no reflected rotor inertia (armature 0 everywhere)."""
    cfg = copy.deepcopy(config)
    cfg["actuators"]["servo_models"]["LFD-06"]["armature"] = 0
    for lm in cfg["actuators"]["linear_models"].values():
        lm["armature"] = 0
    m = build_model(cfg)
    assert np.all(m.armature == 0.0)
    return m


@pytest.fixture(scope="module")
def imposed(motion):
    """q, qd, qdd of the scenario at the 81 comparison times."""
    return motion.evaluate(T81)


@pytest.fixture(scope="module")
def round_trip(model, motion, imposed):
    q, qd, _ = imposed
    eff = round_trip_efforts(model, motion)
    return simulate(model, eff, (0.0, T_END), q[0], qd[0], t_eval=T81)


def deviation(sim, q_ref):
    """Per-parameter max |q_sim - q_ref| over the samples."""
    return np.abs(sim.q - q_ref[: sim.t.size]).max(axis=0)


# --------------------------------------------------------------------------- 1: the round trip


def test_round_trip_reproduces_the_imposed_motion(round_trip, imposed):
    """Section 7.4 with the default model (armature included): 100 % of the
    interval within 1e-6 rad (m) in q and 1e-5 rad/s (m/s) in qd."""
    q, qd, qdd = imposed
    sim = round_trip
    assert sim.success, sim.message
    assert sim.t.size == 81 and sim.t[-1] == T_END
    dq = np.abs(sim.q - q).max(axis=0)
    dqd = np.abs(sim.qd - qd).max(axis=0)
    for name, a, b in zip(CONTROL_NAMES, dq, dqd, strict=True):
        assert a <= 1e-6, f"{name}: q deviates by {a:.3e}"
        assert b <= 1e-5, f"{name}: qd deviates by {b:.3e}"


# --------------------------------------------------------------------------- 2: sampled efforts


def test_sampled_effort_table(model, motion, imposed):
    """The round-trip efforts sampled every 1 ms (801 samples) as a table.

    Cubic: a C2 spline through the samples, whose interpolation error is
    O(dt^4 Q'''') (measured here: ~3e-10 N m at the not-a-knot ends, ~6e-11 N m
    inside, i.e. ~1e-10 of the efforts). That input error acts on the
    open-loop system, which amplifies every perturbation (growth rates of
    ~20 1/s even with the armature), so the trajectory drifts by ~30 x the
    round trip with exact efforts: ~3.5e-6 rad on arm_joint_3, ~4e-11 m on
    the rods. Its sign alternates within each interval, so it averages out.
    The bound is 10 x (or more) the measurement: 5e-5 rad, 5e-10 m.

    Linear: the error is O(dt^2 Q''/8) (~2e-5 N m) and of one sign over each
    interval (the chord lies on one side of a convex curve), a bias that does
    not average out: deviations of ~0.09 rad, 4 orders above cubic. The
    integrator restarts at each of the 800 kinks (DOP853 at rtol 1e-10: 11,200
    right-hand sides, a row's value held up to its end); here it is integrated with RK45 at rtol
    1e-7 on the numpy reference, which measured within 3 % of the DOP853
    rtol 1e-10 result (0.0925 vs 0.0906 rad on arm_joint_3).
    """
    q, qd, _ = imposed
    ts = motion.sample_times(1e-3)
    assert ts.shape == (801,)
    table = efforts(model, *motion.evaluate(ts))

    cubic = EffortInput.from_table(ts, table, "cubic")
    # the table reproduces its samples
    assert np.abs(np.array([cubic(x) for x in ts[::50]]) - table[::50]).max() <= 1e-12

    sim_c = simulate(model, cubic, (0.0, T_END), q[0], qd[0], t_eval=T81)
    assert sim_c.success, sim_c.message
    dev_c = deviation(sim_c, q)
    assert np.all(dev_c[ANGULAR] <= 5e-5), dev_c
    assert np.all(dev_c[LINEAR] <= 5e-10), dev_c

    linear = EffortInput.from_table(ts, table, "linear")
    sim_l = simulate(model, linear, (0.0, T_END), q[0], qd[0], t_eval=T81,
                     method="RK45", rtol=1e-7, atol=1e-10)
    assert sim_l.success, sim_l.message
    dev_l = deviation(sim_l, q)
    assert np.all(dev_l > 100.0 * dev_c), dev_l / dev_c


def test_effort_table_behaviour():
    """Holds the end values outside the table; 'previous' is a zero-order hold."""
    t = np.array([0.0, 0.1, 0.2, 0.3])
    v = np.outer(np.array([0.0, 1.0, 4.0, 9.0]), np.arange(1, 14))
    for kind in ("cubic", "linear", "previous"):
        e = EffortInput.from_table(t, v, kind)
        assert np.allclose(e(-1.0), v[0], atol=1e-15)
        assert np.allclose(e(5.0), v[-1], atol=1e-15)
        assert np.allclose(e(0.1), v[1], atol=1e-12)
        assert kind in e.description
    assert np.allclose(EffortInput.from_table(t, v, "previous")(0.19), v[1])
    assert np.allclose(EffortInput.from_table(t, v, "linear")(0.15), 0.5 * (v[1] + v[2]))
    # a quadratic is reproduced exactly by the not-a-knot cubic spline
    assert np.allclose(EffortInput.from_table(t, v, "cubic")(0.15), 2.25 * np.arange(1, 14), atol=1e-12)


# --------------------------------------------------------------------------- 3: energy


# Pose of the scenario at t = 0.4 s, released at rest with no drive: over
# 0.1 s the arm falls ~0.09 rad at joint 2, the thumb servo moves 2e-4 rad
# and the rods (100 kg of reflected rotor inertia) ~4 um, so every linkage
# stays well inside its assembly range (checked).
ENERGY_POSE_T = 0.4
ENERGY_T = 0.1


@pytest.mark.parametrize("case, rtol", [("all", 1e-10), ("all", 1e-8), ("arm", 1e-10)])
def test_energy_is_conserved(model, motion, case, rtol):
    """Gravity only, zero efforts: E = T + V is constant. DOP853 controls the
    local error relative to the state (~rtol), so the drift of E relative to
    the kinetic energy it exchanges is a small multiple of rtol at most:
    measured ~5e-11 at rtol 1e-10; asserted <= 10 rtol."""
    q0 = motion.evaluate(np.array([ENERGY_POSE_T]))[0][0]
    free = None if case == "all" else np.r_[np.ones(7, bool), np.zeros(6, bool)]
    t = np.linspace(0.0, ENERGY_T, 21)
    sim = simulate(model, EffortInput.constant(np.zeros(13)), (0.0, ENERGY_T), q0, np.zeros(13), free=free,
                   t_eval=t, rtol=rtol, atol=rtol * 1e-2)
    assert sim.success, sim.message
    # the pose stays in range: rods in their usable strokes, thumb in its servo range
    r = model.admissible_ranges
    assert np.all(sim.q[:, 7:] >= r[7:, 0]) and np.all(sim.q[:, 7:] <= r[7:, 1])
    kin_e, pot = energies(model, kinematics(model, sim.q, sim.qd, sim.qdd))
    e = kin_e + pot
    drift = np.abs(e - e[0]).max() / kin_e.max()
    assert kin_e.max() > 0.05  # it does move: 0.28 J of kinetic energy
    assert drift <= 10 * rtol
    if free is not None:
        # locked parameters do not move
        assert np.array_equal(sim.q[:, 7:], np.broadcast_to(q0[7:], (t.size, 6)))
        assert np.all(sim.qd[:, 7:] == 0.0) and np.all(sim.qdd[:, 7:] == 0.0)


# --------------------------------------------------------------------------- 4: mass matrix


@pytest.mark.parametrize("which", ["default", "thesis"])
def test_mass_matrix(model, thesis_model, which):
    """A of (7.24) at random in-range states: symmetric, positive definite and
    equal to the kinetic-energy form (7.6) built here from the virtual
    velocities, A_kl = sum_b m_b v'_Cb,k . v'_Cb,l + omega'_b,k . J_b omega'_b,l
    + armature_k delta_kl (J_b = R J R^T about the centre of mass); D of
    (7.22) equals the efforts at qdd = 0, also by virtual powers."""
    m = model if which == "default" else thesis_model
    rng = np.random.default_rng(SEED + (0 if which == "default" else 1))
    q, qd, _ = random_states(m, rng, 4)
    worst = {"sym": 0.0, "A": 0.0, "D": 0.0, "D_vp": 0.0}
    v, w = jacobians(m, q)
    kin = kinematics(m, q)
    jg = kin.R @ m.inertia @ np.swapaxes(kin.R, -1, -2)
    for i in range(q.shape[0]):
        A, D = mass_matrix_and_bias(m, q[i], qd[i])
        scale = np.abs(A).max()
        worst["sym"] = max(worst["sym"], np.abs(A - A.T).max() / scale)
        ev = np.linalg.eigvalsh(0.5 * (A + A.T))
        assert ev[0] > 0.0, f"A not positive definite: smallest eigenvalue {ev[0]:.3e}"
        np.linalg.cholesky(A)
        vc = v[i][:, -N_BODIES:]  # (13, 45, 3): centres of mass are the last 45 points
        a_ref = (np.einsum("b,kbi,lbi->kl", m.mass, vc, vc)
                 + np.einsum("kbi,bij,lbj->kl", w[i], jg[i], w[i]) + np.diag(m.armature))
        worst["A"] = max(worst["A"], np.abs(A - a_ref).max() / np.abs(a_ref).max())
        d_id = efforts(m, q[i][None], qd[i][None], np.zeros((1, 13)))[0]
        d_vp = efforts_virtual_power(m, q[i][None], qd[i][None], np.zeros((1, 13)))[0]
        worst["D"] = max(worst["D"], np.abs(D - d_id).max() / np.abs(d_id).max())
        worst["D_vp"] = max(worst["D_vp"], np.abs(D - d_vp).max() / np.abs(d_vp).max())
    assert all(m.point_names[-N_BODIES + k] == f"{b}_com" for k, b in enumerate(m.body_names))
    assert worst["sym"] <= 1e-12
    assert worst["A"] <= 1e-12
    assert worst["D"] <= 1e-12
    assert worst["D_vp"] <= 1e-12


# --------------------------------------------------------------------------- 5: accelerations, validation


@pytest.mark.parametrize("which", ["default", "thesis"])
def test_solve_accelerations_reproduces_qdd(model, thesis_model, which):
    m = model if which == "default" else thesis_model
    rng = np.random.default_rng(SEED + 2)
    q, qd, qdd = random_states(m, rng, 4)
    worst = 0.0
    free = np.r_[np.ones(7, bool), np.zeros(6, bool)]
    for i in range(q.shape[0]):
        A, D = mass_matrix_and_bias(m, q[i], qd[i])
        Q = efforts(m, q[i][None], qd[i][None], qdd[i][None])[0]
        x = solve_accelerations(A, D, Q)
        worst = max(worst, np.abs(x - qdd[i]).max() / np.abs(qdd[i]).max())
        # with the rods and thumb locked (their qdd = 0), only the arm moves
        qdd_l = np.where(free, qdd[i], 0.0)
        Q_l = efforts(m, q[i][None], qd[i][None], qdd_l[None])[0]
        x_l = solve_accelerations(A, D, Q_l, free)
        assert np.all(x_l[~free] == 0.0)
        worst = max(worst, np.abs(x_l - qdd_l).max() / np.abs(qdd_l).max())
    assert worst <= 1e-9


def test_solve_accelerations_errors():
    eye = np.eye(13)
    z = np.zeros(13)
    not_pd = np.diag(np.r_[np.ones(12), -1.0])
    with pytest.raises(DynamicsError, match="not positive definite"):
        solve_accelerations(not_pd, z, z)
    with pytest.raises(DynamicsError, match="not positive definite"):
        solve_accelerations(np.zeros((13, 13)), z, z)
    asym = eye.copy()
    asym[0, 1] = 0.5
    with pytest.raises(DynamicsError, match="not symmetric"):
        solve_accelerations(asym, z, z)
    # DynamicsError is an ArithmeticError
    with pytest.raises(ArithmeticError):
        solve_accelerations(not_pd, z, z)
    # positive definite on the free subset: solvable with the bad one locked
    free = np.r_[np.ones(12, bool), False]
    x = solve_accelerations(not_pd, z, np.ones(13), free)
    assert np.array_equal(x, np.r_[np.ones(12), 0.0])


def test_effort_input_validation(model):
    with pytest.raises(ValueError, match="constant efforts must be 13 numbers"):
        EffortInput.constant(np.zeros(12))
    with pytest.raises(ValueError, match="must be 13 numbers"):
        EffortInput.constant(np.zeros((13, 1)))
    with pytest.raises(ValueError, match="non-finite"):
        EffortInput.constant(np.r_[np.zeros(12), np.nan])
    t = np.linspace(0.0, 1.0, 5)
    with pytest.raises(ValueError, match=r"needs times \(K,\) and values \(K, 13\)"):
        EffortInput.from_table(t, np.zeros((5, 12)))
    with pytest.raises(ValueError, match=r"needs times \(K,\) and values \(K, 13\)"):
        EffortInput.from_table(t, np.zeros((4, 13)))
    with pytest.raises(ValueError, match=r"needs times \(K,\) and values \(K, 13\)"):
        EffortInput.from_table(t[None], np.zeros((5, 13)))
    with pytest.raises(ValueError, match=r"needs times \(K,\) and values \(K, 13\)"):
        EffortInput.from_table(t[:1], np.zeros((1, 13)))
    with pytest.raises(ValueError, match="increase strictly"):
        EffortInput.from_table([0.0, 0.1, 0.1, 0.2], np.zeros((4, 13)))
    with pytest.raises(ValueError, match="increase strictly"):
        EffortInput.from_table([0.3, 0.2, 0.1, 0.0], np.zeros((4, 13)))
    bad = np.zeros((5, 13))
    bad[2, 3] = np.inf
    with pytest.raises(ValueError, match="finite"):
        EffortInput.from_table(t, bad)
    with pytest.raises(ValueError, match="interpolation must be 'cubic', 'linear' or 'previous', got 'quadratic'"):
        EffortInput.from_table(t, np.zeros((5, 13)), "quadratic")
    cb = EffortInput.from_callable(lambda tt: np.zeros(3))
    with pytest.raises(ValueError, match="efforts at t = 0.5 must be 13 numbers"):
        cb(0.5)
    zero = EffortInput.constant(np.zeros(13))
    with pytest.raises(ValueError, match="free must be 13 booleans"):
        simulate(model, zero, (0.0, 0.01), np.zeros(13), np.zeros(13), free=np.ones(12, bool),
                 )
    with pytest.raises(ValueError, match="q0 must be 13 numbers"):
        simulate(model, zero, (0.0, 0.01), np.zeros(12), np.zeros(13))
    with pytest.raises(ValueError, match="qd0 contains non-finite"):
        simulate(model, zero, (0.0, 0.01), np.zeros(13), np.full(13, np.nan))


# --------------------------------------------------------------------------- 6: coupled mode

# The coupled runs' right-hand side is not smooth: the deadbands switch the
# drive on and off (servo by 1.6 % of its stall torque, rod by 33 %), the
# saturation of the loops has kinks. DOP853 at rtol 1e-10 spends ~9500
# right-hand sides (30 s) on 0.3 s resolving them; RK23 at rtol 1e-4 needs
# ~630 (default) to ~1300 (x20), and its lags agree with DOP853 at rtol 1e-8
# to < 1e-5 rad and 1e-7 m (measured), far below what is asserted.
COUPLED = dict(method="RK23", rtol=1e-4, atol=1e-7)
T_COUPLED = 0.3
T31 = np.linspace(0.0, T_COUPLED, 31)
GAIN = 30.0  # 1/s, ServoModel's position-loop gain


def _coupled(m, motion):
    q, qd, _ = motion.evaluate(T31)
    sim = simulate(m, coupled_efforts(m, motion), (0.0, T_COUPLED), q[0], np.zeros(13), t_eval=T31,
                   **COUPLED)
    assert sim.success, sim.message
    return sim, q, qd, actuator_states(m, sim, motion)


def test_coupled_mode_weak_servo_lags(model, motion):
    """The default servos (0.59 N m) driven along the scenario's commands.

    Servo 2 must hold ~3.8 N m of gravity: far beyond its stall torque, it
    cannot hold the arm, which falls ahead of the command (measured 0.44 rad
    at 0.3 s), torque-limited. (Servos 1 and 4 need up to 1.7 N m, also
    beyond 0.59: they drift by ~0.2 rad as well.) Servos 5, 6, 7 are strong
    enough: they stay in their proportional band (|error| < w0 / gain =
    0.218 rad, status ok throughout), but a proportional position loop of
    gain 30 1/s lags by speed / gain, 37 ... 93 mrad at the scenario's
    speeds, plus the loop's compliance under load (ts gain / w0 = 2.7 N m/rad):
    measured 85, 64, 53 mrad, so they are NOT within a few milliradians.
    The rods, 100 kg of reflected inertia behind a 50 1/s loop, lag by
    speed / gain = 0.3 mm plus their load: measured 0.41 mm.
    """
    sim, q, qd, st = _coupled(model, motion)
    err = np.abs(sim.q - q).max(axis=0)
    assert err[1] > 0.05
    assert "torque-limited" in set(st[:, 1]) or "stalled" in set(st[:, 1])
    for k in (4, 5, 6):
        assert err[k] < 0.1, f"{CONTROL_NAMES[k]} lags by {err[k]:.3g} rad"
        assert set(st[:, k]) == {"ok"}
        assert err[1] > 4 * err[k]
    assert np.all(err[LINEAR] < 5e-4)


def test_coupled_mode_strong_servo_tracks(config, motion):
    """With the LFD-06's stall torque x 20 (11.8 N m) servo 2 holds the arm:
    its error is the gravity sag of its position loop, |Q2| / k with
    k = 20 ts gain / w0 = 54.1 N m/rad and |Q2| ~ 3.8 N m: 0.071 rad, which
    the opposite velocity lag reduces (measured 0.064 rad). Asserted < 0.08.
    No servo saturates any more."""
    cfg = copy.deepcopy(config)
    cfg["actuators"]["servo_models"]["LFD-06"]["stall_torque"] *= 20
    m = build_model(cfg)
    assert all(a.params["stall_torque"] == pytest.approx(11.8) for a in m.actuators[:8])
    sim, q, qd, st = _coupled(m, motion)
    err = np.abs(sim.q - q).max(axis=0)
    assert err[1] < 0.08
    for k in range(8):
        assert set(st[:, k]) == {"ok"}, (CONTROL_NAMES[k], set(st[:, k]))
    assert np.all(err[LINEAR] < 5e-4)


# --------------------------------------------------------------------------- 7: the thesis' model


def test_thesis_model_round_trip_diverges(thesis_model, motion, imposed):
    """With armature 0 (the thesis' model) the roll joints 3 and 5 have tiny
    axial inertia and the open-loop replay is exponentially unstable
    (linearised growth rates 27-61 1/s): errors at the rounding level at
    t ~ 0 grow by ~1e12 over 0.8 s. This is what stopped the thesis at ~88 %;
    no integrator tolerance cures it."""
    q, qd, _ = imposed
    eff = round_trip_efforts(thesis_model, motion)
    try:
        sim = simulate(thesis_model, eff, (0.0, T_END), q[0], qd[0], t_eval=T81)
    except (ArithmeticError, ValueError):  # DynamicsError, AssemblyError: the run broke down
        return
    dev_t = np.abs(sim.q - q[: sim.t.size]).max(axis=1)
    assert (not sim.success) or dev_t[-1] > 1e-3


# --------------------------------------------------------------------------- A and D by the virtual powers


def test_mass_matrix_and_bias_by_virtual_powers(model):
    """A and D of (7.22)-(7.24) are built from 14 inverse dynamics per state; built from the virtual powers
    of (6.28) (no reactions, numpy) instead of the compiled Newton-Euler, they agree to 1e-10 relative."""
    def vp(m, q, qd, qdd, loads=None):
        return efforts_virtual_power(m, q, qd, qdd, loads)

    rng = np.random.default_rng(SEED + 3)
    q, qd, _ = random_states(model, rng, 3)
    worst = 0.0
    for i in range(q.shape[0]):
        A0, D0 = mass_matrix_and_bias(model, q[i], qd[i], efforts_fn=vp)
        A1, D1 = mass_matrix_and_bias(model, q[i], qd[i])
        worst = max(worst, np.abs(A1 - A0).max() / np.abs(A0).max(), np.abs(D1 - D0).max() / np.abs(D0).max())
    assert worst <= 1e-10


def test_mass_matrix_from_jacobians_is_the_thesis_one(model):
    """A from the body Jacobians (core.eom_kernel: sum m J_v^T J_v + J_w^T I J_w + armature) against the
    thesis' (7.23)-(7.24), 13 more inverse dynamics at qdd = e_l, over the whole scenario (every 10 ms, with
    random velocities, which enter D but must not enter A), also with tip loads and tilted gravity (which
    must cancel from the thesis' columns). Measured 4e-16 of max |A|; asserted 1e-12. D, one inverse
    dynamics at qdd = 0 with the loads in both, is the same bits."""
    motion = load_motion()
    t = np.linspace(0.0, motion.t_end, 81)
    q, qd, _ = motion.evaluate(t)
    rng = np.random.default_rng(SEED + 4)
    qd = qd + rng.normal(size=qd.shape) * 0.5 * np.r_[np.ones(8), np.full(5, 0.01)]
    loads = Loads(gravity=np.array([1.0, -2.0, -9.0]), tip_force=rng.normal(size=(5, 3)),
                  tip_moment=rng.normal(size=(5, 3)) * 0.01)
    worst = 0.0
    for ld in (None, loads):
        for i in range(t.size):
            A0, D0 = mass_matrix_and_bias(model, q[i], qd[i], ld, method=THESIS)
            A1, D1 = mass_matrix_and_bias(model, q[i], qd[i], ld)
            assert np.array_equal(A1, A1.T) and np.array_equal(D1, D0)
            worst = max(worst, np.abs(A1 - A0).max() / np.abs(A0).max())
    assert worst <= 1e-12
    Ab, Db = mass_matrix_and_bias_batch(model, q, qd, loads)
    assert np.array_equal(Ab[40], mass_matrix_and_bias(model, q[40], qd[40], loads)[0])
    assert np.array_equal(Db[40], mass_matrix_and_bias(model, q[40], qd[40], loads)[1])


def test_output_accelerations_are_the_batched_solve(model, round_trip):
    """The accelerations at a run's outputs, one compiled call per chunk (direct_kernel.output_accelerations:
    the assembly and Cholesky solve of every right-hand side), against A and D of the batch and numpy's LU
    solve of (7.17) at the same states and efforts: the same to rounding (measured 4e-14 of the largest
    |qdd|; the rods' own are some 1e-10 here, so the rounding carried over from the servos' is compared
    with the largest)."""
    sim = round_trip
    A, D = mass_matrix_and_bias_batch(model, sim.q, sim.qd)
    qdd = np.linalg.solve(A, (sim.efforts - D)[..., None])[..., 0]
    assert np.abs(sim.qdd - qdd).max() <= 1e-12 * np.abs(qdd).max()
