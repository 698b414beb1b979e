#!/usr/bin/env python3
"""The node pipeline trajectory_generator -> hardware_sim -> kinematics -> inverse_dynamics,
in one process (as `bringup` runs it) and across processes (one console script each),
at several rates: sustained rate, drops, end-to-end latency.

    tools/isolated .venv/bin/python bench/bench_pipeline.py [--rates 100 500 1000] [--seconds 10]
        [--mode both|one|multi] [--executor events|single] [--dynamics coupled|kinematic]
        [--sched-fifo PRIORITY]

What is measured, per rate:
* set-points: messages received by the measuring node per second;
* efforts / joint_states: the same for the last stages (inverse_dynamics
  follows the set-points, kinematics the measured states of hardware_sim);
* drops: set-points whose stamp never came back on the efforts;
* latency: set-point stamp (taken when the generator publishes) to the
  efforts carrying that stamp received by the measuring node, p50 / p99;
* measured states: hardware_sim's handarm/actuator_states received per second;
* where the time goes: each node's own callback cost from its /diagnostics (median and worst over the
  last second: kinematics' and inverse_dynamics' sample callback, the generator's tick, hardware_sim's
  step and real-time margin), as last reported in the window;
* CPU: the cores the pipeline's processes used in the window (user + system time of every thread, the
  middleware's included), per process across processes;
* the machine's load average at the start and before each run (the figures depend on it).

The measuring node runs in the bench process; in the one-process mode it
shares the executor with the four nodes (what a user's monitor does in
bringup), across processes it has its own.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent
NODES = ("trajectory_generator", "hardware_sim", "kinematics", "inverse_dynamics")


def _measurer(context=None):
    """The measuring node. Its stream subscriptions are raw (the CDR bytes): it only counts messages and
    reads their header stamps, from the bytes (messages.header_stamp; deserialized where those are not
    little-endian CDR). A Python message object per input (some 20 us, four streams at the rate) would
    load the executor it shares with the nodes in --mode one, and its own process's core otherwise."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from handarm_ros.nodes.messages import deserialize, header_stamp, stamp_to_ns

    def stamp_ns(blob, typ):
        stamp = header_stamp(blob)
        if stamp is None:
            msg, _ = deserialize(blob, typ)
            if msg is None:
                return None
            stamp = msg.header.stamp
        return stamp_to_ns(stamp)
    from handarm_ros.nodes.qos import (ACTUATOR_EFFORTS, ACTUATOR_STATES, DIAGNOSTICS, DIAGNOSTICS_TOPIC,
                                       JOINT_STATES, SETPOINT, STREAM)

    class Measurer(Node):
        def __init__(self):
            super().__init__("bench_measurer", context=context)
            self.on = False
            self.draining = False  # after the window: efforts of its last set-points still count as answers
            self.sp: set[int] = set()  # stamps of the set-points received in the window
            self.answered: set[int] = set()  # stamps of the efforts received (in the window, then draining)
            self.lat: list[float] = []
            self.n_eff = 0
            self.n_js = 0
            self.n_states = 0
            self.diag: dict[str, str] = {}
            self.cpu: dict[str, float] = {}  # cores used in the window, per process
            self.create_subscription(JointTrajectory, SETPOINT, self._sp, STREAM, raw=True)
            self.create_subscription(JointState, ACTUATOR_EFFORTS, self._eff, STREAM, raw=True)
            self.create_subscription(JointState, JOINT_STATES, self._js, STREAM, raw=True)
            self.create_subscription(JointState, ACTUATOR_STATES, self._states, STREAM, raw=True)
            self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._diag, DIAGNOSTICS)

        def _sp(self, m):
            if self.on:
                ns = stamp_ns(m, JointTrajectory)
                if ns is not None:
                    self.sp.add(ns)

        def _eff(self, m):
            # Efforts carry their set-point's stamp. They may arrive before this node has taken that
            # set-point from its own queue (two topics, no order between them): matched at the end.
            if self.on or self.draining:
                ns = stamp_ns(m, JointState)
                if ns is None:
                    return
                self.answered.add(ns)
                if self.on:
                    self.n_eff += 1
                    self.lat.append((self.get_clock().now().nanoseconds - ns) * 1e-6)

        def _js(self, m):
            if self.on:
                self.n_js += 1

        def _states(self, m):
            if self.on:
                self.n_states += 1

        def _diag(self, m):
            if not self.on:
                return
            for s in m.status:
                node = s.name.split(":")[0].rsplit("/", 1)[-1]  # the fully qualified name: /ns/node
                if node not in NODES:
                    continue
                for kv in s.values:
                    if " cost " in kv.key or "margin" in kv.key:
                        self.diag[f"{node}: {kv.key}"] = kv.value

    return Measurer()


def _report(mode, rate, m, seconds):
    n_sp = len(m.sp)
    drops = len(m.sp - m.answered)  # set-points of the window whose efforts never came
    lat = np.array(m.lat) if m.lat else np.array([np.nan])
    print(f"{mode:6s} {rate:6.0f} Hz  setpoints {n_sp / seconds:7.1f}/s  efforts {m.n_eff / seconds:7.1f}/s  "
          f"measured states {m.n_states / seconds:7.1f}/s  joint_states {m.n_js / seconds:7.1f}/s  "
          f"drops {drops:5d} ({100 * drops / max(n_sp, 1):4.1f}%)  "
          f"latency p50 {np.percentile(lat, 50):6.2f} p99 {np.percentile(lat, 99):6.2f} ms", flush=True)
    total = sum(m.cpu.values())
    print(f"         CPU in the window (cores, every thread): {total:.2f} of {os.cpu_count()}"
          + ("" if len(m.cpu) == 1 else ": " + ", ".join(f"{k} {v:.2f}" for k, v in m.cpu.items())), flush=True)
    for k, v in sorted(m.diag.items()):
        try:
            shown = f"{float(v):.1f}"
        except ValueError:
            shown = v
        print(f"         {k}: {shown}", flush=True)


def _window(executor, m, seconds, warmup, cpu):
    end = time.monotonic() + warmup
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    m.on = True
    c0, t0 = cpu(), time.monotonic()
    end = t0 + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    m.on = False
    c1, t1 = cpu(), time.monotonic()
    m.cpu = {k: (c1[k] - c0[k]) / (t1 - t0) for k in c0}
    m.draining = True
    end = time.monotonic() + 0.2  # in-flight efforts of the window's last set-points
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    m.draining = False


def _overrides(rate, dynamics):
    return {"trajectory_generator": {"rate": float(rate), "loop": "forth_back"},
            "hardware_sim": {"rate": float(rate), "dynamics": dynamics},
            "kinematics": {"source": "measured", "marker_rate": 0.0},
            "inverse_dynamics": {"source": "setpoint"}}


def one_process(rate, seconds, warmup, executor_name, dynamics):
    import rclpy
    from rclpy.parameter import Parameter

    from handarm_ros.nodes.hardware_sim import HardwareSimNode
    from handarm_ros.nodes.inverse_dynamics import InverseDynamicsNode
    from handarm_ros.nodes.kinematics import KinematicsNode
    from handarm_ros.nodes.trajectory_generator import TrajectoryGeneratorNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ov = _overrides(rate, dynamics)
    classes = {"trajectory_generator": TrajectoryGeneratorNode, "hardware_sim": HardwareSimNode,
               "kinematics": KinematicsNode, "inverse_dynamics": InverseDynamicsNode}
    nodes = [cls(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in ov[name].items()])
             for name, cls in classes.items()]
    m = _measurer(ctx)
    ex = _executor(executor_name, ctx)
    for n in (*nodes, m):
        ex.add_node(n)
    try:
        _window(ex, m, seconds, warmup, lambda: {"the process": time.process_time()})
        _report("one", rate, m, seconds)
    finally:
        for n in (*nodes, m):
            n.destroy_node()
        ex.shutdown()
        ctx.try_shutdown()


def _executor(name, ctx):
    import rclpy

    if name == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=ctx)
    return rclpy.executors.SingleThreadedExecutor(context=ctx)


def multi_process(rate, seconds, warmup, dynamics, executor_name):
    import rclpy

    ov = _overrides(rate, dynamics)
    procs = []
    for name in NODES:
        args = [str(BIN / name), "--ros-args"]
        for k, v in ov[name].items():
            args += ["-p", f"{k}:={v}"]
        env = dict(os.environ, HANDARM_EXECUTOR=executor_name)  # the console scripts' executor
        procs.append(subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, env=env))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    m = _measurer(ctx)
    ex = _executor(executor_name, ctx)
    ex.add_node(m)
    try:
        # wait for the pipeline (a cold numba cache compiles first)
        deadline = time.monotonic() + 90
        m.on = True
        while m.n_eff < 10 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        m.on = False
        m.sp.clear()
        m.answered.clear()
        m.lat.clear()
        m.n_eff = m.n_js = m.n_states = 0
        def cpu():
            out = {name: _proc_cpu(p.pid) for name, p in zip(NODES, procs, strict=True)}
            out["bench_measurer"] = time.process_time()
            return out

        _window(ex, m, seconds, warmup, cpu)
        _report("multi", rate, m, seconds)
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
        m.destroy_node()
        ex.shutdown()
        ctx.try_shutdown()


def _proc_cpu(pid: int) -> float:
    """CPU seconds (user + system, every thread) of a running process, from /proc."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[100.0, 500.0, 1000.0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--warmup", type=float, default=2.0)
    ap.add_argument("--mode", choices=("both", "one", "multi"), default="both")
    ap.add_argument("--executor", choices=("events", "single"), default="events",
                    help="of the one-process pipeline, of each console script (HANDARM_EXECUTOR) and of the "
                         "measuring node")
    ap.add_argument("--dynamics", choices=("coupled", "kinematic"), default="coupled")
    ap.add_argument("--sched-fifo", type=int, default=None, metavar="PRIORITY",
                    help="run every process of the pipeline and the measuring one under SCHED_FIFO at this "
                         "priority (HANDARM_SCHED_FIFO, as a user runs the nodes so)")
    a = ap.parse_args()
    if os.environ.get("HANDARM_NET_ISOLATED") != "1":
        sys.exit("bench_pipeline: run it inside tools/isolated")
    if a.sched_fifo is not None:
        from handarm_ros.nodes.runner import SCHED_FIFO_ENV, realtime_from_env

        os.environ[SCHED_FIFO_ENV] = str(a.sched_fifo)  # the console scripts inherit it
        try:
            if not realtime_from_env("bench_pipeline"):
                sys.exit("bench_pipeline: --sched-fifo: the system refused real-time scheduling")
        except ValueError as exc:
            sys.exit(f"bench_pipeline: {exc}")
    sched = f"SCHED_FIFO {a.sched_fifo}" if a.sched_fifo is not None else "the default scheduler"
    print(f"pipeline benchmark: {os.cpu_count()} cores, Python {sys.version.split()[0]}, "
          f"executor {a.executor}, hardware_sim {a.dynamics}, {sched}, {a.seconds:g} s per rate", flush=True)
    print(f"load average at start: {_load()}", flush=True)
    for rate in a.rates:
        print(f"load average before {rate:g} Hz: {_load()}", flush=True)
        if a.mode in ("both", "one"):
            one_process(rate, a.seconds, a.warmup, a.executor, a.dynamics)
        if a.mode in ("both", "multi"):
            multi_process(rate, a.seconds, a.warmup, a.dynamics, a.executor)


if __name__ == "__main__":
    main()
