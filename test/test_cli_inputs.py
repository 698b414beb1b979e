"""Every input of the offline tool refused cleanly: one line
``handarm: error: ...`` naming the culprit, exit status 2, never a traceback
or a numpy repr; valid but implausible values are warned about and kept;
number options read negative numbers in scientific notation; a dt that does
not divide the interval still ends on the end time; a closed stdout pipe
ends the run quietly."""
import os
import re
from pathlib import Path
import subprocess
import sys
import warnings

import numpy as np
import pytest
import yaml

from handarm_ros.cli import MAX_SAMPLES, main
from handarm_ros.core import ConfigError, build_model, load_model, load_motion
from handarm_ros.core.config_schema import MAX_EXPRESSION_CHARS, PlausibilityWarning, read_yaml
from handarm_ros.core.model import default_model_path
from handarm_ros.core.motion import default_scenario_path
from handarm_ros.export import read_csv

REPO = Path(__file__).resolve().parents[1]
FAST = ("--no-plots", "--dt", "0.1")  # 9 samples: each run well under a second


def run(capsys, *argv):
    """main(argv): (exit status, stdout, stderr)."""
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line_error(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("handarm: error: "), err
    assert "Traceback" not in err and "np.float64" not in err and "array(" not in err, err
    return lines[0]


def scenario(tmp_path, capsys, *options):
    out = tmp_path / "out"
    return (*run(capsys, "scenario", "--out", out, *FAST, *options), out)


def refused(tmp_path, capsys, *options):
    rc, _, err, out = scenario(tmp_path, capsys, *options)
    assert rc == 2, err
    assert not out.exists()  # refused before any work
    return one_line_error(err)


def model_text():
    return default_model_path().read_text()


def scenario_text():
    return default_scenario_path().read_text()


def write(tmp_path, name, data):
    path = tmp_path / name
    (path.write_bytes if isinstance(data, bytes) else path.write_text)(data)
    return path


# --------------------------------------------------------------------------- files


def test_binary_model_file(tmp_path, capsys):
    path = write(tmp_path, "model.png", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)))
    line = refused(tmp_path, capsys, "--config", path)
    assert f"{path} is a binary file, not a YAML model file" in line


def test_non_utf8_scenario_file(tmp_path, capsys):
    text = scenario_text().replace("name: thesis section 4.5", "name: th\xe8se")
    path = write(tmp_path, "latin1.yaml", text.encode("latin-1"))
    line = refused(tmp_path, capsys, "--scenario", path)
    lineno = next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith("name:"))
    assert f"{path} is not UTF-8 text: byte 0xe8 at line {lineno}, column 9" in line


def test_utf8_with_bom_is_read(tmp_path):
    path = write(tmp_path, "bom.yaml", b"\xef\xbb\xbf" + scenario_text().encode())
    assert load_motion(path).name == "thesis section 4.5"


def test_endless_device_is_refused_without_reading_it(tmp_path, capsys):
    line = refused(tmp_path, capsys, "--config", "/dev/zero")
    assert "cannot read model file /dev/zero: a device, not a regular file" in line


def test_huge_file_is_refused_without_reading_it_all(tmp_path, capsys):
    path = tmp_path / "huge.yaml"
    with open(path, "wb") as fh:  # sparse: 17 MiB of zeros on no disk
        fh.truncate(17 * 2**20)
    line = refused(tmp_path, capsys, "--config", path)
    assert f"{path} is larger than 16 MiB: not a model file" in line


def test_directory_as_scenario(tmp_path, capsys):
    line = refused(tmp_path, capsys, "--scenario", tmp_path)
    assert f"cannot read scenario file {tmp_path}" in line


def test_duplicate_key_in_the_model_names_the_key_and_both_lines(tmp_path, capsys):
    text = model_text()
    first = next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith("gravity:"))
    path = write(tmp_path, "dup.yaml", text + "gravity: [0.0, 0.0, 9.81]\n")
    line = refused(tmp_path, capsys, "--config", path)
    last = len(text.splitlines()) + 1
    assert f"{path}: key 'gravity' is written twice, at lines {first} and {last}" in line


def test_duplicate_key_nested_in_the_scenario(tmp_path, capsys):
    lines = scenario_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.strip().startswith("arm_joint_3:"))
    lines.insert(k + 1, lines[k])  # the same parameter written twice, one below the other
    path = write(tmp_path, "dup.yaml", "\n".join(lines) + "\n")
    line = refused(tmp_path, capsys, "--scenario", path)
    assert f"key 'arm_joint_3' is written twice, at lines {k + 1} and {k + 2}" in line


def test_duplicate_key_in_one_flow_mapping(tmp_path, capsys):
    text = scenario_text().replace("arm_joint_6: {law: smooth,", "arm_joint_6: {law: linear, law: smooth,")
    path = write(tmp_path, "dup.yaml", text)
    line = refused(tmp_path, capsys, "--scenario", path)
    n = next(i for i, ln in enumerate(text.splitlines(), 1) if "arm_joint_6" in ln)
    col = text.splitlines()[n - 1].index("law") + 1
    assert f"key 'law' is written twice, at line {n}, columns {col} and {col + 13}" in line


def test_merge_keys_may_be_overridden():
    loader = __import__("handarm_ros.core.config_schema", fromlist=["x"]).UniqueKeyLoader  # a SafeLoader
    data = yaml.load("base: &b {law: smooth, waypoints: [[0, 0]]}\nx: {<<: *b, law: linear}\n", Loader=loader)  # noqa: S506
    assert data["x"] == {"law": "linear", "waypoints": [[0, 0]]}


def test_invalid_yaml_is_one_line_with_its_place(tmp_path, capsys):
    path = write(tmp_path, "broken.yaml", "gravity: [0, 0, -9.81]\n  bad: indent\n")
    line = refused(tmp_path, capsys, "--config", path)
    assert (f"{path} is not valid YAML: expected <block end>, but found '<block mapping start>' "
            "at line 2, column 3") in line


def test_yaml_nested_too_deeply(tmp_path, capsys):
    path = write(tmp_path, "deep.yaml", "name: " + "[" * 5000 + "]" * 5000 + "\n")
    line = refused(tmp_path, capsys, "--scenario", path)
    assert f"{path} is not valid YAML: nested too deeply" in line


# --------------------------------------------------------------------------- values


def test_expression_of_2000_terms(tmp_path, capsys):
    expr = "+".join(["pi/8000"] * 2000)
    text = scenario_text().replace('[0.8, "pi/4"]]}', f'[0.8, "{expr}"]]}}', 1)
    path = write(tmp_path, "expr.yaml", text)
    line = refused(tmp_path, capsys, "--scenario", path)
    assert "parameters.arm_joint_1.waypoints[1][1]: cannot read 'pi/8000+pi/8000" in line
    assert f"longer than {MAX_EXPRESSION_CHARS} characters" in line
    assert len(line) < 300 + len(str(path))  # the expression cut, not quoted whole


def test_expression_of_too_many_terms_within_the_length(tmp_path, capsys):
    text = scenario_text().replace('[0.8, "pi/4"]]}', '[0.8, "' + "+".join(["1"] * 40) + '"]]}', 1)
    line = refused(tmp_path, capsys, "--scenario", write(tmp_path, "expr.yaml", text))
    assert "more than 64 terms and operators (79)" in line


def test_huge_integer(tmp_path, capsys):
    text = scenario_text().replace("[0.8, 0.0078]", "[0.8, " + "9" * 400 + "]")
    line = refused(tmp_path, capsys, "--scenario", write(tmp_path, "big.yaml", text))
    assert (f"scenario file {tmp_path / 'big.yaml'}: line 17, parameters.finger_1_actuator.waypoints[1][1]: "
            "a number of 400 characters, more than 64") in line


@pytest.mark.parametrize("edit, words", [
    (("voltage_range: [4.8, 7.4]", "voltage_range: [-7.4, 7.4]"),
     "actuators.servo_models.LFD-06.voltage_range: must be positive volts, got [-7.4, 7.4]"),
    (("voltage_range: [6.0, 12.0]", "voltage_range: [0.0, 12.0]"),
     "actuators.linear_models.LA-12V-21mm.voltage_range: must be positive volts, got [0, 12]"),
    (("nominal_voltage: 12.0 ", "nominal_voltage: 24.0 "),
     "actuators.linear_models.LA-12V-21mm.nominal_voltage: 24 V is outside voltage_range [6, 12] V"),
    (("nominal_voltage: 6.0 ", "nominal_voltage: -6.0 "),
     "actuators.servo_models.LFD-06.nominal_voltage: must be positive, got -6.0"),
], ids=["negative-range", "zero-range", "nominal-outside", "negative-nominal"])
def test_voltages_checked_for_sign_and_range(tmp_path, capsys, edit, words):
    text = model_text()
    assert edit[0] in text
    line = refused(tmp_path, capsys, "--config", write(tmp_path, "v.yaml", text.replace(*edit, 1)))
    assert words in line


def test_no_numpy_reprs_in_refusals(tmp_path, capsys):
    text = model_text().replace("usable_stroke: [0.006, 0.019]", "usable_stroke: [0.019, 0.006]")
    line = refused(tmp_path, capsys, "--config", write(tmp_path, "m.yaml", text))
    assert "linkages.thumb.usable_stroke: lower bound must be below upper bound, got [0.019, 0.006]" in line
    text = model_text().replace("usable_stroke: [0.006, 0.019]", "usable_stroke: [0.006, 0.03]")
    line = refused(tmp_path, capsys, "--config", write(tmp_path, "m.yaml", text))
    assert "[0.006, 0.03] exceeds actuator finger_1_actuator's stroke [0, 0.021]" in line


@pytest.mark.parametrize("edit, words", [
    (("length: 0.280}", "length: 280}"), "arm.joints[2].length = 280 m is outside 0.0001 ... 2 m"),
    (("arm_link_3: {mass: 0.122779,", "arm_link_3: {mass: 122.779,"),
     "arm_link_3: mass 122.8 kg is outside 1e-06 ... 20 kg"),
], ids=["mm-for-m", "g-for-kg"])
def test_implausible_lengths_and_masses_are_warned_about(tmp_path, capsys, edit, words):
    text = model_text()
    assert edit[0] in text
    path = write(tmp_path, "m.yaml", text.replace(*edit, 1))
    with pytest.warns(PlausibilityWarning, match=re.escape(words)):
        build_model(yaml.safe_load(path.read_text()), source=str(path))
    rc, _, err, _ = scenario(tmp_path, capsys, "--config", path, "--no-dynamics")
    assert rc == 0
    assert f"handarm: warning: {path}: {words}" in err


def test_default_model_is_plausible():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_model()


@pytest.mark.parametrize("options, words", [
    (["--gravity", "0", "0", "-981"], "--gravity: 981 m/s^2 is over 100 m/s^2"),
    (["--payload", "200", "0.05", "0", "0"], "--payload: 200 kg is over 20 kg"),
    (["--payload", "0.2", "50", "0", "-30"], "m from the plate origin, over 2 m"),
    (["--tip-force", "2", "0", "0", "-5e3"], "--tip-force on finger 2"),
])
def test_implausible_loads_are_warned_about(tmp_path, capsys, options, words):
    rc, _, err, _ = scenario(tmp_path, capsys, *options)
    assert rc == 0
    assert words in err and err.startswith("handarm: warning: ")


# --------------------------------------------------------------------------- numbers on the command line


@pytest.mark.parametrize("written, plain", [
    (["--gravity", "0", "0", "-9.81e0"], ["--gravity", "0", "0", "-9.81"]),
    (["--payload", "0.2", "0.05", "0", "-3e-2"], ["--payload", "0.2", "0.05", "0", "-0.03"]),
    (["--tip-force", "2", "0", "-1.5E+0", "-2e0"], ["--tip-force", "2", "0", "-1.5", "-2"]),
    (["--tip-moment", "1", "-1e-3", "0", "0"], ["--tip-moment", "1", "-0.001", "0", "0"]),
], ids=["gravity", "payload", "tip-force", "tip-moment"])
def test_negative_numbers_in_scientific_notation(tmp_path, capsys, written, plain):
    for name, options in (("a", written), ("b", plain)):
        rc = main(["scenario", "--out", str(tmp_path / name), *FAST, *options])
        assert rc == 0, capsys.readouterr().err
    assert (tmp_path / "a" / "efforts.csv").read_bytes() == (tmp_path / "b" / "efforts.csv").read_bytes()


def test_negative_infinity_is_a_number_refused_as_such(tmp_path, capsys):
    line = refused(tmp_path, capsys, "--gravity", "0", "0", "-inf")
    assert "--gravity: GX GY GZ must be finite" in line


def test_negative_dt_in_scientific_notation(tmp_path, capsys):
    line = refused(tmp_path, capsys, "--dt", "-1e-3")
    assert "--dt must be a positive number of seconds, got -0.001" in line


# --------------------------------------------------------------------------- sample counts


@pytest.mark.parametrize("dt", ["1e-300", "1e-12"])
def test_sample_count_that_cannot_fit(tmp_path, capsys, dt):
    line = refused(tmp_path, capsys, "--dt", dt)
    assert f"--dt {float(dt):g} s over t = 0 ... 0.8 s makes" in line
    assert f"more than {MAX_SAMPLES:,}: choose a larger --dt" in line


def test_simulate_t_end_that_cannot_fit(tmp_path, capsys):
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "out", "--t-end", "1e12")
    assert rc == 2 and "(--t-end) makes 1e+15 samples" in one_line_error(err)
    assert not (tmp_path / "out").exists()


def test_dt_that_does_not_divide_ends_on_the_end_time(tmp_path, capsys):
    rc, out, err, path = scenario(tmp_path, capsys, "--dt", "0.3", "--no-dynamics")
    assert rc == 0, err
    _, data = read_csv(path / "joints.csv")
    np.testing.assert_array_equal(data[:, 0], [0.0, 0.3, 0.6, 0.8])
    assert "note:     dt = 0.3 s does not divide the interval: the last step is 0.2 s" in out
    assert "samples:  4, t = 0 ... 0.8 s" in out
    # and the last row is the scenario's end pose
    q_end = load_motion().evaluate(np.array([0.8]))[0][0]
    model = load_model()
    cols, _ = read_csv(path / "joints.csv")
    got = [data[-1, cols.index(f"{n}.q")] for n in ("arm_joint_2", "finger_1_actuator")]
    np.testing.assert_allclose(got, [q_end[1], q_end[8]], rtol=1e-15)
    assert model  # the model loaded


def test_dt_longer_than_the_scenario(tmp_path, capsys):
    # two samples, start and end; no false "methods disagree" warning
    rc, out, err, path = scenario(tmp_path, capsys, "--dt", "10")
    assert rc == 0, err
    assert err == ""
    assert "samples:  2, t = 0 ... 0.8 s, dt = 10 s" in out
    _, data = read_csv(path / "efforts.csv")
    assert data.shape[0] == 2


def test_single_sample_scenario_has_no_false_disagreement(tmp_path, capsys):
    text = "name: one pose\nparameters:\n" + "".join(
        f"  {n}: {{law: smooth, waypoints: [[0.0, {v}]]}}\n" for n, v in zip(
            load_motion().laws and [law.name for law in load_motion().laws],
            [0, "pi/2", 0, 0, 0, 0, 0, 0, 0.018, 0.002, 0.002, 0.002, 0.002], strict=True))
    rc, out, err, path = scenario(tmp_path, capsys, "--scenario", write(tmp_path, "one.yaml", text))
    assert rc == 0, err
    assert err == "" and "samples:  1, t = 0 ... 0 s" in out
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "sim", "--scenario", tmp_path / "one.yaml")
    assert rc == 2 and "the scenario spans no time (t = 0 s only): give --t-end" in one_line_error(err)


# --------------------------------------------------------------------------- effort tables


def test_endless_effort_table(tmp_path, capsys):
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "out", "--efforts", "/dev/zero")
    assert rc == 2
    assert "--efforts: cannot read efforts table /dev/zero: a character device, not a regular file" in \
        one_line_error(err)


def test_binary_effort_table(tmp_path, capsys):
    path = write(tmp_path, "e.csv", b"t,arm_joint_1\n\x00\x01\xff\xfe")
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "out", "--efforts", path)
    assert rc == 2 and f"--efforts: efforts table {path} is a binary file, not a CSV table" in one_line_error(err)


def test_read_yaml_refusals_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="written twice"):
        read_yaml(write(tmp_path, "d.yaml", "a: 1\nb: 2\na: 3\n"), "model file")


# --------------------------------------------------------------------------- a closed pipe


def test_closed_stdout_pipe_ends_quietly(tmp_path):
    """`handarm scenario ... | head -0`: the reader is gone before the summary is
    printed. The run completes, writes its files, says nothing, exits 0."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "handarm_ros.cli", "scenario", "--out", str(out), *FAST],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            cwd=REPO, env=env)
    proc.stdout.close()  # like head: the reading end closes before any output
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert err == ""
    assert (out / "joints.csv").exists() and (out / "efforts.csv").exists()
