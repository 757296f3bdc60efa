"""The recorder and replay nodes in-process: parameters, discovery filters, one bag in and out."""

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from planar_batting_ros.bag import BagReader
from planar_batting_ros.errors import ConfigError
from planar_batting_ros.nodes.recorder import Recorder
from planar_batting_ros.nodes.replay import Replay, wait_entries


def spin_until(executor, predicate, timeout=20.0):
    for _ in range(int(timeout / 0.01)):
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.01)
    return False


def test_recorder_keeps_the_topics_asked_for_with_their_qos(context, tmp_path):
    recorder = Recorder(context=context, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "run")),
        Parameter("topics", value=["kept", "latched", "dropped_by_regex"]),
        Parameter("exclude_regex", value="by_regex$"), Parameter("discovery_period", value=0.02)])
    probe = rclpy.create_node("recorder_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(recorder)
    executor.add_node(probe)
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publishers = {name: probe.create_publisher(String, name, qos) for name, qos in (
        ("kept", reliable), ("latched", latched), ("dropped_by_regex", reliable),
        ("not_asked_for", reliable))}
    try:
        assert spin_until(executor, lambda: all(
            publishers[name].get_subscription_count() >= 1 for name in ("kept", "latched")))
        for name, publisher in publishers.items():
            publisher.publish(String(data=f"on {name}"))
        assert spin_until(executor, lambda: recorder.message_counts().get("/kept") == 1
                          and recorder.message_counts().get("/latched") == 1)
    finally:
        recorder.close()
        executor.shutdown()
        probe.destroy_node()
        recorder.destroy_node()
    reader = BagReader(tmp_path / "run")
    assert set(reader.topics) == {"/kept", "/latched"}
    assert reader.topics["/latched"].offered_qos[0].durability == "transient_local"
    assert reader.topics["/kept"].offered_qos[0].durability == "volatile"
    assert [deserialize_message(m.data, String).data for m in reader.messages(["/kept"])] == [
        "on kept"]
    recorder.close()  # idempotent: the bag was finished once


@pytest.mark.parametrize("name, value, words", [
    ("chunk_size", 10, "chunk_size"), ("compression", "gzip", "compression"),
    ("exclude_regex", "(", "regular expression"), ("queue_depth", 0, "queue_depth"),
])
def test_recorder_rejects_bad_parameters(context, tmp_path, name, value, words):
    with pytest.raises(ConfigError, match=words):
        Recorder(context=context, parameter_overrides=[
            Parameter("output", value=str(tmp_path / "run")), Parameter(name, value=value)])
    assert not (tmp_path / "run").exists()  # parameters are checked before the bag is made


def test_replay_requires_a_bag_and_is_not_on_sim_time(context, tmp_path):
    with pytest.raises(ConfigError, match="'bag'"):
        Replay(context=context)
    with pytest.raises(ConfigError, match="use_sim_time"):
        Replay(context=context, parameter_overrides=[
            Parameter("bag", value=str(tmp_path)), Parameter("use_sim_time", value=True)])


def test_wait_entries_read_as_world_sims():
    assert wait_entries(["", "/chatter", "/clock=3"]) == {"/chatter": 1, "/clock": 3}
    for bad in ("=2", "/clock=0", "/clock=x"):
        with pytest.raises(ConfigError, match="wait_for_subscribers"):
            wait_entries([bad])
