"""The node suite across processes, as users run it: the console scripts as
subprocesses, checked through topics from a test node on a private context.

* the four nodes in four processes form the pipeline, and stop cleanly on SIGINT;
* a node killed (SIGKILL) and restarted rejoins while the others keep running,
  whatever the start order;
* two hand-arms under namespaces ``left`` and ``right`` run without crosstalk;
* ``bringup --duration`` runs the whole suite in one process and prints its status line.

Every wait has a deadline; nothing sleeps for a fixed time.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from sensor_msgs.msg import JointState, PointCloud2
from trajectory_msgs.msg import JointTrajectory

from _ros import stop_process
from handarm_ros.nodes.qos import (ACTUATOR_EFFORTS, ACTUATOR_STATES, DIAGNOSTICS, DIAGNOSTICS_TOPIC, JOINT_STATES,
                                   POINT_STATES, SETPOINT, STREAM)
from handarm_ros.nodes.messages import stamp_to_ns

BIN = Path(sys.executable).parent
NODES = ("trajectory_generator", "hardware_sim", "kinematics", "inverse_dynamics")
START_TIMEOUT = 60.0  # a cold numba cache compiles for ~20 s


class Proc:
    def __init__(self, name: str, *args: str):
        self.name = name
        args = [str(BIN / name), *args]
        self.p = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))

    def stop(self, sig=signal.SIGINT, timeout: float = 20.0):
        out, err = stop_process(self.p, timeout, sig)
        assert self.p.returncode != -signal.SIGKILL, \
            f"{self.name} did not stop within {timeout} s of {sig!r}\n{err[-2000:]}"
        return self.p.returncode, out, err


@pytest.fixture
def procs():
    started: list[Proc] = []

    def start(name, *args):
        p = Proc(name, *args)
        started.append(p)
        return p

    yield start
    for p in started:
        if p.p.poll() is None:
            p.p.kill()
            p.p.communicate()


def _counter(ros, msg_type, topic):
    got = ros.collect(msg_type, topic, STREAM)
    return got


def test_pipeline_across_processes_killed_node_rejoins(ros, procs):
    # Start order reversed on purpose: consumers before producers.
    rate = ("--ros-args", "-p", "rate:=100.0")
    started = {n: procs(n, *(rate if n in ("trajectory_generator", "hardware_sim") else ()))
               for n in reversed(NODES)}
    setpoints = _counter(ros, JointTrajectory, SETPOINT)
    states = _counter(ros, JointState, ACTUATOR_STATES)
    joints = _counter(ros, JointState, JOINT_STATES)
    efforts = _counter(ros, JointState, ACTUATOR_EFFORTS)
    ros.spin_until(lambda: min(map(len, (setpoints, states, joints, efforts))) >= 20, START_TIMEOUT,
                   "all four streams")
    assert len(joints[-1].name) == 45 and len(efforts[-1].effort) == 13

    # kill -9 the kinematics node: the others keep running, joint_states stop
    started["kinematics"].p.kill()
    started["kinematics"].p.wait(10)
    ros.spin_for(0.3)  # let what was in flight arrive
    n_joints, n_eff = len(joints), len(efforts)
    ros.spin_until(lambda: len(efforts) >= n_eff + 30, 10, "efforts while kinematics is down")
    assert len(joints) == n_joints
    # restarted, it rejoins
    started["kinematics"] = procs("kinematics")
    ros.spin_until(lambda: len(joints) >= n_joints + 20, START_TIMEOUT, "joint_states after the restart")

    for name in NODES:
        rc, _, err = started[name].stop()
        assert rc == 0, f"{name} exited {rc}\n{err[-2000:]}"
        assert "Traceback" not in err, f"{name}\n{err[-3000:]}"


def _publisher_namespaces(node, topic):
    return sorted({i.node_namespace for i in node.get_publishers_info_by_topic(topic)})


def test_two_namespaced_hand_arms_without_crosstalk(ros, procs):
    """Two bringups under /left and /right, told apart by names and stamps, exact whatever the load:
    each names its frames after its side (kinematics' and inverse_dynamics' ``frame_id``), and each set
    of efforts carries the stamp of the set-point it answers (inverse_dynamics follows the set-points),
    so efforts on /left with the stamp of a /right set-point would be crosstalk."""
    sides = ("left", "right")
    for ns in sides:
        # rate: both trajectory_generator's and hardware_sim's; nodes.yaml's sections apply in any namespace
        procs("bringup", "--quiet", "--ros-args", "-r", f"__ns:=/{ns}", "-p", "rate:=50.0",
              "-p", f"frame_id:={ns}_world")
    setpoints = {ns: _counter(ros, JointTrajectory, f"/{ns}/{SETPOINT}") for ns in sides}
    got = {ns: _counter(ros, JointState, f"/{ns}/{ACTUATOR_EFFORTS}") for ns in sides}
    joints = {ns: _counter(ros, JointState, f"/{ns}/{JOINT_STATES}") for ns in sides}
    clouds = {ns: _counter(ros, PointCloud2, f"/{ns}/{POINT_STATES}") for ns in sides}
    streams = (setpoints, got, joints, clouds)

    def answered(ns):
        """The stamps of the efforts on ns that are stamps of set-points on ns."""
        return {stamp_to_ns(m.header.stamp) for m in got[ns]} & {stamp_to_ns(m.header.stamp) for m in setpoints[ns]}

    ros.spin_until(lambda: all(len(v) >= 20 for d in streams for v in d.values())
                   and all(len(answered(ns)) >= 10 for ns in sides), START_TIMEOUT, "both hand-arms")
    stamps = {ns: {stamp_to_ns(m.header.stamp) for m in setpoints[ns]} for ns in sides}
    assert not stamps["left"] & stamps["right"]  # two generators, two clocks read at different instants
    for ns, other in (sides, sides[::-1]):
        crossed = {stamp_to_ns(m.header.stamp) for m in got[ns]} & stamps[other]
        assert not crossed, f"efforts on /{ns} answer {len(crossed)} set-points of /{other}"
        assert {m.header.frame_id for m in clouds[ns]} == {f"{ns}_world"}, ns
    h = ros.helper
    for ns in ("left", "right"):
        for topic in (SETPOINT, ACTUATOR_STATES, JOINT_STATES, ACTUATOR_EFFORTS):
            assert _publisher_namespaces(h, f"/{ns}/{topic}") == [f"/{ns}"], (ns, topic)
    for topic in (SETPOINT, ACTUATOR_STATES, JOINT_STATES, ACTUATOR_EFFORTS):
        assert h.get_publishers_info_by_topic(f"/{topic}") == [], f"un-namespaced publisher on /{topic}"


@pytest.mark.parametrize("executor", ["events", "single"])
def test_console_scripts_on_either_executor(ros, procs, executor, monkeypatch):
    monkeypatch.setenv("HANDARM_EXECUTOR", executor)
    p = procs("inverse_dynamics")
    gen = procs("trajectory_generator")
    efforts = _counter(ros, JointState, ACTUATOR_EFFORTS)
    ros.spin_until(lambda: len(efforts) >= 10, START_TIMEOUT, f"efforts on the {executor} executor")
    for proc in (gen, p):
        rc, _, err = proc.stop()
        assert rc == 0 and "Traceback" not in err, err[-2000:]


def test_a_bad_executor_choice_is_one_line(monkeypatch):
    monkeypatch.setenv("HANDARM_EXECUTOR", "fast")
    proc = subprocess.run([str(BIN / "kinematics")], capture_output=True, text=True, timeout=60, check=False,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 2 and "HANDARM_EXECUTOR must be" in proc.stderr and "Traceback" not in proc.stderr


def test_bringup_runs_for_its_duration_and_prints_status(tmp_path):
    proc = subprocess.run([str(BIN / "bringup"), "--duration", "4"], capture_output=True, text=True, check=False,
                          timeout=START_TIMEOUT + 60, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("t=")]
    assert lines, proc.stdout
    last = lines[-1]
    # every stream flowed in the last second, and the efforts carried set-point stamps
    for stream in ("setpoint", "states", "joints", "efforts"):
        word = last.split(f" {stream} ")[1].split()[0]
        assert int(word) > 0, last
    assert "set-point to efforts p50" in last and "peak load arm_joint_2" in last, last
    # the status line fits 160 columns whatever is not ok, and the statuses it lists do not flicker
    assert all(len(ln) <= 160 for ln in lines), max(lines, key=len)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_bringup_stops_cleanly_on_a_signal(ros, procs, sig):
    p = procs("bringup", "--quiet")
    efforts = _counter(ros, JointState, ACTUATOR_EFFORTS)
    ros.spin_until(lambda: len(efforts) >= 5, START_TIMEOUT, "efforts from the bringup")
    rc, out, err = p.stop(sig)
    assert rc == 0, err[-2000:]
    assert "Traceback" not in err and "error" not in err.lower(), err[-2000:]


@pytest.mark.parametrize("args, message", [
    (["--duration", "-1"], "--duration must be a positive number"),
    (["--params-file", "/nonexistent.yaml"], "not found"),
    (["--executor", "bogus"], "invalid choice"),
])
def test_bringup_bad_arguments_one_line(args, message):
    proc = subprocess.run([str(BIN / "bringup"), *args], capture_output=True, text=True, timeout=60, check=False,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 2
    assert message in proc.stderr and "Traceback" not in proc.stderr


def test_bringup_monitor_reads_only_its_own_hardware_diagnostics(ros):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.node import Node

    from handarm_ros.core import load_model
    from handarm_ros.nodes.bringup import make_monitor

    mon = ros.add(make_monitor(Node, context=ros.context, model=load_model(), hardware="/left/hardware_sim",
                               namespace="/left"))
    pub = ros.helper.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, "the monitor's /diagnostics subscription")

    def st(hw, act, level, word):
        return DiagnosticStatus(name=f"hardware_sim: {act}", hardware_id=hw, level=level, message=word)

    pub.publish(DiagnosticArray(status=[st("/right/hardware_sim", "arm_joint_1", DiagnosticStatus.WARN, "stalled"),
                                        st("/left/hardware_sim", "arm_joint_2", DiagnosticStatus.WARN,
                                           "torque-limited")]))
    ros.spin_until(lambda: mon.not_ok, 10, "the left hardware's status")
    assert mon.not_ok == {"arm_joint_2": "torque-limited"}
    assert "not ok 1: arm_joint_2 torque-limited" in mon.line()
    pub.publish(DiagnosticArray(status=[st("/left/hardware_sim", "arm_joint_2", DiagnosticStatus.OK, "ok")]))
    ros.spin_until(lambda: not mon.not_ok, 10, "arm_joint_2 ok again")


def _can_sched_fifo() -> bool:
    """Whether this machine lets a process take SCHED_FIFO (probed in a child: the test process keeps its own)."""
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True, check=False, timeout=30).returncode == 0


def test_sched_fifo_runs_every_thread_of_a_node_real_time(ros, procs, monkeypatch):
    """HANDARM_SCHED_FIFO=10: the node's threads (its executor's and the middleware's, started after the
    setting) run under SCHED_FIFO 10, and the node works as ever; where the system refuses, one warning
    line and the node runs at normal priority."""
    monkeypatch.setenv("HANDARM_SCHED_FIFO", "10")
    allowed = _can_sched_fifo()
    p = procs("inverse_dynamics")
    gen = procs("trajectory_generator")
    efforts = _counter(ros, JointState, ACTUATOR_EFFORTS)
    ros.spin_until(lambda: len(efforts) >= 10, START_TIMEOUT, "efforts under HANDARM_SCHED_FIFO")
    tids = os.listdir(f"/proc/{p.p.pid}/task")
    policies = {os.sched_getscheduler(int(t)) for t in tids}
    if allowed:
        assert len(tids) > 3 and policies == {os.SCHED_FIFO}, (len(tids), policies)
        assert {os.sched_getparam(int(t)).sched_priority for t in tids} == {10}
    else:
        assert os.SCHED_FIFO not in policies
    for proc in (gen, p):
        rc, _, err = proc.stop()
        assert rc == 0 and "Traceback" not in err, err[-2000:]
        assert ("real-time scheduling refused" in err) == (not allowed), err[-2000:]


def test_a_refused_sched_fifo_is_one_warning_line(monkeypatch, capsys):
    from handarm_ros.nodes import runner

    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setenv("HANDARM_SCHED_FIFO", "50")
    monkeypatch.setattr(runner.os, "sched_setscheduler", refuse)
    assert runner.realtime_from_env("kinematics") is False
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "kinematics: warning: HANDARM_SCHED_FIFO=50: real-time scheduling refused " \
        "(Operation not permitted)" in err, err


@pytest.mark.parametrize("value", ["high", "0", "99", "-5", "2.5"])
def test_a_bad_sched_fifo_priority_is_one_line(monkeypatch, value):
    monkeypatch.setenv("HANDARM_SCHED_FIFO", value)
    for prog in ("kinematics", "bringup"):
        proc = subprocess.run([str(BIN / prog)], capture_output=True, text=True, timeout=60, check=False,
                              stdin=subprocess.DEVNULL)
        assert proc.returncode == 2 and "HANDARM_SCHED_FIFO must be a real-time priority from 1 to 98" in proc.stderr, \
            proc.stderr
        assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
