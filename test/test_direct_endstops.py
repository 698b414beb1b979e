"""End stops, stalls and the coupled mode of the direct dynamics.

A parameter reaching an end of its admissible range (a servo's mechanical
range, a rod's usable stroke) stops there (plastic impact), is held while its
stop has to push, and is released when its effort pulls it back; the events
are located in time and reported. The integration never grinds: a chatter
ends the run with the time and the cause. The coupled mode samples its
actuator controllers (zero-order hold at 1 kHz) and integrates with RK4,
which matches an error-controlled method on the same model; the sizing
report and the coupled run tell the same story about fingers driven at their
no-load speed.
"""
import numpy as np
import pytest

from handarm_ros.cli import main
from handarm_ros.core import CONTROL_NAMES, load_motion
from handarm_ros.core import direct_run
from handarm_ros.core.actuators import Status, actuator_models
from handarm_ros.core.coupling import ActuatorBank, actuator_states, coupled_efforts
from handarm_ros.core.direct_run import DirectRun, simulate
from handarm_ros.core.effort_inputs import EffortInput, motion_at, round_trip_efforts
from handarm_ros.core.eom import mass_matrix_and_bias
from handarm_ros.core.timegrid import TimeGrid
from handarm_ros.core.dynamics import efforts
from handarm_ros.core.motion import build_motion
from handarm_ros.export import read_csv
from handarm_ros.sizing import format_report, size_actuators
from _states import random_states

K2 = CONTROL_NAMES.index("finger_2_actuator")
ARM2 = CONTROL_NAMES.index("arm_joint_2")
ONLY_FINGER_2 = np.array([k == K2 for k in range(13)])


@pytest.fixture(scope="module")
def motion():
    return load_motion()


def _rod_push(model, force, t_end, t_eval, q0=None, **kw):
    """Finger 2's rod alone (all else locked) under a constant force from rest."""
    q0 = load_motion().evaluate(np.array([0.0]))[0][0] if q0 is None else q0
    eff = np.zeros(13)
    eff[K2] = force
    return simulate(model, EffortInput.constant(eff), (0.0, t_end), q0, np.zeros(13), free=ONLY_FINGER_2,
                    t_eval=t_eval, **kw)


# --------------------------------------------------------------------------- a rod at its stroke end


def test_rod_stops_at_the_end_of_its_usable_stroke(model):
    """20 N extending the rod from 2 mm (100 kg of reflected rotor inertia: ~0.2
    m/s^2) reaches the 21 mm end at ~0.43 s (measured, at 87 mm/s), and stays
    there: q on the end, at rest."""
    hi = model.admissible_ranges[K2, 1]
    t = np.linspace(0.0, 1.0, 101)
    sim = _rod_push(model, 20.0, 1.0, t)
    assert sim.success, sim.message
    assert [(ev.name, ev.kind, ev.end) for ev in sim.events] == [("finger_2_actuator", "stop", "upper")]
    ev = sim.events[0]
    assert ev.position == hi and ev.speed > 0.0
    after = sim.t > ev.t
    assert np.all(sim.q[after, K2] == hi) and np.all(sim.qd[after, K2] == 0.0) and np.all(sim.qdd[after, K2] == 0.0)
    assert np.all(sim.held[after, K2]) and not np.any(sim.held[~after, K2])
    assert np.all(sim.q[:, K2] <= hi)
    # the event time is where the same motion without stops crosses the end
    free_run = _rod_push(model, 20.0, ev.t, [0.0, ev.t], stops=False)
    assert free_run.q[-1, K2] == pytest.approx(hi, abs=1e-11)
    assert free_run.qd[-1, K2] == pytest.approx(ev.speed, rel=1e-6)


def test_rod_released_when_its_effort_pulls_it_back(model):
    """+20 N until 0.8 s (at the end from ~0.43 s), then -20 N: held until the
    force reverses, then it leaves the end inwards."""
    t_tab = np.array([0.0, 0.8, 0.8 + 1e-9, 1.2])
    eff = np.zeros((4, 13))
    eff[:, K2] = [20.0, 20.0, -20.0, -20.0]
    q0 = load_motion().evaluate(np.array([0.0]))[0][0]
    t = np.linspace(0.0, 1.2, 121)
    sim = simulate(model, EffortInput.from_table(t_tab, eff, "previous"), (0.0, 1.2), q0, np.zeros(13),
                   free=ONLY_FINGER_2, t_eval=t)
    assert sim.success, sim.message
    kinds = [(ev.kind, ev.end) for ev in sim.events]
    assert kinds == [("stop", "upper"), ("release", "upper")], sim.events
    release = sim.events[1]
    assert 0.8 <= release.t <= 0.8 + 2e-9
    later = sim.t > 0.85
    assert np.all(sim.q[later, K2] < model.admissible_ranges[K2, 1]) and np.all(sim.qd[later, K2] < 0.0)


def test_plastic_impact_changes_the_momentum_of_the_stopped_parameter_only(model):
    """The impulse acts on the stopped parameter alone: A qd changes in that
    component only, its speed becomes 0, and the kinetic energy drops."""
    rng = np.random.default_rng(5)
    q, qd, _ = random_states(model, rng, 3)
    run = DirectRun(model, EffortInput.constant(np.zeros(13)), (0.0, 1.0), q[0], qd[0])
    for i in range(3):
        for k in (ARM2, K2):
            x = np.concatenate([q[i], qd[i]])
            limit = float(q[i, k])
            end = "upper" if qd[i, k] > 0 else "lower"
            run.events.clear()
            x_after, held, _ = run._apply(0.0, x, ("stop", k, end, limit), np.zeros(13, bool), np.zeros(13))
            A, _ = mass_matrix_and_bias(model, q[i], qd[i])
            dp = A @ (x_after[13:] - qd[i])
            others = np.delete(dp, k)
            assert x_after[13 + k] == 0.0
            assert np.abs(others).max() <= 1e-12 * np.abs(A @ qd[i]).max()
            assert 0.5 * x_after[13:] @ A @ x_after[13:] < 0.5 * qd[i] @ A @ qd[i]
            assert run.events[0].kind == "stop" and run.events[0].speed == qd[i, k]


# --------------------------------------------------------------------------- a servo at its range


@pytest.fixture(scope="module")
def coupled_08(model, motion):
    q0 = motion.evaluate(np.array([0.0]))[0][0]
    t = np.linspace(0.0, 0.8, 801)
    sim = simulate(model, coupled_efforts(model, motion, control_rate=1000.0), (0.0, 0.8), q0, np.zeros(13),
                   t_eval=t, method="RK4", step=1e-3)
    assert sim.success, sim.message
    return sim


def test_servo_stops_at_its_mechanical_range(model, motion, coupled_08):
    """The shoulder servo cannot hold the arm (0.59 N m against ~3.8 N m): gravity
    back-drives joint 2 to its range's end at pi, where it stops and stays."""
    sim = coupled_08
    stops = [ev for ev in sim.events if ev.name == "arm_joint_2"]
    assert stops and stops[0].kind == "stop" and stops[0].end == "upper" and stops[0].position == np.pi
    t_stop = stops[0].t
    assert 0.4 < t_stop < 0.7
    held = sim.held[:, ARM2]
    assert np.all(sim.q[held, ARM2] == np.pi)
    r = model.admissible_ranges
    assert np.all(sim.q[:, :8] <= r[:8, 1]) and np.all(sim.q[:, :8] >= r[:8, 0])
    st = actuator_states(model, sim, motion)
    assert set(st[held, ARM2]) == {Status.AT_STROKE_END.value}


def test_round_trip_past_the_scenario_end_stays_in_the_strokes(tmp_path, capsys):
    """`simulate --t-end 1.2`: past 0.8 s the efforts hold the final pose, but the
    rods still move at 12.75 and 15 mm/s: finger 1's reaches the end of its usable
    stroke and stops there; nothing leaves its range, the run ends in time."""
    out = tmp_path / "o"
    rc = main(["simulate", "--out", str(out), "--t-end", "1.2", "--no-plots", "--quiet"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert ("note:     past the scenario's end (t = 0.8 s) the efforts are those that hold its final "
            "pose") in captured.out
    assert "finger_1_actuator stopped at its lower end 0.006 m" in captured.out
    cols, data = read_csv(out / "imposed_vs_simulated.csv")
    model_ranges = __import__("handarm_ros.core", fromlist=["load_model"]).load_model().admissible_ranges
    for k, name in enumerate(CONTROL_NAMES):
        q = data[:, cols.index(f"{name}.q_sim")]
        assert np.all(q >= model_ranges[k, 0] - 1e-12) and np.all(q <= model_ranges[k, 1] + 1e-12), name
    ecols = (out / "events.csv").read_text().splitlines()
    assert ecols[0] == "t,parameter,event,end,position,speed"
    assert any(",finger_1_actuator,stop,lower,0.0060000000000000001," in ln for ln in ecols[1:])


# --------------------------------------------------------------------------- never grinds


def test_a_chattering_effort_ends_as_a_stall_not_a_hang(model, motion):
    """An effort switching every 0.3 us forces the error-controlled method to
    tiny steps: the window detector ends the run after STALL_STEPS steps,
    naming the time, with what was computed."""
    q0, qd0, _ = (x[0] for x in motion.evaluate(np.array([0.0])))
    base = round_trip_efforts(model, motion)
    fn = lambda t: base(t) + np.sign(np.sin(1e7 * t)) * 0.5  # noqa: E731
    run = DirectRun(model, EffortInput(fn, "chatter"), (0.0, 0.1), q0, qd0, t_eval=np.linspace(0.0, 0.1, 101),
                    efforts_fn=None)
    chunks = list(run.chunks())
    assert not run.success
    assert run.message.startswith("the integration stalled at t = ")
    assert f"{direct_run.STALL_STEPS} steps advanced only" in run.message
    assert 0.0 <= run.t_reached < 0.01
    assert sum(c.t.size for c in chunks) >= 1  # the outputs up to there


# --------------------------------------------------------------------------- the coupled mode


def test_actuator_bank_is_the_actuator_models(model):
    """The vectorised drive equals ServoModel/LinearActuatorModel.effort and
    status_at, actuator by actuator, at random commands and states (inside the
    deadband, saturated, beyond the range, back-driven)."""
    acts = actuator_models(model)
    bank = ActuatorBank.of(model)
    rng = np.random.default_rng(9)
    r = model.admissible_ranges
    n = 400
    q = rng.uniform(r[:, 0], r[:, 1], size=(n, 13))
    span = r[:, 1] - r[:, 0]
    cmd = q + rng.choice([0.0, 1e-5, 1e-3, 0.05, 0.5], size=(n, 13)) * span * rng.choice([-1, 1], size=(n, 13))
    cmd[::7] = r[:, 1] + 0.1 * span  # beyond the range
    w0 = bank.w0
    qd = rng.normal(size=(n, 13)) * w0 * rng.choice([0.0, 0.5, 1.0, 1.2], size=(n, 13))
    eff = bank.effort(bank.duty(cmd, q), qd)
    st = bank.status(cmd, q, qd)
    for k, a in enumerate(acts):
        ref = np.array([a.effort(c, x, v) for c, x, v in zip(cmd[:, k], q[:, k], qd[:, k], strict=True)])
        np.testing.assert_array_equal(eff[:, k], ref)
        ref_st = [a.status_at(c, x, v).value for c, x, v in zip(cmd[:, k], q[:, k], qd[:, k], strict=True)]
        assert list(st[:, k]) == ref_st, CONTROL_NAMES[k]
    assert len(set(st.ravel())) >= 4


def test_motion_at_one_time_is_motion_evaluate(motion):
    data = {"name": "multi", "parameters": {n: {"law": law.law, "waypoints": [[float(a), float(b)] for a, b in
                                                                             zip(law.times, law.values, strict=True)]}
                                            for n, law in zip(CONTROL_NAMES, motion.laws, strict=True)}}
    data["parameters"]["arm_joint_3"] = {"law": "smooth", "waypoints": [[0.1, 0], [0.3, 1], [0.5, -0.5], [0.7, 0.2]]}
    data["parameters"]["finger_2_actuator"] = {"law": "linear", "waypoints": [[0.2, 0.002], [0.4, 0.01], [0.6, 0.003]]}
    data["parameters"]["arm_joint_6"] = {"law": "smooth", "waypoints": [[0.3, 0.2]]}
    for m in (motion, build_motion(data)):
        at = motion_at(m)
        ts = np.concatenate([np.linspace(-0.5, 1.5, 801), [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]])
        ref = m.evaluate(ts)
        got = [np.array([at(t)[i] for t in ts]) for i in range(3)]
        for i in range(3):
            np.testing.assert_array_equal(got[i], ref[i])


def test_round_trip_efforts_past_the_end_hold_the_final_pose(model, motion):
    e = round_trip_efforts(model, motion)
    q_end = motion.evaluate(np.array([0.8]))[0]
    hold = efforts(model, q_end, np.zeros((1, 13)), np.zeros((1, 13)))[0]
    np.testing.assert_allclose(e(1.5), hold, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(e.at(np.array([1.0, 2.0])), [hold, hold], rtol=1e-14, atol=1e-15)


def test_coupled_rk4_matches_an_error_controlled_method(model, motion):
    """The sampled-controller model (1 kHz, zero-order hold) is smooth between
    ticks: RK4 at one step a tick matches DOP853 at rtol 1e-9 on the same model
    (measured 3e-9 rad, 1e-11 m over 0.8 s); asserted over 0.3 s to 1e-7 rad,
    1e-9 m. The continuous-loop model differs from it by the sampling itself
    (~1e-3 rad)."""
    q0 = motion.evaluate(np.array([0.0]))[0][0]
    t = np.linspace(0.0, 0.3, 31)
    rk4 = simulate(model, coupled_efforts(model, motion, control_rate=1000.0), (0.0, 0.3), q0, np.zeros(13),
                   t_eval=t, method="RK4", step=1e-3)
    ref = simulate(model, coupled_efforts(model, motion, control_rate=1000.0), (0.0, 0.3), q0, np.zeros(13),
                   t_eval=t, method="DOP853", rtol=1e-9, atol=1e-12)
    assert rk4.success and ref.success
    dq = np.abs(rk4.q - ref.q).max(axis=0)
    assert dq[:8].max() < 1e-7 and dq[8:].max() < 1e-9
    assert rk4.nfev < ref.nfev / 2


def test_coupled_mode_thesis_scenario_and_two_seconds_beyond(tmp_path, capsys):
    """The thesis scenario and two seconds of holding its last waypoints: to 2.8 s, RK4 at 1 kHz,
    ~11,200 right-hand sides (four a step), arm_joint_2 stopped at pi on the way."""
    rc = main(["simulate", "--out", str(tmp_path / "c"), "--coupled", "--t-end", "2.8", "--no-plots", "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "integrator: RK4, fixed step 0.001 s" in out
    nfev = int(next(ln for ln in out.splitlines() if ln.startswith("right-hand sides:")).split()[2])
    assert nfev < 4 * 2800 * 1.2
    assert "arm_joint_2 stopped at its upper end 3.14159 rad" in out


# --------------------------------------------------------------------------- one story


def test_sizing_and_coupled_mode_tell_one_story(model, motion, coupled_08):
    """Fingers 2-5 are asked for 15 mm/s, their no-load speed: the sizing puts
    them beyond the force-speed line (no force left at that speed) and says how
    slow they run under their load; the coupled run has them at full drive
    (torque-limited) almost all the time. Finger 1, at 85 % of it, is inside
    the line and seldom limited."""
    t = motion.sample_times(1e-3)
    q, qd, qdd = motion.evaluate(t)
    reports = {r.name: r for r in size_actuators(model, t, efforts(model, q, qd, qdd), qd)}
    text = format_report(reports.values())
    st = actuator_states(model, coupled_08, motion)
    limited = np.isin(st, ["torque-limited", "speed-limited", "stalled"]).mean(axis=0)
    for d in range(2, 6):
        name = f"finger_{d}_actuator"
        r = reports[name]
        assert np.isinf(r.force_speed_ratio) and r.force_speed_intervals == ((0.0, 0.8),)
        assert r.status == "ok"  # the ratings themselves (64 N, 15 mm/s) are not exceeded
        assert limited[CONTROL_NAMES.index(name)] > 0.9
        line = next(ln for ln in text.splitlines() if ln.startswith(f"  {name}: at 0.000-0.800 s; asked 15 mm/s"))
        assert "it reaches 14.95 mm/s (0.3" in line and "% slow)" in line
    r1 = reports["finger_1_actuator"]
    assert r1.force_speed_ratio < 0.1 and not r1.force_speed_intervals
    assert limited[CONTROL_NAMES.index("finger_1_actuator")] < 0.1
    assert "4 linear actuators are beyond the force-speed line" in text
    assert "force-speed" in text.splitlines()[text.splitlines().index(next(
        ln for ln in text.splitlines() if ln.startswith("linear actuator")))]


def test_a_held_table_costs_about_one_step_a_row(model, motion):
    """A zero-order-hold table jumps at every row: the integrator restarts
    there and, inside a row, sees the row's value up to its end (the left
    limit), so a step landing on the next row is not rejected down to 1e-10 s
    (before: ~330 right-hand sides a row; now one DOP853 step, 12-14)."""
    ts = np.arange(0.0, 0.1 + 1e-12, 1e-3)
    table = efforts(model, *motion.evaluate(ts))
    q, qd, _ = (x[0] for x in motion.evaluate(ts[:1]))
    for kind in ("previous", "linear"):
        sim = simulate(model, EffortInput.from_table(ts, table, kind), (0.0, 0.1), q, qd, t_eval=ts[::10],
                       efforts_fn=None)
        assert sim.success, sim.message
        assert sim.nfev <= 20 * (ts.size - 1), kind
        # the rows' values are applied over their rows: the outputs' efforts are the table's
        np.testing.assert_allclose(sim.efforts, table[::10], rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------- failures that tell the truth


def _push_out(model, **kw):
    """Finger 2's rod driven by 10 kN with the end stops off and RK4 at 1 ms: within 0.02 s its slider-crank
    passes the point where it can close (past the usable stroke, 21 mm)."""
    q0, qd0 = (x[0] for x in load_motion().evaluate(np.array([0.0]))[:2])
    eff = np.zeros(13)
    eff[K2] = 1e4
    return DirectRun(model, EffortInput.constant(eff), (0.0, 0.3), q0, qd0, stops=False, method="RK4", step=1e-3,
                     t_eval=TimeGrid.spanning(0.0, 0.3, 1e-3), **kw)


def test_leaving_the_assembly_range_ends_the_run_naming_time_and_finger(model):
    run = _push_out(model)
    chunks = list(run.chunks())
    t = np.concatenate([c.t for c in chunks])
    assert not run.success
    msg = run.message
    assert msg.startswith(f"the motion left the assembly range at t = {run.t_reached:.9g} s"), msg
    assert "finger slider-crank O11 O12 A O13 loop of finger 2 cannot close" in msg and "sample" not in msg
    assert "finger_2_actuator = " in msg and "admissible range being [0, 0.021] m" in msg
    assert 0.005 < run.t_reached < 0.1 and t[-1] <= run.t_reached + 1e-12
    assert np.allclose(np.diff(t), 1e-3) and t[0] == 0.0  # every output up to the failure, none after
    q = np.concatenate([c.q for c in chunks])
    assert q[-1, K2] > 0.021  # past the usable stroke, where it still closed


def test_an_output_that_cannot_be_evaluated_keeps_those_before(model):
    """The efforts at the outputs (a batch call of their own) fail from t = 0.05 s: the run ends there,
    naming the time, and yields every output before it."""
    q0, qd0 = (x[0] for x in load_motion().evaluate(np.array([0.0]))[:2])
    hold = efforts(model, q0, np.zeros(13), np.zeros(13))[0]

    def batch(t, q=None, qd=None):
        if np.any(t >= 0.05):
            raise ValueError("efforts at t = 0.05 s contain non-finite values")
        return np.tile(hold, (len(t), 1))

    run = DirectRun(model, EffortInput(lambda t: hold, "hold", batch=batch), (0.0, 0.1), q0, np.zeros(13),
                    t_eval=TimeGrid.spanning(0.0, 0.1, 1e-3))
    t = np.concatenate([c.t for c in run.chunks()])
    assert not run.success and "at t = 0.05 s" in run.message and "non-finite" in run.message, run.message
    np.testing.assert_allclose(t, np.arange(50) * 1e-3, atol=1e-12)
    assert run.t_reached == pytest.approx(0.05)


def test_simulate_cli_leaving_the_assembly_range_exits_1_with_its_outputs(tmp_path, capsys, monkeypatch):
    """`handarm simulate`: the run ends with the time and the finger on one line, exit code 1 (the work
    ran but did not complete, not a usage error) and the tables of everything computed up to there."""
    real = direct_run.DirectRun

    def without_stops(*args, **kw):  # the CLI always has end stops: take them away to get past the range
        kw["stops"] = False
        return real(*args, **kw)

    monkeypatch.setattr(direct_run, "DirectRun", without_stops)
    table = tmp_path / "push.csv"
    table.write_text("t," + ",".join(CONTROL_NAMES) + "\n" +
                     "".join(f"{t}," + ",".join("1e4" if k == K2 else "0" for k in range(13)) + "\n" for t in (0, 1)))
    out = tmp_path / "out"
    rc = main(["simulate", "--out", str(out), "--efforts", str(table), "--method", "RK4", "--step", "1e-3",
               "--t-end", "0.3", "--no-plots", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert err[-1].startswith("handarm: error: the motion left the assembly range at t = ") and "finger 2" in err[-1]
    cols, data = read_csv(out / "imposed_vs_simulated.csv")
    assert 5 <= data.shape[0] < 300 and (out / "joints.csv").is_file() and (out / "efforts_applied.csv").is_file()
    assert not any("Traceback" in line for line in err)


# --------------------------------------------------------------------------- the compiled stepping


@pytest.mark.parametrize("dt", [1e-3, 4e-4])
def test_compiled_coupled_stepping_is_the_python_stepping(model, motion, monkeypatch, dt):
    """The coupled mode's RK4 in compiled chunks (core.direct_kernel) against the same run stepped in
    Python (integrators.RK4 over the right-hand side, a step at a time), over the thesis scenario: the same
    stop of arm_joint_2 at the same instant (held after it), q and qd equal to rounding (the same
    operations), the efforts equal, the accelerations to 1e-12 of their scale (Cholesky against the
    outputs' LU). With outputs every 0.4 ms most fall within a step, from RK4's continuous extension."""
    q0 = motion.evaluate(np.array([0.0]))[0][0]
    grid = TimeGrid.spanning(0.0, 0.8, dt)

    def run():
        r = DirectRun(model, coupled_efforts(model, motion, control_rate=1000.0), (0.0, 0.8), q0, np.zeros(13),
                      t_eval=grid, method="RK4", step=1e-3, chunk=150)
        chunks = list(r.chunks())
        assert r.success, r.message
        assert max(c.t.size for c in chunks) <= 2 * 150  # streamed in bounded chunks
        cat = {f: np.concatenate([getattr(c, f) for c in chunks]) for f in ("t", "q", "qd", "qdd", "efforts", "held")}
        return r, cat

    fast, a = run()
    monkeypatch.setattr(DirectRun, "_compiled_stepper", lambda self: None)
    slow, b = run()
    assert [(e.name, e.kind, e.end) for e in fast.events] == [("arm_joint_2", "stop", "upper")]
    assert [(e.t, e.index, e.kind, e.speed) for e in fast.events] == \
        [(e.t, e.index, e.kind, e.speed) for e in slow.events]
    np.testing.assert_array_equal(a["t"], b["t"])
    np.testing.assert_array_equal(a["held"], b["held"])
    assert a["held"][:, ARM2].any()
    np.testing.assert_allclose(a["q"], b["q"], rtol=0, atol=1e-13)
    np.testing.assert_allclose(a["qd"], b["qd"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(a["efforts"], b["efforts"], rtol=0, atol=1e-10 * np.abs(b["efforts"]).max())
    np.testing.assert_allclose(a["qdd"], b["qdd"], rtol=0, atol=1e-12 * np.abs(b["qdd"]).max())
    # four right-hand sides a step, the stop's holding force from the step's end (Python: evaluated again)
    assert 4 * 800 <= fast.nfev <= slow.nfev
