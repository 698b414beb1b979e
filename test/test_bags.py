"""The bag library without ROS: what it writes is what independent readers read.

Checks against readers that are not ours: rosbags' rosbag2 Reader and
typestore (MCAP and sqlite3), and the mcap package's own ROS 2 decoder
(mcap-ros2-support), which builds its decoder from the ros2msg schema the
file embeds. Damaged input: a one-line error, or what can be recovered is."""

import numpy as np
import pytest
import yaml

from handarm_ros.bags import (
    BagError,
    BagExists,
    BagWriter,
    CorruptBag,
    NotABag,
    bag_info,
    deserialize,
    format_info,
    open_bag,
    qos_records,
    typestore,
)
from handarm_ros.bags.types import qos_record

TS = typestore()
JS = TS.types["sensor_msgs/msg/JointState"]
STR = TS.types["std_msgs/msg/String"]
H = TS.types["std_msgs/msg/Header"]
T = TS.types["builtin_interfaces/msg/Time"]
QOS = qos_record(history="keep_last", depth=10, reliability="reliable", durability="volatile",
                 deadline_ns=0, lifespan_ns=0, liveliness="automatic", lease_ns=0)
LATCHED = dict(QOS, depth=1, durability="transient_local")
N = 500


def joint_state(i):
    return JS(header=H(stamp=T(sec=i // 1000, nanosec=(i % 1000) * 1_000_000), frame_id=""),
              name=["a", "b", "c"], position=np.array([i, i * 0.5, -i], dtype=float),
              velocity=np.array([1.0, 2.0, 3.0]), effort=np.zeros(0))


def write_bag(path, storage="mcap", n=N, **kw):
    """n JointStates at 1 kHz on /js, one latched String on /desc; returns the CDR bytes written in order."""
    written = []
    with BagWriter(path, storage=storage, **kw) as w:
        js = w.add_topic("/js", "sensor_msgs/msg/JointState", [QOS])
        desc = w.add_topic("/desc", "std_msgs/msg/String", [LATCHED])
        data = TS.serialize_cdr(STR(data="<robot/>"), "std_msgs/msg/String")
        w.write(desc, 10**9, data)
        written.append(("/desc", 10**9, bytes(data)))
        for i in range(n):
            data = TS.serialize_cdr(joint_state(i), "sensor_msgs/msg/JointState")
            t = 10**9 + (i + 1) * 1_000_000
            w.write(js, t, data)
            written.append(("/js", t, bytes(data)))
    return written


@pytest.mark.parametrize("storage,kw", [("mcap", {}), ("mcap", {"compression": "zstd", "chunk_size": 4096}),
                                        ("mcap", {"compression": "lz4", "split_size": 8_000, "chunk_size": 2048}),
                                        ("sqlite3", {}), ("sqlite3", {"compression": "zstd"})])
def test_written_bag_reads_back_identically_with_rosbags(tmp_path, storage, kw):
    from rosbags.rosbag2 import Reader

    path = tmp_path / "bag"
    written = write_bag(path, storage, **kw)
    with Reader(path) as r:  # rosbags' own reader, metadata and storage
        got = [(c.topic, t, bytes(d)) for c, t, d in r.messages()]
        assert {c.topic: c.msgtype for c in r.connections} == {"/js": "sensor_msgs/msg/JointState",
                                                              "/desc": "std_msgs/msg/String"}
        assert r.message_count == N + 1
        assert r.duration == N * 1_000_000 + 1
    assert got == written
    ours = [(m.topic, m.t_ns, m.data) for m in open_bag(path).messages()]
    assert ours == written
    msg = deserialize(ours[7][2], "sensor_msgs/msg/JointState")
    assert msg.position.tolist() == [6.0, 3.0, -6.0]
    if kw.get("split_size"):
        files = sorted(p.name for p in path.glob("*.mcap"))
        assert len(files) >= 3 and files[0] == "bag_0.mcap"
        meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        names = [f"bag_{i}.mcap" for i in range(len(files))]
        assert [f["path"] for f in meta["files"]] == meta["relative_file_paths"] == names
        assert sum(f["message_count"] for f in meta["files"]) == N + 1
        # max_bag_size counts the file's bytes (compressed), as rosbag2 does: each file but the last
        # passes the limit by less than one chunk and its message indexes before its summary starts
        # (the footer says where)
        for n in names[:-1]:
            data = (path / n).read_bytes()
            summary_start = int.from_bytes(data[-28:-20], "little")
            assert kw["split_size"] <= summary_start < kw["split_size"] + kw["chunk_size"] + 1024, (n, summary_start)


def test_mcap_decodes_with_mcap_ros2_support_from_the_embedded_schemas(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = tmp_path / "bag"
    write_bag(path)
    with open(path / "bag_0.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas["sensor_msgs/msg/JointState"].encoding == "ros2msg"
        assert b"float64[] position" in schemas["sensor_msgs/msg/JointState"].data
        assert summary.statistics.message_count == N + 1
        ch = {c.topic: c for c in summary.channels.values()}
        assert ch["/js"].message_encoding == "cdr"
        assert yaml.safe_load(ch["/desc"].metadata["offered_qos_profiles"]) == [LATCHED]
        assert ch["/js"].metadata["topic_type_hash"] == TS.hash_rihs01("sensor_msgs/msg/JointState")
        decoded = [(c.topic, d) for _, c, _, d in reader.iter_decoded_messages(log_time_order=True)]
    assert decoded[0][1].data == "<robot/>"
    js = [d for topic, d in decoded if topic == "/js"]
    assert len(js) == N
    for i in (0, 123, N - 1):
        assert list(js[i].position) == [i, i * 0.5, -i] and list(js[i].name) == ["a", "b", "c"]
        assert js[i].header.stamp.nanosec == (i % 1000) * 1_000_000


def test_metadata_has_what_rosbag2_jazzy_writes(tmp_path):
    path = tmp_path / "bag"
    write_bag(path)
    doc = yaml.safe_load((path / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    # the keys of rosbag2_storage's metadata_io.cpp for version 9
    assert set(info) == {"version", "storage_identifier", "duration", "starting_time", "message_count",
                         "topics_with_message_count", "compression_format", "compression_mode",
                         "relative_file_paths", "files", "custom_data", "ros_distro"}
    assert info["version"] == 9 and info["ros_distro"] == "jazzy" and info["storage_identifier"] == "mcap"
    assert info["message_count"] == N + 1
    assert info["starting_time"]["nanoseconds_since_epoch"] == 10**9
    assert info["duration"]["nanoseconds"] == N * 1_000_000
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    js = topics["/js"]
    assert js["message_count"] == N
    assert set(js["topic_metadata"]) == {"name", "type", "serialization_format", "offered_qos_profiles",
                                         "type_description_hash"}
    assert js["topic_metadata"]["serialization_format"] == "cdr"
    assert js["topic_metadata"]["offered_qos_profiles"] == [QOS]
    assert js["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    # the QoS records parse with rosbags' own parser into the same profile
    from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
    assert dump_qos_v9(parse_qos([QOS])) == [QOS]


def test_info_reports_counts_rates_and_a_complete_bag(tmp_path):
    path = tmp_path / "bag"
    write_bag(path)
    info = bag_info(path)
    assert not info.cut_short and info.count == N + 1 and info.storage == "mcap"
    js = {t.name: t for t in info.topics}["/js"]
    assert js.count == N and js.rate_hz == pytest.approx(1000.0, rel=1e-9)
    text = format_info(info)
    assert "complete" in text and "sensor_msgs/msg/JointState" in text


def test_truncated_mcap_reads_up_to_its_last_complete_chunk(tmp_path):
    path = tmp_path / "bag"
    written = write_bag(path, chunk_size=8192)
    f = path / "bag_0.mcap"
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])  # a crash halfway: no summary, no footer, a partial chunk
    bag = open_bag(path)
    got = [(m.topic, m.t_ns, m.data) for m in bag.messages()]
    assert bag.cut_short and any("cut short" in p or "no summary" in p for p in bag.problems)
    assert 0 < len(got) < len(written)
    assert got == written[: len(got)]  # an exact prefix: nothing invented, nothing reordered
    # about half the messages: all but the chunk that was cut (a chunk holds ~8 kB / 100 B messages)
    assert len(got) > len(written) // 2 - 2 * 8192 // 100
    info = bag_info(path)
    assert info.cut_short and "CUT SHORT" in format_info(info)


def test_flipped_byte_in_a_chunk_is_found(tmp_path):
    path = tmp_path / "bag"
    written = write_bag(path, chunk_size=8192)
    f = path / "bag_0.mcap"
    data = bytearray(f.read_bytes())
    data[len(data) // 3] ^= 0xFF
    f.write_bytes(bytes(data))
    bag = open_bag(path)
    got = [(m.topic, m.t_ns, m.data) for m in bag.messages()]
    assert bag.cut_short
    # the chunk index reaches past the damaged chunk: what is missing is one contiguous run of messages,
    # and the problem names its time range and count
    lost = [w for w in written if w not in got]
    assert lost and len(got) + len(lost) == len(written)
    i = written.index(lost[0])
    assert written[i:i + len(lost)] == lost and got == written[:i] + written[i + len(lost):]
    assert len(got) > len(written) - 2 * 8192 // 100
    (problem,) = bag.problems
    assert "1 damaged chunk" in problem and f"{len(lost)} messages lost" in problem
    assert f"{lost[0][1] * 1e-9:.9f}-{lost[-1][1] * 1e-9:.9f} s" in problem


@pytest.mark.parametrize("make,match", [
    (lambda p: p.mkdir(), "not a bag: no metadata.yaml and no .mcap"),
    (lambda p: p.write_text("hello"), "not a bag: neither a folder nor an MCAP file"),
    (lambda p: (p.mkdir(), (p / "metadata.yaml").write_text("a: [b")), "is not valid YAML"),
    (lambda p: (p.mkdir(), (p / "metadata.yaml").write_text("x: 1")), "no rosbag2_bagfile_information"),
    (lambda p: (p.mkdir(), (p / "x.db3").write_bytes(b"")), "has a .db3 file but no metadata.yaml"),
])
def test_not_a_bag_is_one_line(tmp_path, make, match):
    p = tmp_path / "thing"
    make(p)
    with pytest.raises(NotABag if "not a bag" in match or "db3" in match else CorruptBag, match=match) as e:
        open_bag(p)
    assert "\n" not in str(e.value)


def test_missing_path_and_empty_mcap(tmp_path):
    with pytest.raises(NotABag, match="does not exist"):
        open_bag(tmp_path / "nothing")
    path = tmp_path / "bag"
    write_bag(path, n=3)
    (path / "bag_0.mcap").write_bytes(b"")
    with pytest.raises(CorruptBag, match="is empty"):
        open_bag(path)


def test_bag_without_metadata_is_recovered_from_its_files(tmp_path):
    path = tmp_path / "bag"
    written = write_bag(path)
    (path / "metadata.yaml").unlink()
    bag = open_bag(path)
    assert not bag.has_metadata and bag.problems
    assert [(m.topic, m.t_ns, m.data) for m in bag.messages()] == written
    assert bag.topic_types["/js"] == "sensor_msgs/msg/JointState"


def test_corrupted_sqlite3_is_one_line(tmp_path):
    path = tmp_path / "bag"
    write_bag(path, "sqlite3", n=10)
    (path / "bag.db3").write_bytes(b"garbage" * 100)
    with pytest.raises(CorruptBag) as e:
        list(open_bag(path).messages())
    assert "\n" not in str(e.value)


def test_writer_refuses(tmp_path):
    (tmp_path / "x").mkdir()
    with pytest.raises(BagExists, match="exists already"):
        BagWriter(tmp_path / "x")
    with pytest.raises(BagError, match="storage 'zip'"):
        BagWriter(tmp_path / "y", storage="zip")
    with pytest.raises(BagError, match="needs the mcap storage"):
        BagWriter(tmp_path / "y", storage="sqlite3", split_size=10)
    with pytest.raises(BagError, match="compression 'lz4'"):
        BagWriter(tmp_path / "y", storage="sqlite3", compression="lz4")


def test_abort_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError), BagWriter(tmp_path / "bag") as w:
        w.add_topic("/s", "std_msgs/msg/String")
        raise RuntimeError("failed run")
    assert not (tmp_path / "bag").exists()


def test_qos_records_of_rosbags_objects():
    from rosbags.rosbag2.metadata import parse_qos
    assert qos_records(parse_qos([QOS])) == [QOS]
