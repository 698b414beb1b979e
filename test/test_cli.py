"""The offline `handarm` tool: scenario CSVs and plots, inverse dynamics and sizing output,
load options, error handling, export helpers (simulate: test_cli_simulate.py)."""
import importlib.util
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

from _cli import DT, PNG_MAGIC, one_line_error
from _cli import scenario_run as run_scenario
from handarm_ros import __version__
from handarm_ros.cli import main
from handarm_ros.core.dynamics import Loads, efforts_virtual_power, inverse_dynamics, with_payload
from handarm_ros.core.kinematics import kinematics
from handarm_ros.core.model import CONTROL_NAMES, default_model_path
from handarm_ros.core.motion import load_motion
from handarm_ros.export import read_csv, write_table
from handarm_ros.plots import DYNAMICS_FIGURES, FIGURES

REPO = Path(__file__).resolve().parents[1]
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
    return run_scenario(tmp_path_factory.mktemp("scenario") / "out")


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
                          timeout=RUN_TIMEOUT, stdin=subprocess.DEVNULL, check=False)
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
    line = one_line_error(err)
    assert "bodies.arm_link_3.mass" in line and "positive" in line
    assert not out.exists()  # nothing written for a refused model


@pytest.mark.parametrize("dt", ["0", "-0.01", "nan", "inf"])
def test_bad_dt_is_refused(tmp_path, capsys, dt):
    rc = main(["scenario", "--out", str(tmp_path / "out"), "--dt", dt])
    line = one_line_error(capsys.readouterr().err)
    assert rc == 2
    assert "dt must be a positive number of seconds" in line


def test_missing_config_file(tmp_path, capsys):
    missing = tmp_path / "nope.yaml"
    rc = main(["scenario", "--config", str(missing), "--out", str(tmp_path / "out")])
    line = one_line_error(capsys.readouterr().err)
    assert rc == 2
    assert str(missing) in line


def test_missing_scenario_file(tmp_path, capsys):
    rc = main(["scenario", "--scenario", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "out")])
    line = one_line_error(capsys.readouterr().err)
    assert rc == 2 and "nope.yaml" in line


def test_out_of_range_scenario_names_the_parameter(tmp_path, capsys):
    data = yaml.safe_load((REPO / "config" / "scenario_thesis.yaml").read_text())
    data["parameters"]["finger_1_actuator"]["waypoints"] = [[0.0, 0.018], [0.8, 0.002]]
    bad = tmp_path / "scenario.yaml"
    bad.write_text(yaml.safe_dump(data))
    rc = main(["scenario", "--scenario", str(bad), "--out", str(tmp_path / "out")])
    line = one_line_error(capsys.readouterr().err)
    assert rc == 2 and "parameters.finger_1_actuator" in line


def test_unwritable_output_is_a_one_line_error(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    rc = main(["scenario", "--out", str(blocker), "--dt", "0.1", "--no-plots"])
    line = one_line_error(capsys.readouterr().err)
    assert rc == 2 and "a_file" in line


@pytest.mark.parametrize("finger", ["0", "6", "-1", "x", "2.5"])
def test_bad_tip_force_finger_is_refused(tmp_path, capsys, finger):
    out = tmp_path / "out"
    rc = main(["scenario", "--out", str(out), "--tip-force", finger, "0", "0", "1"])
    line = one_line_error(capsys.readouterr().err)
    assert rc == 2
    assert "--tip-force" in line and "FINGER must be 1, 2, 3, 4 or 5" in line and repr(finger) in line
    assert not out.exists()  # refused before any work


@pytest.mark.parametrize("force", [["0", "abc", "1"], ["nan", "0", "0"], ["0", "0", "inf"]])
def test_bad_tip_force_value_is_refused(tmp_path, capsys, force):
    rc = main(["scenario", "--out", str(tmp_path / "out"), "--tip-force", "2", *force])
    line = one_line_error(capsys.readouterr().err)
    assert rc == 2 and "--tip-force" in line and "finger 2" in line


@pytest.mark.parametrize("options, words", [
    (["--gravity", "0", "0", "x"], ["--gravity", "numbers"]),
    (["--payload", "-1", "0", "0", "0"], ["--payload", "MASS must be positive"]),
    (["--payload", "0.1", "0", "nan", "0"], ["--payload", "finite"]),
    (["--no-dynamics", "--tip-force", "1", "0", "0", "1"], ["--tip-force", "--no-dynamics"]),
])
def test_bad_load_options_are_refused(tmp_path, capsys, options, words):
    rc = main(["scenario", "--out", str(tmp_path / "out"), *options])
    line = one_line_error(capsys.readouterr().err)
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
                          timeout=RUN_TIMEOUT, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_urdf_command(tmp_path, capsys):
    if importlib.util.find_spec("handarm_ros.core.urdf") is None:
        assert main(["urdf"]) == 2
        assert "urdf" in one_line_error(capsys.readouterr().err)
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
    one_line_error(capsys.readouterr().err)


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
