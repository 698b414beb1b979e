"""Fuzz suite: every subscribed topic and every service of every node of the suite gets random
messages of its type (test/_fuzz.py: NaN, inf, 1e308, random lengths and names, random, future and
past stamps, random order), with real rclpy in-process on a private context. Each run asserts that
no node dies (a callback that raises ends the executor's spin here, failing the test), nothing
non-finite or out of range is published, no traceback is logged, and normal input gives normal
output again within 1 s after the fuzzing stops.

Bounded for CI: a fixed number of hypothesis examples, each a short burst (at most 10 messages per
topic per burst, the depth of the stream QoS); bench/fuzz_nodes.py runs 100,000 messages per node.
The seed corpus (``@example``) holds the numbered cases of the robustness review."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from builtin_interfaces.msg import Time
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.srv import SetParameters
from std_srvs.srv import Trigger

import _fuzz
from _fuzz import Suite
from handarm_ros.nodes import messages

# numpy's RuntimeWarning (an overflow, an invalid value) in a node is a line of noise on the user's terminal:
# none may come from a fuzzed input.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


EXAMPLES = 60
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                           HealthCheck.data_too_large])


@pytest.fixture
def suite(ros):
    return Suite(ros)


def _corpus(now_ns):
    """The numbered cases of the robustness review, as messages: (kind, message)."""
    q = _fuzz.RANGES.mean(axis=1)
    z = np.zeros(13)
    future = messages.setpoint_msg(_fuzz._time(now_ns + 10**6 * _fuzz.S), q, z, z)  # 1: now + 1e6 s
    ahead = messages.setpoint_msg(_fuzz._time(now_ns + 2 * _fuzz.S), q, z, z)  # 1: a clock 2 s ahead
    thumb = q.copy()
    thumb[7] = 40.0  # 4: the thumb at 40 rad
    arm = q.copy()
    arm[2] = 1e308  # 4: arm_joint_3 at 1e308
    w = [_wrench(now_ns, f) for f in (1e200, 1e4, 1e308)]  # 3: absurd tip wrenches
    goal = messages.setpoint_msg(Time(), q[:1], z[:1], z[:1], names=["arm_joint_1"])  # 5: 0.71 rad in 1 ms
    goal.points[0].positions = [float(q[0] + 0.71)]
    goal.points[0].velocities, goal.points[0].accelerations = [], []
    goal.points[0].time_from_start.nanosec = 1_000_000
    return [("setpoint", future), ("setpoint", ahead), ("setpoint", messages.setpoint_msg(_fuzz._time(now_ns), thumb,
                                                                                          z, z)),
            ("setpoint", messages.setpoint_msg(_fuzz._time(now_ns), arm, z, z)),
            ("states", messages.joint_state_msg(_fuzz._time(now_ns + 10**6 * _fuzz.S), _fuzz.CONTROL_NAMES, q, z, z)),
            ("wrench1", w[0]), ("wrench2", w[1]), ("wrench3", w[2]),
            ("wrench1", _wrench(now_ns - 3600 * _fuzz.S, 1.0)),  # 3: a wrench stamped earlier
            ("goal", goal)]


def _wrench(ns, fx):
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Header

    m = WrenchStamped(header=Header(stamp=_fuzz._time(ns), frame_id="world"))
    m.wrench.force.x = float(fx)
    return m


KINDS = ["setpoint", "states", "command", "goal", "alt_setpoint", "alt_states"] + [f"wrench{d}" for d in range(1, 6)]


@st.composite
def burst(draw, now_ns):
    """A burst of messages on random topics, in random order."""
    out = []
    for _ in range(draw(st.integers(1, 10))):
        kind = draw(st.sampled_from(KINDS))
        if kind in ("setpoint", "alt_setpoint"):
            msg = draw(_fuzz.setpoint(now_ns))
        elif kind in ("states", "command", "alt_states"):
            msg = draw(_fuzz.joint_state(now_ns))
        elif kind == "goal":
            msg = draw(_fuzz.goal(now_ns))
        else:
            msg = draw(_fuzz.wrench(now_ns))
        out.append((kind, msg))
    return out


def test_topics_fuzzed_no_node_dies_nothing_absurd_published(suite, capfd):
    now = suite.now()

    @SETTINGS
    @given(burst(now))
    @example(_corpus(now))
    def run(msgs):
        for kind, msg in msgs:
            suite.send(kind, msg)
        suite.drain(20 + 4 * len(msgs))
        suite.check_outputs()

    run()
    suite.drain(50)
    suite.check_outputs()
    suite.alive()
    err = capfd.readouterr().err
    assert "Traceback" not in err and "internal error" not in err, err[-3000:]
    assert sum(suite.tried.values()) > EXAMPLES and set(suite.tried) >= set(KINDS), suite.tried
    # the messages reached the nodes: each took (accepted or refused) most of what was sent to it (not all:
    # a burst may overrun a subscription's depth of 10 before the executor turns to it)
    sent = suite.tried
    assert suite.kin.samples + suite.kin.refusals.total() >= 0.6 * sent["setpoint"], (sent, suite.kin.refusals.count)
    assert suite.hw.refusals.total() + suite.hw.applied > 0.6 * (sent["setpoint"] + sent["command"]) - 20
    assert suite.idyn.refusals.total() > 0.5 * sent["states"]
    assert suite.tg.refusals.count.get("goal", 0) + suite.tg.goals_accepted >= 0.6 * sent["goal"]
    assert suite.kin2.samples + suite.kin2.refusals.total() >= 0.6 * sent["alt_states"]
    assert suite.idyn2.samples + suite.idyn2.refusals.total() >= 0.6 * sent["alt_setpoint"]


def test_services_fuzzed_no_node_dies_and_it_answers_after(suite, capfd):
    @SETTINGS
    @given(st.lists(st.one_of(
        st.tuples(st.just("parameters"), st.sampled_from(sorted(suite.params)),
                  st.lists(_fuzz.parameter(), max_size=3)),
        st.tuples(st.just("change_state"), st.just(""), _fuzz.transition()),
        st.tuples(st.just("trigger"), st.sampled_from(["start", "stop", "reset"]), st.just(None)),
    ), min_size=1, max_size=6))
    @example([("change_state", "", Transition(id=Transition.TRANSITION_ACTIVATE)),  # 2: activate while active
              ("change_state", "", Transition(id=99)),  # 2: an unknown id
              ("change_state", "", Transition(label="bogus")),
              ("parameters", "/gen/trajectory_generator", [_int_param("rate", 500)]),  # 7: an integer for a double
              ("parameters", "/gen/trajectory_generator", [_int_param("no_such", 1)])])  # 7: an undeclared name
    def run(calls):
        for kind, target, arg in calls:
            if kind == "parameters":
                suite.request("set_parameters", suite.params[target], SetParameters.Request(parameters=arg))
            elif kind == "change_state":
                suite.request("change_state", suite.change, ChangeState.Request(transition=arg))
            else:
                suite.request(f"~/{target}", suite.triggers[target], Trigger.Request())
        suite.drain()
        suite.check_outputs()

    run()
    assert suite.hw.lifecycle_state in ("unconfigured", "inactive", "active")
    suite.alive()
    err = capfd.readouterr().err
    assert "Traceback" not in err and "internal error" not in err, err[-3000:]


def _int_param(name, value):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue

    return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value))


def test_the_corpus_cases_are_refused_with_their_reasons(suite):
    now = suite.now()
    for kind, msg in _corpus(now):
        suite.send(kind, msg)
    suite.drain(100)
    suite.check_outputs()
    kin = suite.kin.refusals.last.get("setpoint", "")
    assert kin, suite.kin.refusals.last
    assert suite.tg.refusals.count.get("goal", 0) == 1 and "no-load speed" in suite.tg.refusals.last["goal"]
    assert "max_tip_force" in " ".join(v for k, v in suite.idyn.refusals.last.items() if k.startswith("tip_wrench"))
    assert math.isfinite(suite.now())


@pytest.fixture
def bag_suite(ros, tmp_path):
    return _fuzz.BagSuite(ros, tmp_path)


BAG_SERVICES = ["recorder/pause", "recorder/resume", "recorder/is_paused", "recorder/split_bagfile",
                "player/pause", "player/resume", "player/toggle_paused", "player/is_paused", "player/get_rate",
                "player/play_next"]


@st.composite
def bag_action(draw, now_ns):
    """One input to the bag nodes: a message on a recorded topic, /clock, a seek, a service, a parameter set."""
    kind = draw(st.sampled_from([*_fuzz.BAG_TOPICS, "/clock", "seek", "service", "parameters"]))
    if kind == "/fz/states":
        return kind, draw(_fuzz.joint_state(now_ns))
    if kind == "/fz/setpoint":
        return kind, draw(_fuzz.setpoint(now_ns))
    if kind == "/fz/wrench":
        return kind, draw(_fuzz.wrench(now_ns))
    if kind == "/clock":
        from rosgraph_msgs.msg import Clock

        return kind, Clock(clock=draw(_fuzz.seek_time(now_ns)))
    if kind == "seek":
        return kind, draw(_fuzz.seek_time(now_ns))
    if kind == "service":
        return kind, draw(st.sampled_from(BAG_SERVICES))
    return kind, (draw(st.sampled_from(["/recorder", "/player", "/live_view"])),
                  draw(st.lists(_fuzz.bag_parameter(), max_size=3)))


def test_bag_nodes_fuzzed_recorder_player_live_view_go_on(bag_suite, capfd):
    suite = bag_suite
    now = suite.now()

    @SETTINGS
    @given(st.lists(bag_action(now), min_size=1, max_size=8))
    @example([("seek", Time(sec=-(2**31))), ("seek", Time(sec=2**31 - 1, nanosec=2**32 - 1)),
              ("/clock", _clock(Time(sec=-1))), ("/clock", _clock(Time(sec=2**31 - 1, nanosec=2**32 - 1))),
              ("parameters", ("/player", [_int_param("rate", 2)])),
              ("parameters", ("/player", [_double_param("rate", math.inf)])),
              ("parameters", ("/player", [_double_param("rate", 5e-324)])),
              *(("service", s) for s in BAG_SERVICES), ("service", "player/resume"), ("service", "player/play_next"),
              ("service", "recorder/pause"), ("/fz/states", messages.joint_state_msg(Time(), ["a"], [math.nan]))])
    def run(actions):
        for kind, arg in actions:
            if kind == "service":
                suite.request(kind + " " + arg, suite.services[arg], Trigger.Request())
            elif kind == "parameters":
                suite.request("set_parameters", suite.params[arg[0]], SetParameters.Request(parameters=arg[1]))
            else:
                suite.send(kind, arg)
        suite.drain(20 + 2 * len(actions))
        suite.check_outputs()

    run()
    suite.drain(50)
    took = suite.alive()
    err = capfd.readouterr().err
    assert "Traceback" not in err and "internal error" not in err, err[-3000:]
    assert set(suite.tried) >= {*_fuzz.BAG_TOPICS, "/clock", "seek", "set_parameters"}, suite.tried
    assert sum(1 for k in suite.tried if k.startswith("service ")) == len(BAG_SERVICES), suite.tried
    assert suite.rec.count + suite.rec.dropped > 0 and suite.live.forwarded > 0
    assert all(t <= 1.0 for t in took.values()), took


def _clock(t):
    from rosgraph_msgs.msg import Clock

    return Clock(clock=t)


def _double_param(name, value):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue

    return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))
