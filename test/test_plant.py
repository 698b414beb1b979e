"""The simulated hardware's plant (handarm_ros.core.plant), proven with numbers.

1. Its drive is the actuator models' own effort (exactly), in each command mode.
2. The coupled stepper against the reference integrator (core.direct.simulate
   with coupled_efforts, LSODA, what `handarm simulate --coupled` runs).
3. Closed forms: a servo spinning up in its DC-motor envelope, a rod reaching
   its speed, voltage scaling; energy balance with the power cut (the
   shorted motors dissipate exactly what the robot loses).
4. The kinematic mode against the actuator models' step() closed forms.
5. Faults (stall, freeze, power cut), stops, refusals, the sensors.
"""
import numpy as np
import pytest

from handarm_ros.core import CONTROL_NAMES, kinematics, load_motion
from handarm_ros.core.actuators import Status
from handarm_ros.core.coupling import coupled_efforts
from handarm_ros.core.direct_run import simulate
from handarm_ros.core.eom import mass_matrix_and_bias
from handarm_ros.core.dynamics import Loads, energies
from handarm_ros.core.loader import build_model
from handarm_ros.core.errors import PlantError
from handarm_ros.core.plant import DT, EFFORT, FAULTED, METHOD, Plant, Sensors
from _plant_oracle import ReferencePlant
from _states import random_states

ZERO_G = Loads(gravity=np.zeros(3))
J7, ROD2 = 6, 9  # indices of arm_joint_7 and finger_2_actuator
T_REF = 0.3


@pytest.fixture(scope="module")
def motion():
    return load_motion()


@pytest.fixture(scope="module")
def pose(motion):
    """The scenario's pose at t = 0.4 s (mid-motion, every linkage well inside its range)."""
    return motion.evaluate(np.array([0.4]))[0][0]


def only(k):
    """Stall mask locking every parameter but k."""
    m = np.ones(13, bool)
    m[k] = False
    return m


# --------------------------------------------------------------------------- 1: the drive


@pytest.mark.parametrize("powered", [True, False])
def test_drive_is_the_actuator_models_effort(model, powered):
    """The vectorised drive equals ServoModel.effort / LinearActuatorModel.effort bit for bit at random
    states, commands (inside and beyond the range, inside the deadband) and bus voltages; unpowered it
    is the shorted motor's braking, the model's effort with the drive off (command = position)."""
    rng = np.random.default_rng(7)
    q, qd, _ = random_states(model, rng, 40)
    worst = 0.0
    for i in range(40):
        vs, vl = rng.uniform(4.8, 7.4), rng.uniform(6.0, 12.0)
        p = Plant(model, q0=q[i], qd0=qd[i], servo_voltage=vs, linear_voltage=vl, powered=powered)
        r = p.range
        span = r[:, 1] - r[:, 0]
        cmd = q[i] + rng.choice([0.0, 1e-4, 0.01, 0.3, 2.0], 13) * span * rng.choice([-1, 1], 13)
        # off the rods' stroke ends, where the controller drives onto the limit switch (tested below)
        p.command_position(np.clip(cmd, r[:, 0] + 1e-6, r[:, 1] - 1e-6))
        got = p._drive(0.0, q[i], qd[i])
        volts = [vs] * 8 + [vl] * 5
        want = np.array([a.effort(c if powered else x, x, v, u) for a, c, x, v, u in
                         zip(p.actuators, p.target, q[i], qd[i], volts, strict=True)])
        worst = max(worst, float(np.abs(got - want).max()))
    assert worst == 0.0


def test_effort_command_is_clipped_to_the_envelope(model, pose):
    """Effort mode: the motor applies the command inside its envelope at the current speed and voltage,
    the envelope's bound beyond it (ServoModel.envelope; the rods' the same DC-motor form)."""
    qd = np.r_[np.full(8, 2.0), np.full(5, 0.005)]
    p = Plant(model, q0=pose, qd0=qd, servo_voltage=5.0, linear_voltage=9.0)
    asked = np.r_[np.full(8, 10.0), np.full(5, -500.0)]
    p.command_effort(asked)
    got = p._drive(0.0, pose, qd)
    for k, a in enumerate(p.actuators):
        ts, w0 = a.limits(5.0 if k < 8 else 9.0)
        lo, hi = -ts * (1 + qd[k] / w0), ts * (1 - qd[k] / w0)
        assert got[k] == (hi if asked[k] > 0 else lo)
        assert p.statuses()[k] == "torque-limited"
    small = np.r_[np.full(8, 0.1), np.full(5, 3.0)]
    p.command_effort(small)
    assert np.array_equal(p._drive(0.0, pose, qd), small)
    assert set(p.statuses()) == {"ok"}


# --------------------------------------------------------------------------- 2: against the reference


@pytest.fixture(scope="module")
def reference(model, motion):
    """`handarm simulate --coupled` over t = 0 ... 0.3 s, LSODA at rtol 1e-9 (the CLI's 1e-6 is within
    4e-7 rad of it, bench/bench_plant.py)."""
    t = np.round(np.arange(0.0, T_REF + 1e-9, DT), 12)
    q0 = motion.evaluate(t[:1])[0][0]
    sim = simulate(model, coupled_efforts(model, motion), (0.0, T_REF), q0, np.zeros(13), t_eval=t,
                   method="LSODA", rtol=1e-9, atol=1e-12)
    assert sim.success, sim.message
    return t, sim


@pytest.mark.parametrize("held", [False, True])
def test_coupled_plant_reproduces_the_reference(model, motion, reference, held):
    """The plant (METHOD, DT) from the same start, the scenario as the position command.

    exact (the command evaluated at every stage): the integrator's own error, measured 5.6e-5 rad and
    6e-7 m over 0.3 s (8e-5 rad, 1.1e-6 m over 0.56 s); asserted 3e-4 rad, 5e-6 m.
    held (sampled every 1 ms and held, as the node applies 1 kHz set-points): the command lags dt / 2 on
    average, speed x 0.5 ms = 1.6e-3 rad at joint 5's 3.3 rad/s, measured 1.66e-3 rad; asserted
    2.5e-3 rad, 2e-5 m."""
    t, sim = reference
    commands = motion.evaluate(t)[0]
    p = Plant(model, q0=commands[0]) if held else ReferencePlant(model, q0=commands[0])
    assert p.method == METHOD and p.dt == DT and p.substeps == 1
    if not held:  # the oracle's step with the command at every stage: the integrator's own error
        p.command_fn = lambda tt: motion.evaluate(np.array([tt]))[0][0]
    qs = [p.q]
    for k in range(t.size - 1):
        if held:
            p.command_position(commands[k])
        p.step()
        qs.append(p.q)
    assert p.t == pytest.approx(T_REF, abs=1e-12)
    err = np.abs(np.array(qs) - sim.q).max(axis=0)
    assert err[:8].max() < (2.5e-3 if held else 3e-4)
    assert err[8:].max() < (2e-5 if held else 5e-6)
    # the physics it reproduces: servo 2 cannot hold the arm
    assert sim.q[-1, 1] - commands[-1, 1] > 0.3 and p.q[1] - commands[-1, 1] > 0.3


# --------------------------------------------------------------------------- 3: closed forms


@pytest.mark.parametrize("volts", [6.0, 4.8, 7.4])
def test_servo_spins_up_along_its_envelope(model, volts):
    """Joint 7 alone (the others stalled), no gravity, a command 3 rad away: the loop saturates and the
    motor gives T_s (1 - w / w_0) to a constant inertia J = A_77 (nothing else acts), so
    w(t) = w_0 (1 - exp(-t / tau)), tau = J w_0 / T_s, both T_s and w_0 ~ V. RK2 at 1 ms: global error
    ~ (dt / tau)^2 / 6 = 1.4e-4 relative; measured 5.3e-5 of w_0; asserted 1e-4."""
    q = load_motion().evaluate(np.array([0.4]))[0][0]
    q[J7] = -1.5
    p = Plant(model, q0=q, loads=ZERO_G, servo_voltage=volts)
    p.set_stalled(only(J7))
    cmd = q.copy()
    cmd[J7] = 1.5
    p.command_position(cmd)
    A, D = mass_matrix_and_bias(model, q, np.zeros(13), ZERO_G)
    assert D[J7] == pytest.approx(0.0, abs=1e-15)
    ts, w0 = p.actuators[J7].limits(volts)
    assert w0 == pytest.approx(6.54 * volts / 6.0) and ts == pytest.approx(0.59 * volts / 6.0)
    tau = A[J7, J7] * w0 / ts
    w = []
    for _ in range(200):
        p.step()
        w.append(p.qd[J7])
    t = DT * np.arange(1, 201)
    err = np.abs(np.array(w) - w0 * (1 - np.exp(-t / tau))).max() / w0
    assert err < 1e-4
    assert p.q[J7] == pytest.approx(-1.5 + w0 * (t[-1] - tau * (1 - np.exp(-t[-1] / tau))), abs=1e-4)
    assert p.statuses()[J7] == "torque-limited"  # saturated, the back-emf below w_0


def test_rod_reaches_its_speed_and_stops_at_the_stroke_end(model, pose):
    """Finger 2's rod alone, no gravity, full voltage, commanded to its stroke end: the controller
    drives it by polarity, v -> v_0 = 15 mm/s with tau = m v_0 / F_s (m ~ the 100 kg of reflected rotor
    inertia, A_kk), onto the limit switch, which cuts the power: it rests at 21 mm, effort = braking = 0.
    An effort command pushing it further is cut the same way."""
    p = Plant(model, q0=pose, loads=ZERO_G)
    p.set_stalled(only(ROD2))
    cmd = pose.copy()
    cmd[ROD2] = 0.021
    p.command_position(cmd)
    A, _ = mass_matrix_and_bias(model, pose, np.zeros(13), ZERO_G)
    fs, v0 = p.actuators[ROD2].limits(12.0)
    tau = A[ROD2, ROD2] * v0 / fs
    p.step(60)
    want = v0 * (1 - np.exp(-60 * DT / tau))
    assert p.qd[ROD2] == pytest.approx(want, rel=1e-3)
    while p.q[ROD2] < 0.021 and p.t < 2.0:
        assert p.statuses()[ROD2] in ("ok", "torque-limited", "speed-limited")
        p.step()
    p.step(20)
    assert p.q[ROD2] == 0.021 and p.qd[ROD2] == 0.0 and p.effort[ROD2] == 0.0
    assert p.statuses()[ROD2] == "at stroke end"
    p.command_effort(np.full(13, 50.0), mask=~only(ROD2))
    p.step(20)
    assert p.q[ROD2] == 0.021 and p.qd[ROD2] == 0.0
    assert p.effort[ROD2] == 0.0  # 50 N asked, the power is cut
    assert p.statuses()[ROD2] == "at stroke end"
    # it stays cut until the drive reverses: then it leaves the switch
    p.command_effort(np.full(13, -50.0), mask=~only(ROD2))
    p.step(20)
    assert p.q[ROD2] < 0.021 and p.qd[ROD2] < 0.0 and p.effort[ROD2] < 0.0


def test_energy_balance_with_the_power_cut(model, pose):
    """Unpowered, under gravity: the shorted motors brake with T = -c w (c = T_s / w_0) and nothing else
    does work but gravity, so E = T + V falls by exactly the dissipated integral of sum c w^2
    (energies() counts the rotors). Over 0.1 s the arm falls 0.08 rad at joint 2 and loses 8.1e-3 J;
    measured residual 3e-7 J (RK2 plus the trapezoid rule); asserted 1e-3 of the dissipated energy."""
    p = Plant(model, q0=pose, powered=False)
    q, qd = [p.q], [p.qd]
    for _ in range(100):
        p.step()
        q.append(p.q)
        qd.append(p.qd)
    q, qd = np.array(q), np.array(qd)
    kin_e, pot = energies(model, kinematics(model, q, qd, np.zeros_like(q)))
    e = kin_e + pot
    power = ((p._ts / p._w0) * qd ** 2).sum(axis=1)
    dissipated = np.r_[0.0, np.cumsum(0.5 * (power[1:] + power[:-1]) * DT)]
    resid = np.abs(e - e[0] + dissipated).max()
    assert q[-1, 1] - q[0, 1] > 0.05  # it falls
    assert resid < 1e-3 * dissipated[-1]
    assert set(p.statuses()) == {FAULTED} and set(p.fault_reasons()) == {"unpowered"}


def test_velocity_command(model, pose):
    """Joint 7 alone, no gravity: a velocity command 1 rad/s moves the target at 1 rad/s; the actuator
    runs at it (after the loop's transient) and lags it by v / gain. 20 rad/s is beyond w_0: the target
    stays the saturation error ahead, the servo runs at its no-load speed, saturated."""
    p = Plant(model, q0=pose, loads=ZERO_G)
    p.set_stalled(only(J7))
    v = np.zeros(13)
    v[J7] = -1.0
    p.command_velocity(v)
    p.step(900)  # the loop settles at rate zeta w_n = 14.5 1/s
    q1 = p.q[J7]
    p.step(100)
    gain = p.actuators[J7].gain
    # the target moves by v dt at each step: the speed ripples by ~4e-4 rad/s about v within a step
    assert (p.q[J7] - q1) / (100 * DT) == pytest.approx(-1.0, abs=1e-6)
    assert p.qd[J7] == pytest.approx(-1.0, abs=1e-3)
    # the lag v / gain, measured after the step's advance of the target (half a step's travel)
    assert p.target[J7] - p.q[J7] == pytest.approx(-1.0 / gain + 0.5 * DT, abs=1e-5)
    assert p.target[J7] == pytest.approx(pose[J7] - 1.0, abs=1e-9)
    v[J7] = 20.0
    p.command_velocity(v)
    p.step(350)  # saturated: w -> w_0 at tau = 34 ms
    w0 = p.actuators[J7].no_load_speed
    assert p.qd[J7] == pytest.approx(w0, rel=2e-4)
    assert p.target[J7] - p.q[J7] == pytest.approx(w0 / gain, rel=1e-5)  # saturated all through the step
    # saturated just below w_0 (status_at says speed-limited only at w_0 itself)
    assert p.statuses()[J7] == "torque-limited"


# --------------------------------------------------------------------------- 4: the kinematic mode


@pytest.mark.parametrize("servo_v, linear_v", [(6.0, 12.0), (4.8, 6.0)])
def test_kinematic_mode_speed_limit_and_voltage(model, pose, servo_v, linear_v):
    """A step command beyond what the speed limit covers in one step: each actuator moves at its
    no-load speed (servo 6.54 rad/s, rod 15 mm/s at nominal voltage; both ~ V), less its load
    (ServoModel.step: w_0 (1 - load / T_s), load = the inverse dynamics at the state). Zero gravity and
    joint 7 alone: no load, exactly w_0 V / V_n."""
    for k, cmd_k, speed in ((J7, pose[J7] + 1.0, 6.54 * servo_v / 6.0), (ROD2, 0.018, 0.015 * linear_v / 12.0)):
        # one actuator at a time: joint 7 spinning would load the rods centrifugally
        p = Plant(model, dynamics="kinematic", q0=pose, loads=ZERO_G, servo_voltage=servo_v,
                  linear_voltage=linear_v)
        p.set_stalled(only(k))
        cmd = pose.copy()
        cmd[k] = cmd_k
        p.command_position(cmd)
        p.step(10)
        # the rod's own motion loads it (velocity terms of its linkage, 6e-4 N of 96): 6e-6 slower
        assert (p.q[k] - pose[k]) / (10 * DT) == pytest.approx(speed, rel=1e-9 if k == J7 else 2e-5)
        assert p.qd[k] == pytest.approx(speed, rel=1e-9 if k == J7 else 2e-5)
        if k == J7:
            assert p.statuses()[k] == "speed-limited"


def test_kinematic_mode_under_load_and_stroke_end(model, pose):
    """With gravity, every servo's step is ServoModel.step with the inverse-dynamics load of the state
    and command acceleration; the rod driven past its stroke stops at 21 mm with the power cut by its
    limit switch (LinearActuatorModel.drive: at stroke end, no motion, it stays)."""
    from handarm_ros.core.dynamics import efforts

    p = Plant(model, dynamics="kinematic", q0=pose)
    cmd = pose + np.r_[np.full(8, 0.2), np.zeros(5)]
    cmd[ROD2] = 0.05  # beyond the stroke: clamped to it, reported
    acc = np.r_[np.full(8, 1.0), np.zeros(5)]
    clamped = p.command_position(cmd, qdd=acc)
    assert clamped.tolist() == [k == ROD2 for k in range(13)]
    load = efforts(model, pose[None], np.zeros((1, 13)), acc[None])[0]
    p.step()
    for k in range(8):
        s = p.actuators[k].step(pose[k], cmd[k], load[k], DT, 6.0)
        assert p.q[k] == s.position and p.qd[k] == s.velocity
    steps = 0
    while p.q[ROD2] < 0.021 and steps < 2000:
        p.step()
        steps += 1
    p.step(5)
    assert p.q[ROD2] == 0.021 and p.qd[ROD2] == 0.0
    assert p.statuses()[ROD2] == "at stroke end"
    with pytest.raises(ValueError, match="coupled"):
        p.command_effort(np.zeros(13))


def test_kinematic_mode_power_cut(model, pose):
    """Unpowered, kinematic: a rod's lead screw holds (drive with polarity 0); a servo is back-driven at
    the speed where its shorted-motor braking balances its load, w = -w_0 load / T_s."""
    from handarm_ros.core.dynamics import efforts

    p = Plant(model, dynamics="kinematic", q0=pose, powered=False)
    load = efforts(model, pose[None], np.zeros((1, 13)), np.zeros((1, 13)))[0]
    p.step()
    assert np.array_equal(p.q[8:], pose[8:]) and np.all(p.qd[8:] == 0.0)
    w = -6.54 * load[:8] / 0.59
    assert np.allclose(p.qd[:8], w, rtol=1e-12, atol=1e-12)  # (q1 - q) / dt rounds at 1e-13
    assert abs(w[1]) > 10  # servo 2 carries 3.8 N m: it drops fast


# --------------------------------------------------------------------------- 5: faults, stops, refusals


@pytest.mark.parametrize("dynamics", ["coupled", "kinematic"])
def test_stall_and_freeze_faults(model, pose, dynamics):
    p = Plant(model, dynamics=dynamics, q0=pose)
    p.command_position(pose + np.r_[np.full(8, 0.1), np.full(5, 0.002)])
    p.step(5)
    stalled = np.zeros(13, bool)
    stalled[[3, 10]] = True
    q_at = p.q.copy()
    p.set_stalled(stalled)
    frozen = np.zeros(13, bool)
    frozen[[5, 11]] = True
    p.set_frozen(frozen)
    held = [x.copy() for x in p.measure()]
    p.step(50)
    assert np.array_equal(p.q[stalled], q_at[stalled]) and np.all(p.qd[stalled] == 0.0)
    moving = ~stalled & ~frozen
    assert np.all(np.abs(p.q[moving] - q_at[moving]) > 1e-5)
    meas = p.measure()
    for got, was, true in zip(meas, held, (p.q, p.qd, p.effort), strict=True):
        assert np.array_equal(got[frozen], was[frozen])
        assert np.array_equal(got[~frozen], true[~frozen])
    assert p.q[5] != held[0][5]  # the frozen sensor's actuator still moves
    st = p.statuses()
    assert [st[k] for k in (3, 10, 5, 11)] == [FAULTED] * 4
    assert p.fault_reasons()[3] == "stalled (fault)" and p.fault_reasons()[5] == "sensor frozen"
    p.set_stalled(np.zeros(13, bool))
    assert p.command[3] == p.q[3]  # released: it holds where it is
    p.set_frozen(np.zeros(13, bool))
    assert np.array_equal(p.measure()[0], p.q)


def test_power_cut_then_restored_holds(model, pose):
    p = Plant(model, q0=pose)
    p.set_power(False)
    p.step(20)
    p.set_power(True)
    assert np.array_equal(p.command, p.q) and set(p.mode) == {0}


def test_servo_stops_at_its_range(model, pose):
    """Joint 7 alone, no gravity, an effort command of 0.5 N m: it accelerates and hits its stop at
    pi/2, where it rests (inelastic stop, pressed against it: locked) while the motor keeps pushing."""
    p = Plant(model, q0=pose, loads=ZERO_G)
    p.set_stalled(only(J7))
    e = np.zeros(13)
    e[J7] = 0.5
    p.command_effort(e, mask=~only(J7))
    for _ in range(400):
        p.step()
        assert p.q[J7] <= np.pi / 2
    assert p.q[J7] == np.pi / 2 and p.qd[J7] == 0.0 and p.effort[J7] == 0.5


def test_refused_step_keeps_the_state(model, pose):
    """A step whose dynamics is not finite, or whose pose a linkage cannot assemble, is refused with
    PlantError and the state stays what it was."""
    from handarm_ros.core.dynamics import efforts

    poison = {"on": False}

    def poisoned(m, q, qd, qdd, loads):
        out = efforts(m, q, qd, qdd, loads)
        return out * np.nan if poison["on"] else out

    for dynamics in ("coupled", "kinematic"):
        poison["on"] = False
        p = Plant(model, dynamics=dynamics, q0=pose, efforts_fn=poisoned)
        p.step()
        poison["on"] = True
        if dynamics == "coupled":  # its step is the compiled one: loads that overflow the dynamics
            p.loads = Loads(gravity=np.array([0.0, 0.0, -1e308]))
        before = (p.t, p.q.copy(), p.qd.copy(), p.effort.copy(), p.steps)
        for _ in range(3):
            with pytest.raises(PlantError, match="t = "):
                p.step()
        assert (p.t, p.steps) == (before[0], before[4])
        assert all(np.array_equal(a, b) for a, b in zip((p.q, p.qd, p.effort), before[1:4], strict=True))

    p = Plant(model, q0=pose)
    q = p.q.copy()
    q[9] = 0.2  # finger 2's rod far beyond its stroke: the slider-crank cannot close
    p.q = q
    with pytest.raises(PlantError, match="cannot assemble"):
        p.step()
    assert p.t == 0.0 and np.array_equal(p.q, q)


def test_refusals(model, pose):
    p = Plant(model, q0=pose)
    with pytest.raises(ValueError, match=r"4\.8.*7\.4"):
        p.set_voltage("servo", 9.0)
    with pytest.raises(ValueError, match=r"6\.0.*12\.0"):
        p.set_voltage("linear", 5.0)
    with pytest.raises(ValueError, match="bus"):
        p.set_voltage("thumb", 6.0)
    with pytest.raises(ValueError, match="finite"):
        p.command_position(np.r_[np.nan, pose[1:]])
    with pytest.raises(ValueError, match="13"):
        p.command_velocity(np.zeros(12))
    with pytest.raises(ValueError, match="unknown"):
        p.names_mask(["arm_joint_9"])
    with pytest.raises(ValueError, match="twice"):
        p.names_mask(["arm_joint_1", "arm_joint_1"])
    with pytest.raises(ValueError, match="admissible"):
        Plant(model, q0=np.r_[pose[:8], 0.001, pose[9:]])  # finger 1's usable stroke starts at 6 mm
    with pytest.raises(ValueError, match="dynamics"):
        Plant(model, dynamics="exact")
    # a NaN among unselected values is fine; the selected ones are applied
    mask = np.zeros(13, bool)
    mask[0] = True
    p.command_position(np.r_[0.1, np.full(12, np.nan)], mask=mask)
    assert p.target[0] == 0.1 and p.target[1] == pose[1]
    # finger 1 beyond its usable stroke: clamped and reported
    c = pose.copy()
    c[8] = 0.0
    assert p.command_position(c)[8] and p.target[8] == 0.006
    assert p.mode[0] == 0 and EFFORT == 2
    assert p.names_mask(CONTROL_NAMES[:2]).sum() == 2


def test_stiff_model_takes_substeps(raw, pose):
    """Without rotor inertia (the thesis' model) the roll joints and the rods are stiff under their
    motors' damping: the plant takes the substeps that keep it stable (measured 91 at 1 ms) and stays
    finite and near its start while holding."""
    import copy

    cfg = copy.deepcopy(raw)
    for group in ("servo_models", "linear_models"):
        for spec in cfg["actuators"][group].values():
            spec["armature"] = 0.0
    p = Plant(build_model(cfg), q0=pose)
    assert p.substeps > 10
    p.step(20)
    assert np.all(np.isfinite(p.q)) and np.abs(p.q - pose).max() < 0.05


def test_sensors_noise_and_latency():
    n = 4000
    s = Sensors(position_std=1e-3, velocity_std=1e-2, latency=0.005, seed=3)
    frozen = np.zeros(13, bool)
    frozen[2] = True
    q = np.arange(13.0)
    for i in range(n):
        s.record(i * 1e-3, q, q, q, frozen)
    assert s.read(0.0049) is None or s.read(0.0049)[0] <= -0.0001  # nothing taken 5 ms before yet
    got = s.read(0.010)
    assert got[0] == pytest.approx(0.005)
    # seeded: the same noise again
    s2 = Sensors(position_std=1e-3, velocity_std=1e-2, latency=0.005, seed=3)
    for i in range(6):
        s2.record(i * 1e-3, q, q, q, frozen)
    assert np.array_equal(s2.read(0.010)[1], got[1])
    samples = []
    s3 = Sensors(position_std=1e-3, velocity_std=1e-2, seed=5)
    for i in range(n):
        s3.record(i, q, q, q, frozen)
        samples.append(s3.read(i)[1:3])
    pos = np.array([x[0] for x in samples])
    vel = np.array([x[1] for x in samples])
    assert np.all(pos[:, 2] == 2.0) and np.all(vel[:, 2] == 2.0)  # a frozen sensor reads a constant
    assert np.std(pos[:, 0] - 0.0) == pytest.approx(1e-3, rel=0.05)
    assert np.std(vel[:, 5] - 5.0) == pytest.approx(1e-2, rel=0.05)
    with pytest.raises(ValueError, match="latency"):
        s.configure(latency=-1.0)
    assert Status.OK.value == "ok"


# --------------------------------------------------------------------------- 6: the compiled step


def _twins(model, rng, q, qd, method):
    """Two plants in one random state of commands, faults, supply and loads: the compiled step (Plant) and
    the Python oracle (test/_plant_oracle.ReferencePlant)."""
    vs, vl = rng.uniform(4.8, 7.4), rng.uniform(6.0, 12.0)
    loads = None if rng.random() < 0.5 else Loads(gravity=rng.normal(size=3) * 5.0,
                                                  tip_force=rng.normal(size=(5, 3)),
                                                  tip_moment=rng.normal(size=(5, 3)) * 0.01)
    q = q.copy()
    ends = rng.random(13) < 0.3  # parameters resting on a stop (rods: on a limit switch)
    lo, hi = np.array(model.admissible_ranges).T
    q[ends] = np.where(rng.random(13) < 0.5, lo, hi)[ends]
    qd = np.where(ends & (rng.random(13) < 0.5), 0.0, qd)
    plants = []
    for cls in (Plant, ReferencePlant):
        p = cls(model, q0=q, qd0=qd, method=method, servo_voltage=vs, linear_voltage=vl, loads=loads,
                powered=rng.random() < 0.85 if cls is Plant else plants[0].powered)
        plants.append(p)
    r = plants[0].range
    span = r[:, 1] - r[:, 0]
    cmd = q + rng.choice([0.0, 1e-4, 0.01, 0.3, 2.0], 13) * span * rng.choice([-1, 1], 13)
    mode = rng.choice(3, 13, p=[0.6, 0.2, 0.2])
    vel = rng.normal(size=13) * np.r_[np.full(8, 2.0), np.full(5, 0.02)]
    eff = rng.normal(size=13) * np.r_[np.full(8, 0.5), np.full(5, 60.0)]
    stalled = rng.random(13) < 0.15
    for p in plants:
        p.command_position(cmd, mask=mode == 0)
        p.command_velocity(vel, mask=mode == 1)
        p.command_effort(eff, mask=mode == 2)
        p.set_stalled(stalled)
    return plants


@pytest.mark.parametrize("method", ["rk2", "euler", "rk4"])
def test_compiled_step_is_the_reference_step(model, method):
    """The compiled step (one call: per stage A from the body Jacobians and D by one inverse dynamics, the
    drive, Cholesky) against the Python oracle (the thesis' 14 inverse dynamics of (7.21)-(7.24), scipy's
    Cholesky, numpy) from the same random states: commands of every mode (beyond the range, onto the limit switches,
    effort), parameters on their stops and switches, stalls, power cuts, bus voltages, loads; 5 steps
    each. Measured up to 1.8e-13 of each array's largest magnitude (the Cholesky's rounding against
    LAPACK's); asserted 1e-12. The limit-switch latches and the statuses are the same."""
    rng = np.random.default_rng({"rk2": 11, "euler": 12, "rk4": 13}[method])
    n = 40 if method == "rk2" else 12
    q, qd, _ = random_states(model, rng, n)
    worst = 0.0
    for i in range(n):
        fast_p, ref = _twins(model, rng, q[i], qd[i], method)
        for _ in range(5):
            fast_p.step()
            ref.step()
            for a, b in ((fast_p.q, ref.q), (fast_p.qd, ref.qd), (fast_p.effort, ref.effort)):
                worst = max(worst, float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)))
            assert np.array_equal(fast_p.latch, ref.latch)
            assert fast_p.statuses() == ref.statuses()
    assert worst < 1e-12


def test_compiled_step_refusals_name_the_cause(model, pose):
    """What the compiled step cannot take (a non-finite state, a pose a linkage cannot assemble, equations
    of motion that are not finite) it refuses with a PlantError naming the cause, the state kept; the oracle
    refuses the same steps."""
    bad = [("qd", 3, np.nan, "not finite|non-finite"), ("q", 9, 0.2, "cannot assemble")]
    for what, k, value, reason in bad:
        for cls in (Plant, ReferencePlant):
            p = cls(model, q0=pose)
            x = getattr(p, what).copy()
            x[k] = value
            setattr(p, what, x)
            with pytest.raises(PlantError, match=reason if cls is Plant else "t = 0"):
                p.step()
            assert p.steps == 0 and p.t == 0.0
    for cls in (Plant, ReferencePlant):
        p = cls(model, q0=pose)
        p.loads = Loads(gravity=np.array([0.0, 0.0, -1e308]))  # finite, but the dynamics overflows
        with pytest.raises(PlantError, match="is refused|non-finite"):
            p.step()
        assert p.steps == 0
