"""`handarm modal-signal`, `handarm modal`, `handarm modal-fit`: true outputs, and one-line errors."""
import math

import numpy as np
import pytest
from test_vibration import FS, HALF_BIN, T, tapped

from handarm_ros.cli import main
from handarm_ros.core import load_model, modal
from handarm_ros.export import read_csv, write_table

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def first_line_hz(text):
    line = text.splitlines()[0]
    number, unit = line.split()
    assert unit == "Hz"
    return float(number)


def write_bag(path, t, x, stamps=True):
    """A rosbag2 (sqlite3) of sensor_msgs/JointState whose position[3] is x, written by rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    JointState, Header, Time = (ts.types[n] for n in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                                         "builtin_interfaces/msg/Time"))
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection("handarm/actuator_states", JointState.__msgtype__, typestore=ts)
        for tk, xk in zip(t, x, strict=True):
            sec = int(tk)
            stamp = Time(sec=sec, nanosec=round((tk - sec) * 1e9)) if stamps else Time(sec=0, nanosec=0)
            msg = JointState(header=Header(stamp=stamp, frame_id=""), name=["a", "b", "c", "d"],
                             position=np.array([0.0, 1.0, 2.0, xk]), velocity=np.zeros(4), effort=np.zeros(4))
            w.write(conn, int((tk + 100.0) * 1e9), ts.serialize_cdr(msg, JointState.__msgtype__))


def test_modal_signal_csv_prints_the_frequency_first_and_writes_the_figure(tmp_path, capsys):
    csv = write_table(tmp_path / "vib.csv", T, ["velocity"], tapped(hum=0.3, noise=0.02)[:, None])
    rc = main(["modal-signal", str(csv), "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert rc == 0
    assert abs(first_line_hz(out) - 24.2) < HALF_BIN
    assert "resolution  0.1000 Hz" in out
    assert "steady      50.00 Hz" in out
    zeta = float(out.split("zeta = ")[1].split()[0])
    assert zeta == pytest.approx(0.02, rel=0.10)
    assert "taps        5:" in out
    assert (tmp_path / "out" / "signal_spectrum.png").read_bytes()[:8] == PNG_MAGIC


def test_modal_signal_reads_a_bag_topic_field(tmp_path, capsys):
    # 3 s (bags are bigger): half a bin is 0.17 Hz; the interpolation does far better
    n = int(3 * FS)
    x = tapped(taps=(0.2, 1.6), amps=(1.0, 0.7))[:n]
    rng = np.random.default_rng(2)
    t = T[:n] + 1700000000.0 + rng.uniform(-1e-5, 1e-5, n)  # stamp jitter: resampled
    bag = tmp_path / "rec"
    write_bag(bag, t, x)
    rc = main(["modal-signal", str(bag), "--topic", "handarm/actuator_states", "--column", "position[3]"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert abs(first_line_hz(out) - 24.2) < 0.03
    assert "taps        2:" in out


@pytest.mark.parametrize("argv,message", [
    (["missing.csv"], "no such file"),
    (["{csv}", "--column", "nope"], "no column 'nope'"),
    (["{flat}"], "constant"),
    (["{notime}"], "no time column 't'"),
    (["{bag}", "--topic", "other"], "no topic 'other'"),
    (["{bag}", "--topic", "handarm/actuator_states", "--column", "position[9]"], "position[9] is out of range"),
    (["{bag}", "--topic", "handarm/actuator_states", "--column", "name[0]"], "not a number"),
    (["{bag}", "--topic", "handarm/actuator_states", "--column", "position[3"], "not a name with optional"),
    (["{bag}"], "is a directory: a bag needs --topic"),
    (["{csv}", "--fmax", "-3"], "--fmax"),
])
def test_modal_signal_bad_input_is_one_line(tmp_path, capsys, argv, message):
    csv = write_table(tmp_path / "vib.csv", T, ["v"], tapped()[:, None])
    flat = write_table(tmp_path / "flat.csv", T, ["v"], np.ones((T.size, 1)))
    notime = tmp_path / "notime.csv"
    notime.write_text("a,b\n1,2\n3,4\n")
    bag = tmp_path / "rec"
    write_bag(bag, T[:200], tapped()[:200])
    argv = [a.format(csv=csv, flat=flat, notime=notime, bag=bag) for a in argv]
    if argv[0] == "missing.csv":
        argv[0] = str(tmp_path / "missing.csv")
    rc = main(["modal-signal", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("handarm: error: ") and message in lines[0], err
    assert "Traceback" not in err


def test_modal_prints_modes_and_writes_the_sweep(tmp_path, capsys):
    rc = main(["modal", "--finger", "1", "--sweep", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    model = load_model()
    expect = modal.analyse_finger(model, 1, 0.0, count=2).frequencies
    assert f"mode 1: {expect[0]:9.2f} Hz" in out and f"mode 2: {expect[1]:9.2f} Hz" in out
    assert "perpendicular to the plate" in out.splitlines()[1] and "parallel to the plate" in out.splitlines()[2]
    cols, data = read_csv(tmp_path / "sweep_finger_1.csv")
    assert cols[:3] == ["theta_deg", "f1_Hz", "f2_Hz"]
    np.testing.assert_allclose(data[:, 0], np.arange(0, 65, 8), atol=1e-9)  # table 8.1's steps
    flexed = modal.analyse_finger(model, 1, math.radians(40.0), count=2).frequencies
    np.testing.assert_allclose(data[5, 1:3], flexed, rtol=1e-9)
    for name in ("sweep_finger_1.png", "mode_1_finger_1_extended.png", "mode_2_finger_1_flexed.png"):
        assert (tmp_path / name).read_bytes()[:8] == PNG_MAGIC


def test_modal_hand_and_theta(capsys):
    assert main(["modal", "--hand", "--flexed", "--count", "3"]) == 0
    out = capsys.readouterr().out
    model = load_model()
    h = modal.analyse_pose(model, modal.hand_pose(model, True), "hand", None, count=3).frequencies
    assert all(f"mode {i + 1}: {h[i]:9.2f} Hz" in out for i in range(3)) and "fingers flexed" in out
    assert main(["modal", "--finger", "3", "--theta", "20", "--count", "2"]) == 0
    f = modal.analyse_finger(load_model(), 3, math.radians(20.0), count=1).frequencies[0]
    assert f"mode 1: {f:9.2f} Hz" in capsys.readouterr().out


@pytest.mark.parametrize("argv,message", [
    (["modal", "--finger", "7"], "--finger: 1 ... 5"),
    (["modal", "--finger", "3", "--theta", "80"], "outside what its usable stroke reaches"),
    (["modal", "--finger", "3", "--sweep"], "give --out DIR"),
    (["modal", "--hand", "--sweep", "--out", "x"], "--sweep is for one finger"),
    (["modal", "--hand", "--theta", "10"], "--theta is the flexion of one finger"),
    (["modal", "--finger", "2", "--flexed"], "--flexed is for --hand/--arm"),
    (["modal", "--finger", "3", "--scale", "0"], "--scale: must be a positive number"),
    (["modal", "--finger", "3", "--count", "0"], "--count"),
    (["modal-fit", "--target", "-1"], "--target: a positive frequency"),
    (["modal-fit", "--target", "1e9"], "no stiffness scale"),
    (["modal-fit", "--target", "24.2", "--finger", "0"], "--finger: 1 ... 5"),
])
def test_modal_bad_input_is_one_line(capsys, argv, message):
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("handarm: error: ") and message in lines[0], err


def test_modal_fit_recovers_a_synthetic_measurement(capsys):
    # a finger 1 made with a known scale rings at f; the fit finds the scale, and the predictions are that
    # model's own frequencies
    model = load_model()
    truth = 0.0421
    st = modal.Stiffness(scale=truth)
    f = modal.analyse_finger(model, 1, 0.0, st, count=1).frequencies[0]
    rc = main(["modal-fit", "--target", repr(float(f))])
    out = capsys.readouterr().out
    assert rc == 0
    assert float(out.split()[1]) == pytest.approx(truth, rel=1e-5)
    f3 = modal.analyse_finger(model, 3, modal.FLEXED[3], st, count=2).frequencies
    row = next(line for line in out.splitlines() if line.strip().startswith("finger 3"))
    np.testing.assert_allclose([float(v) for v in row.split()[-2:]], f3, rtol=1e-3)
    assert "hand on the wrist, extended" in out


def test_modal_elastic_phalanges(tmp_path, capsys):
    model = load_model()
    assert main(["modal", "--finger", "3", "--elastic", "--count", "2", "--scale", "1e6", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    f = modal.analyse_finger(model, 3, 0.0, modal.Stiffness(scale=1e6), count=2,
                             elastic=modal.ElasticPhalanges()).frequencies
    assert "elastic phalanges" in out and f"mode 1: {f[0]:9.2f} Hz" in out and "phalanges' bending" in out
    assert (tmp_path / "mode_1_finger_3_flexed.png").read_bytes()[:8] == PNG_MAGIC
    truth = 0.05
    f1 = modal.analyse_finger(model, 1, 0.0, modal.Stiffness(scale=truth), count=1,
                              elastic=modal.ElasticPhalanges()).frequencies[0]
    assert main(["modal-fit", "--target", repr(float(f1)), "--elastic"]) == 0
    assert float(capsys.readouterr().out.split()[1]) == pytest.approx(truth, rel=1e-5)


def test_modal_signal_reads_an_mcap_without_headers(tmp_path, capsys):
    # std_msgs/Float64 has no header: the bag's receive times are the time base; field 'data' by default
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    Float64 = ts.types["std_msgs/msg/Float64"]
    x = tapped(taps=(0.3, 1.9), amps=(1.0, 0.8))[:3000]
    with Writer(tmp_path / "rec", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("vibrometer", Float64.__msgtype__, typestore=ts)
        for k, xk in enumerate(x):
            w.write(conn, 5_000_000_000 + k * 1_000_000, ts.serialize_cdr(Float64(data=float(xk)), Float64.__msgtype__))
    mcap = next((tmp_path / "rec").glob("*.mcap"))
    assert main(["modal-signal", str(mcap), "--topic", "vibrometer"]) == 0
    assert abs(first_line_hz(capsys.readouterr().out) - 24.2) < 0.03
