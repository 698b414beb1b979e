"""The hot inputs read from their CDR bytes (raw subscriptions, messages.RawReader) give exactly what the
message path gives: the same arrays and stamps to compute, the same refusals with the same reasons, for
the canonical layout (read from the bytes) and for everything else (deserialized, then the message path).

Real rclpy on a private context: the blobs are what a raw subscription receives of messages published
as objects, and of bytes published as they are (truncated, corrupted). The nodes under test take them
by direct calls of their raw and their message callbacks, one node per path, in the same order."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from _ros import params
from handarm_ros.core import load_motion
from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.nodes import messages
from handarm_ros.nodes.hardware_sim import HardwareSimNode
from handarm_ros.nodes.inverse_dynamics import InverseDynamicsNode
from handarm_ros.nodes.kinematics import KinematicsNode

Q, QD, QDD = (x[2] for x in load_motion().evaluate(np.linspace(0.0, 0.8, 5)))
MS = 1_000_000
SHUFFLE = [CONTROL_NAMES[i] for i in (3, 0, 12, 5, 1, 2, 4, 6, 7, 8, 9, 10, 11)]
ORDER = [CONTROL_NAMES.index(n) for n in SHUFFLE]


def _sp(ns, q=Q, qd=QD, qdd=QDD, names=CONTROL_NAMES, frame_id=""):
    return messages.setpoint_msg(messages.ns_to_stamp(ns), q, qd, qdd, names, frame_id)


def _state(ns, q=Q, qd=QD, names=CONTROL_NAMES, effort=None):
    return messages.joint_state_msg(messages.ns_to_stamp(ns), names, q, qd, np.zeros(len(names)) if effort is None
                                    else effort)


def _wire(ros, msg_type, items):
    """The blobs a raw subscription receives of ``items`` (message objects, or bytes published as they are)."""
    topic = "raw_inputs_wire"
    got: list[bytes] = []
    ros.helper.create_subscription(msg_type, topic, got.append, 1000, raw=True)
    pub = ros.helper.create_publisher(msg_type, topic, 1000)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, "the raw subscription")
    for m in items:
        pub.publish(m)
    ros.spin_until(lambda: len(got) == len(items), 10, "every blob")
    return got


def _bad_bytes(blob: bytes) -> list[bytes]:
    """Bytes no rmw serializes: cut short, cut very short, a names' length corrupted, big-endian
    encapsulation of little-endian data, nothing but the encapsulation."""
    corrupt = bytearray(blob)
    corrupt[12:16] = (2**31).to_bytes(4, "little")  # the frame_id's length: far beyond the message
    return [blob[:-9], blob[:10], bytes(corrupt), b"\x00\x00" + blob[2:], blob[:4]]


class Recorder:
    """Everything one input path hands on: each compute call (stamp, q, qd, qdd) and each refusal."""

    def __init__(self, node):
        self.calls: list[tuple] = []
        self.refusals: list[tuple[str, str]] = []
        inp = node.input
        compute, refuse = inp._compute, inp.refuse

        def rec_compute(stamp, q, qd, qdd):
            self.calls.append(((stamp.sec, stamp.nanosec), q.copy(), qd.copy(), qdd.copy()))
            return compute(stamp, q, qd, qdd)

        def rec_refuse(kind, reason):
            self.refusals.append((kind, reason))
            refuse(kind, reason)

        inp._compute, inp.refuse = rec_compute, rec_refuse

    def events(self):
        return self.calls, self.refusals


def _same(a: Recorder, b: Recorder) -> None:
    ca, ra = a.events()
    cb, rb = b.events()
    assert ra == rb
    assert len(ca) == len(cb)
    for x, y in zip(ca, cb, strict=True):
        assert x[0] == y[0]
        for u, v in zip(x[1:], y[1:], strict=True):
            assert u.tobytes() == v.tobytes()  # bit for bit


def _setpoints(now):
    t = [now - 500 * MS + k * MS for k in range(40)]
    nan = Q.copy()
    nan[4] = np.nan
    far = Q.copy()
    far[0] = 1e3
    pt = JointTrajectoryPoint(positions=messages.darray(Q), velocities=messages.darray(QD))
    two = _sp(t[9])
    two.points = [pt, pt]
    short = _sp(t[10])
    short.points[0].velocities = messages.darray(QD[:12])
    empty = _sp(t[11])
    empty.points[0].velocities = messages.darray(())
    effort = _sp(t[12])
    effort.points[0].effort = messages.darray(QD)
    late = _sp(t[13])
    late.points[0].time_from_start.nanosec = 5
    return [
        _sp(t[0]), _sp(t[1]),                               # canonical: from the bytes
        _sp(t[2], frame_id="world"),                        # another frame: deserialized, accepted
        _sp(t[3], Q[ORDER], QD[ORDER], QDD[ORDER], SHUFFLE),  # shuffled names: deserialized, accepted
        _sp(t[4], Q[ORDER], QD[ORDER], QDD[ORDER], SHUFFLE),  # then those names from the bytes
        _sp(t[5]),                                          # back to the canonical order
        _sp(t[6], nan),                                     # NaN: the layout, refused with its reason
        _sp(t[7], far),                                     # out of range
        _sp(t[7] - 100 * MS),                               # stamp behind
        two, short, empty, effort, late,
        _sp(t[14], qd=QD * 1e6),                            # too fast
        _sp(t[15]),
    ]


def _feed_both(blobs, on_raw, on_msg, typ, raw):
    """Each blob to the raw path and, deserialized, to the message path; per blob, whether the raw path
    read it from its bytes (else it deserialized it)."""
    taken = []
    for blob in blobs:
        before = raw.input.from_bytes
        on_raw(blob)
        taken.append(raw.input.from_bytes > before)
        on_msg(deserialize_message(blob, typ))
    return taken


@pytest.mark.parametrize("node_cls", [KinematicsNode, InverseDynamicsNode])
def test_setpoints_from_bytes_as_from_messages(ros, node_cls):
    raw = node_cls("raw_path", context=ros.context, parameter_overrides=params(marker_rate=0.0)
                   if node_cls is KinematicsNode else [])
    msg = node_cls("msg_path", context=ros.context, parameter_overrides=params(marker_rate=0.0)
                   if node_cls is KinematicsNode else [])
    ros.nodes += [raw, msg]  # closed with the fixture; not spun: the test calls their callbacks
    ra, rb = Recorder(raw), Recorder(msg)
    items = _setpoints(raw.get_clock().now().nanoseconds)
    blobs = _wire(ros, JointTrajectory, items)
    ours = messages.SetpointOut().fill(items[0].header.stamp, Q, QD, QDD)  # what the generator sends
    assert len(blobs[0]) == len(ours) and messages.setpoint_reader().take(ours)  # (their padding may differ)
    taken = _feed_both(blobs, raw.input._on_setpoint_raw, msg.input._on_setpoint, JointTrajectory, raw)
    _same(ra, rb)
    assert len(ra.calls) == 10 and len(ra.refusals) == 6, ra.refusals
    # read from the bytes: the canonical ones, the shuffled names once accepted, NaN and out of range
    # (the layout: then gather refuses and the message path gives the reason), the stamp behind
    assert taken == [True, True, False, False, True, False, True, True, True,
                     False, False, False, False, False, True, True]
    reasons = [r for _, r in ra.refusals]
    assert "not finite" in reasons[0] or "nan" in reasons[0].lower(), reasons[0]

    # bytes no message has: one refusal each, a one-line reason, no traceback
    bad = _wire(ros, JointTrajectory, _bad_bytes(blobs[0]))
    n = len(ra.refusals)
    for blob in bad:
        raw.input._on_setpoint_raw(blob)
    new = ra.refusals[n:]
    assert len(new) == len(bad) and len(ra.calls) == 10
    for kind, reason in new:
        assert kind == "setpoint" and "\n" not in reason and "not a JointTrajectory" in reason, reason
    assert raw.input.refusals.total() == msg.input.refusals.total() + len(bad)


def _states(now):
    t = [now - 500 * MS + k * MS for k in range(40)]
    nan = QD.copy()
    nan[2] = np.inf
    return [
        _state(t[0]), _state(t[1], Q + 1e-4, QD + 1e-3),         # canonical
        _state(t[2], Q + 2e-4, QD + 2e-3, effort=np.zeros(0)),  # no efforts: deserialized
        _state(t[3], (Q + 3e-4)[ORDER], (QD + 3e-3)[ORDER], SHUFFLE),
        _state(t[4], (Q + 4e-4)[ORDER], (QD + 4e-3)[ORDER], SHUFFLE),
        _state(t[5], Q + 5e-4, QD + 5e-3),
        _state(t[6], Q, nan),                                   # not finite
        _state(t[5], Q + 6e-4, QD),                             # the last one's stamp again: refused (strict)
        _state(t[7], Q + 7e-4, QD * 1e6),                       # too fast
        _state(t[8], Q + 8e-4, QD + 8e-3, effort=np.full(13, np.nan)),  # efforts are not read
        _state(t[9], Q[:12], QD[:12], CONTROL_NAMES[:12]),      # 12 names
    ]


@pytest.mark.parametrize("node_cls", [KinematicsNode, InverseDynamicsNode])
def test_measured_states_from_bytes_as_from_messages(ros, node_cls):
    over = params(source="measured", **({"marker_rate": 0.0} if node_cls is KinematicsNode else {}))
    raw = node_cls("raw_path", context=ros.context, parameter_overrides=over)
    msg = node_cls("msg_path", context=ros.context, parameter_overrides=over)
    ros.nodes += [raw, msg]
    ra, rb = Recorder(raw), Recorder(msg)
    blobs = _wire(ros, JointState, _states(raw.get_clock().now().nanoseconds))
    taken = _feed_both(blobs, raw.input._on_state_raw, msg.input._on_state, JointState, raw)
    _same(ra, rb)
    assert len(ra.calls) == 7 and len(ra.refusals) == 4, ra.refusals
    assert taken == [True, True, False, False, True, False, True, True, True, True, False]
    bad = _wire(ros, JointState, _bad_bytes(blobs[0]))
    for blob in bad:
        raw.input._on_state_raw(blob)
    assert len(ra.refusals) == 4 + len(bad) and all("not a JointState" in r for _, r in ra.refusals[4:])


def test_hardware_sim_setpoints_from_bytes_as_from_messages(ros):
    nodes = [HardwareSimNode(f"hw_{k}", context=ros.context, parameter_overrides=params(publish_clock=False))
             for k in ("raw", "msg")]
    ros.nodes += nodes
    got: list[list] = [[], []]
    for node, out in zip(nodes, got, strict=True):
        def queue(source, ns, mode, values, mask, qdd=None, out=out):
            out.append(("queued", source, ns, mode, values.tobytes(), mask.tobytes(),
                        None if qdd is None else qdd.tobytes()))

        def refuse(kind, reason, out=out):
            out.append(("refused", kind, reason))

        node._queue_command, node._refuse = queue, refuse
    raw, msg = nodes
    items = _setpoints(raw._sim_ns())
    blobs = _wire(ros, JointTrajectory, items)
    taken = []
    for blob in blobs:
        reader = raw._sp_reader
        before = reader.taken
        raw._on_setpoint_raw(blob)
        taken.append(reader.taken > before or (raw._sp_reader is not reader and raw._sp_reader.taken > 0))
        msg._on_setpoint(deserialize_message(blob, JointTrajectory))
    assert got[0] == got[1]
    # refused: NaN, two points, 12 velocities (out of range is clamped; rates are not checked; a stamp
    # already past is applied at once)
    assert [g[0] for g in got[0]].count("refused") == 3, got[0]
    assert taken[:2] == [True, True] and taken[2:4] == [False, False] and taken[4] is True
    bad = _wire(ros, JointTrajectory, _bad_bytes(blobs[0]))
    n = len(got[0])
    for blob in bad:
        raw._on_setpoint_raw(blob)
    assert [g[:2] for g in got[0][n:]] == [("refused", "setpoint")] * len(bad)


def test_reader_compares_fields_not_padding():
    stamp = messages.ns_to_stamp(1_700_000_000_123_456_789)
    blob = messages.SetpointOut().fill(stamp, Q, QD, QDD)
    reader = messages.setpoint_reader()
    assert reader.take(blob) and reader.stamp(blob) == (stamp.sec, stamp.nanosec)
    for v, x in zip(reader.views, (Q, QD, QDD), strict=True):
        assert v.tobytes() == np.asarray(x).tobytes() and v.ctypes.data % 8 == 0
    # the padding after the frame_id's NUL (bytes 17..19) is no field: rmw leaves it as its buffer held it
    padded = bytearray(blob)
    padded[17:20] = b"abc"
    assert reader.take(bytes(padded))
    for at in (0, 1, 12, 20, 30, len(blob) - 1):  # encapsulation, frame length, a name, time_from_start
        changed = bytearray(blob)
        changed[at] ^= 0x40
        assert not reader.take(bytes(changed)), at
    assert not reader.take(blob + b"\x00\x00\x00\x00")
    # a message object rmw serializes: the same bytes once its unwritten tail is cut
    sp = _sp(messages.stamp_to_ns(stamp))
    assert reader.take(serialize_message(sp)[:len(blob)])
    assert messages.header_stamp(blob) == (stamp.sec, stamp.nanosec)
    assert messages.header_stamp(b"\x00\x00" + blob[2:]) is None and messages.header_stamp(blob[:8]) is None


def test_live_node_reads_canonical_setpoints_from_bytes(ros):
    """Through the executor: the generator's bytes and a message object of the same layout are read from
    their bytes, a set-point in another frame is deserialized; all three give the same efforts."""
    node = ros.add(InverseDynamicsNode(context=ros.context))
    got = ros.collect(JointState, "handarm/actuator_efforts")
    pub = ros.helper.create_publisher(JointTrajectory, "handarm/setpoint", 10)
    ros.spin_until(lambda: pub.get_subscription_count() > 0 and node.efforts_pub.get_subscription_count() > 0, 10,
                   "discovery")
    now = node.get_clock().now().nanoseconds
    out = messages.SetpointOut()
    sent = [out.fill_ns(now - 3 * MS, Q, QD, QDD), _sp(now - 2 * MS), _sp(now - MS, frame_id="world")]
    counts = []
    for k, m in enumerate(sent):
        pub.publish(m)
        ros.spin_until(lambda k=k: len(got) > k, 10, f"efforts {k}")
        counts.append(node.input.from_bytes)
    assert counts == [1, 2, 2] and node.refusals.total() == 0
    assert [messages.stamp_to_ns(m.header.stamp) for m in got] == [now - 3 * MS, now - 2 * MS, now - MS]
    assert got[0].effort.tobytes() == got[1].effort.tobytes() == got[2].effort.tobytes()


@pytest.mark.parametrize("which", ["setpoint", "measured"])
def test_mutated_bytes_never_raise(ros, which):
    """Canonical blobs with random bytes changed, cut or appended: each one is taken (computed) or
    refused with a one-line reason, by the raw callback as by the message path where rclpy can
    deserialize it; never an exception."""
    rng = np.random.default_rng(7)
    over = params(source=which)
    raw = InverseDynamicsNode("raw_path", context=ros.context, parameter_overrides=over)
    msg = InverseDynamicsNode("msg_path", context=ros.context, parameter_overrides=over)
    ros.nodes += [raw, msg]
    ra, rb = Recorder(raw), Recorder(msg)
    now = raw.get_clock().now().nanoseconds
    typ = JointTrajectory if which == "setpoint" else JointState
    for k in range(300):
        ns = now - 400 * MS + k * MS
        blob = bytearray(messages.SetpointOut().fill_ns(ns, Q, QD, QDD) if which == "setpoint"
                         else messages.JointStateOut(CONTROL_NAMES).fill_ns(ns, Q, QD, np.zeros(13)))
        for _ in range(int(rng.integers(1, 4))):
            kind = rng.integers(3)
            if kind == 0:
                blob[int(rng.integers(len(blob)))] = int(rng.integers(256))
            elif kind == 1:
                del blob[int(rng.integers(len(blob))):]
            else:
                blob += bytes(rng.integers(0, 256, int(rng.integers(1, 16)), dtype=np.uint8))
        n = len(ra.calls) + len(ra.refusals)
        (raw.input._on_setpoint_raw if which == "setpoint" else raw.input._on_state_raw)(bytes(blob))
        assert len(ra.calls) + len(ra.refusals) == n + 1
        try:
            m = deserialize_message(bytes(blob), typ)
        except Exception:  # noqa: BLE001  # the raw path refused it as no message
            assert "not a " + typ.__name__ in ra.refusals[-1][1]
            rb.refusals.append(ra.refusals[-1])  # (the message path never sees it)
            continue
        (msg.input._on_setpoint if which == "setpoint" else msg.input._on_state)(m)
    assert all("\n" not in r for _, r in ra.refusals)
    _same(ra, rb)


def test_monitor_reads_efforts_from_bytes_as_from_messages(ros):
    """bringup's monitor: inverse_dynamics' efforts read from their bytes give the peak load and the
    stamp that the same efforts in another names order give as a message; bytes that are no message
    are no effort."""
    from rclpy.node import Node

    from handarm_ros.core import load_model
    from handarm_ros.nodes.bringup import make_monitor
    from handarm_ros.nodes.qos import ACTUATOR_EFFORTS

    mon = ros.add(make_monitor(Node, context=ros.context, model=load_model()))
    pub = ros.helper.create_publisher(JointState, ACTUATOR_EFFORTS, 10)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, "the monitor's subscription")
    eff = np.linspace(-0.5, 0.4, 13)
    now = mon.get_clock().now().nanoseconds
    sent = [messages.JointStateOut(CONTROL_NAMES).fill_ns(now, Q, QD, eff), b"\x00\x01\x00\x00no message",
            messages.joint_state_msg(messages.ns_to_stamp(now), SHUFFLE, Q[ORDER], QD[ORDER], eff[ORDER])]
    worst = []
    for m in sent:
        n = mon.rates["efforts"].count()
        pub.publish(m)
        if isinstance(m, bytes) and m.startswith(b"\x00\x01\x00\x00no"):
            continue  # (nothing to wait for: the next one is counted after it)
        ros.spin_until(lambda n=n: mon.rates["efforts"].count() > n, 10, "the efforts")
        worst.append(mon.worst)
        mon.worst = ("", 0.0)
    assert mon.rates["efforts"].count() == 2 and mon._effort_reader.taken == 1
    assert worst[0] == worst[1] and worst[0][1] > 0
    lat = mon.latency.values()
    assert len(lat) == 2
