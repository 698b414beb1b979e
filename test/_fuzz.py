"""The fuzzing both the fuzz suite (test/test_fuzz_nodes.py) and bench/fuzz_nodes.py run: every node of
the suite in one private rclpy context, random messages of each subscribed topic's type and random
service requests, and the checks of what the nodes publish meanwhile.

The messages are drawn by hypothesis strategies: values including NaN, inf, -inf, 1e308 and
subnormals; random lengths; joint names that are the 13, a subset, a permutation, repeated, or
random text; stamps random, zero, far future and far past, or near the receiver's now; in random
order across topics. Lifecycle requests exclude the shutdown transitions (a finalized node stays
finalized by design; test_robustness covers it), parameter sets are random names, types and values
and are undone after a run, so that "normal input gives normal output again" is a fair check."""
from __future__ import annotations

import math
import time

import numpy as np
from hypothesis import strategies as st
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Float64, Header
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from handarm_ros.core import load_model
from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.nodes import messages
from handarm_ros.nodes.qos import (ACTUATOR_EFFORTS, ACTUATOR_STATES, DIAGNOSTICS_TOPIC, JOINT_REACTIONS, JOINT_STATES,
                                   POINT_STATES, ROBOT_JOINT_COMMAND, ROBOT_JOINT_STATES, SETPOINT, STREAM, TIP_WRENCH)

MODEL = load_model()
RANGES = MODEL.admissible_ranges
PAD = 0.01 * (RANGES[:, 1] - RANGES[:, 0])  # the nodes' default range_tolerance
S = 1_000_000_000

# --------------------------------------------------------------------------- strategies

NASTY = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0, -0.0, 1e200, 40.0])
FLOATS = st.one_of(NASTY, st.floats(allow_nan=True, allow_infinity=True), st.floats(-3.5, 3.5),
                   st.floats(-0.05, 0.05))


def floats(n=None):
    return st.lists(FLOATS, min_size=0 if n is None else n, max_size=16 if n is None else n)


def names():
    return st.one_of(
        st.just(list(CONTROL_NAMES)), st.just(list(CONTROL_NAMES)), st.just(list(CONTROL_NAMES)),
        st.permutations(list(CONTROL_NAMES)),
        st.lists(st.sampled_from(CONTROL_NAMES), max_size=15),  # subsets, repeats
        st.lists(st.text(max_size=12), max_size=14),
    )


def stamps(now_ns: int):
    offsets = st.one_of(st.just(0), st.integers(-10 * S, 10 * S), st.integers(0, S // 100), st.integers(0, S // 100),
                        st.sampled_from([2 * S, 10**6 * S, -3600 * S]))
    near = offsets.map(lambda d: _time(now_ns + d))
    raw = st.builds(Time, sec=st.integers(-(2**31), 2**31 - 1), nanosec=st.integers(0, 2**32 - 1))
    return st.one_of(near, near, raw, st.just(Time()))


def _time(ns: int) -> Time:
    ns = max(ns, 0)
    return Time(sec=min(ns // S, 2**31 - 1), nanosec=ns % S)


def _plausible(draw, n):
    """Mostly good values with a few bad ones: the paths past the first check get exercised too."""
    if draw(st.booleans()):
        return draw(floats(n))
    mid = RANGES.mean(axis=1)
    out = [float(x) for x in mid]
    for i in draw(st.lists(st.integers(0, 12), max_size=3)):
        out[i] = draw(FLOATS)
    return out


@st.composite
def setpoint(draw, now_ns):
    nm = draw(names())
    n = draw(st.sampled_from([len(nm)] * 4 + [-1]))
    n = draw(st.integers(0, 15)) if n < 0 else n
    pts = []
    for _ in range(draw(st.sampled_from([1, 1, 1, 0, 2]))):
        pts.append(JointTrajectoryPoint(positions=_plausible(draw, n) if n == 13 else draw(floats(n)),
                                        velocities=draw(st.one_of(st.just([]), floats(n))),
                                        accelerations=draw(st.one_of(st.just([]), floats(n)))))
    return JointTrajectory(header=Header(stamp=draw(stamps(now_ns))), joint_names=nm, points=pts)


@st.composite
def joint_state(draw, now_ns):
    nm = draw(names())
    n = draw(st.sampled_from([len(nm)] * 4 + [-1]))
    n = draw(st.integers(0, 15)) if n < 0 else n
    field = st.one_of(st.just([]), floats(n))
    return JointState(header=Header(stamp=draw(stamps(now_ns))), name=nm,
                      position=_plausible(draw, n) if n == 13 else draw(field),
                      velocity=draw(field), effort=draw(field))


@st.composite
def wrench(draw, now_ns):
    m = WrenchStamped(header=Header(stamp=draw(stamps(now_ns)),
                                    frame_id=draw(st.sampled_from(["", "world", "base", "ü"]))))
    v = [draw(st.one_of(FLOATS, st.floats(-20, 20))) for _ in range(6)]
    m.wrench.force.x, m.wrench.force.y, m.wrench.force.z, m.wrench.torque.x, m.wrench.torque.y, \
        m.wrench.torque.z = v
    return m


@st.composite
def goal(draw, now_ns):
    nm = draw(names())
    pts = []
    for _ in range(draw(st.integers(0, 3))):
        k = len(nm) if draw(st.booleans()) else draw(st.integers(0, 15))
        t = draw(st.one_of(st.floats(-1, 5), NASTY))
        sec = int(t) if math.isfinite(t) and abs(t) < 2**30 else 0
        pts.append(JointTrajectoryPoint(positions=draw(floats(k)), velocities=draw(st.one_of(st.just([]), floats(k))),
                                        time_from_start=Duration(sec=max(min(sec, 2**31 - 1), -(2**31)),
                                                                 nanosec=draw(st.integers(0, 2**32 - 1)))))
    return JointTrajectory(header=Header(stamp=draw(stamps(now_ns))), joint_names=nm, points=pts)


PARAM_NAMES = ["rate", "max_lead", "range_tolerance", "accel_cutoff_hz", "tip_wrench_timeout", "max_tip_force",
               "gravity", "payload.mass", "frame_id", "goal_law", "servo_voltage", "noise.position_std",
               "fault.stall", "latency", "trail_length", "marker_rate", "no_such", "", "tip_force.finger_2"]


@st.composite
def parameter(draw):
    kind = draw(st.sampled_from(["int", "double", "string", "bool", "doubles", "strings", "none"]))
    v = ParameterValue()
    if kind == "int":
        v.type, v.integer_value = ParameterType.PARAMETER_INTEGER, draw(st.integers(-(2**63), 2**63 - 1))
    elif kind == "double":
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, draw(FLOATS)
    elif kind == "string":
        v.type, v.string_value = ParameterType.PARAMETER_STRING, draw(st.text(max_size=8))
    elif kind == "bool":
        v.type, v.bool_value = ParameterType.PARAMETER_BOOL, draw(st.booleans())
    elif kind == "doubles":
        v.type, v.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, draw(floats())
    elif kind == "strings":
        v.type, v.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, draw(
            st.lists(st.one_of(st.sampled_from(CONTROL_NAMES), st.text(max_size=5)), max_size=3))
    return ParameterMsg(name=draw(st.one_of(st.sampled_from(PARAM_NAMES), st.text(max_size=10))), value=v)


@st.composite
def transition(draw):
    ids = st.sampled_from([Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_CLEANUP,
                           Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_DEACTIVATE, 0, 8, 99, 255])
    labels = st.sampled_from(["", "configure", "activate", "deactivate", "cleanup", "bogus", "ACTIVATE"])
    return Transition(id=draw(ids), label=draw(labels))


# --------------------------------------------------------------------------- the suite under fuzz


class Suite:
    """The nodes of the suite on ``ros`` (test/_ros.Ros), the fuzzers' publishers and clients, and
    collectors of everything the nodes publish."""

    def __init__(self, ros):
        from handarm_ros.nodes.hardware_sim import HardwareSimNode
        from handarm_ros.nodes.inverse_dynamics import InverseDynamicsNode
        from handarm_ros.nodes.kinematics import KinematicsNode
        from handarm_ros.nodes.trajectory_generator import TrajectoryGeneratorNode
        from handarm_ros.nodes.vibration_monitor import VibrationMonitorNode

        self.ros = ros
        ctx = ros.context
        P = Parameter
        # the generator in a namespace of its own: its set-points are told apart from the fuzzer's
        self.tg = ros.add(TrajectoryGeneratorNode(context=ctx, namespace="gen",
                                                  parameter_overrides=[P("autostart", value=False)]))
        self.hw = ros.add(HardwareSimNode(context=ctx, parameter_overrides=[P("rate", value=100.0)]))
        self.kin = ros.add(KinematicsNode(context=ctx, parameter_overrides=[P("marker_rate", value=0.0)]))
        self.idyn = ros.add(InverseDynamicsNode(context=ctx, parameter_overrides=[P("source", value="measured")]))
        self.vib = ros.add(VibrationMonitorNode(context=ctx))
        # the other source of each: kinematics on measured states, inverse_dynamics on set-points
        self.kin2 = ros.add(KinematicsNode(context=ctx, namespace="alt", parameter_overrides=[
            P("marker_rate", value=0.0), P("source", value="measured")]))
        self.idyn2 = ros.add(InverseDynamicsNode(context=ctx, namespace="alt"))
        self.nodes = [self.tg, self.hw, self.kin, self.idyn, self.vib, self.kin2, self.idyn2]
        self.saved = {n.get_fully_qualified_name(): {name: n.get_parameter(name) for name in n._parameters}
                      for n in self.nodes}
        h = ros.helper
        self.pubs = {
            "setpoint": h.create_publisher(JointTrajectory, SETPOINT, STREAM),
            "states": h.create_publisher(JointState, ACTUATOR_STATES, STREAM),
            "command": h.create_publisher(JointState, ROBOT_JOINT_COMMAND, STREAM),
            "goal": h.create_publisher(JointTrajectory, "/gen/trajectory_generator/goal", STREAM),
            "alt_setpoint": h.create_publisher(JointTrajectory, "/alt/" + SETPOINT, STREAM),
            "alt_states": h.create_publisher(JointState, "/alt/" + ACTUATOR_STATES, STREAM),
            **{f"wrench{d}": h.create_publisher(WrenchStamped, TIP_WRENCH.format(d), STREAM)
               for d in range(1, 6)},
        }
        self.params = {n.get_fully_qualified_name(): h.create_client(
            SetParameters, f"{n.get_fully_qualified_name()}/set_parameters") for n in self.nodes}
        self.triggers = {s: h.create_client(Trigger, f"/gen/trajectory_generator/{s}")
                         for s in ("start", "stop", "reset")}
        self.change = h.create_client(ChangeState, "/hardware_sim/change_state")
        self.get_state = h.create_client(GetState, "/hardware_sim/get_state")
        self.out = {k: ros.collect(t, topic, STREAM) for k, (t, topic) in {
            "setpoints": (JointTrajectory, "/gen/" + SETPOINT),
            "states": (JointState, ROBOT_JOINT_STATES),  # hardware_sim's mirror: only it publishes there
            "joints": (JointState, JOINT_STATES), "points": (PointCloud2, POINT_STATES),
            "efforts": (JointState, ACTUATOR_EFFORTS), "reactions": (PointCloud2, JOINT_REACTIONS),
            "frequency": (Float64, "handarm/vibration/frequency"),
            "joints2": (JointState, "/alt/" + JOINT_STATES),
            "efforts2": (JointState, "/alt/" + ACTUATOR_EFFORTS),
            "diagnostics": (DiagnosticArray, DIAGNOSTICS_TOPIC)}.items()}
        ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in self.pubs.values())
                       and all(c.service_is_ready() for c in (*self.params.values(), *self.triggers.values(),
                                                              self.change, self.get_state)), 20, "discovery")
        self.tried: dict[str, int] = {}

    def now(self) -> int:
        return self.kin.get_clock().now().nanoseconds

    def send(self, kind: str, msg) -> None:
        self.tried[kind] = self.tried.get(kind, 0) + 1
        self.pubs[kind].publish(msg)

    def request(self, kind: str, client, req) -> None:
        """A service request, answered within a deadline (a node that does not answer is a failure)."""
        self.tried[kind] = self.tried.get(kind, 0) + 1
        fut = client.call_async(req)
        self.ros.spin_until(fut.done, 10, f"the answer to {kind}")
        assert fut.exception() is None, fut.exception()

    def drain(self, n: int = 20) -> None:
        """Let the nodes take what was sent (a bounded number of executor turns)."""
        for _ in range(n):
            self.ros.executor.spin_once(timeout_sec=0.001)

    def restore(self) -> None:
        """Undo the parameter sets and bring hardware_sim back to active, as an operator would."""
        for n in self.nodes:
            saved = self.saved[n.get_fully_qualified_name()]
            back = [p for name, p in saved.items() if n.get_parameter(name).value != p.value
                    and not n.describe_parameter(name).read_only]
            for p in back:
                n.set_parameters([p])
        hw = self.hw
        if hw.lifecycle_state == "unconfigured":
            hw.trigger_configure()
        if hw.lifecycle_state == "inactive":
            hw.trigger_activate()

    def check_outputs(self) -> None:
        """Nothing non-finite or out of range was published; empties the collectors."""
        for m in self.out["setpoints"]:
            q = np.asarray(m.points[0].positions)
            assert np.all(np.isfinite(m.points[0].positions + m.points[0].velocities + m.points[0].accelerations))
            assert np.all((q >= RANGES[:, 0] - 1e-9) & (q <= RANGES[:, 1] + 1e-9)), q
        for key in ("states", "efforts", "efforts2"):
            for m in self.out[key]:
                assert list(m.name) == list(CONTROL_NAMES), m
                assert np.all(np.isfinite(np.asarray([*m.position, *m.velocity, *m.effort]))), m
                q = np.asarray(m.position)
                assert np.all((q >= RANGES[:, 0] - PAD) & (q <= RANGES[:, 1] + PAD)), (key, q)
        for m in self.out["joints"] + self.out["joints2"]:
            assert np.all(np.isfinite(np.asarray([*m.position, *m.velocity]))), m
        for key in ("points", "reactions"):
            for m in self.out[key]:
                assert np.all(np.isfinite(messages.read_cloud(m)[1]))
        for m in self.out["frequency"]:  # NaN is documented: no peak in the window (yet)
            assert math.isnan(m.data) or (math.isfinite(m.data) and m.data >= 0.0), m
        for v in self.out.values():
            v.clear()

    def alive(self) -> dict[str, float]:
        """Normal input gives normal output again within 1 s: set-points and states stamped now, sent
        at 20 Hz as a publisher would, reach kinematics, hardware_sim and the /alt pair;
        hardware_sim's states reach inverse_dynamics; the generator answers ~/start and publishes.

        Measured by the nodes' own stamps, fairly on a loaded machine: the outputs of kinematics
        and the /alt pair carry the stamp of the input they were computed from, which is taken by
        the stamp rule at the latest on the third normal input (the previous accepted stamp may be up
        to ``max_lead`` ahead: the third in-order earlier stamp re-anchors); the generator's
        set-points, hardware_sim's states and the efforts computed from them carry the nodes' own
        clock. Each of those stamps is at most 1 s after the fuzzing stopped. Delivery to this test's
        collectors has a deadline of 10 s: the claim is the nodes' reaction, not the test
        executor's. Returns each reaction (s)."""
        self.restore()
        for v in self.out.values():
            v.clear()
        q = RANGES.mean(axis=1)
        z = np.zeros(13)
        t_stop = self.now()
        sent: list[int] = []
        ns = messages.stamp_to_ns
        fut = self.triggers["start"].call_async(Trigger.Request())

        def after(key):
            return [ns(m.header.stamp) for m in self.out[key] if ns(m.header.stamp) >= t_stop]

        keys = ("joints", "joints2", "efforts2", "setpoints", "efforts")

        def done():
            if all(after(k) for k in keys) and fut.done():
                return True
            now = self.now()
            if not sent or now - sent[-1] >= S // 20:
                stamp = _time(now)
                sent.append(ns(stamp))
                self.pubs["setpoint"].publish(messages.setpoint_msg(stamp, q, z, z))
                self.pubs["alt_setpoint"].publish(messages.setpoint_msg(stamp, q, z, z))
                self.pubs["alt_states"].publish(messages.joint_state_msg(stamp, CONTROL_NAMES, q, z, z))
            return False

        self.ros.spin_until(done, 10.0, "normal output after the fuzzing")
        assert fut.result().message  # answered (success depends on the state the fuzzing left it in)
        for key in ("joints", "joints2", "efforts2"):  # computed from one of the first three normal inputs
            assert min(after(key)) in sent[:3], (key, [(t - t_stop) * 1e-9 for t in sent[:4]],
                                                 (min(after(key)) - t_stop) * 1e-9)
        took = {k: (min(after(k)) - t_stop) * 1e-9 for k in keys}
        assert all(t <= 1.0 for t in took.values()), took
        self.check_outputs()
        self.triggers["stop"].call_async(Trigger.Request())
        return took


# --------------------------------------------------------------------------- the bag nodes under fuzz

BAG_TOPICS = {"/fz/states": JointState, "/fz/setpoint": JointTrajectory, "/fz/wrench": WrenchStamped}
PLAYED = "/fz/played"  # where the player plays the bag's one topic
BAG_LEN = 50


def numbered(i: int) -> JointState:
    """The i-th message of the bag the player plays: finite, told apart by position[0]."""
    return messages.joint_state_msg(messages.ns_to_stamp(10**9 + i), ["a", "b"], position=[float(i), -1.0])


def write_bag(path) -> None:
    from rclpy.serialization import serialize_message

    from handarm_ros.bags import BagWriter

    with BagWriter(path) as w:
        tid = w.add_topic("/fz/bag_states", "sensor_msgs/msg/JointState")
        for i in range(BAG_LEN):
            w.write(tid, 10**9 + i * 10_000_000, serialize_message(numbered(i)))


@st.composite
def seek_time(draw, now_ns):
    """Times to seek to: in the bag, before it, after it, absurd."""
    inside = st.integers(0, BAG_LEN * 10_000_000).map(lambda d: _time(10**9 + d))
    return draw(st.one_of(inside, stamps(now_ns), st.just(Time(sec=-(2**31))), st.just(Time(sec=2**31 - 1,
                                                                                              nanosec=2**32 - 1))))


BAG_PARAM_NAMES = ["rate", "discovery_period", "flush_period", "max_bag_size", "topics", "bag", "loop", "port",
                   "no_such", ""]


@st.composite
def bag_parameter(draw):
    p = draw(parameter())
    if draw(st.booleans()):
        p.name = draw(st.sampled_from(BAG_PARAM_NAMES))
    return p


class BagSuite:
    """recorder (recording the suite's types on /fz/...), player (a small bag, looping, played on
    /fz/played) and live_view (every topic) on ``ros``, the fuzzers' publishers and clients, and the
    player's output."""

    def __init__(self, ros, tmp):
        from rosgraph_msgs.msg import Clock

        from handarm_ros.nodes.live_view import LiveView
        from handarm_ros.nodes.player import Player
        from handarm_ros.nodes.recorder import Recorder

        self.ros = ros
        ctx = ros.context
        P = Parameter
        write_bag(tmp / "bag")
        self.rec = ros.add(Recorder(context=ctx, parameter_overrides=[
            P("output", value=str(tmp / "rec")), P("discovery_period", value=0.05),
            P("topics", value=sorted(BAG_TOPICS))]))
        self.player = ros.add(Player(context=ctx, parameter_overrides=[
            P("bag", value=str(tmp / "bag")), P("loop", value=True), P("start_paused", value=True),
            P("remap", value=[f"/fz/bag_states:={PLAYED}"])]))
        self.live = ros.add(LiveView(context=ctx, parameter_overrides=[P("port", value=0),
                                                                        P("discovery_period", value=0.05)]))
        self.nodes = [self.rec, self.player, self.live]
        self.saved = {n.get_fully_qualified_name(): {name: n.get_parameter(name) for name in n._parameters}
                      for n in self.nodes}
        h = ros.helper
        self.pubs = {t: h.create_publisher(cls, t, STREAM) for t, cls in BAG_TOPICS.items()}
        self.pubs["/clock"] = h.create_publisher(Clock, "/clock", STREAM)
        self.pubs["seek"] = h.create_publisher(Time, "/player/seek", 10)
        self.params = {n.get_fully_qualified_name(): h.create_client(
            SetParameters, f"{n.get_fully_qualified_name()}/set_parameters") for n in self.nodes}
        self.services = {f"{node}/{s}": h.create_client(Trigger, f"/{node}/{s}") for node, names in (
            ("recorder", ("pause", "resume", "is_paused", "split_bagfile")),
            ("player", ("pause", "resume", "toggle_paused", "is_paused", "get_rate", "play_next"))) for s in names}
        self.played = ros.collect(JointState, PLAYED, 100)
        ros.spin_until(lambda: len(self.rec.subs) == len(BAG_TOPICS)
                       and all(t in self.live.channels for t in BAG_TOPICS)
                       and all(p.get_subscription_count() > 0 for p in self.pubs.values())
                       and self.player.pubs["/fz/bag_states"].get_subscription_count() > 0
                       and all(c.service_is_ready() for c in (*self.params.values(), *self.services.values())),
                       20, "discovery")
        self.tried: dict[str, int] = {}

    def now(self) -> int:
        return self.rec.get_clock().now().nanoseconds

    def send(self, kind: str, msg) -> None:
        self.tried[kind] = self.tried.get(kind, 0) + 1
        self.pubs[kind].publish(msg)

    request = Suite.request
    drain = Suite.drain

    def restore(self) -> None:
        for n in self.nodes:
            saved = self.saved[n.get_fully_qualified_name()]
            for name, p in saved.items():
                if n.get_parameter(name).value != p.value and not n.describe_parameter(name).read_only:
                    n.set_parameters([p])

    def check_outputs(self) -> None:
        """The player published only what the bag holds (finite, as the bag is)."""
        for m in self.played:
            i = m.position[0] if m.position else math.nan
            assert math.isfinite(i) and 0 <= i < BAG_LEN and m == numbered(int(i)), m
        self.played.clear()
        assert self.player.error is None and not self.player.done, self.player.error

    def alive(self) -> dict[str, float]:
        """Normal input gives normal output again within 1 s: a message on a recorded topic is
        recorded (and forwarded by live_view); the player pauses, plays on resume and pauses again on
        request; live_view's WebSocket server still accepts a client. Returns each reaction (s),
        from the request to the node's own action (the recorder's write, the player's publish), not
        to this test's collector, which a loaded machine may delay."""
        self.restore()
        self.check_outputs()
        took = {}
        ros = self.ros
        for c in ("recorder/resume", "player/pause"):
            ros.call(self.services[c], Trigger.Request())
        acted = _ActionTimes(self.rec.writer, "write", self.player.pubs["/fz/bag_states"], "publish")
        try:
            count, forwarded = self.rec.count, self.live.forwarded
            t0 = time.monotonic()
            self.pubs["/fz/states"].publish(numbered(7))
            ros.spin_until(lambda: self.rec.count > count and self.live.forwarded > forwarded, 10,
                           "a normal message recorded and forwarded")
            took["recorder"] = acted.first(0) - t0
            assert ros.call(self.services["player/is_paused"], Trigger.Request()).success
            self.played.clear()
            fut = self.services["player/resume"].call_async(Trigger.Request())
            t0 = time.monotonic()
            ros.spin_until(lambda: fut.done() and bool(self.played), 10, "the player to play on resume")
            took["player"] = acted.first(1) - t0
        finally:
            acted.undo()
        ros.call(self.services["player/pause"], Trigger.Request())
        assert ros.call(self.services["player/is_paused"], Trigger.Request()).success
        self.check_outputs()
        from websockets.sync.client import connect

        with connect(f"ws://127.0.0.1:{self.live.port}", subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
            assert '"serverInfo"' in ws.recv(timeout=10)
        return took


class _ActionTimes:
    """The monotonic times of calls of ``obj.method`` for each (obj, method) pair given, until undo()."""

    def __init__(self, *pairs):
        self.pairs = list(zip(pairs[::2], pairs[1::2], strict=True))
        self.times: list[list[float]] = [[] for _ in self.pairs]
        for (obj, name), times in zip(self.pairs, self.times, strict=True):
            inner = getattr(obj, name)

            def wrapped(*a, _inner=inner, _times=times, **kw):
                _times.append(time.monotonic())
                return _inner(*a, **kw)

            setattr(obj, name, wrapped)

    def first(self, i: int) -> float:
        assert self.times[i], "no action"
        return self.times[i][0]

    def undo(self) -> None:
        for obj, name in self.pairs:
            if name in vars(obj):
                delattr(obj, name)
