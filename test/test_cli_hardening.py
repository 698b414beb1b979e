"""The offline tool never destructive, never a traceback, never grinding, honest about signals.

Each case of the campaign of bad inputs, run as a user would: the exit status and the one-line
message (naming the file, its role, the data row and the key), and that nothing outside the
output directory changes. Physics checks of the signal half use closed forms (a viscously
damped mode's spectral peak f_n sqrt(1 - 2 zeta^2))."""
import math
import os
import resource
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_vibration import FS, HALF_BIN, T, spectral_peak, tapped

from handarm_ros.cli import main
from handarm_ros.core import CONTROL_NAMES, load_model, load_motion
from handarm_ros.core.direct_run import DirectRun
from handarm_ros.core.effort_inputs import round_trip_efforts
from handarm_ros.core.timegrid import TimeGrid
from handarm_ros.core.model import default_model_path
from handarm_ros.core.motion import default_scenario_path
from handarm_ros.export import read_csv, write_table

REPO = Path(__file__).resolve().parents[1]
FAST = ("--no-plots", "--dt", "0.1")


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("handarm: error: "), err
    for internal in ("Traceback", "np.float64", "array(", "codec", "usecols", "numpy", "NoneType"):
        assert internal not in err, err
    return lines[0]


def write(tmp_path, name, text):
    p = tmp_path / name
    (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
    return p


def scenario_with(tmp_path, old, new, name="s.yaml"):
    text = default_scenario_path().read_text()
    assert old in text
    return write(tmp_path, name, text.replace(old, new, 1))


def handarm(*argv, timeout=120, **kw):
    return subprocess.run([sys.executable, "-m", "handarm_ros.cli", *map(str, argv)], capture_output=True,
                          text=True, timeout=timeout, cwd=kw.pop("cwd", None), check=False, **kw)


# --------------------------------------------------------------------------- 1. outputs never destructive


def test_urdf_out_device_is_refused_and_left_a_device(tmp_path, capsys):
    rc, _, err = run(capsys, "urdf", "--out", "/dev/full")
    assert rc == 2
    assert "--out /dev/full is a character device: only a regular file is written" in one_line(err)
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_urdf_out_fifo_is_refused_and_left_a_fifo(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    rc, _, err = run(capsys, "urdf", "--out", fifo)
    assert rc == 2 and f"--out {fifo} is a FIFO (named pipe)" in one_line(err)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]


def test_urdf_out_directory_leaves_no_temporary_file(tmp_path, capsys):
    target = tmp_path / "d"
    target.mkdir()
    rc, _, err = run(capsys, "urdf", "--out", target)
    assert rc == 2 and f"--out {target} is a directory" in one_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"] and not any(target.iterdir())


@pytest.mark.parametrize("command", [["urdf", "--out", ""], ["scenario", "--out", "", *FAST],
                                     ["simulate", "--out", ""], ["modal", "--finger", "1", "--out", ""]])
def test_empty_output_path_is_refused_before_any_work(tmp_path, capsys, command, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run(capsys, *command)
    assert rc == 2 and "--out: an empty path names no file" in one_line(err)
    assert not any(tmp_path.iterdir())  # nothing written into the current directory


def test_output_directory_that_is_a_file_or_device(tmp_path, capsys):
    f = write(tmp_path, "file", "keep me")
    for path, words in ((f, "is a file: an output directory is needed"),
                        ("/dev/null", "is a character device: an output directory is needed")):
        rc, _, err = run(capsys, "scenario", "--out", path, *FAST)
        assert rc == 2 and words in one_line(err)
    assert f.read_text() == "keep me"


def _full_disk(limit):
    def pre():  # a file may not grow past `limit` bytes: writes fail as on a full disk
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return pre


def test_urdf_on_a_full_disk_names_the_path_and_leaves_the_old_file(tmp_path):
    out = write(tmp_path, "robot.urdf", "old")
    r = handarm("urdf", "--out", out, preexec_fn=_full_disk(10_000))
    assert r.returncode == 2, r.stderr
    line = one_line(r.stderr)
    assert str(out) in line and "too large" in line.lower()
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.urdf"]  # no temporary file left


def test_scenario_on_a_full_disk_names_the_table_and_leaves_nothing(tmp_path):
    out = tmp_path / "out"
    r = handarm("scenario", "--out", out, "--no-plots", "--dt", "1e-3", preexec_fn=_full_disk(200_000))
    assert r.returncode == 2, r.stderr
    line = one_line(r.stderr)
    assert str(out) in line and ".csv" in line
    assert list(out.iterdir()) == []


def test_sigterm_removes_every_temporary_file(tmp_path):
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "handarm_ros.cli", "scenario", "--out", str(out), "--no-plots",
                          "--dt", "1e-5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out.exists() and any(out.iterdir())):  # the tables are being streamed
            assert p.poll() is None and time.monotonic() < deadline, p.stderr.read() if p.stderr else ""
            time.sleep(0.05)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143, err
    assert "handarm: terminated" in err and "Traceback" not in err
    assert list(out.iterdir()) == []



def test_a_temporary_file_is_swept_even_if_no_writer_remembers_it(tmp_path):
    """A signal can land between a temporary file's creation and the code that
    would remember it; the command's last step still removes it, and leaves a
    renamed (finished) output alone."""
    from handarm_ros import outputs

    lost = outputs.temporary_beside(tmp_path / "joints.csv")
    lost.write_text("t\n")
    done = outputs.temporary_beside(tmp_path / "points.csv")
    done.write_text("t\n")
    outputs.renamed(done, tmp_path / "points.csv")
    outputs.remove_temporaries()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["points.csv"]

# --------------------------------------------------------------------------- 2. no traceback


@pytest.mark.parametrize("value, words", [
    ("2024-13-45", "cannot read '2024-13-45' as a timestamp"),
    ("!!int abc", "cannot read 'abc' as an int"),
    ("!!bool maybe", "cannot read 'maybe' as a bool"),
    ("9" * 5000, "a number of 5000 characters, more than 64"),
])
def test_values_the_yaml_library_rejects_name_file_line_and_key(tmp_path, capsys, value, words):
    path = scenario_with(tmp_path, "[0.8, 0.0078]", f"[0.8, {value}]")
    rc, _, err = run(capsys, "scenario", "--out", tmp_path / "out", "--scenario", path, *FAST)
    assert rc == 2
    line = one_line(err)
    lineno = next(i for i, ln in enumerate(path.read_text().splitlines(), 1) if "finger_1_actuator" in ln)
    assert f"scenario file {path}: line {lineno}, parameters.finger_1_actuator.waypoints[1][1]: {words}" in line


def test_the_same_in_a_model_file(tmp_path, capsys):
    text = default_model_path().read_text()
    path = write(tmp_path, "m.yaml", text.replace("gravity: [0.0, 0.0, -9.81]", "gravity: [0.0, 0.0, !!int abc]"))
    assert path.read_text() != text
    rc, _, err = run(capsys, "urdf", "--config", path)
    assert rc == 2 and f"model file {path}: line " in one_line(err) and "gravity[2]: cannot read 'abc'" in err


BOMB = "".join(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}" if i else "1"] * 9) + "]\n" for i in range(9))


@pytest.mark.parametrize("flag, role", [("--scenario", "scenario file"), ("--config", "model file")])
def test_alias_bomb_is_refused_before_it_expands(tmp_path, capsys, flag, role):
    path = write(tmp_path, "bomb.yaml", BOMB)
    assert len(BOMB) < 2000  # 9^9 = 387 million values once expanded
    rc, _, err = run(capsys, "scenario", "--out", tmp_path / "out", flag, path, *FAST)
    assert rc == 2
    assert f"{role} {path}: line 1: anchors and aliases (&name, *name) are not accepted" in one_line(err)


def test_range_check_at_the_users_sampling_whatever_the_span(tmp_path, capsys):
    """--dt 1e8 over a waypoint at 1e9 s: 11 samples, checked exactly (no 1 ms sampling of 1e9 s)."""
    path = scenario_with(tmp_path, '[0.8, "pi/4"]]}', '[0.8, "pi/4"], [1e9, "pi/4"]]}')
    rc, out, err = run(capsys, "scenario", "--out", tmp_path / "out", "--scenario", path, "--dt", "1e8",
                       "--no-plots", "-q")
    assert rc == 0, err
    assert "samples:  11, t = 0 ... 1e+09 s" in out
    _, data = read_csv(tmp_path / "out" / "joints.csv")
    assert data.shape[0] == 11


def test_range_check_names_the_waypoint_and_the_crossing(tmp_path, capsys):
    path = scenario_with(tmp_path, '[0.8, "pi/4"]]}', '[0.8, "pi/4"], [1.8, 2.0]]}')
    rc, _, err = run(capsys, "scenario", "--out", tmp_path / "out", "--scenario", path, *FAST)
    assert rc == 2
    line = one_line(err)
    assert f"scenario file {path}: parameters.arm_joint_1: reaches 2 at t = 1.8 s (waypoint 3)" in line
    # (4.1) from pi/4 at 0.8 s to 2 at 1.8 s crosses pi/2: the closed form's root, to 1e-6 s
    lo, hi = load_model().admissible_ranges[0]
    t = float(line.split("leaving it at t = ")[1].split(" s")[0])
    tau = t - 0.8
    f = math.pi / 4 + (2.0 - math.pi / 4) * (tau - math.sin(2 * math.pi * tau) / (2 * math.pi))
    assert f == pytest.approx(hi, abs=1e-5)


def test_modal_signal_on_a_header_only_csv(tmp_path, capsys):
    path = write(tmp_path, "h.csv", "t,velocity\n")
    rc, _, err = run(capsys, "modal-signal", path)
    assert rc == 2 and f"signal {path}: no data rows, only the header" in one_line(err)


def test_modal_scale_beyond_its_range(capsys):
    rc, _, err = run(capsys, "modal", "--finger", "1", "--scale", "1e300")
    assert rc == 2 and "--scale: must be within 1e-06 ... 1e+06, got 1e+300" in one_line(err)


# --------------------------------------------------------------------------- 3. a FIFO never blocks


@pytest.mark.parametrize("flag, role", [("--config", "model file"), ("--scenario", "scenario file"),
                                        ("--efforts", "efforts table")])
def test_fifo_input_is_refused_without_blocking(tmp_path, flag, role):
    fifo = tmp_path / "in.fifo"
    os.mkfifo(fifo)
    command = "simulate" if flag == "--efforts" else "scenario"
    r = handarm(command, "--out", tmp_path / "out", flag, fifo, "--no-plots", timeout=60)
    assert r.returncode == 2
    assert f"{role} {fifo}: a FIFO (named pipe), not a regular file" in one_line(r.stderr)


def test_fifo_signal_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "sig.fifo"
    os.mkfifo(fifo)
    r = handarm("modal-signal", fifo, timeout=60)
    assert r.returncode == 2 and f"cannot read signal {fifo}: a FIFO" in one_line(r.stderr)


# --------------------------------------------------------------------------- 4. refused before work


@pytest.mark.parametrize("options, words", [
    (["--method", "RK4", "--step", "10"], "--step 10 s is outside what the integrator can do: 1e-06 ... 0.01 s"),
    (["--rtol", "10"], "--rtol 10 is outside what the integrator can do: 1e-13 ... 0.01"),
    (["--coupled", "--control-rate", "1e9"], "--control-rate 1e+09 Hz is outside what the integrator can do"),
    (["--method", "RK4", "--step", "0.2", "--t-end", "3"], "--step 0.2 s is outside"),
])
def test_integrator_options_outside_their_range(tmp_path, capsys, options, words):
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "out", *options)
    assert rc == 2 and words in one_line(err)
    assert not (tmp_path / "out").exists()


def efforts_table(tmp_path, name="e.csv", columns=None, rows=None):
    columns = columns or ["t", *CONTROL_NAMES]
    t = np.linspace(0.0, 0.2, 5)
    rows = rows if rows is not None else [[repr(float(tk))] + ["0.0"] * (len(columns) - 1) for tk in t]
    return write(tmp_path, name, ",".join(columns) + "\n" + "".join(",".join(r) + "\n" for r in rows))


def test_efforts_of_1e300_are_refused_with_row_and_column(tmp_path, capsys):
    rows = [[repr(0.05 * k)] + ["0.0"] * 13 for k in range(5)]
    rows[2][5] = "1e300"
    path = efforts_table(tmp_path, rows=rows)
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "out", "--efforts", path, "--no-plots")
    assert rc == 2
    assert (f"--efforts: efforts table {path}: data row 3, column {CONTROL_NAMES[4]}: 1e+300 is beyond +-1e+06"
            in one_line(err))  # one line: no overflow warnings


def test_efforts_column_written_twice_is_refused(tmp_path, capsys):
    path = efforts_table(tmp_path, columns=["t", *CONTROL_NAMES, CONTROL_NAMES[3]])
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "out", "--efforts", path, "--no-plots")
    assert rc == 2
    assert (f"efforts table {path}: column '{CONTROL_NAMES[3]}' is written twice (columns 5 and 15 of the "
            f"header)") in one_line(err)


def test_efforts_column_of_an_unknown_actuator_is_refused(tmp_path, capsys):
    path = efforts_table(tmp_path, columns=["t", *CONTROL_NAMES, "finger_6_actuator.effort"])
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "out", "--efforts", path, "--no-plots")
    assert rc == 2 and "unknown column 'finger_6_actuator.effort': no actuator 'finger_6_actuator'" in one_line(err)


def test_efforts_extra_text_column_is_ignored_with_a_note(tmp_path, capsys):
    t = np.linspace(0.0, 0.2, 5)
    rows = [[repr(float(tk)), *["0.0"] * 13, "phase-a"] for tk in t]
    path = efforts_table(tmp_path, columns=["t", *CONTROL_NAMES, "label"], rows=rows)
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "out", "--efforts", path, "--no-plots", "-q",
                     "--t-end", "0.1", "--dt", "0.01")
    assert f"handarm: note: efforts table {path}: column label ignored (not an effort)" in err
    assert rc in (0, 1), err  # zero efforts: the arm falls, maybe to a stop; the run is what it is
    assert (tmp_path / "out" / "efforts_applied.csv").exists()
    _, applied = read_csv(tmp_path / "out" / "efforts_applied.csv")
    assert not applied[:, 1:].any()


# --------------------------------------------------------------------------- 5. never grinding


def test_chattering_end_stop_ends_the_run_with_time_and_parameter():
    """RK4 at 0.2 s over 3 s: arm_joint_4's stop would catch and release it tens of thousands of
    times; the rule on the rate of impacts ends the run after 200 within 0.1 s of simulated time."""
    model, motion = load_model(), load_motion()
    q0, qd0, _ = (x[0] for x in motion.evaluate(np.array([0.0])))
    run_ = DirectRun(model, round_trip_efforts(model, motion), (0.0, 3.0), q0, qd0,
                     t_eval=TimeGrid.spanning(0.0, 3.0, 1e-3), method="RK4", step=0.2)
    samples = sum(c.t.size for c in run_.chunks())
    assert not run_.success
    assert "the end stop of arm_joint_4 chatters, 200 impacts in" in run_.message
    assert f"stalled at t = {run_.t_reached:.9g} s" in run_.message
    stops = [ev for ev in run_.events if ev.kind == "stop" and ev.name == "arm_joint_4"]
    assert len(stops) == 200 and stops[-1].t - stops[0].t < 0.1
    assert len(run_.events) < 1000 and run_.nfev < 10_000  # bounded work, not 669,569 right-hand sides
    assert samples == int(run_.t_reached / 1e-3) + 1  # every output up to there


def test_chattering_in_the_cli_exits_1_and_keeps_the_outputs(tmp_path, capsys, monkeypatch):
    import handarm_ros.cli.simulate as sim

    monkeypatch.setattr(sim, "STEP_RANGE", (1e-6, 1.0))  # let the step through to reach the rule
    rc, out, err = run(capsys, "simulate", "--out", tmp_path / "out", "--method", "RK4", "--step", "0.2",
                       "--t-end", "3", "--no-plots", "-q")
    assert rc == 1
    assert "handarm: error: the integration stalled at t = 0.6" in err and "arm_joint_4 chatters" in err
    _, data = read_csv(tmp_path / "out" / "joints.csv")
    assert 600 < data.shape[0] < 700
    assert (tmp_path / "out" / "events.csv").read_text().count(",arm_joint_4,stop,") == 200


# --------------------------------------------------------------------------- 6. modal-signal's time column


def signal_csv(tmp_path, t, x, name="sig.csv"):
    return write_table(tmp_path / name, t, ["velocity"], np.asarray(x)[:, None])


def test_unsorted_time_is_refused_with_its_row(tmp_path, capsys):
    t = T.copy()
    t[[100, 101]] = t[[101, 100]]
    path = signal_csv(tmp_path, t, tapped())
    rc, _, err = run(capsys, "modal-signal", path)
    assert rc == 2 and f"signal {path}: the time goes back at data row 102" in one_line(err)


def test_duplicated_time_is_refused_with_its_row(tmp_path, capsys):
    t = T.copy()
    t[50] = t[49]
    path = signal_csv(tmp_path, t, tapped())
    rc, _, err = run(capsys, "modal-signal", path)
    assert rc == 2 and f"signal {path}: data row 51 repeats t = 0.049 s" in one_line(err)


def test_random_sampling_is_refused(tmp_path, capsys):
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0.0, 10.0, 10_000))
    path = signal_csv(tmp_path, t, np.sin(2 * math.pi * 24.2 * t))
    rc, _, err = run(capsys, "modal-signal", path)
    assert rc == 2 and "not uniformly sampled: the steps scatter by" in one_line(err)


def test_jittered_stamps_are_resampled_with_a_note(tmp_path, capsys):
    rng = np.random.default_rng(2)
    t = T + rng.uniform(-0.05, 0.05, T.size) / FS  # 5 % of a step
    path = signal_csv(tmp_path, t, tapped())
    rc, out, err = run(capsys, "modal-signal", path)
    assert rc == 0, err
    assert "note        resampled linearly on a uniform grid at the median step" in out
    assert abs(float(out.split()[0]) - 24.2) < HALF_BIN


def test_fmax_above_nyquist_is_refused(tmp_path, capsys):
    path = signal_csv(tmp_path, T, tapped())
    rc, _, err = run(capsys, "modal-signal", path, "--fmax", "5000")
    assert rc == 2 and "fmax = 5000 Hz is above the Nyquist frequency 500 Hz" in one_line(err)


def test_record_shorter_than_a_period_of_fmin_is_refused(tmp_path, capsys):
    path = signal_csv(tmp_path, T[:500], tapped()[:500])
    rc, _, err = run(capsys, "modal-signal", path, "--fmin", "1")
    assert rc == 2 and "the record lasts 0.5 s (500 samples), shorter than one period of fmin = 1 Hz" in one_line(err)


# The README's accuracy for drifting records (a ramp and a 0.07 Hz wander of twice the taps'
# amplitude): within 0.03 Hz of the spectral peak at zeta 0.02 ... 0.05 (measured: 0.0035 Hz at
# 0.02, 0.025 Hz at 0.05 over six noise seeds).
DRIFT_ACCURACY = 0.03


@pytest.mark.parametrize("zeta", [0.02, 0.05])
@pytest.mark.parametrize("seed", [0, 3])
def test_a_drifting_record_gives_the_mode_not_the_drift(tmp_path, capsys, zeta, seed):
    drift = 2.0 * (0.3 * T + np.sin(2 * math.pi * 0.07 * T + 0.4))
    x = tapped(31.7, zeta, noise=0.02, seed=seed) + drift
    path = signal_csv(tmp_path, T, x)
    rc, out, err = run(capsys, "modal-signal", path)
    assert rc == 0, err
    f = float(out.split()[0])
    assert abs(f - spectral_peak(31.7, zeta)) < DRIFT_ACCURACY
    assert "low confidence" not in out.splitlines()[0]
    assert out.count("taps        5:") == 1  # no spurious tap from the drift
    assert "next peaks  none" in out


def test_low_confidence_is_said_on_the_first_line(tmp_path, capsys):
    # taps that disagree: the first three ring at 24.2 Hz, the last two at 25.4 Hz
    x = tapped(24.2, taps=(0.5, 2.6, 4.4), amps=(1.0, 0.6, 1.3)) + tapped(25.4, taps=(6.9, 8.3), amps=(0.8, 1.0))
    path = signal_csv(tmp_path, T, x)
    rc, out, err = run(capsys, "modal-signal", path)
    assert rc == 0, err
    first = out.splitlines()[0]
    assert first.split()[1] == "Hz" and "low confidence: " in first
    conf = float(next(ln for ln in out.splitlines() if ln.startswith("confidence")).split()[1])
    assert conf < 0.5


# --------------------------------------------------------------------------- 7. messages


@pytest.mark.parametrize("text", ["", "# only a comment\n", "\n\n   \n"])
def test_empty_or_comment_only_model_names_file_and_role(tmp_path, capsys, text):
    path = write(tmp_path, "m.yaml", text)
    rc, _, err = run(capsys, "urdf", "--config", path)
    assert rc == 2 and f"model file {path}: empty (no YAML mapping: only blanks or comments)" in one_line(err)


def test_dev_null_as_model(capsys):
    rc, _, err = run(capsys, "urdf", "--config", "/dev/null")
    assert rc == 2 and "cannot read model file /dev/null: a device, not a regular file" in one_line(err)


def test_a_list_as_model_names_file_and_role(tmp_path, capsys):
    path = write(tmp_path, "m.yaml", "- 1\n- 2\n")
    rc, _, err = run(capsys, "urdf", "--config", path)
    assert rc == 2 and f"model file {path}: expected a mapping, got list" in one_line(err)


def test_binary_signal_names_the_file(tmp_path, capsys):
    path = write(tmp_path, "sig.csv", b"\xff\xfe\x00\x01" * 100)
    rc, _, err = run(capsys, "modal-signal", path)
    assert rc == 2 and f"signal {path} is a binary file, not a CSV table" in one_line(err)
    path = write(tmp_path, "latin.csv", b"t,v\xff\n0,1\n")
    rc, _, err = run(capsys, "modal-signal", path)
    assert rc == 2 and f"signal {path} is not a text CSV table: byte 0xff in the header" in one_line(err)


def test_efforts_rows_count_from_1_without_library_words(tmp_path, capsys):
    rows = [[repr(0.05 * k)] + ["0.0"] * 13 for k in range(5)]
    rows[0][3] = "oops"
    path = efforts_table(tmp_path, rows=rows)
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "out", "--efforts", path)
    assert rc == 2
    assert f"data row 1, column {CONTROL_NAMES[2]}: cannot read 'oops' as a number" in one_line(err)
    rows = [r[:10] for r in rows]  # ragged: the rows shorter than the header
    path = efforts_table(tmp_path, "r.csv", rows=rows)
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "out", "--efforts", path)
    assert rc == 2 and "data row 1 has 10 values, the header 14 columns" in one_line(err)


def test_an_expression_of_16_terms_is_read(tmp_path):
    expr = "+".join(["pi/64"] * 16)  # 16 terms and 15 operators: pi/4
    path = scenario_with(tmp_path, '[0.8, "pi/4"]]}', f'[0.8, "{expr}"]]}}')
    assert load_motion(path).laws[0].values[1] == pytest.approx(math.pi / 4, abs=1e-15)


def test_a_scenario_too_large_for_the_disk_is_refused_at_once(tmp_path, capsys, monkeypatch):
    """5e4 s at 1 ms: refused for disk space after its first chunk, not after a 49 s range check."""
    import collections
    import shutil

    import handarm_ros.core.motion as motion_mod

    path = scenario_with(tmp_path, '[0.8, "pi/4"]]}', '[0.8, "pi/4"], [5e4, "pi/4"]]}')
    calls = []
    real = motion_mod.Motion.evaluate
    monkeypatch.setattr(motion_mod.Motion, "evaluate", lambda self, t: (calls.append(np.size(t)), real(self, t))[1])
    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**12, 9 * 10**11, 10**11))  # 100 GB free
    rc, _, err = run(capsys, "scenario", "--out", tmp_path / "out", "--scenario", path, "--no-plots")
    assert rc == 2
    assert "the tables (joints.csv, points.csv, efforts.csv, reactions.csv) need about" in one_line(err)
    assert "and only 100.00 GB are free" in err
    assert sum(calls) < 10_000  # the first chunks, not 5e7 samples
    assert list((tmp_path / "out").iterdir()) == []


@pytest.mark.parametrize("command, words", [
    (["modal", "--finger", "1", "--theta", "1e300"], "--theta: must be a number of degrees within -360 ... 360"),
    (["scenario", "--out", "OUT", "--gravity", "1e300", "0", "0"], "--gravity: GX GY GZ must be at most 1e+15"),
    (["scenario", "--out", "OUT", "--tip-force", "1", "0", "0", "-1e300"], "must be at most 1e+15 in magnitude"),
])
def test_option_numbers_are_bounded_in_magnitude(tmp_path, capsys, command, words):
    rc, _, err = run(capsys, *[str(tmp_path / "out") if a == "OUT" else a for a in command])
    assert rc == 2 and words in one_line(err)
    assert not (tmp_path / "out").exists()
