"""Real rclpy in tests: a private Context per test, an executor on it, and
waiting on conditions with deadlines (never fixed sleeps).

    def test_x(ros):
        node = MyNode(context=ros.context, parameter_overrides=[...])
        ros.add(node)
        got = ros.collect(JointState, "joint_states")
        ros.spin_until(lambda: len(got) >= 3, timeout=10)
"""
from __future__ import annotations

import itertools
import os
import signal
import subprocess
import time
from collections.abc import Callable

import pytest

import rclpy  # noqa: E402  (a missing rclpy fails the tests, never skips them)
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402


def require_isolation():
    if os.environ.get("HANDARM_NET_ISOLATED") != "1":
        pytest.fail("rclpy tests must run inside tools/isolated (use tools/test)")


_DOMAINS = itertools.count(int(os.environ.get("ROS_DOMAIN_ID", "0")) + 1)


def next_domain_id() -> int:
    """A DDS domain of its own for each test: a node that an earlier test killed with SIGKILL stays
    in the graph until its lease expires (20 s), and would count as a subscriber here. 0..101 are
    the Linux-safe ids; the run is alone in its network namespace anyway."""
    return next(_DOMAINS) % 102


class Ros:
    def __init__(self, domain_id: int | None = None):
        require_isolation()
        self.domain_id = next_domain_id() if domain_id is None else domain_id
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []
        self._helper = None
        self._clock = None

    @property
    def helper(self):
        """A plain node for test publishers, subscribers and clients."""
        if self._helper is None:
            self._helper = self.add(rclpy.create_node(f"test_helper_{os.getpid()}", context=self.context))
        return self._helper

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def collect(self, msg_type, topic, qos=10, node=None):
        """Subscribe on ``topic``; returns the list the messages are appended to."""
        got = []
        (node or self.helper).create_subscription(msg_type, topic, got.append, qos)
        return got

    def spin_until(self, cond: Callable[[], bool], timeout: float = 10.0, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds: float) -> None:
        """Spin for a while: only to let a stream run (never to wait for an event)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def set_clock(self, node, sec: int, timeout: float = 10.0) -> None:
        """Publish /clock at ``sec`` s and wait until ``node`` (use_sim_time) reads exactly that time."""
        from rosgraph_msgs.msg import Clock
        from builtin_interfaces.msg import Time

        if self._clock is None:
            self._clock = self.helper.create_publisher(Clock, "/clock", 10)
        clock = self._clock
        self.spin_until(lambda: clock.get_subscription_count() > 0, timeout, "/clock subscriber")
        clock.publish(Clock(clock=Time(sec=sec)))
        self.spin_until(lambda: node.get_clock().now().nanoseconds == sec * 10**9, timeout, f"clock at {sec} s")

    def call(self, client, request, timeout: float = 10.0):
        self.spin_until(client.service_is_ready, timeout, f"service {client.srv_name}")
        fut = client.call_async(request)
        self.spin_until(fut.done, timeout, f"reply of {client.srv_name}")
        return fut.result()

    def close(self):
        for n in self.nodes:
            self.executor.remove_node(n)
            n.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()


def stop_process(p, timeout: float = 15.0, sig=signal.SIGINT) -> tuple[str, str]:
    """Stop a console script started with pipes: ``sig`` if it still runs, then its (stdout, stderr); one
    that does not stop within ``timeout`` is killed (its returncode then tells the test)."""
    if p.poll() is None:
        p.send_signal(sig)
    try:
        return p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        return p.communicate()


def params(**kw):
    """parameter_overrides from keyword arguments (dots written as __)."""
    return [Parameter(k.replace("__", "."), value=v) for k, v in kw.items()]


@pytest.fixture
def ros(monkeypatch):
    """A private context on a domain of its own; subprocesses started by the test inherit the domain."""
    r = Ros()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(r.domain_id))
    try:
        yield r
    finally:
        r.close()
