"""rosbag_io: bags we write are real rosbag2 MCAP (checked with mcap's and rosbags' own readers), bags
rosbags writes are read by us, and damaged bags yield what is readable, then raise BagDamaged."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import TwistWithCovarianceStamped, WrenchStamped
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from nav_msgs.msg import Odometry
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from dualslip_ros.bags.rosbag_io import (
    DEFINITION_DELIMITER,
    BagWriter,
    bag_info,
    message_class,
    message_definition,
    read_bag,
    type_name_of,
)
from dualslip_ros.errors import BagDamaged, BagError

TOPICS = {
    "/com": "nav_msgs/msg/Odometry",
    "/grf/left": "geometry_msgs/msg/WrenchStamped",
    "/grf/right": "geometry_msgs/msg/WrenchStamped",
    "/truth/intent": "geometry_msgs/msg/TwistWithCovarianceStamped",
}
T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 10_000_000  # 100 Hz per topic


def _stamp(msg: Any, t_ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.header.frame_id = "odom"


def make_messages(n: int, seed: int = 0) -> list[tuple[str, Any, int]]:
    """``n`` samples of each test topic with random contents, time ordered: (topic, msg, t_ns)."""
    rng = np.random.default_rng(seed)
    out: list[tuple[str, Any, int]] = []
    for i in range(n):
        t = T0_NS + i * PERIOD_NS
        com = Odometry()
        _stamp(com, t)
        com.child_frame_id = "odom"
        com.pose.pose.position.x, com.pose.pose.position.z = rng.normal(size=2)
        com.twist.twist.linear.x, com.twist.twist.linear.z = rng.normal(size=2)
        com.pose.covariance = rng.normal(size=36)
        out.append(("/com", com, t))
        for side in ("left", "right"):
            grf = WrenchStamped()
            _stamp(grf, t)
            grf.wrench.force.x, grf.wrench.force.z = rng.normal(0.0, 300.0, size=2)
            out.append((f"/grf/{side}", grf, t))
        truth = TwistWithCovarianceStamped()
        _stamp(truth, t)
        truth.twist.twist.linear.x, truth.twist.twist.linear.z = 1.2 + rng.normal(scale=0.01), 0.1
        truth.twist.covariance = rng.uniform(size=36)
        out.append(("/truth/intent", truth, t))
    return out


def write_bag(path: Path, messages: list[tuple[str, Any, int]], **kwargs: Any) -> Path:
    with BagWriter(path, {"generator": "test_rosbag_io", "seed": "0"}, **kwargs) as writer:
        for topic, msg, t in messages:
            writer.write(topic, msg, t)
    return path


def assert_same_fields(ours: Any, theirs: Any, where: str = "msg") -> None:
    """Compare an rclpy message with a rosbags dataclass field by field (recursively)."""
    for name in ours.get_fields_and_field_types():
        a, b = getattr(ours, name), getattr(theirs, name)
        if hasattr(a, "get_fields_and_field_types"):
            assert_same_fields(a, b, f"{where}.{name}")
        elif isinstance(a, (str, bool, int, float)):
            assert a == b, f"{where}.{name}: {a!r} != {b!r}"
        else:
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=f"{where}.{name}")


def chunk_layout(path: Path) -> list[tuple[int, int, int]]:
    """(chunk start offset, chunk record length, messages in the chunk), from mcap's own chunk index and
    chunk parser (independent of our record walk)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        out = []
        for index in sorted(summary.chunk_indexes, key=lambda i: i.chunk_start_offset):
            f.seek(index.chunk_start_offset + 9)  # skip opcode and record length
            chunk = Chunk.read(ReadDataStream(f))
            n = sum(isinstance(r, Message) for r in breakup_chunk(chunk, validate_crc=True))
            out.append((index.chunk_start_offset, index.chunk_length, n))
    return out


# ------------------------------------------------------------------------------- definitions & names
def test_message_definition_is_complete_and_in_rosbag2_layout() -> None:
    text = message_definition("nav_msgs/msg/Odometry")
    top = text.split("\n" + DEFINITION_DELIMITER + "\n")[0]
    assert "geometry_msgs/PoseWithCovariance pose" in top and "MSG:" not in top
    names = [line[5:] for line in text.splitlines() if line.startswith("MSG: ")]
    assert len(names) == len(set(names)), "every dependency appears once"
    assert set(names) == {
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
        "geometry_msgs/TwistWithCovariance",
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3",
    }
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("="):
            assert line == "=" * 80 and lines[i + 1].startswith("MSG: ")
    # An independent parser builds the full type from it, with the fields rclpy has.
    types = get_types_from_msg(text, "nav_msgs/msg/Odometry")
    assert "geometry_msgs/msg/Quaternion" in types
    fields = [f[0] for f in types["nav_msgs/msg/Odometry"][1]]
    assert fields == list(Odometry.get_fields_and_field_types())


@pytest.mark.parametrize(
    "type_name",
    [
        "rosgraph_msgs/msg/Clock",
        "diagnostic_msgs/msg/DiagnosticArray",
        "sensor_msgs/msg/JointState",
        "geometry_msgs/msg/TwistWithCovarianceStamped",
        "geometry_msgs/msg/WrenchStamped",
        "std_msgs/msg/String",
    ],
)
def test_definitions_of_other_types_parse_independently(type_name: str) -> None:
    text = message_definition(type_name)
    types = get_types_from_msg(text, type_name)
    assert [f[0] for f in types[type_name][1]] == list(message_class(type_name).get_fields_and_field_types())


def test_definitions_found_through_the_ament_index(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (tmp_path / "share/ament_index/resource_index/packages/demo_msgs").write_text("")
    (tmp_path / "share/demo_msgs/msg").mkdir(parents=True)
    (tmp_path / "share/demo_msgs/msg/Step.msg").write_text("# a step\ngeometry_msgs/Vector3 force\nLeg leg\n")
    (tmp_path / "share/demo_msgs/msg/Leg.msg").write_text("uint8 LEFT=0\nuint8 side\nfloat64[<=2] lengths\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    text = message_definition("demo_msgs/msg/Step")
    assert text.startswith("# a step\n")
    assert [line for line in text.splitlines() if line.startswith("MSG: ")] == [
        "MSG: demo_msgs/Leg",
        "MSG: geometry_msgs/Vector3",  # sorted, as rosbag2 orders them
    ]
    # geometry_msgs is not in that index: it is found next to the installed Python package instead.
    assert "float64 x" in text.split("MSG: geometry_msgs/Vector3\n")[1]
    with pytest.raises(BagError, match="no .msg file"):
        message_definition("demo_msgs/msg/Missing")


def test_type_names_and_classes() -> None:
    assert type_name_of(WrenchStamped()) == "geometry_msgs/msg/WrenchStamped"
    assert message_class("nav_msgs/msg/Odometry") is Odometry
    assert message_class("nav_msgs/Odometry") is Odometry
    with pytest.raises(BagError, match="not installed"):
        message_class("no_such_msgs/msg/Nothing")
    with pytest.raises(BagError, match="pkg/msg/Type"):
        message_class("not a type")
    with pytest.raises(BagError, match="not an rclpy message"):
        type_name_of(object())


# ------------------------------------------------------------------------------------ round trips
def test_bag_is_rosbag2_mcap(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "walk.mcap", make_messages(20))
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 80
        assert {s.name for s in summary.schemas.values()} == set(TOPICS.values())
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            (profile,) = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            assert profile["reliability"] == "reliable" and profile["history"] == "keep_last"
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert meta["dualslip_ros"] == {"generator": "test_rosbag_io", "seed": "0"}
    info = yaml.safe_load(meta["rosbag2"]["serialized_metadata"])["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["message_count"] == 80
    assert info["duration"]["nanoseconds"] == 19 * PERIOD_NS


def test_rosbags_reads_every_message_field_by_field(tmp_path: Path) -> None:
    messages = make_messages(30)
    path = write_bag(tmp_path / "walk.mcap", messages, chunk_size=2000)
    with AnyReader([path]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
        got = [(c.topic, ts, reader.deserialize(raw, c.msgtype)) for c, ts, raw in reader.messages()]
    assert len(got) == len(messages)
    by_key = {(topic, t): msg for topic, msg, t in messages}
    for topic, ts, decoded in got:
        assert_same_fields(by_key[(topic, ts)], decoded, topic)


def test_read_bag_round_trip_and_info(tmp_path: Path) -> None:
    messages = make_messages(25)
    path = write_bag(tmp_path / "walk.mcap", messages, chunk_size=1500, compression="lz4")
    got = list(read_bag(path))
    assert [(m.topic, m.log_time_ns, m.publish_time_ns) for m in got] == [(t, s, s) for t, _, s in messages]
    assert all(m.msg == orig for m, (_, orig, _) in zip(got, messages, strict=True))
    assert got[0].type_name == "nav_msgs/msg/Odometry"
    only = list(read_bag(path, topics=["/grf/left"]))
    assert len(only) == 25 and {m.topic for m in only} == {"/grf/left"}
    info = bag_info(path)
    assert info.damage is None and info.profile == "ros2"
    assert {t.name: (t.type_name, t.message_count) for t in info.topics.values()} == {
        k: (v, 25) for k, v in TOPICS.items()
    }
    assert info.message_count == 100 and info.start_ns == T0_NS and info.duration_ns == 24 * PERIOD_NS
    assert info.metadata["dualslip_ros"]["seed"] == "0"


def test_we_read_and_decode_a_bag_written_by_rosbags(tmp_path: Path) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    wrench_t, time_t = (
        store.types["geometry_msgs/msg/WrenchStamped"],
        store.types["builtin_interfaces/msg/Time"],
    )
    header_t, vec_t = store.types["std_msgs/msg/Header"], store.types["geometry_msgs/msg/Vector3"]
    wrench_body_t = store.types["geometry_msgs/msg/Wrench"]
    bagdir = tmp_path / "rosbags_bag"
    forces = [float(i) * 1.5 for i in range(40)]
    with Writer(bagdir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/grf/left", "geometry_msgs/msg/WrenchStamped", typestore=store)
        for i, fz in enumerate(forces):
            t = T0_NS + i * PERIOD_NS
            msg = wrench_t(
                header_t(time_t(*divmod(t, 1_000_000_000)), "odom"),
                wrench_body_t(vec_t(0.0, 0.0, fz), vec_t(0.0, 0.0, 0.0)),
            )
            writer.write(conn, t, store.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))
    (mcap_file,) = bagdir.glob("*.mcap")
    got = list(read_bag(mcap_file))
    assert [m.msg.wrench.force.z for m in got] == forces
    assert [m.log_time_ns for m in got] == [T0_NS + i * PERIOD_NS for i in range(40)]
    assert all(isinstance(m.msg, WrenchStamped) for m in got)
    assert bag_info(mcap_file).damage is None


# ------------------------------------------------------------------------------------------ damage
def test_truncated_final_chunk_yields_everything_before_it(tmp_path: Path) -> None:
    messages = make_messages(60)
    path = write_bag(tmp_path / "walk.mcap", messages, chunk_size=3000)
    layout = chunk_layout(path)
    assert len(layout) >= 4
    last_start, last_len, _ = layout[-1]
    readable = sum(n for _, _, n in layout[:-1])
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: last_start + last_len // 2])
    got: list[Any] = []
    with pytest.raises(BagDamaged) as caught:
        got.extend(read_bag(cut))  # keeps what was read before the damage
    assert len(got) == readable == caught.value.messages_read
    assert all(m.msg == orig for m, (_, orig, _) in zip(got, messages, strict=False))
    assert str(cut) in str(caught.value) and f"offset {last_start}" in str(caught.value)
    info = bag_info(cut)
    assert info.damage is not None and info.message_count == readable


def test_corrupt_chunk_stops_at_the_damage(tmp_path: Path) -> None:
    messages = make_messages(60)
    path = write_bag(tmp_path / "walk.mcap", messages, chunk_size=3000, compression="none")
    layout = chunk_layout(path)
    start, length, _ = layout[2]
    data = bytearray(path.read_bytes())
    middle = start + length // 2
    data[middle : middle + 8] = bytes(b ^ 0xFF for b in data[middle : middle + 8])
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(BagDamaged, match=f"offset {start}") as caught:
        list(read_bag(bad))
    assert caught.value.messages_read == layout[0][2] + layout[1][2]
    assert "CRC" in str(caught.value) or "crc" in str(caught.value)


def test_corrupt_record_length_is_reported(tmp_path: Path) -> None:
    messages = make_messages(30)
    path = write_bag(tmp_path / "walk.mcap", messages, chunk_size=3000)
    layout = chunk_layout(path)
    start = layout[1][0]
    data = bytearray(path.read_bytes())
    data[start + 1 : start + 9] = struct.pack("<Q", 2**40)  # the chunk claims a terabyte
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(BagDamaged, match=f"offset {start}") as caught:
        list(read_bag(bad))
    assert caught.value.messages_read == layout[0][2]


def test_cut_in_summary_reports_damage_after_all_messages(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "walk.mcap", make_messages(10))
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:-30])
    got: list[Any] = []
    with pytest.raises(BagDamaged, match="footer") as caught:
        got.extend(read_bag(cut))
    assert len(got) == 40 == caught.value.messages_read


@pytest.mark.parametrize("content", [b"", b"\x89MC"])
def test_empty_or_stub_file_is_damaged_with_no_messages(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "stub.mcap"
    path.write_bytes(content)
    with pytest.raises(BagDamaged) as caught:
        list(read_bag(path))
    assert caught.value.messages_read == 0


def test_not_a_bag_is_a_bag_error_not_damage(tmp_path: Path) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("hello, this is not an MCAP file")
    with pytest.raises(BagError, match="not an MCAP file") as caught:
        list(read_bag(path))
    assert not isinstance(caught.value, BagDamaged)
    with pytest.raises(BagError, match="cannot open"):
        list(read_bag(tmp_path / "missing.mcap"))


# ------------------------------------------------------------------------------------- bad input
def test_writer_refuses_bad_input_and_keeps_existing_bag(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "walk.mcap", make_messages(5))
    before = path.read_bytes()
    with pytest.raises(BagError, match="strings"):
        BagWriter(tmp_path / "x.mcap", {"seed": 1})  # type: ignore[dict-item]
    with pytest.raises(BagError, match="exists"):
        BagWriter(path, overwrite=False)
    with pytest.raises(BagError, match="absolute"), BagWriter(path) as writer:
        writer.write("com", Odometry(), T0_NS)
    with pytest.raises(BagError, match="has type"), BagWriter(path) as writer:
        writer.write("/com", Odometry(), T0_NS)
        writer.write("/com", WrenchStamped(), T0_NS)
    with pytest.raises(BagError, match="ns"), BagWriter(path) as writer:
        writer.write("/com", Odometry(), -5)
    assert path.read_bytes() == before, "a failed write must not touch the existing bag"
    assert [p.name for p in tmp_path.iterdir()] == ["walk.mcap"], "no temporary files left behind"
    writer = BagWriter(tmp_path / "closed.mcap")
    writer.close()
    with pytest.raises(BagError, match="closed"):
        writer.write("/com", Odometry(), T0_NS)


def test_flush_makes_a_readable_prefix_while_writing(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    writer = BagWriter(path, {"generator": "test"}, atomic=False)
    messages = make_messages(5)
    for topic, msg, t in messages:
        writer.write(topic, msg, t)
    writer.flush()
    got: list[Any] = []
    with pytest.raises(BagDamaged, match="truncated"):
        got.extend(read_bag(path))
    assert len(got) == 20
    writer.close()
    assert len(list(read_bag(path))) == 20 and bag_info(path).damage is None
