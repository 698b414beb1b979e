"""The vibration_monitor node with real rclpy: a synthetic 24.2 Hz signal in, its frequency out, the band
warning on /diagnostics, and bad messages and parameters refused without the node dying."""
from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
from _ros import params, stop_process
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from handarm_ros.nodes.qos import ACTUATOR_STATES, DIAGNOSTICS_TOPIC, STREAM
from handarm_ros.nodes.vibration_monitor import (
    CONFIDENCE,
    FREQUENCY,
    VibrationMonitorNode,
)

ROOT = Path(__file__).resolve().parents[1]
FS = 1000.0
F = 24.2


def msg(i, x, n=4):
    t = 100.0 + i / FS
    m = JointState()
    m.header.stamp = Time(sec=int(t), nanosec=round((t - int(t)) * 1e9))
    m.name = [f"j{k}" for k in range(n)]
    m.position = [0.0] * (n - 1) + [float(x)] if n >= 4 else [0.0] * n
    return m


class Rig:
    def __init__(self, ros, **kw):
        self.ros = ros
        kw.setdefault("field", "position[3]")  # the test's messages carry 4 positions
        self.node = ros.add(VibrationMonitorNode(context=ros.context, parameter_overrides=params(**kw)))
        self.freq = ros.collect(Float64, FREQUENCY)
        self.conf = ros.collect(Float64, CONFIDENCE)
        self.diags = ros.collect(DiagnosticArray, DIAGNOSTICS_TOPIC)
        self.pub = ros.helper.create_publisher(JointState, ACTUATOR_STATES, STREAM)
        ros.spin_until(lambda: self.pub.get_subscription_count() > 0
                       and self.node.freq_pub.get_subscription_count() > 0, 10, "discovery")

    def feed(self, xs, start=0, batch=10):
        """Publish in batches of 10 (the QoS depth), each taken before the next: none lost."""
        for b in range(0, len(xs), batch):
            before = self.node.samples + self.node.refusals.total()
            chunk = xs[b:b + batch]
            for k, x in enumerate(chunk):
                self.pub.publish(msg(start + b + k, x))
            want = before + len(chunk)
            self.ros.spin_until(lambda want=want: self.node.samples + self.node.refusals.total() >= want,
                                10, "the node to take a batch")

    def status(self):
        return [s for a in self.diags for s in a.status if s.name.endswith("vibration")]


def test_dominant_frequency_of_a_live_signal_and_the_band_warning(ros):
    rig = Rig(ros, window=2.0, rate=5.0, band_low=23.0, band_high=24.0, band_margin=0.5)
    rng = np.random.default_rng(0)
    i = np.arange(int(2.5 * FS))
    xs = np.sin(2 * math.pi * F * i / FS) + 0.05 * rng.standard_normal(i.size) + 0.3
    rig.feed(xs)
    assert rig.node.samples == i.size
    n = len(rig.freq)
    ros.spin_until(lambda: len(rig.freq) > n + 1 and len(rig.conf) > n + 1, 10, "an analysis of the full window")
    # a 2 s window has 0.5 Hz bins: the interpolated peak is within a tenth of one
    assert abs(rig.freq[-1].data - F) < 0.05
    assert rig.conf[-1].data > 0.9
    ros.spin_until(lambda: rig.status() and rig.status()[-1].level == DiagnosticStatus.WARN
                   and "near the band" in rig.status()[-1].message, 10, "the band warning")

    # bad messages: refused, counted, the node goes on
    refused = rig.node.refusals.total()
    rig.pub.publish(msg(i.size + 10, 0.0, n=2))  # position[3] missing
    ros.spin_until(lambda: rig.node.refusals.total() == refused + 1, 10, "the refusal")
    rig.pub.publish(msg(5, 0.0))  # a stamp that goes back
    ros.spin_until(lambda: rig.node.refusals.total() == refused + 2, 10, "the refusal")
    m = msg(i.size + 11, 0.0)
    m.position = [0.0, 0.0, 0.0, float("nan")]
    rig.pub.publish(m)
    ros.spin_until(lambda: rig.node.refusals.total() == refused + 3, 10, "the refusal")
    assert "out of range" in rig.node.refusals.last["message"] or "not finite" in rig.node.refusals.last["message"]

    # the band moved away: OK again
    assert rig.node.set_parameters_atomically([Parameter("band_low", value=40.0),
                                               Parameter("band_high", value=45.0)]).successful
    ros.spin_until(lambda: rig.status() and rig.status()[-1].level == DiagnosticStatus.OK, 10, "OK")


def test_bad_parameters_are_refused_with_the_reason(ros):
    rig = Rig(ros)
    r = rig.node.set_parameters([Parameter("field", value="position[")])[0]
    assert not r.successful and "field" in r.reason
    r = rig.node.set_parameters([Parameter("band_low", value=30.0)])[0]  # above band_high = 0
    assert not r.successful and "below band_low" in r.reason
    r = rig.node.set_parameters([Parameter("fmax", value=0.5)])[0]  # below fmin = 1 Hz
    assert not r.successful and "not above fmin" in r.reason
    r = rig.node.set_parameters([Parameter("window", value=1000.0)])[0]
    assert not r.successful
    assert rig.node.get_parameter("field").value == "position[3]"
    # a valid change of field restarts the window
    assert rig.node.set_parameters([Parameter("field", value="position[2]")])[0].successful
    rig.feed([0.0] * 20)
    assert rig.node.samples == 20


def test_console_script_bad_start_parameter_is_one_line_and_exit_2():
    exe = ROOT / ".venv/bin/vibration_monitor"
    for arg, text in (("msg_type:=nope/msg/Nothing", "no message type"), ("field:=a..b", "field"),
                      ("band_high:=-1.0", "band_high")):
        p = subprocess.run([str(exe), "--ros-args", "-p", arg], capture_output=True, text=True, timeout=60,
                           check=False)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and "error" in lines[0] and text in lines[0], p.stderr


def test_console_script_runs_and_stops_on_sigint(ros):
    exe = ROOT / ".venv/bin/vibration_monitor"
    p = subprocess.Popen([str(exe), "--ros-args", "-p", "rate:=10.0"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        got = ros.collect(Float64, FREQUENCY)
        ros.spin_until(lambda: len(got) >= 2, 30, "the console script's output")
        assert math.isnan(got[-1].data)  # no signal yet: NaN, not a made-up number
    finally:
        _, err = stop_process(p)
    assert p.returncode == 0, err
    assert "Traceback" not in err
