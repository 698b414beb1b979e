"""Bags of killed writers and damaged files, without ROS: reindex, loud failure, any installed type.

Independent readers check the results: rosbags' rosbag2 Reader, Foxglove's
TypeScript MCAP reader (@mcap/core, run by node), mcap-ros2-support's decoder
built from the embedded schema, and sqlite3 itself."""
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from test_bags import JS, LATCHED, QOS, TS, joint_state, write_bag

from handarm_ros.bags import BagError, BagWriter, bag_info, format_info, open_bag
from handarm_ros.bags.reindex import reindex
from handarm_ros.bags.types import type_info

ROOT = Path(__file__).resolve().parents[1]
NODE_DIR = ROOT / ".node"


def handarm(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "handarm_ros.cli", *map(str, args)], check=False,
                          capture_output=True, text=True, timeout=300, cwd=cwd)


@pytest.fixture(scope="module")
def mcap_js():
    """A runner of test/mcap_read.js with Foxglove's @mcap/core, installed into .node/ on first use."""
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("node and npm are needed for Foxglove's TypeScript MCAP reader")
    if not (NODE_DIR / "node_modules" / "@mcap" / "core").is_dir():
        pytest.skip("@mcap/core is not installed in .node/: tools/setup installs it (the tests have no network)")

    def run(mcap_file):
        p = subprocess.run(["node", str(ROOT / "test" / "mcap_read.js"), str(mcap_file)], capture_output=True,
                           text=True, timeout=120, check=False, env={**os.environ, "NODE_PATH": str(NODE_DIR /
                                                                                                   "node_modules")})
        return (json.loads(p.stdout) if p.returncode == 0 else None), p.stderr.strip()

    return run


def _rosbags_read(path):
    from rosbags.rosbag2 import Reader

    with Reader(path) as r:
        return r.message_count, [(c.topic, t, bytes(d)) for c, t, d in r.messages()]


# --------------------------------------------------------------------- killed writers

KILLER = textwrap.dedent("""
    import os, signal, sys
    sys.path.insert(0, {test!r})
    from test_bags import JS, TS, joint_state
    from handarm_ros.bags import BagWriter
    w = BagWriter({out!r}, storage={storage!r}, chunk_size=4096)
    tid = w.add_topic("/js", "sensor_msgs/msg/JointState")
    flushed = 0
    for i in range({n}):
        w.write(tid, 10**9 + i * 1_000_000, TS.serialize_cdr(joint_state(i), "sensor_msgs/msg/JointState"))
        if i % 100 == 99:
            w.flush()
            flushed = i + 1
            print(flushed, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
""")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_killed_writer_loses_only_what_followed_its_last_flush_and_reindex_makes_it_whole(
        tmp_path, storage, mcap_js):
    out = tmp_path / "bag"
    n = 1250  # 12 flushes of 100, then 50 more and SIGKILL
    p = subprocess.run([sys.executable, "-c", KILLER.format(test=str(ROOT / "test"), out=str(out), storage=storage,
                                                            n=n)], capture_output=True, text=True, timeout=120,
                       check=False)
    assert p.returncode == -signal.SIGKILL, p.stderr
    flushed = int(p.stdout.split()[-1])
    assert flushed == 1200
    if storage == "mcap":
        with pytest.raises(Exception):  # noqa: B017 -- rosbags' own error: the file has no end magic
            _rosbags_read(out)
        got, err = mcap_js(out / "bag_0.mcap")
        assert got is None and err  # the TypeScript reader refuses it too
    before = bag_info(out)
    assert before.cut_short
    meta, notes = reindex(out)
    assert notes
    # every flushed message, in order, and nothing invented
    count, msgs = _rosbags_read(out)
    seqs = [int(TS.deserialize_cdr(d, "sensor_msgs/msg/JointState").position[0]) for _, _, d in msgs]
    assert flushed <= len(seqs) <= n and seqs == list(range(len(seqs)))
    assert count == len(seqs) == meta.count
    doc = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert doc["message_count"] == len(seqs)
    assert doc["topics_with_message_count"][0]["message_count"] == len(seqs)
    assert doc["duration"]["nanoseconds"] == (len(seqs) - 1) * 1_000_000
    info = bag_info(out)
    assert not info.cut_short and info.count == len(seqs), info.problems
    if storage == "mcap":
        got, err = mcap_js(out / "bag_0.mcap")
        assert got is not None, err
        assert got["counts"] == {"/js": len(seqs)}
        assert got["schemas"]["sensor_msgs/msg/JointState"][0] == "ros2msg"
    else:
        assert not list(out.glob("*-wal")) and not list(out.glob("*-journal"))
    # a second reindex changes nothing
    meta2, _ = reindex(out)
    assert meta2.count == meta.count
    p = handarm("reindex", out)
    assert p.returncode == 0 and f"{len(seqs)} messages" in p.stdout, p.stderr


def test_reindex_of_a_bag_without_metadata_and_its_errors(tmp_path):
    out = tmp_path / "bag"
    written = write_bag(out, chunk_size=8192)
    (out / "metadata.yaml").unlink()
    f = out / "bag_0.mcap"
    f.write_bytes(f.read_bytes()[:15000])
    p = handarm("reindex", out)
    assert p.returncode == 0, p.stderr
    count, msgs = _rosbags_read(out)
    assert 0 < count == len(msgs) < len(written) and msgs == written[:len(msgs)]
    for target, match in ((tmp_path / "nothing", "does not exist"), (tmp_path, "no .mcap or .db3")):
        p = handarm("reindex", target)
        assert p.returncode == 2 and match in p.stderr and len(p.stderr.strip().splitlines()) == 1


# --------------------------------------------------------------------- loud failure

@pytest.fixture(scope="module")
def suite_bag(tmp_path_factory):
    """A bag of `handarm scenario --bag` (small chunks, so that damage hits one of many) and its CSVs."""
    d = tmp_path_factory.mktemp("suite")
    p = handarm("scenario", "--out", d / "run", "--bag", d / "bag", "--dt", "0.004", "--no-plots", "--quiet")
    assert p.returncode == 0, p.stderr
    return d / "bag"


def _copy(bag, tmp_path):
    out = tmp_path / "bag"
    shutil.copytree(bag, out)
    return out, next(out.glob("*.mcap"))


def test_export_of_a_bag_with_a_damaged_chunk_exits_1_and_names_what_was_lost(suite_bag, tmp_path):
    out, f = _copy(suite_bag, tmp_path)
    whole = handarm("export", out, "--csv", tmp_path / "whole")
    assert whole.returncode == 0, whole.stderr
    rows_whole = len((tmp_path / "whole" / "joints.csv").read_text().splitlines())
    data = bytearray(f.read_bytes())
    start = len(data) // 2
    data[start:start + 64] = bytes(b ^ 0xFF for b in data[start:start + 64])
    f.write_bytes(bytes(data))
    p = handarm("export", out, "--csv", tmp_path / "csv")
    assert p.returncode == 1, p.stderr
    assert "damaged chunk" in p.stderr and "messages lost" in p.stderr and "Traceback" not in p.stderr
    rows = len((tmp_path / "csv" / "joints.csv").read_text().splitlines())
    # the chunk index reaches past the damage: only what the damaged chunk(s) held is missing
    assert rows_whole // 2 < rows < rows_whole
    p = handarm("plot", out, "--out", tmp_path / "fig")
    assert p.returncode == 1 and "damaged chunk" in p.stderr, p.stderr
    assert list((tmp_path / "fig").glob("*.png"))


@pytest.mark.parametrize("damage", ["cut in half", "header only", "listed file missing"])
def test_export_and_plot_of_a_bag_with_no_readable_message_exit_2_and_keep_existing_outputs(
        suite_bag, tmp_path, damage):
    out, f = _copy(suite_bag, tmp_path)
    p = handarm("export", suite_bag, "--csv", tmp_path / "csv")
    assert p.returncode == 0, p.stderr
    before = {c.name: c.read_bytes() for c in (tmp_path / "csv").iterdir()}
    if damage == "cut in half":  # inside its first chunk: no complete chunk is left
        from mcap.reader import make_reader

        with open(f, "rb") as fh:
            first = min(make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
        f.write_bytes(f.read_bytes()[:first.chunk_start_offset + first.chunk_length // 2])
    elif damage == "header only":
        f.write_bytes(f.read_bytes()[:40])
    else:
        f.unlink()
    assert not any(s.count for s in open_bag(out).scan().values())
    p = handarm("export", out, "--csv", tmp_path / "csv")
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert p.stderr.startswith("handarm: error: ") and len(p.stderr.strip().splitlines()) == 1
    assert {c.name: c.read_bytes() for c in (tmp_path / "csv").iterdir()} == before
    p = handarm("plot", out, "--out", tmp_path / "fig")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert not list((tmp_path / "fig").glob("*.png")) if (tmp_path / "fig").exists() else True


def test_a_schema_that_does_not_parse_is_a_warning_for_its_topic(tmp_path):
    out = tmp_path / "bag"
    with BagWriter(out) as w:
        bad = w.add_topic("/srv", "example_interfaces/srv/AddTwoInts", [QOS],
                          definition="SRV: not a message\nint64 a\n---\nint64 sum\n", type_hash="")
        js = w.add_topic("/js", "sensor_msgs/msg/JointState", [QOS])
        w.write(bad, 10**9, b"\x00\x01\x00\x00" + bytes(16))
        w.write(js, 10**9 + 1, TS.serialize_cdr(joint_state(1), "sensor_msgs/msg/JointState"))
    info = bag_info(out)
    assert not info.cut_short and info.count == 2
    text = format_info(info)
    assert "state:        complete" in text and "warning: " in text and "AddTwoInts" in text
    assert len([line for line in text.splitlines() if "warning" in line]) == 1


# --------------------------------------------------------------------- any installed type

def _goals(n):
    ts = TS
    type_info("nav_msgs/msg/Goals")  # taught to the typestore from the installed .msg files
    G = ts.types["nav_msgs/msg/Goals"]
    PS = ts.types["geometry_msgs/msg/PoseStamped"]
    P, Pt, Q = (ts.types[f"geometry_msgs/msg/{x}"] for x in ("Pose", "Point", "Quaternion"))
    H, T = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    out = []
    for i in range(n):
        h = H(stamp=T(sec=1, nanosec=i), frame_id="map")
        out.append(ts.serialize_cdr(G(header=h, goals=[PS(header=h, pose=P(position=Pt(x=float(i), y=2.0, z=3.0),
                                                                       orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)))]),
                                    "nav_msgs/msg/Goals"))
    return out


def test_nav_msgs_goals_is_outside_rosbags_list_but_installed():
    from rosbags.typesys import Stores, get_typestore

    assert "nav_msgs/msg/Goals" not in get_typestore(Stores.ROS2_JAZZY).types
    info = type_info("nav_msgs/msg/Goals")
    assert info.encoding == "ros2msg" and "geometry_msgs/PoseStamped[] goals" in info.definition
    assert "MSG: geometry_msgs/PoseStamped" in info.definition and "MSG: std_msgs/Header" in info.definition
    # the hash rosidl generated at build time (the .json beside the .msg) equals the one of the definition
    assert info.hash == TS.hash_rihs01("nav_msgs/msg/Goals")
    assert info.hash.startswith("RIHS01_")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_type_outside_rosbags_list_is_recorded_with_its_installed_definition(tmp_path, storage):
    out = tmp_path / "bag"
    msgs = _goals(5)
    with BagWriter(out, storage=storage) as w:
        tid = w.add_topic("/goals", "nav_msgs/msg/Goals", [QOS])
        for i, d in enumerate(msgs):
            w.write(tid, 10**9 + i, d)
    # a reader that knows nothing of the type: a fresh typestore taught only from what the bag embeds
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    fresh = get_typestore(Stores.EMPTY)
    with Reader(out) as r:
        (conn,) = r.connections
        assert conn.msgdef.data and conn.digest == type_info("nav_msgs/msg/Goals").hash
        fresh.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        decoded = [fresh.deserialize_cdr(d, conn.msgtype) for _, _, d in r.messages()]
    assert [m.goals[0].pose.position.x for m in decoded] == [0.0, 1.0, 2.0, 3.0, 4.0]
    if storage == "mcap":
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        with open(out / "bag_0.mcap", "rb") as fh:
            got = [d.goals[0].pose.position.x for _, _, _, d in make_reader(
                fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
        assert got == [0.0, 1.0, 2.0, 3.0, 4.0]


def test_a_type_installed_nowhere(tmp_path):
    with BagWriter(tmp_path / "m") as w:
        tid = w.add_topic("/x", "no_such_msgs/msg/Thing", [QOS])
        w.write(tid, 10**9, b"\x00\x01\x00\x00abcd")
    from mcap.reader import make_reader

    with open(tmp_path / "m" / "m_0.mcap", "rb") as fh:
        (schema,) = make_reader(fh).get_summary().schemas.values()
    assert schema.name == "no_such_msgs/msg/Thing" and schema.encoding == "" and schema.data == b""
    assert [m.data for m in open_bag(tmp_path / "m").messages()] == [b"\x00\x01\x00\x00abcd"]
    with BagWriter(tmp_path / "s", storage="sqlite3") as w:
        with pytest.raises(BagError, match="no installed definition"):
            w.add_topic("/x", "no_such_msgs/msg/Thing", [QOS])
        js = w.add_topic("/js", "sensor_msgs/msg/JointState", [QOS])  # the others are recorded all the same
        w.write(js, 10**9, TS.serialize_cdr(joint_state(0), "sensor_msgs/msg/JointState"))
    count, msgs = _rosbags_read(tmp_path / "s")
    assert count == 1 and [t for t, _, _ in msgs] == ["/js"]


# --------------------------------------------------------------------- rosbag2's spelling

def test_metadata_spelling_as_jazzy_writes_it(tmp_path):
    write_bag(tmp_path / "s", "sqlite3", n=5, compression="zstd")
    text = (tmp_path / "s" / "metadata.yaml").read_text()
    assert "compression_mode: MESSAGE" in text and "compression_format: zstd" in text
    assert len(list(open_bag(tmp_path / "s").messages())) == 6
    # two topics with the same QoS: written out twice, never as an anchor and an alias
    with BagWriter(tmp_path / "m") as w:
        w.add_topic("/a", "std_msgs/msg/String", [LATCHED])
        w.add_topic("/b", "std_msgs/msg/String", [LATCHED])
    text = (tmp_path / "m" / "metadata.yaml").read_text()
    assert "&" not in text and "*" not in text


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_info_prints_the_chunk_compression(tmp_path, compression):
    write_bag(tmp_path / "b", n=50, compression=compression)
    assert f"compression {compression} (chunk)" in format_info(bag_info(tmp_path / "b"))
    assert JS  # the module's types are those of test_bags


def test_the_scenario_bags_metadata_has_no_aliases(suite_bag):
    text = (suite_bag / "metadata.yaml").read_text()
    assert "&id" not in text and "*id" not in text
    assert yaml.safe_load(text)["rosbag2_bagfile_information"]["message_count"] > 0


def test_modal_signal_on_a_type_without_definition_is_one_line(tmp_path):
    with BagWriter(tmp_path / "b") as w:
        tid = w.add_topic("/x", "no_such_msgs/msg/Thing", [QOS])
        for i in range(100):
            w.write(tid, 10**9 + i * 1_000_000, b"\x00\x01\x00\x00abcd")
    p = handarm("modal-signal", tmp_path / "b", "--topic", "/x", "--column", "a")
    assert p.returncode == 2 and "no definition" in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_definitions_from_an_ament_prefix_msg_and_idl(tmp_path, monkeypatch):
    """A prefix of AMENT_PREFIX_PATH with a package of its own: a .msg using a sibling type by its bare
    name, and a type installed only as .idl (rosbag2 then embeds the IDL, encoding ros2idl)."""
    msg_dir = tmp_path / "share" / "demo18_msgs" / "msg"
    msg_dir.mkdir(parents=True)
    (msg_dir / "Thing.msg").write_text("# a thing\nint32 a\nstring b\n")
    (msg_dir / "Pair.msg").write_text("Thing first\nThing[] more\nstd_msgs/Header header\n")
    (msg_dir / "Blob.idl").write_text(textwrap.dedent("""\
        module demo18_msgs {
          module msg {
            struct Blob {
              int32 size;
              string name;
            };
          };
        };
        """))
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    type_info.cache_clear()
    try:
        pair = type_info("demo18_msgs/msg/Pair")
        assert pair.encoding == "ros2msg" and pair.definition.startswith("Thing first\n")
        assert "\nMSG: demo18_msgs/Thing\n# a thing\nint32 a\n" in pair.definition
        assert "\nMSG: std_msgs/Header\n" in pair.definition and pair.hash.startswith("RIHS01_")
        blob = type_info("demo18_msgs/msg/Blob")
        assert blob.encoding == "ros2idl" and blob.definition.startswith("=" * 80 + "\nIDL: demo18_msgs/msg/Blob\n")
        B = TS.types["demo18_msgs/msg/Blob"]  # taught to the typestore: its messages decode
        data = TS.serialize_cdr(B(size=3, name="abc"), "demo18_msgs/msg/Blob")
        out = tmp_path / "bag"
        with BagWriter(out) as w:
            w.write(w.add_topic("/blob", "demo18_msgs/msg/Blob", [QOS]), 10**9, data)
        from mcap.reader import make_reader

        with open(out / "bag_0.mcap", "rb") as fh:
            (schema,) = make_reader(fh).get_summary().schemas.values()
        assert schema.encoding == "ros2idl" and b"struct Blob" in schema.data
        (rec,) = open_bag(out).messages()
        assert TS.deserialize_cdr(rec.data, "demo18_msgs/msg/Blob").name == "abc"
    finally:
        type_info.cache_clear()


def test_a_closed_sqlite3_bag_is_one_plain_database_file(tmp_path):
    import sqlite3

    write_bag(tmp_path / "s", "sqlite3", n=20)
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == ["metadata.yaml", "s.db3"]
    conn = sqlite3.connect(f"file:{tmp_path / 's' / 's.db3'}?mode=ro", uri=True)
    try:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
        assert conn.execute("SELECT COUNT(*) FROM messages").fetchone()[0] == 21
    finally:
        conn.close()
