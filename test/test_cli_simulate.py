"""The offline `handarm simulate` (direct dynamics, chapter 7): the round trip reproduces the imposed
motion, tables of efforts drive it, the coupled mode reports statuses and lags, bad options and solver
failures are one-line errors."""
import numpy as np
import pytest

from _cli import DT, PNG_MAGIC, one_line_error, run_main, scenario_run
from handarm_ros.cli import main
from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.core.motion import load_motion
from handarm_ros.export import read_csv, write_table


@pytest.fixture(scope="module")
def scenario_out(tmp_path_factory):
    """`handarm scenario` at the same sampling, without plots: the tables simulate is compared with."""
    return scenario_run(tmp_path_factory.mktemp("scenario") / "out", "--no-plots")[0]


SIM_T_END = "0.2"  # short runs: the coupled mode is stiff for DOP853
SIM_OPTIONS = ("--t-end", SIM_T_END, "--dt", str(DT))
SIM_SAMPLES = 21  # t = 0, 0.01, ..., 0.2
COMPARISON_SUFFIXES = ("q_imposed", "q_sim", "qd_imposed", "qd_sim", "qdd_imposed", "qdd_sim")
# Measured with the scenario's efforts.csv at dt = 0.01 s, cubic spline, to 0.2 s:
# 7.1e-7 rad (arm_joint_3), 1.3e-5 rad/s; 5.9e-11 m (finger_1_actuator), 7.6e-10 m/s.
# (From a 1 ms table the same run gives 1.6e-10 rad: the spline's O(dt^4).)
TABLE_BOUND_Q = {"servo": 2e-6, "linear": 2e-10}
TABLE_BOUND_QD = {"servo": 4e-5, "linear": 3e-9}


def run_simulate(out, *options):
    """main(['simulate', ...]) with stdout captured: (rc, printed summary)."""
    return run_main("simulate", "--out", str(out), *options)


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    """The default round trip to 0.2 s, with plots: (output directory, summary)."""
    out = tmp_path_factory.mktemp("simulate") / "out"
    rc, summary = run_simulate(out, *SIM_OPTIONS)
    assert rc == 0, summary
    return out, summary


@pytest.fixture(scope="module")
def coupled_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("coupled") / "out"
    rc, summary = run_simulate(out, "--coupled", "--no-plots", *SIM_OPTIONS)
    assert rc == 0, summary
    return out, summary


def comparison(out):
    """imposed_vs_simulated.csv as (t, {suffix: (K, 13)})."""
    columns, data = read_csv(out / "imposed_vs_simulated.csv")
    return data[:, 0], {s: np.stack([data[:, columns.index(f"{n}.{s}")] for n in CONTROL_NAMES], -1)
                        for s in COMPARISON_SUFFIXES}


def assert_within(dev, bounds, model, what):
    for k, name in enumerate(CONTROL_NAMES):
        bound = bounds[model.actuators[k].kind]
        assert np.max(np.abs(dev[:, k])) <= bound, f"{what} {name}: {np.max(np.abs(dev[:, k])):.3g} > {bound}"


def test_simulate_joints_csv_has_the_format_of_scenario(sim_run, scenario_out, model):
    out, _ = sim_run
    assert (out / "joints.csv").read_text().splitlines()[0] == (scenario_out / "joints.csv").read_text().splitlines()[0]
    columns, sim = read_csv(out / "joints.csv")
    ref_columns, ref = read_csv(scenario_out / "joints.csv")
    assert columns == ref_columns
    assert sim.shape == (SIM_SAMPLES, ref.shape[1])
    assert np.array_equal(sim[:, 0], ref[:SIM_SAMPLES, 0])  # the same sample times as `scenario`
    # and the kinematics of the simulated motion is the scenario's (every joint, passive ones too)
    np.testing.assert_allclose(sim[0], ref[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(sim[:, 1::3], ref[:SIM_SAMPLES, 1::3], rtol=0, atol=1e-9)


def test_simulate_round_trip_reproduces_the_imposed_motion(sim_run, scenario_out, model):
    out, _ = sim_run
    header = (out / "imposed_vs_simulated.csv").read_text().splitlines()[0]
    assert header == ",".join(["t"] + [f"{n}.{s}" for n in CONTROL_NAMES for s in COMPARISON_SUFFIXES])
    t, c = comparison(out)
    np.testing.assert_allclose(t, load_motion().sample_times(DT)[:SIM_SAMPLES], rtol=0, atol=0)
    q, qd, qdd = load_motion().evaluate(t)
    assert np.array_equal(c["q_imposed"], q) and np.array_equal(c["qd_imposed"], qd)
    assert np.array_equal(c["qdd_imposed"], qdd)
    assert np.max(np.abs(c["q_sim"] - q)) < 1e-6
    assert np.max(np.abs(c["qd_sim"] - qd)) < 1e-6
    assert np.max(np.abs(c["qdd_sim"] - qdd)) < 1e-5
    assert np.array_equal(c["q_sim"][0], q[0]) and np.array_equal(c["qd_sim"][0], qd[0])  # starts on the scenario
    # the applied efforts are the inverse dynamics of the scenario (the efforts.csv of `scenario`)
    columns, applied = read_csv(out / "efforts_applied.csv")
    assert columns == ["t"] + [f"{n}.effort" for n in CONTROL_NAMES]
    ecols, eff = read_csv(scenario_out / "efforts.csv")
    ne = np.stack([eff[:SIM_SAMPLES, ecols.index(f"{n}.effort_ne")] for n in CONTROL_NAMES], -1)
    np.testing.assert_allclose(applied[:, 1:], ne, rtol=1e-9, atol=1e-12 * np.abs(ne).max())


def test_simulate_summary(sim_run):
    _, out = sim_run
    lines = out.splitlines()
    assert "solver:   The solver successfully reached the end of the integration interval." in out
    assert any(ln.startswith("right-hand sides: ") and int(ln.split()[2]) > 10 for ln in lines)
    assert "simulated s per wall s" in out and "wall time" in out
    assert "initial state: q, qd of the scenario at t = 0 s" in out
    for name in CONTROL_NAMES:
        row = [ln.split() for ln in lines if ln.startswith(f"  {name} ")]
        assert len(row) == 1, name
        _, dq, uq, dqd, uqd = row[0]
        assert (uq, uqd) == (("rad", "rad/s") if not name.endswith("actuator") else ("m", "m/s")), row
        assert float(dq) < 1e-6 and float(dqd) < 1e-6
    overall = next(ln for ln in lines if ln.strip().startswith("overall max:"))
    assert " rad (" in overall and " m (" in overall
    assert "14 plots: fig_7_01_arm_joint_1.png ... fig_7_deviation.png" in out
    assert len(lines) <= 40, out


def test_simulate_plots_are_written_and_valid(sim_run, model):
    from handarm_ros.plots import simulation_figure_names

    out, _ = sim_run
    names = simulation_figure_names(model)
    assert names[0] == "fig_7_01_arm_joint_1.png" and names[12] == "fig_7_13_finger_5_actuator.png"
    assert len(names) == 14
    assert sorted(p.name for p in out.glob("*.png")) == sorted(names)
    for name in names:
        p = out / name
        assert p.read_bytes()[:8] == PNG_MAGIC, p
        assert p.stat().st_size > 10_000, p


def test_simulate_from_the_scenario_efforts_csv(tmp_path, scenario_out, model):
    out = tmp_path / "out"
    rc, summary = run_simulate(out, "--efforts", str(scenario_out / "efforts.csv"), "--no-plots", *SIM_OPTIONS)
    assert rc == 0, summary
    assert "columns *.effort_ne), cubic interpolation" in summary
    t, c = comparison(out)
    assert t.size == SIM_SAMPLES
    assert_within(c["q_sim"] - c["q_imposed"], TABLE_BOUND_Q, model, "q")
    assert_within(c["qd_sim"] - c["qd_imposed"], TABLE_BOUND_QD, model, "qd")
    # at the table's own times the spline is the table: the applied efforts are efforts_ne
    _, applied = read_csv(out / "efforts_applied.csv")
    ecols, eff = read_csv(scenario_out / "efforts.csv")
    ne = np.stack([eff[:SIM_SAMPLES, ecols.index(f"{n}.effort_ne")] for n in CONTROL_NAMES], -1)
    np.testing.assert_allclose(applied[:, 1:], ne, rtol=1e-12, atol=1e-14 * np.abs(ne).max())
    assert not list(out.glob("*.png"))  # --no-plots


def test_simulate_from_a_table_with_effort_or_bare_columns(tmp_path, sim_run, model):
    # efforts_applied.csv of a run fed back, half its columns renamed to the bare actuator
    # names, with an unrelated column: a table of `<name>.effort` / `<name>` columns.
    columns, data = read_csv(sim_run[0] / "efforts_applied.csv")
    renamed = [c[:-len(".effort")] if c.startswith("finger_") else c for c in columns[1:]]
    table = write_table(tmp_path / "mine.csv", data[:, 0], renamed + ["comment"],
                        np.column_stack([data[:, 1:], np.zeros(len(data))]))
    out = tmp_path / "out"
    rc, summary = run_simulate(out, "--efforts", str(table), "--no-plots", "--t-end", "0.1", "--dt", str(DT))
    assert rc == 0, summary
    assert "columns *.effort, <name>)" in summary
    _, c = comparison(out)
    assert c["q_sim"].shape == (11, 13)
    assert_within(c["q_sim"] - c["q_imposed"], TABLE_BOUND_Q, model, "q")


def _efforts_table(scenario_out, tmp_path, edit):
    columns, data = read_csv(scenario_out / "efforts.csv")
    columns, data = edit(list(columns), data.copy())
    path = tmp_path / "efforts.csv"
    with open(path, "w") as fh:
        fh.write(",".join(columns) + "\n")
        fh.writelines(",".join(repr(float(x)) for x in row) + "\n" for row in data)
    return path


def _drop(name):
    def edit(columns, data):
        keep = [i for i, c in enumerate(columns) if not c.startswith(name + ".")]
        return [columns[i] for i in keep], data[:, keep]
    return edit


def _set(row, column, value):
    def edit(columns, data):
        data[row, columns.index(column)] = value
        return columns, data
    return edit


@pytest.mark.parametrize("edit, words", [
    (_drop("finger_3_actuator"), ["finger_3_actuator.effort_ne", "finger_3_actuator.effort", "missing column"]),
    (_drop("arm_joint_1"), ["missing column arm_joint_1.effort_ne"]),
    (lambda c, d: (["time"] + c[1:], d), ["missing column 't'"]),
    (lambda c, d: (c, d[:1]), ["at least 2 data rows"]),
    (_set(5, "t", 0.0), ["column t must increase strictly", "data row 6 has t = 0.0 after 0.04"]),
    (_set(3, "arm_joint_4.effort_ne", np.nan), ["data row 4, column arm_joint_4.effort_ne: nan is not a finite"]),
    (lambda c, d: (c + ["extra"], d), ["data row 1 has 27 values, the header 28 columns"]),
], ids=["no-finger-3", "no-arm-1", "no-t", "one-row", "t-not-increasing", "nan", "ragged"])
def test_simulate_malformed_efforts_table_names_the_column(tmp_path, capsys, scenario_out, edit, words):
    path = _efforts_table(scenario_out, tmp_path, edit)
    rc = main(["simulate", "--out", str(tmp_path / "out"), "--efforts", str(path), *SIM_OPTIONS])
    line = one_line_error(capsys.readouterr().err)
    assert rc == 2
    assert line.startswith(f"handarm: error: --efforts: efforts table {path}: "), line
    for w in words:
        assert w in line, line
    assert not (tmp_path / "out").exists()  # refused before any work


def test_simulate_unreadable_efforts_tables(tmp_path, capsys):
    missing = tmp_path / "nope.csv"
    assert main(["simulate", "--out", str(tmp_path / "o"), "--efforts", str(missing), *SIM_OPTIONS]) == 2
    assert str(missing) in one_line_error(capsys.readouterr().err)
    text = tmp_path / "text.csv"
    text.write_text("t," + ",".join(CONTROL_NAMES) + "\n" + "0" + ",1" * 13 + "\n" + "1,1,abc" + ",1" * 11 + "\n")
    assert main(["simulate", "--out", str(tmp_path / "o"), "--efforts", str(text), *SIM_OPTIONS]) == 2
    line = one_line_error(capsys.readouterr().err)
    assert f"efforts table {text}: data row 2, column arm_joint_2: cannot read 'abc' as a number" in line
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    assert main(["simulate", "--out", str(tmp_path / "o"), "--efforts", str(empty), *SIM_OPTIONS]) == 2
    assert "empty file" in one_line_error(capsys.readouterr().err)


def test_simulate_coupled_writes_statuses_and_lags(coupled_run, model):
    import csv

    from handarm_ros.core.actuators import Status

    out, summary = coupled_run
    with open(out / "status.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t"] + [f"{n}.status" for n in CONTROL_NAMES]
    body = rows[1:]
    assert len(body) == SIM_SAMPLES
    assert {s for r in body for s in r[1:]} <= {s.value for s in Status}
    assert [float(r[0]) for r in body] == list(load_motion().sample_times(DT)[:SIM_SAMPLES])
    t, c = comparison(out)
    assert t[-1] == pytest.approx(0.2, abs=1e-15)
    # starts on the scenario's positions, at rest
    assert np.array_equal(c["q_sim"][0], c["q_imposed"][0]) and not np.any(c["qd_sim"][0])
    # arm_joint_2 carries the arm: its servo cannot follow the command. (Gravity
    # back-drives it, so the joint runs ahead of the command: the lag is negative.)
    k = CONTROL_NAMES.index("arm_joint_2")
    lag = c["q_imposed"][-1] - c["q_sim"][-1]
    assert abs(lag[k]) > 0.01
    # the summary: per actuator the fraction of time limited (as in status.csv) and the final lag
    assert "efforts:  coupled:" in summary and "controllers sampled at 1000 Hz" in summary
    assert "integrator: RK4, fixed step 0.001 s" in summary
    statuses = np.array([r[1:] for r in body])
    for i, name in enumerate(CONTROL_NAMES):
        row = next(ln for ln in summary.splitlines() if ln.startswith(f"  {name} ") and "limited" in ln).split()
        assert row[1] == "limited" and row[3] == "%" and row[4] == "lag", row
        fraction = np.isin(statuses[:, i], ["speed-limited", "torque-limited", "stalled"]).mean()
        assert float(row[2]) == pytest.approx(100 * fraction, abs=0.051), row
        assert float(row[5]) == pytest.approx(lag[i], rel=1e-3, abs=1e-12), row
        assert row[6] == ("rad" if model.actuators[i].kind == "servo" else "m")
    assert {"joints.csv", "efforts_applied.csv", "imposed_vs_simulated.csv", "status.csv"} <= {
        p.name for p in out.iterdir()}


@pytest.mark.parametrize("options, words", [
    (["--coupled", "--efforts", "x.csv"], ["--efforts and --coupled"]),
    (["--interp", "linear"], ["--interp", "--efforts"]),
    (["--rtol", "0"], ["--rtol must be a positive number"]),
    (["--atol", "nan"], ["--atol must be a positive number"]),
    (["--t-end", "0"], ["--t-end", "after the scenario's start"]),
    (["--t-end", "inf"], ["--t-end"]),
    (["--dt", "0"], ["dt must be a positive number of seconds"]),
    (["--dt", "1e-300"], ["--dt 1e-300 s over t = 0 ... 0.8 s makes 8e+299 samples"]),
    (["--coupled", "--rtol", "1e-3"], ["--rtol applies to an error-controlled --method, not to RK4"]),
    (["--step", "1e-3"], ["--step is RK4's fixed step; --method DOP853 chooses its own steps"]),
    (["--control-rate", "100"], ["--control-rate applies to --coupled only"]),
    (["--coupled", "--control-rate", "0"], ["--control-rate must be a positive number"]),
    (["--method", "RK4", "--step", "-1e-3"], ["--step must be a positive number, got -0.001"]),
])
def test_simulate_bad_options_are_refused(tmp_path, capsys, options, words):
    out = tmp_path / "out"
    rc = main(["simulate", "--out", str(out), *options])
    line = one_line_error(capsys.readouterr().err)
    assert rc == 2
    for w in words:
        assert w in line, line
    assert not out.exists()


def test_simulate_has_no_backend_choice_left(tmp_path, capsys):
    """One implementation of the inverse dynamics: a --backend option is refused by argparse."""
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--out", str(tmp_path / "out"), "--backend", "numpy", *SIM_OPTIONS])
    assert exc.value.code == 2 and "unrecognized arguments: --backend" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_simulate_solver_failure_exits_1_and_keeps_what_it_has(tmp_path, capsys, monkeypatch):
    from handarm_ros.core import direct_run as direct
    from handarm_ros.core.errors import DynamicsError

    # a stall: the detector made to fire after 2 steps (each advancing less than 1 s)
    monkeypatch.setattr(direct, "STALL_STEPS", 2)
    monkeypatch.setattr(direct, "STALL_MEAN_STEP", 1.0)
    out = tmp_path / "out"
    rc = main(["simulate", "--out", str(out), "--no-plots", "--t-end", "0.05", "--dt", str(DT)])
    captured = capsys.readouterr()
    assert rc == 1
    line = one_line_error(captured.err)
    assert line.startswith("handarm: error: the integration stalled at t = "), line
    assert "2 steps advanced only" in line and "largest acceleration" in line
    t_stop = float(line.split("at t = ")[1].split(" s:")[0])
    assert 0.0 < t_stop < 0.05
    assert f"(stopped at t = {t_stop:g} s)" in captured.out
    for name in ("joints.csv", "imposed_vs_simulated.csv", "efforts_applied.csv"):
        _, data = read_csv(out / name)
        assert data.shape[0] == int(np.floor(t_stop / DT + 1e-9)) + 1, name  # every output up to the stall
        assert data[-1, 0] <= t_stop

    # the equations cannot be solved at some point: what was computed is written, exit 1
    from handarm_ros.core.direct_kernel import StateRhs

    real = StateRhs.imposed  # the round trip's right-hand side

    def singular(self, xm, x, free):
        if singular.calls > 30:
            raise DynamicsError("mass matrix is not positive definite: the 3-th leading minor is not positive")
        singular.calls += 1
        return real(self, xm, x, free)

    singular.calls = 0
    monkeypatch.setattr(direct, "STALL_STEPS", 1000)
    monkeypatch.setattr(StateRhs, "imposed", singular)
    rc = main(["simulate", "--out", str(out), "--no-plots", "--t-end", "0.05", "--dt", str(DT)])
    line = one_line_error(capsys.readouterr().err)
    assert rc == 1 and "the equations of motion could not be solved at t = " in line
    assert "mass matrix is not positive definite" in line
    _, data = read_csv(out / "joints.csv")
    assert 1 <= data.shape[0] < 6


def test_simulate_round_trip_holds_under_loads(tmp_path):
    # the same loads in the inverse dynamics that makes the efforts and in the
    # direct dynamics that replays them: the motion comes back
    rc, out = run_simulate(tmp_path / "loads", "--no-plots", "--t-end", "0.2", "--dt", "0.01",
                           "--tip-force", "2", "0", "0", "3", "--tip-moment", "1", "0", "0.01", "0",
                           "--payload", "0.1", "0.05", "0", "0", "--gravity", "0.5", "0", "-9.81")
    assert rc == 0, out
    assert "tip force finger 2 (0, 0, 3) N" in out and "payload 0.1 kg" in out
    cols, data = read_csv(tmp_path / "loads" / "imposed_vs_simulated.csv")
    for name in CONTROL_NAMES:
        dev = np.abs(data[:, cols.index(f"{name}.q_sim")] - data[:, cols.index(f"{name}.q_imposed")]).max()
        assert dev < 1e-8, (name, dev)
