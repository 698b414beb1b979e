"""vibration_monitor node: the dominant frequency of a live signal over a sliding window.

Subscribes to ``topic`` (message type ``msg_type``, any type) and reads one number of each message
at the field path ``field`` (``position[3]``, ``wrench.force.z``: :mod:`handarm_ros.signals`), timed by
the message's header stamp when it has one, else by the node's clock at arrival. Every ``1 / rate``
seconds, the last ``window`` seconds are resampled on a uniform grid and analysed as a stationary
record (:func:`handarm_ros.core.vibration.dominant`: linear detrend, Hann window, parabolic peak
interpolation on the log magnitude), and the node publishes

* ``handarm/vibration/frequency`` (std_msgs/Float64, Hz; NaN until a window holds a peak),
* ``handarm/vibration/confidence`` (std_msgs/Float64, 0 ... 1: 1 - floor / peak of the spectrum),

and on /diagnostics: OK with the frequency; WARN when the frequency is within ``band_margin`` Hz of
the band [``band_low``, ``band_high``] (the natural frequency to keep clear of, e.g. 24.2 Hz of
section 8.2) with at least ``min_confidence``; WARN when no data came for a window. A message whose
field is missing or not finite, or whose stamp does not follow the previous one or is more than
``max_lead`` s ahead of the node's clock, is refused (:class:`handarm_ros.core.admission.StampGate`:
3 consecutive in-order stamps behind re-anchor the stream, and the window starts afresh) (a throttled log line, counted
in /diagnostics); the node never dies on one. The window is bounded (``MAX_SAMPLES`` samples), so
memory is bounded whatever the input rate.
"""
from __future__ import annotations

import importlib
import math
import sys
from collections import deque
from typing import Any

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_msgs.msg import Float64
from rclpy.parameter import Parameter

from ..core.admission import StampGate
from ..core.errors import SignalError
from ..core.vibration import dominant, resample_uniform
from ..signals import field_value, parse_field_path
from .diagnostics import OK, WARN, Diagnostics, Refusals, Status, status
from .params import Param, declare
from .qos import STREAM
from .runner import run

MAX_SAMPLES = 200_000  # 20 s at 10 kHz
FREQUENCY = "handarm/vibration/frequency"
CONFIDENCE = "handarm/vibration/confidence"

PARAMS = (
    Param("topic", "handarm/actuator_states", "topic of the signal", read_only=True),
    Param("msg_type", "sensor_msgs/msg/JointState", "its message type, package/msg/Type", read_only=True),
    Param("field", "position[8]", "field path of the number in each message (name.name[index]...); "
          "default: finger_1_actuator's stroke in handarm/actuator_states"),
    Param("window", 2.0, "length of the analysed window (s)", range=(0.05, 60.0)),
    Param("rate", 2.0, "analyses per second (Hz)", range=(0.1, 50.0)),
    Param("fmin", 1.0, "lowest frequency searched (Hz)", range=(0.0, 1e5)),
    Param("fmax", 0.0, "highest frequency searched (Hz), 0 = the Nyquist frequency", range=(0.0, 1e5)),
    Param("band_low", 0.0, "lower edge of the band to keep clear of (Hz); band_low = band_high = 0: none",
          range=(0.0, 1e5)),
    Param("band_high", 0.0, "upper edge of that band (Hz)", range=(0.0, 1e5)),
    Param("band_margin", 1.0, "warn within this many Hz of the band", range=(0.0, 1e5)),
    Param("min_confidence", 0.5, "confidence needed for a band warning", range=(0.0, 1.0)),
    Param("max_lead", 1.0, "a message stamped further ahead of this node's clock is refused (s)",
          range=(0.0, 3600.0)),
)


def message_class(type_name: str) -> Any:
    """``sensor_msgs/msg/JointState`` -> the Python class (what rosidl_runtime_py's get_message does)."""
    parts = type_name.strip().split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ValueError(f"parameter msg_type must be package/msg/Type, got {type_name!r}")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f"parameter msg_type: no message type {type_name!r} here") from None


class VibrationMonitorNode(Node):
    def __init__(self, node_name: str = "vibration_monitor", **kwargs: Any):
        super().__init__(node_name, **kwargs)
        v = declare(self, PARAMS)
        cls = message_class(v["msg_type"])
        try:
            self._steps = parse_field_path(v["field"])
        except SignalError as exc:
            raise ValueError(f"parameter field: {exc}") from None
        problem = self._problem(v)
        if problem:
            raise ValueError(problem)
        self._v = dict(v)
        self._buf: deque = deque(maxlen=MAX_SAMPLES)
        self.gate = StampGate("message", v["max_lead"], strict=True)
        self.samples = 0
        self.analyses = 0
        self.frequency = math.nan
        self.confidence = 0.0
        self.refusals = Refusals(self)
        self.freq_pub = self.create_publisher(Float64, FREQUENCY, STREAM)
        self.conf_pub = self.create_publisher(Float64, CONFIDENCE, STREAM)
        self.add_on_set_parameters_callback(self._check)
        self.add_post_set_parameters_callback(self._apply)
        self._timer = self.create_timer(1.0 / v["rate"], self._analyse)
        self.diagnostics = Diagnostics(self, self._collect)
        self._sub = self.create_subscription(cls, v["topic"], self._on_msg, STREAM)

    # ------------------------------------------------------------------ parameters

    @staticmethod
    def _problem(v: dict[str, Any]) -> str | None:
        """What is wrong with a set of values that each range allows, or None."""
        if v["band_high"] < v["band_low"]:
            return f"band_high ({v['band_high']:g} Hz) is below band_low ({v['band_low']:g} Hz)"
        if v["fmax"] and v["fmax"] <= v["fmin"]:
            return f"fmax ({v['fmax']:g} Hz) is not above fmin ({v['fmin']:g} Hz)"
        return None

    def _check(self, changes: list[Parameter]) -> SetParametersResult:
        new = dict(self._v)
        for c in changes:
            new[c.name] = c.value
            if c.name == "field":
                try:
                    parse_field_path(c.value)
                except SignalError as exc:
                    return SetParametersResult(successful=False, reason=f"field: {exc}")
        problem = self._problem(new)
        return SetParametersResult(successful=problem is None, reason=problem or "")

    def _apply(self, changes: list[Parameter]) -> None:
        for c in changes:
            self._v[c.name] = c.value
            if c.name == "field":
                self._steps = parse_field_path(c.value)
                self._buf.clear()  # another signal: the window starts afresh
                self.gate.reset()
            elif c.name == "max_lead":
                self.gate.max_lead = float(c.value)
            elif c.name == "rate":
                self.destroy_timer(self._timer)
                self._timer = self.create_timer(1.0 / c.value, self._analyse)

    # ------------------------------------------------------------------ input and analysis

    def _on_msg(self, msg: Any) -> None:
        try:
            x = field_value(msg, self._steps)
        except SignalError as exc:
            self.refusals("message", str(exc))
            return
        st = getattr(getattr(msg, "header", None), "stamp", None)
        now = self.get_clock().now().nanoseconds
        ns = st.sec * 1_000_000_000 + st.nanosec if st is not None and (st.sec or st.nanosec) else now
        why = self.gate.check(ns, now)
        if why:
            self.refusals("message", why)
            return
        if self.gate.accept(ns):  # a stream taken up again behind the window: the window starts afresh
            self.get_logger().warning(self.gate.last_reanchor)
            self._buf.clear()
        self._buf.append((ns * 1e-9, x))
        self.samples += 1

    def _analyse(self) -> None:
        f, conf = math.nan, 0.0
        if len(self._buf) >= 16:
            data = np.array(self._buf)
            keep = data[:, 0] >= data[-1, 0] - self._v["window"]
            t, x = data[keep, 0], data[keep, 1]
            if t.size >= 16:
                try:
                    tu, xu = resample_uniform(t, x, max_points=4 * t.size + 16)
                    fs = 1.0 / (tu[1] - tu[0])
                    fmax = self._v["fmax"] or None
                    f, conf = dominant(xu, fs, self._v["fmin"], fmax)
                except SignalError:
                    pass
        self.frequency, self.confidence = f, conf
        self.analyses += 1
        self.freq_pub.publish(Float64(data=float(f)))
        self.conf_pub.publish(Float64(data=float(conf)))
        self.diagnostics.changed()

    def near_band(self) -> bool:
        lo, hi, m = self._v["band_low"], self._v["band_high"], self._v["band_margin"]
        if hi <= 0 or not math.isfinite(self.frequency) or self.confidence < self._v["min_confidence"]:
            return False
        return lo - m <= self.frequency <= hi + m

    def _collect(self) -> list[Status]:
        values = {"frequency_hz": self.frequency, "confidence": self.confidence, "samples": self.samples,
                  "field": self._v["field"], **self.refusals.values()}
        if not math.isfinite(self.frequency):
            return [status(self, "vibration", WARN, "no peak: too few samples in the window", values)]
        if self.near_band():
            return [status(self, "vibration", WARN,
                           f"{self.frequency:.2f} Hz near the band {self._v['band_low']:g} ... "
                           f"{self._v['band_high']:g} Hz", values)]
        return [status(self, "vibration", OK, f"{self.frequency:.2f} Hz", values)]


def main(args: list[str] | None = None) -> int:
    return run(VibrationMonitorNode, args)


if __name__ == "__main__":
    sys.exit(main())
