"""The hardware_sim node with real rclpy on a private context: lifecycle, the actuators' rated speed,
stroke end and supply voltage as the models say, coupled mode equal to `handarm simulate --coupled`,
every fault, command mode, refusal and bad input, /clock, the console script.

What the node publishes is compared with the core: the plant (handarm_ros.core.plant, proven in
test_plant.py) and core.direct.simulate with coupled_efforts (what `handarm simulate --coupled`
runs)."""
from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from _ros import params, stop_process
from handarm_ros.core import load_model, load_motion
from handarm_ros.core.coupling import coupled_efforts
from handarm_ros.core.direct_run import simulate
from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.core.plant import DT, Plant
from handarm_ros.nodes import messages
from handarm_ros.nodes.diagnostics import ERROR
from handarm_ros.nodes.qos import (ACTUATOR_STATES, DIAGNOSTICS_TOPIC, ROBOT_JOINT_COMMAND, ROBOT_JOINT_STATES,
                                   SETPOINT, STREAM)
from handarm_ros.nodes.hardware_sim import HardwareSimNode

ROOT = Path(__file__).resolve().parents[1]
MODEL = load_model()
MOTION = load_motion()
Q0 = MOTION.evaluate(np.array([0.0]))[0][0]  # the node's default initial_positions
THUMB, ROD2 = 7, 9  # thumb_rotation_joint, finger_2_actuator
T_HOLD, T_RUN = 0.05, 0.3  # reproduction: held at rest, then the scenario's set-points


def make(ros, **kw):
    node = HardwareSimNode(context=ros.context, parameter_overrides=params(**kw))
    ros.add(node)
    return node


def command(names, field, values, stamp=None):
    msg = JointState(name=list(names))
    if stamp is not None:
        msg.header.stamp = stamp
    setattr(msg, field, [float(v) for v in values])
    return msg


def status_of(node, name):
    """The DiagnosticStatus of one actuator (None if absent)."""
    for s in node._collect():
        if s.name == f"{node.get_fully_qualified_name()}: {name}":
            return s
    return None


def setpoint(q, ns=0):
    return messages.setpoint_msg(messages.ns_to_stamp(ns), q, np.zeros(13), np.zeros(13))


def publisher(ros, typ, topic):
    pub = ros.helper.create_publisher(typ, topic, STREAM)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, f"a subscriber on {topic}")
    return pub


def witness(ros, rate: float, periods: int = 20) -> None:
    """Spin until a witness, published by a timer at ``rate`` on the same executor and through the same
    middleware as the node under test, has arrived ``periods`` times. A node publishing from its own timer
    at that rate would have had about as many messages arrive meanwhile: an absence checked over this
    window is one that a presence would have broken."""
    got = ros.collect(JointState, "absence_witness")
    pub = ros.helper.create_publisher(JointState, "absence_witness", 10)
    timer = ros.helper.create_timer(1.0 / rate, lambda: pub.publish(JointState()))
    ros.spin_until(lambda: len(got) >= periods, 30, f"{periods} witness messages")
    ros.helper.destroy_timer(timer)


def set_params(node, **kw):
    return node.set_parameters([Parameter(k.replace("__", "."), value=v) for k, v in kw.items()])


# --------------------------------------------------------------------------- lifecycle


def test_lifecycle_through_its_services(ros):
    """unconfigured (nothing published) -> configure: the plant runs unpowered, its states are published,
    commands refused -> activate: powered, commands applied -> deactivate: power cut -> cleanup: nothing
    published -> shutdown: finalized. rate_factor 0.2: the unpowered arm sags while the test waits on
    service replies, so simulated time runs slower than the wall's to keep that sag small under load."""
    node = make(ros, autostart=False, rate=200.0, rate_factor=0.2)
    states = ros.collect(JointState, ACTUATOR_STATES)
    mirror = ros.collect(JointState, ROBOT_JOINT_STATES)
    get = ros.helper.create_client(GetState, "hardware_sim/get_state")
    change = ros.helper.create_client(ChangeState, "hardware_sim/change_state")

    def transition(t):
        return ros.call(change, ChangeState.Request(transition=Transition(id=t))).success

    def label():
        return ros.call(get, GetState.Request()).current_state.label

    assert label() == "unconfigured" and node.plant is None
    witness(ros, 200.0)  # the node's rate
    assert not states
    assert transition(Transition.TRANSITION_CONFIGURE) and label() == "inactive"
    ros.spin_until(lambda: len(states) >= 3 and len(mirror) >= 3, 10, "states while inactive")
    assert list(states[0].name) == list(CONTROL_NAMES)
    # robot_joint_states mirrors the same measurement
    by_stamp = {messages.stamp_to_ns(m.header.stamp): m for m in states}
    common_stamps = [messages.stamp_to_ns(m.header.stamp) for m in mirror if messages.stamp_to_ns(m.header.stamp)
                     in by_stamp]
    assert common_stamps
    for m in mirror:
        ns = messages.stamp_to_ns(m.header.stamp)
        if ns in by_stamp:
            assert list(m.position) == list(by_stamp[ns].position) and list(m.effort) == list(by_stamp[ns].effort)
    assert not node.plant.powered
    assert status_of(node, "arm_joint_2").message == "faulted: unpowered"
    pub = publisher(ros, JointTrajectory, SETPOINT)
    pub.publish(setpoint(Q0))
    ros.spin_until(lambda: node.refusals.count.get("setpoint", 0) == 1, 5, "refusal while inactive")
    assert "inactive" in node.refusals.last["setpoint"]

    assert transition(Transition.TRANSITION_ACTIVATE) and label() == "active"
    # powered, holding where it was at activation (it has moved a little since, spinning for the reply)
    assert node.plant.powered and set(node.plant.mode) == {0}
    assert np.abs(node.plant.command - node.plant.q).max() < 0.02
    pub.publish(setpoint(Q0))
    ros.spin_until(lambda: node.applied == 1, 5, "set-point applied")
    assert transition(Transition.TRANSITION_DEACTIVATE) and label() == "inactive"
    assert not node.plant.powered
    assert transition(Transition.TRANSITION_CLEANUP) and label() == "unconfigured"
    assert node.plant is None
    # nothing published from cleanup on (the states still arriving were published before it): a timer left
    # running would have published about 20 while 20 witness messages of a timer at the node's rate arrived
    published = node.published
    witness(ros, 200.0)
    assert node.published == published and len(states) <= published
    assert transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN) and label() == "finalized"


def test_autostart_and_the_node_api(ros):
    node = make(ros, rate=200.0)
    assert node.lifecycle_state == "active" and node.plant.powered
    states = ros.collect(JointState, ACTUATOR_STATES)
    ros.spin_until(lambda: len(states) >= 5, 10, "states")
    stamps = [messages.stamp_to_ns(m.header.stamp) for m in states]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))  # each measurement once, in order
    assert all(np.all(np.isfinite(m.position)) and len(m.effort) == 13 for m in states)
    assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS and not node.plant.powered
    assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS and node.plant is None
    assert set_params(node, dynamics="kinematic")[0].successful  # read at configure: free while unconfigured
    assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert node.plant.dynamics == "kinematic"
    assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS and node.plant.powered


# --------------------------------------------------------------------------- rated speed, stroke, voltage


@pytest.mark.parametrize("dynamics, servo_v, linear_v", [("kinematic", 6.0, 12.0), ("kinematic", 4.8, 6.0),
                                                         ("coupled", 6.0, 12.0), ("coupled", 4.8, 6.0)])
def test_step_command_rated_speed_and_stroke_end(ros, dynamics, servo_v, linear_v):
    """The thumb servo commanded 1 rad away (0.314 -> -0.7 rad) and finger 2's rod past its stroke (0.03 m,
    clamped to 21 mm and reported), by robot_joint_command: each runs at its no-load speed x V / V_n (LFD-06
    6.54 rad/s at 6 V, rod 15 mm/s at 12 V), less its small load (the thumb's 4e-3 N m of 0.59, the rod's ~1 N
    of 96: both < 1.5 %; coupled: after a spin-up of tau = J w_0 / T_s ~ 20 ms); the max speeds within
    [0.97, 1] of it (kinematic: never above it). The rod stops exactly at 21 mm, at rest, status 'at stroke
    end'; coupled, the limit switch has cut the power: its effort is 0."""
    node = make(ros, dynamics=dynamics, servo_voltage=servo_v, linear_voltage=linear_v, rate=200.0,
                rate_factor=4.0)
    states = ros.collect(JointState, ACTUATOR_STATES)
    pub = publisher(ros, JointState, ROBOT_JOINT_COMMAND)
    pub.publish(command(["thumb_rotation_joint", "finger_2_actuator"], "position", [-0.7, 0.03]))
    ros.spin_until(lambda: node.applied == 1, 5, "command applied")
    assert node.clamped == 1
    ros.spin_until(lambda: states and states[-1].position[ROD2] == 0.021 and states[-1].velocity[ROD2] == 0.0,
                   60, "the rod at its stroke end")
    w_thumb = max(abs(m.velocity[THUMB]) for m in states)
    v_rod = max(m.velocity[ROD2] for m in states)
    w0 = 6.54 * servo_v / 6.0
    v0 = 0.015 * linear_v / 12.0
    # kinematic: never beyond the no-load speed; coupled, a load that helps can push it a little past
    # w_0, where the motor brakes (bench/bench_actuators.py prints the fractions reached)
    over = 1e-9 if dynamics == "kinematic" else 0.01
    assert 0.97 * w0 <= w_thumb <= w0 * (1 + over)
    assert 0.97 * v0 <= v_rod <= v0 * (1 + over)
    ros.spin_for(0.05)
    last = states[-1]
    assert last.position[ROD2] == 0.021 and last.velocity[ROD2] == 0.0
    assert status_of(node, "finger_2_actuator").message == "at stroke end"
    if dynamics == "coupled":
        assert last.effort[ROD2] == 0.0


def test_a_look_collects_the_statuses_only_when_a_level_or_message_moves(ros):
    """hardware_sim looks for a change 20 times a second inside its tick: a look computes the levels and
    messages alone; the statuses are collected for a change (Diagnostics.changed, and the changed ones
    published) only when one moved, here the thumb commanded to move."""
    node = make(ros, rate=200.0)
    diags = ros.collect(DiagnosticArray, DIAGNOSTICS_TOPIC)
    changes, looks = [], []  # looks: (headlines moved, the look asked for the statuses)
    inner, look = node.diagnostics.changed, node._look
    node.diagnostics.changed = lambda: changes.append(1) or inner()

    def counted_look():
        seen, n = node._looked, len(changes)
        look()
        looks.append((node._looked != seen, len(changes) > n))
    node._look = counted_look
    ros.spin_until(lambda: sum(1 for moved, _ in looks if not moved) >= 5, 10, "five looks with nothing moved")
    # (the arm settling at the start may move a headline: servo 2 torque-limited, stalled)
    assert all(moved == asked for moved, asked in looks)  # asked for the statuses exactly when one moved
    n_changes = len(changes)
    before = status_of(node, "thumb_rotation_joint").message
    n_arrays = len(diags)
    publisher(ros, JointState, ROBOT_JOINT_COMMAND).publish(command(["thumb_rotation_joint"], "position", [-0.7]))

    def thumb_moved():
        return [a for a in diags[n_arrays:] for s in a.status
                if s.name == "/hardware_sim: thumb_rotation_joint" and s.message != before]

    ros.spin_until(thumb_moved, 10, "the thumb's status on change")
    assert len(changes) > n_changes  # (that only the changed statuses are sent: test_diagnostics.py)


def test_voltage_drop_at_run_time_slows_the_servo(ros):
    """Kinematic: the thumb moves at w_0 V / V_n; dropping the servo bus from 7.4 V to 4.8 V while it
    moves (still 0.5 rad from its command, beyond the saturation error 0.27 rad) changes its speed in
    that ratio (both less the same small load)."""
    node = make(ros, dynamics="kinematic", servo_voltage=7.4, rate=200.0)
    states = ros.collect(JointState, ACTUATOR_STATES)
    pub = publisher(ros, JointState, ROBOT_JOINT_COMMAND)
    pub.publish(command(["thumb_rotation_joint"], "position", [-0.7]))
    ros.spin_until(lambda: states and abs(states[-1].velocity[THUMB]) > 0, 10, "thumb moving")
    fast = abs(states[-1].velocity[THUMB])
    assert set_params(node, servo_voltage=4.8)[0].successful
    n = len(states)
    ros.spin_until(lambda: len(states) >= n + 2, 5, "states after the drop")
    slow = abs(states[-1].velocity[THUMB])
    assert slow / fast == pytest.approx(4.8 / 7.4, rel=2e-3)
    assert node.plant.voltage[THUMB] == 4.8 and node.plant.voltage[ROD2] == 12.0


# --------------------------------------------------------------------------- coupled = simulate --coupled


class _Held:
    """The scenario as a command held at its start until T_HOLD, then played."""

    def evaluate(self, t):
        return MOTION.evaluate(np.maximum(np.asarray(t, dtype=float) - T_HOLD, 0.0))


@pytest.fixture(scope="module")
def reference():
    """core.direct.simulate with coupled_efforts (`handarm simulate --coupled`), LSODA rtol 1e-9, from
    rest at the scenario's start, the command held there for T_HOLD s then the scenario."""
    t = np.round(np.arange(0.0, T_HOLD + T_RUN + 1e-9, DT), 12)
    sim = simulate(MODEL, coupled_efforts(MODEL, _Held()), (0.0, t[-1]), Q0, np.zeros(13), t_eval=t,
                   method="LSODA", rtol=1e-9, atol=1e-12)
    assert sim.success, sim.message
    return sim


def test_coupled_mode_reproduces_simulate_coupled(ros, reference):
    """The scenario's 1 kHz set-points, each stamped with the simulated time it is for (the node's
    stamps), fed to the node from rest at the scenario's start: every one is applied at its stamp, so
    the published states equal, bit for bit, the plant stepped offline with the same held commands, and
    `handarm simulate --coupled` (continuous command) within what holding a command for 1 ms costs
    (test_plant.py bounds it for the plant alone): 2.5e-3 rad, 2e-5 m. rate_factor 0.1 leaves the node
    10 x the time it needs, so it does not slip even on a loaded machine."""
    node = make(ros, rate=200.0, rate_factor=0.1)
    states = ros.collect(JointState, ACTUATOR_STATES)
    pub = publisher(ros, JointTrajectory, SETPOINT)
    ros.spin_until(lambda: states, 10, "first state")
    t0 = node.plant.t
    assert node.plant.steps * DT <= T_HOLD / 2, "the node ran ahead of the test"
    slip = node.slip
    ks = np.arange(int(round(T_RUN / DT)) + 1)
    q, qd, qdd = MOTION.evaluate(ks * DT)
    start = int(round(T_HOLD / DT))
    sent = [0]

    def feed():
        # stay up to 30 ms ahead of the plant, a few messages at a time (the subscription keeps 10)
        for _ in range(3):
            k = sent[0]
            if k >= ks.size or (start + k) * DT > node.plant.t + 0.03:
                return
            ns = node.stamp_ns((start + k) * DT)
            pub.publish(messages.setpoint_msg(messages.ns_to_stamp(ns), q[k], qd[k], qdd[k]))
            sent[0] += 1

    timer = ros.helper.create_timer(0.002, feed)
    end_ns = node.stamp_ns(T_HOLD + T_RUN)
    ros.spin_until(lambda: states and messages.stamp_to_ns(states[-1].header.stamp) >= end_ns, 60,
                   "the end of the run")
    ros.helper.destroy_timer(timer)
    assert t0 == 0.0
    # all applied at their stamps (the last one, for the end time itself, may still wait)
    assert node.applied_late == 0 and node.slip == slip
    assert node.applied + len(node.commands) == sent[0] >= ks.size - 1
    # the published samples, by plant time
    t = np.array([(messages.stamp_to_ns(m.header.stamp) - node.stamp_ns(0.0)) * 1e-9 for m in states])
    k = np.round(t / DT).astype(int)
    assert np.allclose(t, k * DT, atol=1e-9)
    got = np.array([m.position for m in states])
    keep = k <= reference.t.size - 1
    got, k = got[keep], k[keep]
    # the same plant, offline
    p = Plant(MODEL, q0=Q0)
    offline = {0: p.q}
    for i in range(int(k.max())):
        if i >= start:
            p.command_position(q[i - start], qdd=qdd[i - start])
        p.step()
        offline[i + 1] = p.q
    assert np.array_equal(got, np.array([offline[i] for i in k]))
    err = np.abs(got - reference.q[k]).max(axis=0)
    assert err[:8].max() < 2.5e-3 and err[8:].max() < 2e-5
    assert got[-1, 1] - q[-1, 1] > 0.2  # servo 2 cannot hold the arm: it sags behind its command


# --------------------------------------------------------------------------- faults


def test_faults_at_run_time(ros):
    """fault.stall: the jammed actuator stops dead (servo 2 would fall); fault.freeze: the published
    value holds while the actuator moves on; fault.power_cut: unpowered, restored it holds; each shows
    as 'faulted: <why>' on /diagnostics (ERROR while active)."""
    node = make(ros, rate=200.0)
    states = ros.collect(JointState, ACTUATOR_STATES)
    diags = ros.collect(DiagnosticArray, DIAGNOSTICS_TOPIC)
    ros.spin_until(lambda: len(states) >= 2, 10, "states")
    assert set_params(node, fault__stall=["arm_joint_2"], fault__freeze=["arm_joint_1"])[0].successful
    assert node.plant.stalled[1] and node.plant.frozen[0]
    n = len(states)
    pub = publisher(ros, JointState, ROBOT_JOINT_COMMAND)
    pub.publish(command(["arm_joint_1"], "position", [Q0[0] + 0.3]))
    ros.spin_until(lambda: len(states) >= n + 20 and abs(node.plant.q[0] - Q0[0]) > 0.1, 10, "joint 1 moving")
    after = np.array([m.position for m in states[n:]])
    assert np.all(after[:, 1] == after[0, 1])  # stalled
    assert np.all(after[:, 0] == after[0, 0]) and abs(node.plant.q[0] - after[0, 0]) > 0.1  # frozen
    ros.spin_until(lambda: any(s.name == "/hardware_sim: arm_joint_2" and s.message == "faulted: stalled (fault)"
                               for d in diags for s in d.status), 5, "stall diagnostic")
    s = status_of(node, "arm_joint_1")
    assert s.message == "faulted: sensor frozen" and s.level == ERROR
    assert set_params(node, fault__stall=[], fault__freeze="")[0].successful
    assert not node.plant.stalled.any() and not node.plant.frozen.any()
    assert set_params(node, fault__power_cut=True)[0].successful
    assert not node.plant.powered and status_of(node, "arm_joint_3").message == "faulted: unpowered"
    assert status_of(node, "arm_joint_3").level == ERROR
    assert set_params(node, fault__power_cut=False)[0].successful
    assert node.plant.powered and np.array_equal(node.plant.command, node.plant.q)


def test_noise_and_latency(ros):
    """Noise: std of the published positions of a jammed actuator (constant truth) ~ noise.position_std
    (200 samples: +-15 %); latency: each state is published at least `latency` after its stamp."""
    node = make(ros, rate=500.0, noise__position_std=1e-3, noise__seed=4, latency=0.02,
                fault__stall=list(CONTROL_NAMES))
    states = ros.collect(JointState, ACTUATOR_STATES)
    lag = []

    def on_state(m):
        lag.append(node.stamp_ns(node.plant.t) - messages.stamp_to_ns(m.header.stamp))

    ros.helper.create_subscription(JointState, ACTUATOR_STATES, on_state, 10)
    ros.spin_until(lambda: len(states) >= 200, 20, "200 states")
    pos = np.array([m.position for m in states])
    assert np.std(pos[:, 4]) == pytest.approx(1e-3, rel=0.15)
    assert abs(np.mean(pos[:, 4]) - Q0[4]) < 3e-4
    assert min(lag) >= 0.02e9 - 1


# --------------------------------------------------------------------------- command modes


def test_joint_command_modes(ros):
    """robot_joint_command: positions for a subset (the others keep theirs), then a velocity (the thumb
    at -0.5 rad/s: its target moves at that speed, the servo follows at that mean speed, less the change
    of its small load's compliance lag), then an effort
    (finger 3's rod pushed by 20 N: applied as asked, inside its envelope; it extends)."""
    node = make(ros, rate=200.0)
    states = ros.collect(JointState, ACTUATOR_STATES)
    pub = publisher(ros, JointState, ROBOT_JOINT_COMMAND)
    before = node.plant.command.copy()
    pub.publish(command(["finger_3_actuator", "thumb_rotation_joint"], "position", [0.01, 0.1]))
    ros.spin_until(lambda: node.applied == 1, 5, "position command")
    assert node.plant.command[10] == 0.01 and node.plant.command[THUMB] == 0.1
    others = [k for k in range(13) if k not in (10, THUMB)]
    assert np.array_equal(node.plant.command[others], before[others])
    ros.spin_until(lambda: states and abs(states[-1].position[10] - 0.01) < 2e-4, 10, "rod 3 at 10 mm")

    pub.publish(command(["thumb_rotation_joint"], "velocity", [-0.5]))
    ros.spin_until(lambda: node.applied == 2, 5, "velocity command")
    assert node.plant.mode[THUMB] == 1
    ros.spin_for(0.3)
    n, slip = len(states), node.slip
    ros.spin_for(0.2)
    a, b = states[n - 1], states[-1]
    # stamps advance through slip while the plant rests (core/pacing.py): the simulated time between the
    # two states is their stamps' difference less the slip between them
    dt = (messages.stamp_to_ns(b.header.stamp) - messages.stamp_to_ns(a.header.stamp)) * 1e-9 - (node.slip - slip)
    speed = (b.position[THUMB] - a.position[THUMB]) / dt
    assert speed == pytest.approx(-0.5, rel=0.01)

    pub.publish(command(["finger_3_actuator"], "effort", [20.0]))
    ros.spin_until(lambda: node.applied == 3, 5, "effort command")
    x0 = node.plant.q[10]
    n = len(states)
    ros.spin_until(lambda: len(states) > n + 5, 5, "states")
    assert states[-1].effort[10] == 20.0 and node.plant.q[10] > x0


# --------------------------------------------------------------------------- refusals


def test_parameter_refusals(ros):
    node = make(ros)
    cases = {
        "servo_voltage": (9.0, "4.8"),
        "linear_voltage": (5.0, "6"),
        "fault.stall": (["arm_joint_9"], "unknown actuator"),
        "fault.freeze": (["arm_joint_1", "arm_joint_1"], "twice"),
        "dynamics": ("kinematic", "read at configure"),
        "model": ("other.yaml", "read at configure"),
        "initial_positions": ([0.0] * 13, "read at configure"),
        "rate": (5000.0, ""),
        "rate_factor": (0.0, ""),
        "latency": (-1.0, ""),
        "noise.position_std": (float("nan"), ""),
    }
    for name, (value, why) in cases.items():
        r = node.set_parameters([Parameter(name, value=value)])[0]
        assert not r.successful, name
        assert why in r.reason, (name, r.reason)
    assert node.plant.voltage[0] == 6.0 and not node.plant.stalled.any()
    r = node.set_parameters([Parameter("dynamics", value="exact")])[0]
    assert not r.successful
    node.trigger_deactivate()
    node.trigger_cleanup()
    assert not set_params(node, dynamics="exact")[0].successful
    assert not set_params(node, initial_positions=[0.0] * 12)[0].successful
    assert set_params(node, dynamics="kinematic")[0].successful
    assert ros.executor is not None  # still alive; the start values below are refused at construction


@pytest.mark.parametrize("kw, why", [
    (dict(servo_voltage=9.0), "outside its rated range"),
    (dict(model="/nonexistent/handarm.yaml"), "configure failed"),
    (dict(fault__stall=["thumb"]), "unknown actuator"),
    (dict(initial_positions=[0.0] * 13), "admissible range"),
    (dict(rate=0.0), "rate"),
    (dict(dynamics="exact"), "dynamics"),
])
def test_bad_start_parameters(ros, kw, why):
    with pytest.raises(ValueError, match=why):
        HardwareSimNode(context=ros.context, parameter_overrides=params(**kw))


def test_bad_inputs_are_refused_and_the_node_goes_on(ros):
    node = make(ros, rate=200.0)
    states = ros.collect(JointState, ACTUATOR_STATES)
    sp = publisher(ros, JointTrajectory, SETPOINT)
    cmd = publisher(ros, JointState, ROBOT_JOINT_COMMAND)
    good = Q0.copy()
    good[THUMB] = 0.2
    now = node.stamp_ns(node.plant.t)
    sp.publish(setpoint(good, now))
    ros.spin_until(lambda: node.applied == 1, 5, "a good set-point")

    def bad_setpoints():
        names = list(CONTROL_NAMES)
        yield setpoint(np.r_[np.nan, Q0[1:]], now)
        yield messages.setpoint_msg(messages.ns_to_stamp(now), Q0[:12], [], [], names[:12])
        yield messages.setpoint_msg(messages.ns_to_stamp(now), Q0, [], [], names[:12] + ["arm_joint_9"])
        yield messages.setpoint_msg(messages.ns_to_stamp(now), Q0, [], [], names[:12] + [names[0]])
        m = setpoint(Q0, now)
        m.points[0].velocities = [0.0] * 5
        yield m
        m = setpoint(Q0, now)
        m.points.append(JointTrajectoryPoint(positions=list(Q0)))
        yield m
        yield setpoint(Q0, now - 1_000_000)  # earlier than the previous one
        yield setpoint(Q0, now + 10_000_000_000)  # 10 s ahead
        m = setpoint(Q0, now)
        m.points[0].positions[3] = float("inf")
        yield m

    def bad_commands():
        yield command(["arm_joint_1"], "position", [np.nan])
        m = command(["arm_joint_1"], "position", [0.1])
        m.velocity = [0.1]
        yield m
        yield JointState(name=["arm_joint_1"])
        yield command([], "position", [])
        yield command(["arm_joint_1", "arm_joint_1"], "position", [0.1, 0.2])
        yield command(["wrist"], "velocity", [0.1])
        yield command(["arm_joint_1", "arm_joint_2"], "effort", [0.1])

    n_sp = n_cmd = 0
    for m in bad_setpoints():
        sp.publish(m)
        n_sp += 1
    for m in bad_commands():
        cmd.publish(m)
        n_cmd += 1
    ros.spin_until(lambda: node.refusals.count.get("setpoint", 0) == n_sp
                   and node.refusals.count.get("command", 0) == n_cmd, 10, "every refusal")
    assert node.applied == 1 and node.plant.command[THUMB] == 0.2  # the last good command stands
    n = len(states)
    ros.spin_until(lambda: len(states) >= n + 5, 5, "states go on")
    assert all(np.all(np.isfinite(np.r_[m.position, m.velocity, m.effort])) for m in states)
    s = [x for x in node._collect() if x.name == "/hardware_sim: plant"][0]
    assert any(kv.key == "refused setpoint" and kv.value == str(n_sp) for kv in s.values)


def test_effort_command_refused_in_kinematic_mode(ros):
    node = make(ros, dynamics="kinematic")
    cmd = publisher(ros, JointState, ROBOT_JOINT_COMMAND)
    cmd.publish(command(["finger_2_actuator"], "effort", [1.0]))
    ros.spin_until(lambda: node.refusals.count.get("command", 0) == 1, 5, "refusal")
    assert "coupled" in node.refusals.last["command"]


# --------------------------------------------------------------------------- clock and rate factor


def test_clock_and_rate_factor(ros):
    """publish_clock: /clock carries the simulated time, the stamps of the states lie on it; with
    rate_factor 0.2 the simulated time runs at most 0.2 x the wall time."""
    node = make(ros, rate=200.0, publish_clock=True, rate_factor=0.2)
    clocks = ros.collect(Clock, "/clock")
    states = ros.collect(JointState, ACTUATOR_STATES)
    ros.spin_until(lambda: len(clocks) >= 3 and states, 10, "clock")
    t_wall0, c0 = time.monotonic(), messages.stamp_to_ns(clocks[-1].clock)
    ros.spin_until(lambda: len(clocks) >= 60, 10, "60 clocks")
    wall, sim = time.monotonic() - t_wall0, (messages.stamp_to_ns(clocks[-1].clock) - c0) * 1e-9
    assert 0 < sim <= 0.2 * wall + 0.01
    c = [messages.stamp_to_ns(m.clock) for m in clocks]
    assert all(b >= a for a, b in zip(c, c[1:], strict=False))
    assert {messages.stamp_to_ns(m.header.stamp) for m in states if messages.stamp_to_ns(m.header.stamp) >= c[0]} \
        <= set(c)
    assert set_params(node, publish_clock=False)[0].successful and node._clock_pub is None


# --------------------------------------------------------------------------- console script


def test_console_script_publishes_and_stops_on_sigint(ros):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([str(ROOT / ".venv/bin/hardware_sim"), "--ros-args", "-r", "__ns:=/hw_script",
                          "-p", "rate:=50.0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        got = ros.collect(JointState, f"/hw_script/{ACTUATOR_STATES}")
        deadline = time.monotonic() + 60
        while len(got) < 3:
            assert time.monotonic() < deadline and p.poll() is None, p.poll()
            ros.spin_for(0.05)
        assert list(got[-1].name) == list(CONTROL_NAMES) and np.all(np.isfinite(got[-1].position))
    finally:
        out, err = stop_process(p)
    assert p.returncode == 0, err
    assert "Traceback" not in out + err, err
