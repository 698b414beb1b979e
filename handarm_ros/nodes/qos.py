"""The QoS and the names of the suite's topics, chosen here once.

* ``STREAM``: reliable, keep last 10, volatile: the per-sample streams
  (set-points, states, efforts, clouds). Reliable because a controller or a
  recorder must not lose samples on a loopback; depth 10 absorbs a burst
  of 10 ms at 1 kHz without unbounded queues. A best-effort subscriber
  (RViz's default for some displays) still matches.
* ``LATCHED``: reliable, keep last 1, transient local: /robot_description and
  the cloud name lists, as robot_state_publisher does, so a late joiner
  gets them.
* ``DIAGNOSTICS``: reliable, keep last 10, as diagnostic_updater publishes.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

# Topic names, relative so that a namespace (`__ns:=left`) and remapping apply.
SETPOINT = "handarm/setpoint"
ACTUATOR_STATES = "handarm/actuator_states"
ACTUATOR_EFFORTS = "handarm/actuator_efforts"
JOINT_STATES = "joint_states"
POINT_STATES = "handarm/point_states"
JOINT_REACTIONS = "handarm/joint_reactions"
MARKERS = "handarm/markers"
WRENCH_MARKERS = "handarm/wrench_markers"
TIP_WRENCH = "handarm/tip_wrench/finger_{}"  # .format(1..5)
ROBOT_DESCRIPTION = "robot_description"
ROBOT_JOINT_COMMAND = "robot_joint_command"  # ros2_control topic_based hardware interface convention
ROBOT_JOINT_STATES = "robot_joint_states"
DIAGNOSTICS_TOPIC = "/diagnostics"  # absolute, as diagnostic_aggregator expects
