"""BagWriter -> independent readers (rosbags, the mcap library) and our reader (issue 6).

Messages are real CDR bytes from rclpy; what comes back is checked against
the values the test put in, read by ``rosbags.highlevel.AnyReader`` and the
``mcap`` library, then by ``delayed_arm_sim.bag.reader``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import yaml
import pytest
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from delayed_arm_sim.bag import BagWriter, open_bag
from delayed_arm_sim.bag.msgdefs import full_definition

T_S = 200_000                                   # ns between samples
N = 50
INFINITE = {"sec": 9223372036, "nsec": 854775807}


def joint_state(t_ns, k):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.name = ["joint1", "joint2"]
    msg.position = [0.5 * k, -0.25 * k]
    msg.velocity = [1.0, 2.0]
    msg.effort = [3.0, float(k)]
    return msg


def clock(t_ns):
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
    return msg


def reference(t_ns, k):
    msg = JointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.joint_names = ["joint1", "joint2"]
    point = JointTrajectoryPoint()
    point.positions = [float(k), 0.0]
    point.velocities = [0.0, 1.0]
    point.accelerations = [2.0, 0.0]
    msg.points = [point]
    return msg


@pytest.fixture
def bag(tmp_path):
    """A 3-topic bag: sample k at t = 1 s + k T_s on each topic."""
    path = tmp_path / "run1"
    writer = BagWriter(path)
    writer.add_topic("/clock", "rosgraph_msgs/msg/Clock",
                     qos={"depth": 1000, "reliability": "reliable"})
    writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    writer.add_topic("/reference", "trajectory_msgs/msg/JointTrajectory")
    for k in range(N):
        t = 1_000_000_000 + k * T_S
        writer.write("/clock", serialize_message(clock(t)), t)
        writer.write("/joint_states", serialize_message(joint_state(t, k)), t)
        if k % 2 == 0:
            writer.write("/reference", serialize_message(reference(t, k)), t)
    writer.add_metadata("delayed_arm_sim/config", {"text": "plant: {}\n"})
    writer.close()
    return path


def test_directory_holds_metadata_and_one_mcap(bag):
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "run1_0.mcap"]


def test_rosbags_reads_types_counts_stamps_and_values(bag):
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag], default_typestore=typestore) as reader:
        topics = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        assert topics == {
            "/clock": ("rosgraph_msgs/msg/Clock", N),
            "/joint_states": ("sensor_msgs/msg/JointState", N),
            "/reference": ("trajectory_msgs/msg/JointTrajectory", N // 2),
        }
        states = [(t, reader.deserialize(raw, c.msgtype))
                  for c, t, raw in reader.messages()
                  if c.topic == "/joint_states"]
        assert reader.start_time == 1_000_000_000
        assert reader.end_time == 1_000_000_000 + (N - 1) * T_S + 1   # rosbags: exclusive end
    assert [t for t, _ in states] == [1_000_000_000 + k * T_S for k in range(N)]
    for k, (t, msg) in enumerate(states):
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == t
        assert list(msg.position) == [0.5 * k, -0.25 * k]
        assert list(msg.name) == ["joint1", "joint2"]


def shipped_hash(type_name):
    """The RIHS01 hash rosidl ships in share/<pkg>/msg/<Type>.json (issue 12 item 5)."""
    package, _, name = type_name.split("/")
    path = Path(sys.prefix) / "share" / package / "msg" / f"{name}.json"
    hashes = json.loads(path.read_text())["type_hashes"]
    (found,) = [h["hash_string"] for h in hashes if h["type_name"] == type_name]
    assert found.startswith("RIHS01_") and len(found) == 7 + 64
    return found


def test_metadata_yaml_is_rosbag2_jazzy(bag):
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["starting_time"] == {"nanoseconds_since_epoch": 1_000_000_000}
    assert info["duration"] == {"nanoseconds": (N - 1) * T_S}
    assert info["message_count"] == 2 * N + N // 2
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["relative_file_paths"] == ["run1_0.mcap"]
    assert info["files"] == [{
        "path": "run1_0.mcap",
        "starting_time": {"nanoseconds_since_epoch": 1_000_000_000},
        "duration": {"nanoseconds": (N - 1) * T_S},
        "message_count": 2 * N + N // 2,
    }]
    assert info["custom_data"] is None
    first = info["topics_with_message_count"][0]
    assert first["message_count"] == N
    assert first["topic_metadata"] == {
        "name": "/clock",
        "type": "rosgraph_msgs/msg/Clock",
        "serialization_format": "cdr",
        "offered_qos_profiles": [{
            "history": "keep_last", "depth": 1000, "reliability": "reliable",
            "durability": "volatile", "deadline": INFINITE, "lifespan": INFINITE,
            "liveliness": "automatic", "liveliness_lease_duration": INFINITE,
            "avoid_ros_namespace_conventions": False,
        }],
        "type_description_hash": shipped_hash("rosgraph_msgs/msg/Clock"),
    }
    assert [t["topic_metadata"]["name"] for t in info["topics_with_message_count"]] == [
        "/clock", "/joint_states", "/reference"]


def test_mcap_records_follow_rosbag2_storage_mcap(bag):
    with open(bag / "run1_0.mcap", "rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        schemas_by_id = {s.id: s.name for s in summary.schemas.values()}
        assert set(schemas) == {"rosgraph_msgs/msg/Clock", "sensor_msgs/msg/JointState",
                                "trajectory_msgs/msg/JointTrajectory"}
        for name, schema in schemas.items():
            assert schema.encoding == "ros2msg"
            assert schema.data.decode() == full_definition(name)
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["durability"] \
                == "volatile"
            assert channel.metadata["topic_type_hash"] == shipped_hash(
                schemas_by_id[channel.schema_id])
        assert summary.chunk_indexes and all(c.compression == "zstd"
                                             for c in summary.chunk_indexes)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert metadata["delayed_arm_sim/config"] == {"text": "plant: {}\n"}
    serialized = yaml.safe_load(metadata["rosbag2"]["serialized_metadata"])
    assert serialized["version"] == 9 and serialized["message_count"] == 2 * N + N // 2


def test_reader_returns_bytes_in_log_time_order(bag):
    messages = list(open_bag(bag).messages())
    assert len(messages) == 2 * N + N // 2
    times = [m.log_time_ns for m in messages]
    assert times == sorted(times)
    states = [m for m in messages if m.topic == "/joint_states"]
    assert all(m.type_name == "sensor_msgs/msg/JointState" for m in states)
    for k, m in enumerate(states):
        msg = deserialize_message(m.data, JointState)
        assert list(msg.effort) == [3.0, float(k)]
        assert m.log_time_ns == 1_000_000_000 + k * T_S
    assert open_bag(bag).topics == {
        "/clock": ("rosgraph_msgs/msg/Clock", N),
        "/joint_states": ("sensor_msgs/msg/JointState", N),
        "/reference": ("trajectory_msgs/msg/JointTrajectory", N // 2),
    }
    only = list(open_bag(bag).messages(["/reference"]))
    assert [m.log_time_ns for m in only] == [1_000_000_000 + k * T_S for k in range(0, N, 2)]


def test_reader_sorts_messages_written_out_of_order(tmp_path):
    """Across chunks and within them, the order is by log time."""
    writer = BagWriter(tmp_path / "b", chunk_size=200)      # a few messages per chunk
    writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    written = [5, 3, 9, 1, 1, 7, 2, 8, 0, 6, 4]
    for t in written:
        writer.write("/clock", serialize_message(clock(t * T_S)), t * T_S)
    writer.close()
    bag = open_bag(tmp_path / "b")
    assert bag.start_time_ns == 0 and bag.end_time_ns == 9 * T_S
    assert [m.log_time_ns // T_S for m in bag.messages()] == sorted(written)
    with open(tmp_path / "b" / "b_0.mcap", "rb") as stream:
        assert len(make_reader(stream).get_summary().chunk_indexes) > 2


def test_bare_mcap_without_metadata_yaml(bag):
    (bag / "metadata.yaml").unlink()
    assert open_bag(bag).topics["/joint_states"] == ("sensor_msgs/msg/JointState", N)
    assert open_bag(bag / "run1_0.mcap").topics["/clock"] == ("rosgraph_msgs/msg/Clock", N)


def test_chunks_packed_in_the_background_read_back_in_order(tmp_path):
    """``background=True`` (the live recorder): chunks compressed in a thread are
    written in order, with metadata after them; the mcap library reads every
    message back with its bytes and log time, and the file is the same as the
    one written without the thread."""
    from delayed_arm_sim.interface.cdr import JointStateEncoder
    enc = JointStateEncoder(("joint1", "joint2"))
    messages = [(k * T_S, enc.encode(k * T_S, (0.001 * k, 2.0), (3.0, -k), (5.0, 6.0)))
                for k in range(3000)]
    for background in (False, True):
        writer = BagWriter(tmp_path / f"b{background}", chunk_size=4096, background=background)
        writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for t_ns, data in messages[:1500]:
            writer.write("/joint_states", data, t_ns)
        writer.add_metadata("halfway", {"k": "1500"})
        for t_ns, data in messages[1500:]:
            writer.write("/joint_states", data, t_ns)
        writer.close()
    chunks = []
    for background in (False, True):
        with open(tmp_path / f"b{background}" / f"b{background}_0.mcap", "rb") as stream:
            reader = make_reader(stream)
            got = [(m.log_time, bytes(m.data))
                   for _, _, m in reader.iter_messages(log_time_order=False)]   # file order
            assert got == messages
            assert [r.metadata for r in reader.iter_metadata() if r.name == "halfway"] == [
                {"k": "1500"}]
            chunks.append([(c.message_start_time, c.message_end_time, c.uncompressed_size)
                           for c in reader.get_summary().chunk_indexes])
    assert len(chunks[1]) > 50 and chunks[1] == chunks[0]
