"""``handarm info`` on whole, cut-short and broken bags: its report, and one-line errors with exit 2."""
import subprocess
import sys

from test_bags import N, write_bag


def handarm(*args):
    return subprocess.run([sys.executable, "-m", "handarm_ros.cli", *map(str, args)], check=False, capture_output=True,
                          text=True, timeout=120)


def test_info_of_a_complete_and_a_cut_short_bag(tmp_path):
    path = tmp_path / "bag"
    write_bag(path, chunk_size=8192)
    p = handarm("info", path)
    assert p.returncode == 0, p.stderr
    assert "state:        complete" in p.stdout
    assert f"messages:     {N + 1}" in p.stdout
    assert "/js    sensor_msgs/msg/JointState       500    1000.00" in p.stdout
    f = path / "bag_0.mcap"
    f.write_bytes(f.read_bytes()[:20000])
    p = handarm("info", path)
    assert p.returncode == 0 and "CUT SHORT" in p.stdout and "last complete chunk" in p.stdout


def test_info_errors_are_one_line(tmp_path):
    for target in (tmp_path / "missing", tmp_path):
        p = handarm("info", target)
        assert p.returncode == 2 and p.stdout == ""
        assert p.stderr.startswith("handarm: error: ") and len(p.stderr.strip().splitlines()) == 1


def test_scenario_bag_exports_to_the_scenarios_own_csvs_byte_for_byte(tmp_path):
    # --dt 0.003 does not divide 0.8 s: the last, shorter step must come back as the same float too
    p = handarm("scenario", "--out", tmp_path / "run", "--bag", tmp_path / "bag", "--dt", "0.003", "--no-plots",
                "--quiet")
    assert p.returncode == 0, p.stderr
    from handarm_ros.bags import bag_info

    info = bag_info(tmp_path / "bag")
    counts = {t.name: t.count for t in info.topics}
    n = 268  # 0, 0.003, ..., 0.798, then 0.8
    for topic in ("/handarm/setpoint", "/joint_states", "/handarm/point_states", "/handarm/actuator_efforts",
                  "/handarm/joint_reactions", "/handarm/actuator_efforts_vp"):
        assert counts[topic] == n, topic
    assert counts["/robot_description"] == 1 and not info.cut_short
    assert info.end_ns == 800_000_000
    p = handarm("export", tmp_path / "bag", "--csv", tmp_path / "csv")
    assert p.returncode == 0, p.stderr
    for table in ("joints", "points", "efforts", "reactions"):
        assert (tmp_path / "csv" / f"{table}.csv").read_bytes() == (tmp_path / "run" / f"{table}.csv").read_bytes()


def test_scenario_bag_decodes_with_mcap_ros2_support(tmp_path):
    import numpy as np
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from handarm_ros.core import load_motion
    from handarm_ros.core.model import CONTROL_NAMES

    p = handarm("scenario", "--out", tmp_path / "run", "--bag", tmp_path / "bag", "--dt", "0.1", "--no-plots",
                "--quiet", "--tables", "joints")
    assert p.returncode == 0, p.stderr
    q, qd, qdd = load_motion().evaluate(np.arange(9) * 0.1)
    with open(tmp_path / "bag" / "bag_0.mcap", "rb") as fh:
        sp = [m for _, c, _, m in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["/handarm/setpoint"])]
    assert len(sp) == 9
    for k, m in enumerate(sp):
        assert list(m.joint_names) == list(CONTROL_NAMES)
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == round(k * 0.1 * 1e9)
        assert np.array_equal(m.points[0].positions, q[k]) and np.array_equal(m.points[0].velocities, qd[k])
        assert np.array_equal(m.points[0].accelerations, qdd[k])


def test_export_and_scenario_bag_errors(tmp_path):
    (tmp_path / "exists").mkdir()
    p = handarm("scenario", "--out", tmp_path / "run", "--bag", tmp_path / "exists", "--quiet")
    assert p.returncode == 2 and "exists already" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    p = handarm("export", tmp_path / "exists", "--csv", tmp_path / "csv")
    assert p.returncode == 2 and p.stderr.startswith("handarm: error: ") and "not a bag" in p.stderr
    write_bag(tmp_path / "other")  # a bag of other topics
    p = handarm("export", tmp_path / "other", "--csv", tmp_path / "csv")
    assert p.returncode == 2 and "nothing to export" in p.stderr


def test_plot_of_a_scenario_bag_and_of_its_csvs_are_the_scenarios_own_figures(tmp_path):
    p = handarm("scenario", "--out", tmp_path / "run", "--bag", tmp_path / "bag", "--dt", "0.01", "--quiet")
    assert p.returncode == 0, p.stderr
    own = sorted(x.name for x in (tmp_path / "run").glob("*.png"))
    assert len(own) == 15
    for source, out in ((tmp_path / "bag", tmp_path / "from_bag"), (tmp_path / "run", tmp_path / "from_csv")):
        p = handarm("plot", source, "--out", out)
        assert p.returncode == 0, p.stderr
        assert sorted(x.name for x in out.glob("*.png")) == own
        for name in own:  # the same data through the same figure code: the same PNG, byte for byte
            assert (out / name).read_bytes() == (tmp_path / "run" / name).read_bytes(), (source.name, name)


def test_plot_draws_commanded_against_measured_states(tmp_path):
    import numpy as np

    from handarm_ros import layouts as L
    from handarm_ros.bags import BagWriter
    from handarm_ros.bags.layouts import ROSBAGS as C
    from handarm_ros.core import load_motion
    from handarm_ros.core.model import CONTROL_NAMES

    t = np.arange(0, 81) * 0.01
    q, qd, qdd = load_motion().evaluate(t)
    with BagWriter(tmp_path / "bag") as w:
        sp = w.add_topic("/handarm/setpoint", "trajectory_msgs/msg/JointTrajectory")
        st = w.add_topic("/handarm/actuator_states", "sensor_msgs/msg/JointState")
        for k in range(len(t)):
            ns = round(t[k] * 1e9)
            w.write_message(sp, ns, L.setpoint_msg(C, L.ns_to_stamp(C, ns), q[k], qd[k], qdd[k]))
            # a measured state 2 ms later, lagging by 0.01 rad / m
            w.write_message(st, ns + 2_000_000, L.joint_state_msg(C, L.ns_to_stamp(C, ns + 2_000_000), CONTROL_NAMES,
                                                                  q[k] - 0.01, qd[k], np.zeros(13)))
    p = handarm("plot", tmp_path / "bag", "--out", tmp_path / "fig")
    assert p.returncode == 0, p.stderr
    names = {x.name for x in (tmp_path / "fig").glob("*.png")}
    assert "fig_7_deviation.png" in names and "fig_7_01_arm_joint_1.png" in names
    assert "fig_4_07_driving_angles.png" in names and "fig_6_13_arm_joint_forces.png" not in names  # no efforts


def test_plot_errors_are_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "joints.csv").write_text("t,x\n0,1\n")
    for source, what in ((tmp_path / "nothing", "does not exist"), (tmp_path / "empty", "nothing to plot"),
                         (tmp_path / "bad", "has no column")):
        p = handarm("plot", source, "--out", tmp_path / "out")
        assert p.returncode == 2 and p.stderr.startswith("handarm: error: ") and what in p.stderr, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1
