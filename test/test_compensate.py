"""`handarm compensate` and the design library (handarm_ros.compensation): a synthetic case whose optimum is
known in closed form, the report of active bounds, the command end to end, and its refusals (bad elements in a
model file, bad bounds, outputs it must not replace)."""
import copy
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from handarm_ros.cli import main
from handarm_ros.compensation import Bounds, Problem, bounds_from_yaml, optimise
from handarm_ros.core import kinematics, load_model, load_motion
from handarm_ros.core.errors import ConfigError

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
X_CW = -0.1  # m: the counterweight's x on link 2, held


def rest_sweep(model, n=25):
    """Joint 2 over its range at rest, the others at the thesis scenario's start: a 'scenario' whose load is
    the holding torque only."""
    q0 = load_motion().evaluate(np.array([0.0]))[0][0]
    q = np.tile(q0, (n, 1))
    q[:, 1] = np.linspace(*model.admissible_ranges[1], n)
    z = np.zeros_like(q)
    return np.arange(n) * 0.1, q, z, z


def exact_counterweight(model, pose):
    """m, z of the counterweight at (X_CW, 0, z) on link 2 that cancels the moment of everything joint 2 carries
    about its axis (y2) at every angle: m (X_CW, z) = -M (cx, cz), the distal centre of mass c in frame 2."""
    kin = kinematics(model, pose)
    R2, o2 = kin.R[0, 1], kin.origin[0, 1]
    distal = np.arange(1, len(model.body_names))
    m_tot = model.mass[distal].sum()
    c = R2.T @ ((model.mass[distal, None] * kin.p[0, -45:][distal]).sum(0) / m_tot - o2)
    m = -m_tot * c[0] / X_CW
    return m, -m_tot * c[2] / m


def test_optimiser_recovers_the_exact_counterweight(model):
    t, q, qd, qdd = rest_sweep(model)
    m_star, z_star = exact_counterweight(model, q[0])
    assert 0.5 < m_star < 5.0 and abs(z_star) < 0.1
    bounds = Bounds(mass=(0.0, 5.0), position=((X_CW, X_CW), (0.0, 0.0), (-0.1, 0.1)))
    problem = Problem(model, ["arm_joint_2"], "counterweight", bounds, t, q, qd, qdd)
    before = problem.loads(model)
    lines = []
    result = optimise(problem, starts=3, seed=1, maxfev=600, progress=lines.append)
    summaries = [ln for ln in lines if "(best" in ln]  # one per start, besides the lines every 250 evaluations
    assert len(summaries) == 3 and "start 3 of 3" in summaries[-1]
    cw = result.compensation.counterweights[0]
    assert before[1][0] > 5.0  # servo 2 cannot hold the arm uncompensated
    assert cw.mass == pytest.approx(m_star, rel=1e-3)
    assert cw.position[2] == pytest.approx(z_star, abs=1e-4)
    assert result.objective < 1e-2 and result.met
    assert result.active == []


def test_a_bound_that_stops_the_design_is_named(model):
    t, q, qd, qdd = rest_sweep(model, 9)
    m_star, z_star = exact_counterweight(model, q[0])
    bounds = Bounds(mass=(0.0, 0.5 * m_star), position=((X_CW, X_CW), (0.0, 0.0), (z_star, z_star)))
    result = optimise(Problem(model, ["arm_joint_2"], "counterweight", bounds, t, q, qd, qdd), starts=1, maxfev=200)
    assert not result.met
    assert result.active == [f"counterweight on arm_link_2: mass at its upper bound {0.5 * m_star:g} kg"]
    assert result.compensation.counterweights[0].mass == pytest.approx(0.5 * m_star, rel=1e-3)


def test_problem_refuses_bad_joints_and_kinds(model):
    t, q, qd, qdd = rest_sweep(model, 3)
    for joints, kind, words in ((["finger_1_actuator"], "spring", "unknown servo joint"),
                                (["arm_joint_2", "arm_joint_2"], "spring", "named twice"),
                                (["arm_joint_2"], "magnet", "kind must be")):
        with pytest.raises(ValueError, match=words):
            Problem(model, joints, kind, Bounds(), t, q, qd, qdd)


@pytest.mark.parametrize("data, key", [
    ({"counterweight": {"mass": [-1.0, 1.0]}}, "counterweight.mass"),
    ({"spring": {"stiffness": [0.0, 10.0]}}, "spring.stiffness"),
    ({"spring": {"anchor": [[0, 1], [0, 1]]}}, "spring.anchor"),
    ({"spring": {"attach": [[0, 1], [2, 1], [0, 0]]}}, "spring.attach[1]"),
    ({"magnet": {}}, "magnet"),
])
def test_bad_bounds_are_refused_with_their_key(data, key):
    with pytest.raises(ConfigError) as exc:
        bounds_from_yaml(data)
    assert exc.value.key == key


# --------------------------------------------------------------------------- the command

FAST = ["--starts", "1", "--max-evaluations", "40", "--design-dt", "0.1", "--dt", "0.02", "--quiet"]


def test_command_writes_a_model_that_loads_with_the_design(tmp_path, capsys):
    out, plot = tmp_path / "compensated.yaml", tmp_path / "torque.png"
    rc = main(["compensate", "--joints", "arm_joint_2,arm_joint_4", "--kind", "both", "--out", str(out),
               "--plot", str(plot), *FAST])
    printed = capsys.readouterr().out
    assert rc == 0
    assert "holding before" in printed and "arm_joint_2" in printed and "torque-speed before" in printed
    assert "without gravity at all" in printed
    model = load_model(out)
    comp = model.compensation
    assert {s.name for s in comp.linear_springs} == {"spring_arm_joint_2", "spring_arm_joint_4"}
    assert plot.read_bytes()[:8] == PNG_MAGIC
    # the original model's text and comments are kept above the section
    assert out.read_text().startswith(Path(load_model().source).read_text().rstrip("\n"))


def test_command_says_what_the_best_design_reaches_and_which_bound_stops_it(tmp_path, capsys):
    out = tmp_path / "cw.yaml"
    assert main(["compensate", "--joints", "arm_joint_2", "--kind", "counterweight", "--mass-max", "0.01",
                 "--out", str(out), *FAST]) == 0
    printed = capsys.readouterr().out
    assert "not met within the bounds: the best design reaches" in printed
    assert "active bounds (widen them to do better):" in printed
    assert "counterweight on arm_link_2: mass at its upper bound 0.01 kg" in printed
    assert load_model(out).compensation.counterweights[0].mass == pytest.approx(0.01, rel=1e-3)


def test_command_names_the_bounds_file_and_its_bad_key(tmp_path, capsys):
    bad = tmp_path / "bounds.yaml"
    bad.write_text("counterweight:\n  mass: [-1, 2]\n")
    assert main(["compensate", "--joints", "arm_joint_2", "--bounds", str(bad), "--out", str(tmp_path / "o.yaml"),
                 *FAST]) == 2
    err = capsys.readouterr().err
    assert f"--bounds {bad}: counterweight.mass: must not be negative" in err and err.count("\n") == 1


def test_reach_clips_the_free_coordinates_only():
    b = Bounds().within(0.05)
    assert b.position == ((-0.05, -0.01), (0.0, 0.0), (0.0, 0.0))
    assert b.attach == ((0.01, 0.05), (0.0, 0.0), (-0.05, 0.05))
    assert b.mass == Bounds().mass and b.stiffness == Bounds().stiffness


def test_command_refuses_to_replace_outputs(tmp_path, capsys):
    out = tmp_path / "exists.yaml"
    out.write_text("keep me\n")
    assert main(["compensate", "--joints", "arm_joint_2", "--out", str(out), *FAST]) == 2
    err = capsys.readouterr().err
    assert "exists; not replaced (use --force" in err and err.count("\n") == 1
    assert out.read_text() == "keep me\n"
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    assert main(["compensate", "--joints", "arm_joint_2", "--out", str(fifo), "--force", *FAST]) == 2
    assert "is a FIFO (named pipe): only a regular file is written" in capsys.readouterr().err
    assert main(["compensate", "--joints", "arm_joint_2", "--out", str(tmp_path / "nodir" / "x.yaml"), *FAST]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["--joints", "finger_1_actuator"], "unknown servo joint"),
    (["--joints", "arm_joint_2", "--mass-max", "-1"], "--mass-max must be a positive number"),
    (["--joints", "arm_joint_2", "--hold-limit", "0"], "holding limit must be a positive"),
    (["--joints", "arm_joint_2", "--starts", "0"], "--starts must be at least 1"),
    (["--joints", "arm_joint_2", "--reach", "0.001"], "--reach 0.001 m leaves nothing of the bounds"),
    (["--joints", "arm_joint_2", "--reach", "-1"], "--reach must be a positive number"),
])
def test_command_refuses_bad_options(tmp_path, capsys, argv, words):
    assert main(["compensate", *FAST, *argv, "--out", str(tmp_path / "o.yaml")]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1 and not (tmp_path / "o.yaml").exists()


BAD_ELEMENTS = [
    ({"counterweights": [{"body": "arm_link_2", "mass": -0.2, "position": [0, 0, 0]}]},
     "compensation.counterweights[0].mass: must be positive"),
    ({"torsion_springs": [{"joint": "arm_joint_2", "stiffness": -3, "neutral": 0}]},
     "compensation.torsion_springs[0].stiffness: must be positive"),
    ({"counterweights": [{"body": "arm_link_99", "mass": 0.2, "position": [0, 0, 0]}]},
     "compensation.counterweights[0].body: unknown body"),
    ({"linear_springs": [{"a": {"point": "O42"}, "b": {"body": "arm_link_2", "position": [0.1, 0, 0]},
                          "stiffness": 10}]}, "compensation.linear_springs[0].a.point: unknown point"),
    ({"linear_springs": [{"a": {"body": "world", "position": [0, 0, 0.2]},
                          "b": {"body": "arm_link_2", "position": [0.0, 0.03, 0.0]}, "stiffness": 10}]},
     "compensation.linear_springs[0].b: lies on the axis of arm_link_2's own joint arm_joint_2"),
]


@pytest.mark.parametrize("section, message", BAD_ELEMENTS)
def test_cli_refuses_bad_elements_in_a_model_file(tmp_path, capsys, raw, section, message):
    data = copy.deepcopy(raw)
    data["compensation"] = section
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    for argv in (["urdf", "--config", str(path)],
                 ["compensate", "--config", str(path), "--joints", "arm_joint_2", "--out", str(tmp_path / "o.yaml"),
                  *FAST]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_compensate_refuses_a_model_that_is_already_compensated(tmp_path, capsys, raw):
    data = copy.deepcopy(raw)
    data["compensation"] = {"counterweights": [{"body": "arm_link_2", "mass": 0.1, "position": [-0.05, 0, 0]}]}
    path = tmp_path / "done.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["compensate", "--config", str(path), "--joints", "arm_joint_2", "--out",
                 str(tmp_path / "o.yaml"), *FAST]) == 2
    assert "already has a compensation section" in capsys.readouterr().err
