#!/usr/bin/env python3
"""The simulated hardware's plant (handarm_ros.core.plant): accuracy of each
fixed-step method against the reference integrator, and microseconds per step.

Accuracy: the thesis scenario as the position command of the 13 actuator
models from rest (what ``handarm simulate --coupled`` runs), integrated by
core.direct.simulate with coupled_efforts (LSODA at rtol 1e-9 as the
reference; the CLI's rtol 1e-6 is printed against it), and by the plant at
each method and step, with the command

* ``exact``: evaluated at every stage time (the integrator's own error);
* ``held``: sampled every 1 ms and held (the node's set-points at 1 kHz).

Compared over t = 0 ... 0.56 s: the reference, which has no hard stops, takes
servo 2 beyond its mechanical range (pi) at 0.565 s, where the plant stops it.

Cost: best time of one step (coupled: each method, by the compiled step of
core.plant_kernel, the plant's only step, and by the Python oracle of the
tests, test/_plant_oracle.py, for scale; kinematic) at a mid-motion state, and
of one statuses() call; then the mean and median over the scenario's steps as
the node runs them. The "exact" command (evaluated at every stage) needs a
Python command, so it runs on the oracle.

The node's tick (``--node``, inside tools/isolated): the hardware_sim node at
1 kHz as users run it, a set-point of the scenario arriving each millisecond
through the middleware and a subscriber on both state topics (so publishing
serializes and delivers): the wall time of its set-point callback, of its tick
(commands applied, the step, the state measured and published twice, /clock
with ``publish_clock``) and of both, per millisecond, median and p99 (best of
``--rounds`` rounds); the node's own timer is stopped and the bench calls the
tick each millisecond, so that every tick takes one step.

    .venv/bin/python bench/bench_plant.py [--quick]
    tools/isolated .venv/bin/python bench/bench_plant.py --node [--seconds 3] [--rounds 3]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from _timing import best_time
from handarm_ros.core import load_model, load_motion
from handarm_ros.core.coupling import coupled_efforts
from handarm_ros.core.direct_run import simulate
from handarm_ros.core.plant import DT, METHOD, METHODS, Plant

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "test"))
from _plant_oracle import ReferencePlant  # noqa: E402 - the tests' Python step

T_COMPARE = 0.56
SAMPLE = 1e-3


def reference(model, motion, rtol, efforts_fn):
    t = np.round(np.arange(0.0, T_COMPARE + 1e-9, SAMPLE), 12)
    q0 = motion.evaluate(t[:1])[0][0]
    t0 = time.perf_counter()
    sim = simulate(model, coupled_efforts(model, motion), (0.0, T_COMPARE), q0, np.zeros(13), t_eval=t,
                   method="LSODA", rtol=rtol, atol=1e-12, efforts_fn=efforts_fn)
    assert sim.success, sim.message
    return sim.q, sim.nfev, time.perf_counter() - t0


def run_plant(model, motion, method, dt, held):
    tt = np.round(np.arange(0.0, T_COMPARE + 1e-9, SAMPLE), 12)
    commands = motion.evaluate(tt)[0]
    p = Plant(model, q0=commands[0], dt=dt, method=method) if held else \
        ReferencePlant(model, q0=commands[0], dt=dt, method=method)
    if not held:
        p.command_fn = lambda t: motion.evaluate(np.array([t]))[0][0]
    n = int(round(T_COMPARE / dt))
    qs, ts = [p.q.copy()], [0.0]
    for _ in range(n):
        if held:
            p.command_position(commands[int(np.floor(p.t / SAMPLE + 1e-9))])
        p.step()
        qs.append(p.q.copy())
        ts.append(p.t)
    ts = np.array(ts)
    k = np.round(ts / SAMPLE).astype(int)
    on_grid = np.abs(ts / SAMPLE - k) < 1e-6
    return np.array(qs)[on_grid], k[on_grid]


def _node_round(node_cls, seconds: float, clock: bool) -> dict[str, np.ndarray]:
    """One round of the node's tick: per millisecond, the set-point callback's and the tick's wall time (ns)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from handarm_ros.nodes import messages
    from handarm_ros.nodes.qos import ACTUATOR_STATES, ROBOT_JOINT_STATES, SETPOINT, STREAM

    motion = load_motion()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = node_cls(context=ctx, parameter_overrides=[
        Parameter("autostart", value=False), Parameter("rate", value=1000.0),
        Parameter("publish_clock", value=clock)])
    sp_ns: list[int] = []
    on_setpoint = node._on_setpoint_raw

    def timed_setpoint(blob):  # the subscription's callback, as rclpy calls it (raw: the message's bytes)
        t0 = time.perf_counter_ns()
        on_setpoint(blob)
        sp_ns.append(time.perf_counter_ns() - t0)

    node._on_setpoint_raw = timed_setpoint  # before configure creates the subscription
    sink = rclpy.create_node("bench_sink", context=ctx)
    got = [0]
    for topic in (ACTUATOR_STATES, ROBOT_JOINT_STATES):
        sink.create_subscription(JointState, topic, lambda m: got.__setitem__(0, got[0] + 1), STREAM)
    pub = sink.create_publisher(JointTrajectory, SETPOINT, STREAM)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(sink)
    try:
        node.trigger_configure()
        node.trigger_activate()
        node._timer.cancel()  # the bench calls the tick itself, each millisecond
        while not (pub.get_subscription_count() and node.states_pub.get_subscription_count()
                   and node.mirror_pub.get_subscription_count()):
            ex.spin_once(timeout_sec=0.01)
        n = int(seconds * 1000)
        tt = motion.t_start + (np.arange(n) * DT) % (motion.t_end - motion.t_start)
        q, qd, qdd = motion.evaluate(tt)
        msgs = [messages.setpoint_msg(messages.ns_to_stamp(0), q[k], qd[k], qdd[k]) for k in range(n)]
        tick_ns = np.empty(n, dtype=np.int64)
        steps = np.empty(n, dtype=np.int64)
        clock_ = node.get_clock()
        node._tick()
        # each tick half a step after the step it is due for (the pacer counts from this first tick): one
        # step a tick, however the wake-up jitters within half a millisecond
        next_ns = node.pacer._wall0 + 500_000
        for k in range(n):
            next_ns += 1_000_000
            now = time.monotonic_ns()
            if next_ns < now:  # a stall: the next tick is the next one on the schedule, as rcl's timers keep it
                next_ns += (now - next_ns) // 1_000_000 * 1_000_000 + 1_000_000
            m = msgs[k]
            s = clock_.now().nanoseconds
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(s, 1_000_000_000)
            before = len(sp_ns)
            pub.publish(m)
            deadline = time.monotonic() + 1.0
            while len(sp_ns) == before and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.01)
            if len(sp_ns) == before:  # the callback timed is not the subscription's: the bench is wrong
                raise RuntimeError("the set-point did not reach hardware_sim's set-point callback within 1 s")
            while time.monotonic_ns() < next_ns:
                ex.spin_once(timeout_sec=0.0001)
            s0 = node.plant.steps
            t0 = time.perf_counter_ns()
            node._tick()
            tick_ns[k] = time.perf_counter_ns() - t0
            steps[k] = node.plant.steps - s0
        sp = np.array(sp_ns[-n:], dtype=np.int64)
        return {"set-point callback": sp, "tick": tick_ns, "set-point + tick": sp + tick_ns, "steps": steps,
                "states": np.array([got[0]]), "applied": np.array([node.applied])}
    finally:
        ex.shutdown()
        node.destroy_node()
        sink.destroy_node()
        ctx.try_shutdown()


def tick_figures(r: dict[str, np.ndarray]) -> dict[str, tuple[float, float]]:
    """(median, p99) in us of one round's callbacks: over the ticks that took one step (the nominal tick),
    the tick over all ticks (a tick after a stall of the bench's own loop takes the catch-up steps), and the
    ticks of k > 1 steps (at least 5 of them)."""
    one = r["steps"] == 1
    out = {}
    for key in ("set-point callback", "tick", "set-point + tick"):
        x = r[key][one] * 1e-3
        out[key] = (float(np.median(x)), float(np.percentile(x, 99)))
    x = r["tick"] * 1e-3
    out["tick, all ticks"] = (float(np.median(x)), float(np.percentile(x, 99)))
    for k in range(2, int(r["steps"].max(initial=0)) + 1):  # what a late tick costs: its catch-up steps
        x = r["tick"][r["steps"] == k] * 1e-3
        if x.size >= 5:
            out[f"tick of {k} steps"] = (float(np.median(x)), float(np.percentile(x, 99)))
    return out


def node_tick(seconds: float, rounds: int, node_cls=None, label: str = "") -> None:
    """Print the node's tick figures: median and p99 (us), best of the rounds."""
    if node_cls is None:
        from handarm_ros.nodes.hardware_sim import HardwareSimNode as node_cls
    for clock in (False, True):
        best: dict[str, list[float]] = {}
        one_step = []
        for _ in range(rounds):
            r = _node_round(node_cls, seconds, clock)
            one_step.append(float(np.mean(r["steps"] == 1)))
            for key, (med, p99) in tick_figures(r).items():
                b = best.setdefault(key, [np.inf, np.inf])
                b[0], b[1] = min(b[0], med), min(b[1], p99)
        print(f"hardware_sim node tick at 1 kHz{label}, a set-point each ms, publish_clock {clock} "
              f"({seconds:g} s x {rounds}, best of each; ticks of one step: {min(one_step) * 100:.1f} % or more), "
              f"load {' '.join(f'{x:.2f}' for x in os.getloadavg())}:")
        for key, (med, p99) in best.items():
            print(f"  {key:20s} median {med:6.1f} us  p99 {p99:6.1f} us")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="timings only")
    ap.add_argument("--node", action="store_true", help="only the node's tick (inside tools/isolated)")
    ap.add_argument("--seconds", type=float, default=3.0, help="of each round of the node's tick")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of the node's tick")
    args = ap.parse_args(argv)
    if args.node:
        if os.environ.get("HANDARM_NET_ISOLATED") != "1":
            print("bench_plant --node: run it inside tools/isolated", file=sys.stderr)
            return 2
        print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        node_tick(args.seconds, args.rounds)
        return 0
    model = load_model()
    motion = load_motion()
    from handarm_ros.core.dynamics import efforts

    efforts_fn = efforts
    q0 = motion.evaluate(np.array([0.3]))[0][0]
    step_cmd = q0 + np.r_[0.05 * np.ones(8), np.zeros(5)]
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"plant default: {METHOD} at dt = {DT * 1e3:g} ms")
    print("\ncost per step (best of 7, mid-motion state of the thesis scenario):")
    for dyn, methods in (("coupled", METHODS), ("kinematic", (METHOD,))):
        for m in methods:
            cost = {}
            for compiled in ((True, False) if dyn == "coupled" else (False,)):
                p = (Plant if compiled or dyn == "kinematic" else ReferencePlant)(model, dynamics=dyn, q0=q0, method=m)
                p.command_position(step_cmd)

                def one(p=p):
                    p.q, p.qd = q0.copy(), np.zeros(13)
                    p.step()

                us = cost[compiled] = best_time(one, 7) * 1e6
                path = ("compiled" if compiled else "oracle") if dyn == "coupled" else "python"
                print(f"  {dyn:9s} {m if dyn == 'coupled' else '-':6s} {path:8s} {us:7.0f} us/step   "
                      f"{us / (DT * 1e6) * 100:5.1f} % of one core at real time (dt {DT * 1e3:g} ms)")
            if len(cost) == 2:
                print(f"  {'':9s} {'':6s} {'':8s} compiled {cost[False] / cost[True]:.2f} x faster")
    p = Plant(model, q0=q0)
    print(f"  statuses() {best_time(p.statuses, 7) * 1e6:.0f} us;  measure() {best_time(p.measure, 7) * 1e6:.0f} us")
    commands = motion.evaluate(motion.sample_times(DT))[0]
    print(f"sustained (mean over the {commands.shape[0]} steps of the thesis scenario, commands applied, as the "
          "node runs it; best of 3 runs):")
    for dyn in ("coupled", "kinematic"):
        best, med = float("inf"), float("inf")
        for _ in range(3):
            p = Plant(model, dynamics=dyn, q0=commands[0])
            each = np.empty(commands.shape[0])
            t0 = time.perf_counter()
            for k, c in enumerate(commands):
                t1 = time.perf_counter()
                p.command_position(c)
                p.step()
                each[k] = time.perf_counter() - t1
            best = min(best, (time.perf_counter() - t0) / commands.shape[0])
            med = min(med, float(np.median(each)))
        path = "compiled" if dyn == "coupled" else "python"
        print(f"  {dyn:9s} {METHOD if dyn == 'coupled' else '-':6s} {path:8s} {best * 1e6:7.0f} us/step mean, "
              f"{med * 1e6:5.0f} us median")
    if args.quick:
        return 0

    print(f"\naccuracy over t = 0 ... {T_COMPARE} s of the thesis scenario (coupled, from rest):")
    q_ref, nfev, wall = reference(model, motion, 1e-9, efforts_fn)
    q_cli, nfev_cli, wall_cli = reference(model, motion, 1e-6, efforts_fn)
    e = np.abs(q_cli - q_ref).max(axis=0)
    print(f"  reference LSODA rtol 1e-9: {nfev} right-hand sides, {wall:.1f} s; the CLI's rtol 1e-6 "
          f"({nfev_cli} RHS, {wall_cli:.1f} s) is within {e[:8].max():.2e} rad, {e[8:].max():.2e} m of it")
    print(f"  {'method':6s} {'step':>7s} {'command':8s} {'max |q - q_ref| servos':>24s} {'rods':>10s}")
    for m in METHODS:
        for dt in (0.5e-3, 1e-3, 2e-3):
            for held in (False, True):
                q, k = run_plant(model, motion, m, dt, held)
                err = np.abs(q - q_ref[k]).max(axis=0)
                j = int(err[:8].argmax())
                print(f"  {m:6s} {dt * 1e3:5.2f}ms {'held' if held else 'exact':8s} {err[:8].max():13.2e} rad "
                      f"(joint {j + 1}) {err[8:].max():9.2e} m", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
