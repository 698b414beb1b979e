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
