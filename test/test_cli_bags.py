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
