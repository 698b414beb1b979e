"""The offline `handarm` tool: scenario CSVs and plots, inverse dynamics and sizing output,
load options, error handling, export helpers."""
import contextlib
import importlib.util
import io
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

from handarm_ros import __version__
from handarm_ros.cli import main
from handarm_ros.core.dynamics import Loads, efforts_virtual_power, inverse_dynamics, with_payload
from handarm_ros.core.kinematics import kinematics
from handarm_ros.core.model import CONTROL_NAMES, default_model_path
from handarm_ros.core.motion import load_motion
from handarm_ros.export import read_csv, write_table
from handarm_ros.plots import DYNAMICS_FIGURES, FIGURES

REPO = Path(__file__).resolve().parents[1]
DT = 0.01
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
POINT_SUFFIXES = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
RUN_TIMEOUT = 120


@pytest.fixture(scope="module")
def reference(model):
    """The kinematics the CLI must have written, from one direct core call."""
    motion = load_motion()
    t = motion.sample_times(DT)
    return t, kinematics(model, *motion.evaluate(t))


@pytest.fixture(scope="module")
def reference_dynamics(model, reference):
    """The inverse dynamics the CLI must have written, from one direct core call."""
    motion = load_motion()
    return inverse_dynamics(model, *motion.evaluate(reference[0]))


@pytest.fixture(scope="module")
def scenario_run(tmp_path_factory):
    """One full run (CSVs and plots): its output directory and printed summary."""
    out = tmp_path_factory.mktemp("scenario") / "out"  # not existing yet: the CLI creates it
    summary = io.StringIO()
    with contextlib.redirect_stdout(summary):
        rc = main(["scenario", "--out", str(out), "--dt", str(DT)])
    assert rc == 0
    return out, summary.getvalue()


@pytest.fixture(scope="module")
def scenario_out(scenario_run):
    return scenario_run[0]


def run_efforts(tmp_path, *options):
    """Run the scenario (no plots) with extra options; the efforts.csv table."""
    out = tmp_path / "_".join(o.replace("-", "").replace(".", "p") for o in options)[:60]
    rc = main(["scenario", "--out", str(out), "--dt", str(DT), "--no-plots", *options])
    assert rc == 0
    columns, data = read_csv(out / "efforts.csv")
    return columns, data


def ne_column(columns, data, actuator):
    return data[:, columns.index(f"{actuator}.effort_ne")]


def _one_line_error(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("handarm: error: "), err
    assert "Traceback" not in err
    return lines[0]


# --------------------------------------------------------------------------- scenario output


def test_joints_csv_layout_and_values(scenario_out, model, reference):
    t, kin = reference
    columns, data = read_csv(scenario_out / "joints.csv")
    assert len(model.joint_names) == 61
    assert columns == ["t"] + [f"{j}.{s}" for j in model.joint_names for s in ("q", "qd", "qdd")]
    assert data.shape == (t.size, len(columns))
    np.testing.assert_allclose(data[:, 0], t, rtol=1e-15, atol=0)
    for k, arr in enumerate((kin.jq, kin.jqd, kin.jqdd)):
        np.testing.assert_allclose(data[:, 1 + k::3], arr, rtol=1e-15, atol=0)


def test_actuator_speeds_have_the_thesis_signs(scenario_out):
    # Section 4.5: v_ML1 = -12.75 mm/s (retracting flexes the thumb), v_ML2-5 = +15 mm/s.
    columns, data = read_csv(scenario_out / "joints.csv")
    t = data[:, 0]
    inside = (t > 0.0) & (t < 0.8)
    assert inside.sum() >= 70
    qd1 = data[inside, columns.index("finger_1_actuator.qd")]
    np.testing.assert_allclose(qd1, -0.01275, rtol=1e-12)
    for d in range(2, 6):
        qd = data[inside, columns.index(f"finger_{d}_actuator.qd")]
        np.testing.assert_allclose(qd, 0.015, rtol=1e-12)
    # and the fingers flex: theta13 grows from the extended pose
    for d in range(1, 6):
        q13 = data[:, columns.index(f"finger_{d}_joint_O13.q")]
        assert abs(q13[0]) < 1e-9 and q13[-1] > np.radians(20)


def test_points_csv_layout_and_values(scenario_out, model, reference):
    t, kin = reference
    columns, data = read_csv(scenario_out / "points.csv")
    assert columns == ["t"] + [f"{p}.{s}" for p in model.point_names for s in POINT_SUFFIXES]
    assert data.shape == (t.size, 1 + 9 * len(model.point_names))
    body = data[:, 1:].reshape(t.size, len(model.point_names), 9)
    for k, arr in enumerate((kin.p, kin.v, kin.a)):
        np.testing.assert_allclose(body[..., 3 * k:3 * k + 3], arr, rtol=1e-15, atol=0)


def test_points_follow_the_thesis_motion_laws(scenario_out):
    # (4.1) starts and ends at rest: the arm joints O2..O7 too (fig. 5.9, 5.28);
    # (4.2) does not: finger 1's tip already moves at t = 0 (fig. 5.11).
    columns, data = read_csv(scenario_out / "points.csv")
    for p in ("O2", "O3", "O4", "O5", "O6", "O7"):
        cols = [columns.index(f"{p}.{s}") for s in ("vx", "vy", "vz", "ax", "ay", "az")]
        np.testing.assert_allclose(data[[0, -1]][:, cols], 0.0, atol=1e-12)
    e = [columns.index(f"finger_1_E.{s}") for s in ("vx", "vy", "vz")]
    assert np.linalg.norm(data[0, e]) > 1e-3


def test_pngs_are_written_and_valid(scenario_out):
    pngs = sorted(scenario_out.glob("*.png"))
    assert len(pngs) >= 7 + 7
    assert {p.name for p in pngs} >= {name for name, _ in FIGURES + DYNAMICS_FIGURES}
    for fig in ("6_13", "6_14", "6_15", "6_16", "6_17", "6_18"):
        assert any(f"fig_{fig}_" in p.name for p in pngs), fig
    for p in pngs:
        head = p.read_bytes()[:8]
        assert p.stat().st_size > 10_000, p
        assert head == PNG_MAGIC, p


def test_summary_is_printed(tmp_path, capsys):
    rc = main(["scenario", "--out", str(tmp_path), "--dt", "0.1", "--no-plots"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "samples:  9" in out
    assert "finger 1:" in out and "finger 5:" in out
    assert "joints.csv" in out and "points.csv" in out and "wall time" in out
    assert "efforts.csv" in out and "reactions.csv" in out
    assert not list(tmp_path.glob("*.png"))  # --no-plots


def test_summary_has_the_sizing_table_and_stays_short(scenario_run):
    out = scenario_run[1]
    lines = out.splitlines()
    for name in CONTROL_NAMES:  # one table row per actuator
        row = [ln for ln in lines if ln.startswith(name + " ")]
        assert len(row) == 1, name
        assert row[0].endswith(("  ok", "  exceeds rating")), row[0]
    assert "loads:    gravity (0, 0, -9.81) m/s^2" in out
    ne_vp = next(ln for ln in lines if ln.startswith("max |NE - VP|"))
    assert "N m (servos)" in ne_vp and "N (linear)" in ne_vp
    assert "actuators exceed their rating" in out
    assert "15 plots: fig_4_07_driving_angles.png ... fig_sizing_load.png" in out  # one line for the PNGs
    assert len(lines) <= 55, out


def test_subprocess_run_matches_in_process(tmp_path, scenario_out):
    out = tmp_path / "sub"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-m", "handarm_ros.cli", "scenario", "--out", str(out),
                           "--dt", str(DT)], capture_output=True, text=True, cwd=REPO, env=env,
                          timeout=RUN_TIMEOUT, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    for name in ("joints.csv", "points.csv", "efforts.csv", "reactions.csv"):
        assert (out / name).read_bytes() == (scenario_out / name).read_bytes(), name
    assert len(list(out.glob("*.png"))) >= 14


# --------------------------------------------------------------------------- inverse dynamics output


def test_efforts_csv_header_is_exact(scenario_out):
    header = (scenario_out / "efforts.csv").read_text().splitlines()[0]
    expected = ["t"] + [f"{a}.{m}" for a in CONTROL_NAMES for m in ("effort_ne", "effort_vp")]
    assert header == ",".join(expected)
    assert header.startswith("t,arm_joint_1.effort_ne,arm_joint_1.effort_vp,arm_joint_2.effort_ne,")
    assert header.endswith(",thumb_rotation_joint.effort_vp,finger_1_actuator.effort_ne,"
                           "finger_1_actuator.effort_vp,finger_2_actuator.effort_ne,finger_2_actuator.effort_vp,"
                           "finger_3_actuator.effort_ne,finger_3_actuator.effort_vp,finger_4_actuator.effort_ne,"
                           "finger_4_actuator.effort_vp,finger_5_actuator.effort_ne,finger_5_actuator.effort_vp")
    assert len(expected) == 27


def test_efforts_ne_equals_vp(scenario_out, reference, reference_dynamics):
    t, _ = reference
    columns, data = read_csv(scenario_out / "efforts.csv")
    assert data.shape == (t.size, 27)
    np.testing.assert_allclose(data[:, 0], t, rtol=1e-15, atol=0)
    ne, vp = data[:, 1::2], data[:, 2::2]
    for k, name in enumerate(CONTROL_NAMES):
        scale = np.max(np.abs(ne[:, k]))
        assert scale > 0, name
        assert np.max(np.abs(ne[:, k] - vp[:, k])) <= 1e-9 * scale, name
    # and they are the core's efforts, written exactly
    np.testing.assert_allclose(ne, reference_dynamics.efforts, rtol=1e-15, atol=0)


def test_reactions_csv_layout_and_values(scenario_out, model, reference, reference_dynamics):
    t, _ = reference
    path = scenario_out / "reactions.csv"
    header = path.read_text().splitlines()[0]
    expected = ["t"] + [f"{j}.{s}" for j in model.joint_names for s in ("fx", "fy", "fz", "mx", "my", "mz")]
    assert header == ",".join(expected)
    assert header.startswith("t,arm_joint_1.fx,arm_joint_1.fy,arm_joint_1.fz,arm_joint_1.mx,arm_joint_1.my,"
                             "arm_joint_1.mz,arm_joint_2.fx,")
    assert header.endswith(",finger_5_joint_D.mx,finger_5_joint_D.my,finger_5_joint_D.mz")
    columns, data = read_csv(path)
    assert data.shape == (t.size, 1 + 6 * 61)
    body = data[:, 1:].reshape(t.size, 61, 6)
    np.testing.assert_allclose(body[..., :3], reference_dynamics.R, rtol=1e-15, atol=0)
    np.testing.assert_allclose(body[..., 3:], reference_dynamics.M, rtol=1e-15, atol=0)
    # spherical joints carry no moment (section 6.3.1)
    for j in ("finger_1_joint_A", "finger_1_joint_B", "finger_1_joint_D", "thumb_rotation_joint_F"):
        assert np.all(body[:, model.joint_index(j), 3:] == 0.0), j


def test_tip_force_against_flexion_raises_the_actuator_force(tmp_path, model, reference):
    # At t = 0 the arm is at rest ((4.1) starts at rest) and finger 2's rod
    # moves at 15 mm/s, so the fingertip velocity is the flexion direction
    # dE/ds * 0.015. A force F = -10 N along it resists flexion; by virtual
    # powers (6.28) the rod must push harder by -F . dE/ds = 10 |v_E| / 0.015.
    t, kin = reference
    v_e = kin.v[0, model.point_index("finger_2_E")]
    assert np.linalg.norm(v_e) > 1e-3
    force = -10.0 * v_e / np.linalg.norm(v_e)
    base_cols, base = run_efforts(tmp_path)
    cols, loaded = run_efforts(tmp_path, "--tip-force", "2", *(repr(float(f)) for f in force))
    assert cols == base_cols
    f2, f2_base = ne_column(cols, loaded, "finger_2_actuator"), ne_column(cols, base, "finger_2_actuator")
    expected = 10.0 * np.linalg.norm(v_e) / 0.015
    assert f2[0] - f2_base[0] == pytest.approx(expected, rel=1e-9)
    assert f2[0] > f2_base[0] + 1.0 and f2[0] > 0  # the rod now pushes
    assert np.max(np.abs(f2)) > np.max(np.abs(f2_base))
    # the other fingers' actuators do not feel it; the arm servos do
    for d in (1, 3, 4, 5):
        np.testing.assert_allclose(ne_column(cols, loaded, f"finger_{d}_actuator"),
                                   ne_column(cols, base, f"finger_{d}_actuator"), rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(ne_column(cols, loaded, "arm_joint_2") - ne_column(cols, base, "arm_joint_2"))) > 0.1
    # NE and VP still agree under the load, and match a direct core call
    tip = np.zeros((5, 3))
    tip[1] = force
    direct = inverse_dynamics(model, *load_motion().evaluate(t), loads=Loads(tip_force=tip)).efforts
    np.testing.assert_allclose(loaded[:, 1::2], direct, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(loaded[:, 2::2], direct, rtol=1e-9, atol=1e-9 * np.abs(direct).max())


def test_repeated_tip_forces_on_one_finger_add_up(tmp_path):
    cols, twice = run_efforts(tmp_path, "--tip-force", "3", "0", "0", "-1", "--tip-force", "3", "0", "0", "-2")
    _, once = run_efforts(tmp_path, "--tip-force", "3", "0", "0", "-3")
    np.testing.assert_allclose(twice, once, rtol=1e-12, atol=1e-15)


def test_tip_moment_option_matches_the_core(tmp_path, model, reference):
    t, kin = reference
    cols, data = run_efforts(tmp_path, "--tip-moment", "2", "0", "0.02", "0", "--tip-force", "4", "0", "0", "1")
    m = np.zeros((5, 3))
    m[1] = [0.0, 0.02, 0.0]
    f = np.zeros((5, 3))
    f[3] = [0.0, 0.0, 1.0]
    direct = inverse_dynamics(model, *load_motion().evaluate(t), loads=Loads(tip_force=f, tip_moment=m)).efforts
    np.testing.assert_allclose(data[:, 1::2], direct, rtol=1e-12, atol=1e-15)
    # a moment on finger 2's distal phalanx loads finger 2's rod, not finger 3's
    _, free = run_efforts(tmp_path)
    assert np.abs(ne_column(cols, data, "finger_2_actuator") - ne_column(cols, free, "finger_2_actuator")).max() > 0.1
    np.testing.assert_allclose(ne_column(cols, data, "finger_3_actuator"), ne_column(cols, free, "finger_3_actuator"),
                               rtol=1e-12, atol=1e-15)


def test_gravity_option(tmp_path, model, reference):
    t, kin = reference
    cols, data = run_efforts(tmp_path, "--gravity", "0", "0", "0")
    direct = inverse_dynamics(model, *load_motion().evaluate(t), loads=Loads(gravity=np.zeros(3))).efforts
    np.testing.assert_allclose(data[:, 1::2], direct, rtol=1e-12, atol=1e-15)
    # the default is the model's gravity; the efforts are affine in g:
    # E(2 g) + E(0) = 2 E(g)
    _, default = run_efforts(tmp_path)
    _, explicit = run_efforts(tmp_path, "--gravity", "0", "0", "-9.81")
    assert np.array_equal(explicit, default)
    _, double = run_efforts(tmp_path, "--gravity", "0", "0", "-19.62")
    np.testing.assert_allclose(double[:, 1:] + data[:, 1:], 2.0 * default[:, 1:], rtol=0,
                               atol=1e-12 * np.abs(default[:, 1:]).max())


def test_payload_option(tmp_path, model):
    cols, data = run_efforts(tmp_path, "--payload", "0.2", "0.05", "0", "-0.03")
    _, base = run_efforts(tmp_path)
    heavy = with_payload(model, 0.2, [0.05, 0.0, -0.03])
    motion = load_motion()
    t = motion.sample_times(DT)
    q, qd, qdd = motion.evaluate(t)
    direct = efforts_virtual_power(heavy, q, qd, qdd)
    np.testing.assert_allclose(data[:, 2::2], direct, rtol=1e-12, atol=1e-12)
    k = CONTROL_NAMES.index("arm_joint_2")
    assert np.max(np.abs(data[:, 1 + 2 * k])) > np.max(np.abs(base[:, 1 + 2 * k])) + 0.5


def test_no_dynamics(tmp_path, capsys):
    rc = main(["scenario", "--out", str(tmp_path), "--dt", "0.1", "--no-plots", "--no-dynamics"])
    out = capsys.readouterr().out
    assert rc == 0
    assert (tmp_path / "joints.csv").exists() and (tmp_path / "points.csv").exists()
    assert not (tmp_path / "efforts.csv").exists() and not (tmp_path / "reactions.csv").exists()
    assert "max |NE - VP|" not in out and "exceed" not in out and "loads:" not in out
    assert "dynamics" not in next(ln for ln in out.splitlines() if ln.startswith("wall time"))


# --------------------------------------------------------------------------- errors


def test_bad_config_names_the_key(tmp_path, capsys):
    data = yaml.safe_load(default_model_path().read_text())
    data["bodies"]["arm_link_3"]["mass"] = -0.1
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    rc = main(["scenario", "--config", str(bad), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    line = _one_line_error(err)
    assert "bodies.arm_link_3.mass" in line and "positive" in line
    assert not out.exists()  # nothing written for a refused model


@pytest.mark.parametrize("dt", ["0", "-0.01", "nan", "inf"])
def test_bad_dt_is_refused(tmp_path, capsys, dt):
    rc = main(["scenario", "--out", str(tmp_path / "out"), "--dt", dt])
    line = _one_line_error(capsys.readouterr().err)
    assert rc == 2
    assert "dt must be a positive number of seconds" in line


def test_missing_config_file(tmp_path, capsys):
    missing = tmp_path / "nope.yaml"
    rc = main(["scenario", "--config", str(missing), "--out", str(tmp_path / "out")])
    line = _one_line_error(capsys.readouterr().err)
    assert rc == 2
    assert str(missing) in line


def test_missing_scenario_file(tmp_path, capsys):
    rc = main(["scenario", "--scenario", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "out")])
    line = _one_line_error(capsys.readouterr().err)
    assert rc == 2 and "nope.yaml" in line


def test_out_of_range_scenario_names_the_parameter(tmp_path, capsys):
    data = yaml.safe_load((REPO / "config" / "scenario_thesis.yaml").read_text())
    data["parameters"]["finger_1_actuator"]["waypoints"] = [[0.0, 0.018], [0.8, 0.002]]
    bad = tmp_path / "scenario.yaml"
    bad.write_text(yaml.safe_dump(data))
    rc = main(["scenario", "--scenario", str(bad), "--out", str(tmp_path / "out")])
    line = _one_line_error(capsys.readouterr().err)
    assert rc == 2 and "parameters.finger_1_actuator" in line


def test_unwritable_output_is_a_one_line_error(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    rc = main(["scenario", "--out", str(blocker), "--dt", "0.1", "--no-plots"])
    line = _one_line_error(capsys.readouterr().err)
    assert rc == 2 and "a_file" in line


@pytest.mark.parametrize("finger", ["0", "6", "-1", "x", "2.5"])
def test_bad_tip_force_finger_is_refused(tmp_path, capsys, finger):
    out = tmp_path / "out"
    rc = main(["scenario", "--out", str(out), "--tip-force", finger, "0", "0", "1"])
    line = _one_line_error(capsys.readouterr().err)
    assert rc == 2
    assert "--tip-force" in line and "FINGER must be 1, 2, 3, 4 or 5" in line and repr(finger) in line
    assert not out.exists()  # refused before any work


@pytest.mark.parametrize("force", [["0", "abc", "1"], ["nan", "0", "0"], ["0", "0", "inf"]])
def test_bad_tip_force_value_is_refused(tmp_path, capsys, force):
    rc = main(["scenario", "--out", str(tmp_path / "out"), "--tip-force", "2", *force])
    line = _one_line_error(capsys.readouterr().err)
    assert rc == 2 and "--tip-force" in line and "finger 2" in line


@pytest.mark.parametrize("options, words", [
    (["--gravity", "0", "0", "x"], ["--gravity", "numbers"]),
    (["--payload", "-1", "0", "0", "0"], ["--payload", "MASS must be positive"]),
    (["--payload", "0.1", "0", "nan", "0"], ["--payload", "finite"]),
    (["--no-dynamics", "--tip-force", "1", "0", "0", "1"], ["--tip-force", "--no-dynamics"]),
])
def test_bad_load_options_are_refused(tmp_path, capsys, options, words):
    rc = main(["scenario", "--out", str(tmp_path / "out"), *options])
    line = _one_line_error(capsys.readouterr().err)
    assert rc == 2
    for w in words:
        assert w in line


def test_tip_force_needs_four_values(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["scenario", "--out", str(tmp_path / "out"), "--tip-force", "2", "0", "1"])
    assert exc.value.code == 2
    assert "--tip-force" in capsys.readouterr().err


# --------------------------------------------------------------------------- other commands


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"handarm {__version__}"


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "scenario" in capsys.readouterr().err


def test_help_does_not_import_matplotlib_or_numpy():
    code = ("import sys\n"
            "from handarm_ros.cli import build_parser\n"
            "build_parser().format_help()\n"
            "print(sorted(m for m in ('matplotlib', 'numpy') if m in sys.modules))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                          timeout=RUN_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_urdf_command(tmp_path, capsys):
    if importlib.util.find_spec("handarm_ros.core.urdf") is None:
        assert main(["urdf"]) == 2
        assert "urdf" in _one_line_error(capsys.readouterr().err)
        return
    assert main(["urdf"]) == 0
    xml = capsys.readouterr().out
    assert "<robot" in xml
    out = tmp_path / "handarm.urdf"
    assert main(["urdf", "--out", str(out)]) == 0
    assert out.read_text().strip() == xml.strip()


def test_urdf_bad_config(tmp_path, capsys):
    rc = main(["urdf", "--config", str(tmp_path / "nope.yaml")])
    assert rc == 2
    _one_line_error(capsys.readouterr().err)


# --------------------------------------------------------------------------- export helpers


def test_write_table_round_trips_float64(tmp_path):
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 1.0, 13)
    data = rng.normal(size=(13, 4)) * 10.0 ** rng.integers(-300, 300, size=(13, 4))
    data[0, 0] = -0.0
    data[1, 1] = 5e-324  # smallest subnormal
    data[2, 2] = np.finfo(float).max
    path = write_table(tmp_path / "x.csv", t, ["a.q", "b", "c", "d"], data)
    columns, back = read_csv(path)
    assert columns == ["t", "a.q", "b", "c", "d"]
    assert np.array_equal(back, np.column_stack([t, data]))
    assert path.read_text().splitlines()[0] == "t,a.q,b,c,d"
    assert not list(tmp_path.glob(".*.tmp"))


def test_write_table_single_row_and_refusals(tmp_path):
    path = write_table(tmp_path / "one.csv", [0.5], ["x"], [[1.25]])
    columns, back = read_csv(path)
    assert columns == ["t", "x"] and back.shape == (1, 2) and back[0, 1] == 1.25
    with pytest.raises(ValueError, match="does not fit"):
        write_table(tmp_path / "bad.csv", [0.0, 1.0], ["x"], [[1.0]])
    with pytest.raises(ValueError, match="column names"):
        write_table(tmp_path / "bad.csv", [0.0], ["x,y"], [[1.0]])
    with pytest.raises(ValueError, match="duplicate"):
        write_table(tmp_path / "bad.csv", [0.0], ["t"], [[1.0]])
    assert not (tmp_path / "bad.csv").exists()


# --------------------------------------------------------------------------- simulate (direct dynamics, chapter 7)

SIM_T_END = "0.2"  # short runs: the round trip costs ~1 s, the coupled mode ~25 s (stiff for DOP853)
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
    summary = io.StringIO()
    with contextlib.redirect_stdout(summary):
        rc = main(["simulate", "--out", str(out), *options])
    return rc, summary.getvalue()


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
    line = _one_line_error(capsys.readouterr().err)
    assert rc == 2
    assert line.startswith(f"handarm: error: --efforts: efforts table {path}: "), line
    for w in words:
        assert w in line, line
    assert not (tmp_path / "out").exists()  # refused before any work


def test_simulate_unreadable_efforts_tables(tmp_path, capsys):
    missing = tmp_path / "nope.csv"
    assert main(["simulate", "--out", str(tmp_path / "o"), "--efforts", str(missing), *SIM_OPTIONS]) == 2
    assert str(missing) in _one_line_error(capsys.readouterr().err)
    text = tmp_path / "text.csv"
    text.write_text("t," + ",".join(CONTROL_NAMES) + "\n" + "0" + ",1" * 13 + "\n" + "1,1,abc" + ",1" * 11 + "\n")
    assert main(["simulate", "--out", str(tmp_path / "o"), "--efforts", str(text), *SIM_OPTIONS]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert f"efforts table {text}: data row 2, column arm_joint_2: cannot read 'abc' as a number" in line
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    assert main(["simulate", "--out", str(tmp_path / "o"), "--efforts", str(empty), *SIM_OPTIONS]) == 2
    assert "empty file" in _one_line_error(capsys.readouterr().err)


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
    line = _one_line_error(capsys.readouterr().err)
    assert rc == 2
    for w in words:
        assert w in line, line
    assert not out.exists()


def test_simulate_has_no_backend_choice_left(tmp_path, capsys):
    """One implementation of the inverse dynamics: the former --backend option is refused by argparse."""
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
    line = _one_line_error(captured.err)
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
    line = _one_line_error(capsys.readouterr().err)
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
