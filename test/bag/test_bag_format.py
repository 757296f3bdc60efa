"""The bag layer: what it writes is what rosbag2 writes, rosbags reads it, damage is survived.

Payloads are serialized here by rosbags (exact CDR, no padding garbage), from the schema text
our writer built, so every check is made by an independent implementation of the formats.
"""

import json
import math

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from planar_batting_ros.bag import BagError, BagReader, BagWriter, QosProfile
from planar_batting_ros.bag.schema import (
    SEPARATOR,
    ament_prefixes,
    interface_file,
    message_definition,
    type_hash,
    type_schema,
)

BELIEF = "planar_batting_msgs/msg/Belief"
JOINT_STATE = "sensor_msgs/msg/JointState"
CLOCK = "rosgraph_msgs/msg/Clock"
SENSOR = QosProfile(history="keep_last", depth=100, reliability="reliable",
                    durability="volatile")
LATCHED = QosProfile(history="keep_last", depth=1, reliability="best_effort",
                     durability="transient_local")


def typestore_for(*type_names):
    """A rosbags typestore that knows our types from the schema texts we write."""
    store = get_typestore(Stores.ROS2_KILTED)
    for name in type_names:
        store.register(get_types_from_msg(message_definition(name), name))
    return store


def belief(store, k):
    types = store.types
    time = types["builtin_interfaces/msg/Time"](sec=k, nanosec=5 * k)
    header = types["std_msgs/msg/Header"](stamp=time, frame_id="world")

    def state(shift):
        return types["planar_batting_msgs/msg/ObjectState"](
            header=header, shape_id=k % 7, x=1.0 + shift, y=2.0, phi=0.5, vx=-0.1, vy=0.2,
            omega=k * 0.01, in_play=bool(k % 2))

    return types[BELIEF](header=header, best=state(0.0), mean=state(0.5),
                         position_covariance=np.array([1.0, 0.1, 0.1, 2.0]),
                         entropy=1.5 - k * 0.01,
                         shape_probability=np.full(7, 1.0 / 7), effective_sample_size=300.0,
                         particle_count=500, rejected_measurement_count=k)


def joint_state(store, k):
    types = store.types
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=0, nanosec=k), frame_id="")
    return types[JOINT_STATE](header=header, name=["bat_joint"],
                              position=np.array([0.01 * k]), velocity=np.array([0.2]),
                              effort=np.array([], dtype=np.float64))


def write_sample(path, count=60, chunk_size=2048):
    """A bag of ``count`` joint states (log time k ms) and count // 3 beliefs; returns both."""
    store = typestore_for(BELIEF)
    written = []
    with BagWriter(path, chunk_size=chunk_size) as bag:
        bag.add_topic("/joint_states", JOINT_STATE, [SENSOR])
        bag.add_topic("/estimator/belief", BELIEF, [SENSOR, LATCHED])
        for k in range(count):
            data = store.serialize_cdr(joint_state(store, k), JOINT_STATE)
            bag.write("/joint_states", data, log_time_ns=k * 1_000_000)
            written.append(("/joint_states", k * 1_000_000, bytes(data)))
            if k % 3 == 0:
                data = store.serialize_cdr(belief(store, k), BELIEF)
                bag.write("/estimator/belief", data, log_time_ns=k * 1_000_000 + 1)
                written.append(("/estimator/belief", k * 1_000_000 + 1, bytes(data)))
    return store, written


def test_schema_text_is_the_msg_then_each_dependency_once():
    text = message_definition(BELIEF)
    belief_msg = interface_file("planar_batting_msgs", "Belief", ".msg", ament_prefixes())
    assert text.startswith(belief_msg.read_text())
    blocks = text.split(SEPARATOR + "\n")
    headers = [block.splitlines()[0] for block in blocks[1:]]
    assert headers == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time",
                       "MSG: planar_batting_msgs/ObjectState"]
    # rosbags builds the same type from it as from the installed definitions
    store = typestore_for(BELIEF)
    fields = [name for name, _ in store.fielddefs[BELIEF][1]]
    assert fields[:3] == ["header", "best", "mean"]


def test_type_hash_is_the_installed_one_and_rosbags_agrees():
    store = typestore_for(BELIEF)
    for name in (BELIEF, JOINT_STATE, "planar_batting_msgs/msg/ObjectState"):
        package, _, short = name.split("/")
        installed = json.loads(interface_file(package, short, ".json", ament_prefixes())
                               .read_text())["type_hashes"][0]
        assert installed["type_name"] == name
        assert type_hash(name) == installed["hash_string"]
        assert type_hash(name) == store.hash_rihs01(name)  # computed from our schema text


def test_unknown_type_has_no_schema():
    schema = type_schema("no_such_pkg/msg/Thing")
    assert (schema.encoding, schema.text, schema.type_hash) == ("", "", "")


def test_round_trip_through_our_reader(tmp_path):
    _, written = write_sample(tmp_path / "run")
    reader = BagReader(tmp_path / "run")
    got = [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]
    assert got == written
    assert reader.damage is None
    assert reader.topics["/estimator/belief"].offered_qos == [SENSOR, LATCHED]
    assert reader.topics["/joint_states"].message_count == 60
    # a single .mcap file reads the same, with its topics from the channels
    single = BagReader(tmp_path / "run" / "run_0.mcap")
    assert [(m.topic, m.log_time_ns, m.data) for m in single.messages()] == written
    assert single.topics["/estimator/belief"].type_hash == type_hash(BELIEF)


def test_mcap_file_is_what_rosbag2_writes(tmp_path):
    write_sample(tmp_path / "run")
    with open(tmp_path / "run" / "run_0.mcap", "rb") as stream:
        mcap = make_reader(stream)
        assert mcap.get_header().profile == "ros2"
        summary = mcap.get_summary()
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            JOINT_STATE: "ros2msg", BELIEF: "ros2msg"}
        channels = {c.topic: c for c in summary.channels.values()}
        assert {c.message_encoding for c in channels.values()} == {"cdr"}
        belief_channel = channels["/estimator/belief"]
        assert belief_channel.metadata["topic_type_hash"] == type_hash(BELIEF)
        profiles = yaml.safe_load(belief_channel.metadata["offered_qos_profiles"])
        assert profiles[1]["durability"] == "transient_local"
        assert profiles[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
        assert all(chunk.compression == "zstd" for chunk in summary.chunk_indexes)
        assert len(summary.chunk_indexes) > 3
        assert summary.statistics.message_count == 80
        rosbag2_record = next(iter(mcap.iter_metadata()))
        assert rosbag2_record.name == "rosbag2"
        assert "serialized_metadata" in rosbag2_record.metadata


def test_metadata_yaml_is_version_9(tmp_path):
    write_sample(tmp_path / "run")
    info = yaml.safe_load((tmp_path / "run" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "kilted"
    assert info["relative_file_paths"] == ["run_0.mcap"]
    assert info["message_count"] == 80
    assert info["starting_time"]["nanoseconds_since_epoch"] == 0
    assert info["duration"]["nanoseconds"] == 59_000_000
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/joint_states"]["message_count"] == 60
    meta = topics["/estimator/belief"]["topic_metadata"]
    assert meta["type"] == BELIEF and meta["serialization_format"] == "cdr"
    assert meta["type_description_hash"] == type_hash(BELIEF)
    assert meta["offered_qos_profiles"][0]["reliability"] == "reliable"


def test_rosbags_opens_the_bag_and_deserializes_every_message(tmp_path):
    store, written = write_sample(tmp_path / "run")
    with Rosbag2Reader(tmp_path / "run") as bag:
        connections = {c.topic: c for c in bag.connections}
        assert connections["/joint_states"].msgcount == 60
        assert connections["/estimator/belief"].digest == type_hash(BELIEF)
        qos = connections["/estimator/belief"].ext.offered_qos_profiles
        assert qos[0].reliability == QosReliability.RELIABLE
        assert qos[1].durability == QosDurability.TRANSIENT_LOCAL
    # AnyReader builds the types from the bag's own schemas (a plain Kilted store lacks ours)
    with AnyReader([tmp_path / "run"],
                   default_typestore=get_typestore(Stores.ROS2_KILTED)) as bag:
        decoded = [(c.topic, t, bag.deserialize(raw, c.msgtype))
                   for c, t, raw in bag.messages()]
    assert [(topic, t) for topic, t, _ in decoded] == [(w[0], w[1]) for w in written]
    beliefs = [m for topic, _, m in decoded if topic == "/estimator/belief"]
    assert [b.rejected_measurement_count for b in beliefs] == list(range(0, 60, 3))
    assert math.isclose(beliefs[2].entropy, 1.5 - 0.06)
    assert beliefs[1].best.header.frame_id == "world"


def test_finish_is_idempotent_and_closes_the_bag(tmp_path):
    bag = BagWriter(tmp_path / "run")
    bag.add_topic("/clock", CLOCK)
    bag.write("/clock", b"\x00\x01\x00\x00" + bytes(8), log_time_ns=5)
    first = bag.finish()
    assert bag.finish() is first and first.message_count == 1
    with pytest.raises(BagError, match="finished"):
        bag.write("/clock", b"\x00\x01\x00\x00" + bytes(8), log_time_ns=6)


@pytest.mark.parametrize("bad", [1.5, -1, None])
def test_times_are_integer_nanoseconds(tmp_path, bad):
    with BagWriter(tmp_path / "run") as bag:
        bag.add_topic("/clock", CLOCK)
        with pytest.raises(BagError, match="integer nanoseconds"):
            bag.write("/clock", bytes(12), log_time_ns=bad)


def test_refuses_a_non_empty_directory_and_unknown_topics(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "other").write_text("x")
    with pytest.raises(BagError, match="not empty"):
        BagWriter(tmp_path / "run")
    with BagWriter(tmp_path / "fresh") as bag, pytest.raises(BagError, match="not added"):
        bag.write("/nowhere", bytes(4), log_time_ns=0)


def chunk_spans(path):
    """(end offset, first and last log time) of each chunk of an intact file."""
    with open(path, "rb") as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
    return [(c.chunk_start_offset + c.chunk_length, c.message_start_time, c.message_end_time)
            for c in indexes]


def test_truncated_file_yields_every_message_of_the_complete_chunks(tmp_path):
    _, written = write_sample(tmp_path / "run", count=90)
    path = tmp_path / "run" / "run_0.mcap"
    spans = chunk_spans(path)
    data = path.read_bytes()
    (tmp_path / "run" / "metadata.yaml").unlink()  # as after a SIGKILL
    for end, _, _ in spans[1:-1]:
        for cut in (end - 7, end, end + 5):
            path.write_bytes(data[:cut])
            reader = BagReader(tmp_path / "run")
            got = [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]
            last_time = max(t for e, _, t in spans if e <= cut)
            assert got == [w for w in written if w[1] <= last_time], cut
            assert "did not finish" in reader.damage and "\n" not in reader.damage
            assert f"{len(got)} complete messages read" in reader.damage


def test_corrupt_chunk_is_skipped_and_reported(tmp_path):
    _, written = write_sample(tmp_path / "run", count=90)
    path = tmp_path / "run" / "run_0.mcap"
    spans = chunk_spans(path)
    data = bytearray(path.read_bytes())
    end, first, last = spans[2]
    data[end - 30] ^= 0xFF  # inside the third chunk's compressed data
    path.write_bytes(bytes(data))
    reader = BagReader(path)
    got = [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]
    assert got == [w for w in written if not first <= w[1] <= last]
    assert "1 corrupt chunk(s) skipped" in reader.damage


def test_what_is_not_a_bag_is_one_clear_error(tmp_path):
    with pytest.raises(BagError, match="no such bag"):
        BagReader(tmp_path / "missing")
    (tmp_path / "notes.mcap").write_text("hello, not an mcap file\n")
    with pytest.raises(BagError, match="not an MCAP file"):
        BagReader(tmp_path / "notes.mcap")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="not a bag"):
        BagReader(tmp_path / "empty")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "metadata.yaml").write_text("just: [text")
    with pytest.raises(BagError, match="not rosbag2 metadata"):
        BagReader(tmp_path / "broken")
