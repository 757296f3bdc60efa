"""The recorder as a process over DDS: it records what the graph published, byte for byte.

- A real graph (world_sim, camera) on sim time: every message the test saw on the world's and
  the camera's topics is in the bag, in order, with the same bytes; the bag opens in rosbags.
- SIGTERM finishes the bag as SIGINT does; after SIGKILL every complete chunk is readable.
- Bad parameters stop it with one line and exit status 2.

The camera's topic is found by its type, not its name (the name is per camera on main).
"""

import os
import signal
import time
from collections import defaultdict

import pytest
from planar_batting_msgs.msg import CameraSegment, ObjectState, WorldEvent
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from planar_batting_ros.bag import BagReader

SIM_SECONDS = 2.0
PHYSICS_RATE = 200
DEEP = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
WORLD_TOPICS = {"/joint_states": JointState, "/world/object_state": ObjectState,
                "/world/events": WorldEvent, "/clock": Clock}
CAMERA_TYPE = "planar_batting_msgs/msg/CameraSegment"
MESSAGE_RECORD_OVERHEAD = 31  # [bytes] an MCAP message record around its payload


def start_recorder(ros_graph, output, *parameters, node_name="recorder"):
    """The recorder, named ``node_name``: a test that waits for it by name must not find the
    lingering entry of a recorder an earlier test killed (discovery keeps a participant that
    died without saying so until its lease runs out, 20 s)."""
    args = ["--ros-args", "-r", f"__node:={node_name}", "-p", f"output:={output}",
            "-p", "use_sim_time:=true", "-p", "status_period:=0.2"]
    for parameter in parameters:
        args += ["-p", parameter]
    return ros_graph.start_executable("recorder", args)


def status_counts(process):
    """Per-topic counts of the recorder's last status line ("recorded N messages: /a 3, ...")."""
    lines = [line for line in process.output().splitlines() if "recorded" in line
             and "messages:" in line]
    if not lines:
        return {}
    entries = lines[-1].split("messages:", 1)[1].split(",")
    return {topic: int(count) for topic, count in (entry.split() for entry in entries if entry)}


def wait_until_recorded(process, expected, timeout=120.0):
    """Wait until the recorder says it has ``expected`` ({topic: count}) messages: it has taken
    everything it was sent (asserting on what flows, not on how fast it drained)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        counts = status_counts(process)
        if all(counts.get(topic, 0) >= count for topic, count in expected.items()):
            return
        assert process.running(), process.output()
        time.sleep(0.2)
    raise AssertionError(f"the recorder has {status_counts(process)}, not {expected}")


def wait_for(predicate, ros_graph, rclpy_node, timeout, what):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}\n{ros_graph.report()}"
        ros_graph.raise_if_any_died()
        rclpy_node.spin_until(lambda: False, timeout=0.1)


def recorded(bag_path, topics):
    """``{topic: [payload, ...]}`` of the bag, and the reader (for its damage)."""
    reader = BagReader(bag_path)
    got = defaultdict(list)
    for message in reader.messages(topics):
        got[message.topic].append(message.data)
    return got, reader


def test_recorder_records_the_simulated_graph(ros_graph, rclpy_node, tmp_path):
    node = rclpy_node.node
    seen = defaultdict(list)
    for topic, kind in WORLD_TOPICS.items():
        node.create_subscription(kind, topic, seen[topic].append, DEEP, raw=True)
    recorder = start_recorder(ros_graph, tmp_path / "run", node_name="recorder_of_the_graph")
    ros_graph.start_executable("camera")
    ros_graph.wait_for_nodes(["recorder_of_the_graph", "camera"], timeout=60)
    wait_for(lambda: any(CAMERA_TYPE in types for types in ros_graph.topic_names().values()),
             ros_graph, rclpy_node, 60, "the camera's topic")
    camera_topic = next(t for t, types in ros_graph.topic_names().items() if CAMERA_TYPE in types)
    camera_sub = node.create_subscription(CameraSegment, camera_topic, seen[camera_topic].append,
                                          DEEP, raw=True)
    # The recorder subscribes to the camera's topic once it sees it; ours is matched too.
    wait_for(lambda: node.count_subscribers(camera_topic) >= 2
             and camera_sub.get_publisher_count() >= 1, ros_graph, rclpy_node, 60,
             "the recorder's subscription to the camera")
    ros_graph.start_executable("world_sim", [
        "--ros-args", "-p", f"duration:={SIM_SECONDS}", "-p", "wait_timeout:=60.0",
        "-p", "wait_for_subscribers:=[joint_states=2, world/object_state=3, world/events=2, "
              "/clock=3]"])
    expected_joint_states = int(SIM_SECONDS * PHYSICS_RATE) + 1
    wait_for(lambda: len(seen["/joint_states"]) >= expected_joint_states
             and "reached" in ros_graph.processes["world_sim"].output(),
             ros_graph, rclpy_node, 120, "the simulated run")
    rclpy_node.spin_until(lambda: False, timeout=0.5)
    wait_until_recorded(recorder, {topic: len(seen[topic])
                                   for topic in [*WORLD_TOPICS, camera_topic]})
    codes = ros_graph.stop(["recorder"])
    assert codes == {"recorder": 0}, ros_graph.report()

    topics = [*WORLD_TOPICS, camera_topic]
    got, reader = recorded(tmp_path / "run", topics)
    assert reader.damage is None
    assert len(seen["/joint_states"]) == expected_joint_states
    assert seen[camera_topic]  # how many is the camera's business: it skips frames when late
    for topic in topics:
        assert got[topic] == seen[topic], (topic, len(got[topic]), len(seen[topic]))
    # the recorder's own counters say the same
    output = recorder.output()
    for topic in topics:
        assert f"recorder:   {topic}: {len(seen[topic])} recorded" in output
    counts = {t.name: t.message_count for t in reader.summary.topics}
    assert all(counts[topic] == len(seen[topic]) for topic in topics)
    # opened and decoded by rosbags, with the schemas the bag carries
    with AnyReader([tmp_path / "run"],
                   default_typestore=get_typestore(Stores.ROS2_KILTED)) as bag:
        decoded = [(c.topic, bag.deserialize(raw, c.msgtype)) for c, _, raw in bag.messages()]
    assert len(decoded) == reader.summary.message_count
    last_joint = [m for t, m in decoded if t == "/joint_states"][-1]
    assert last_joint.header.stamp.sec == int(SIM_SECONDS) and last_joint.name == ["bat_joint"]
    assert ros_graph.stop() == {"recorder": 0, "camera": 0, "world_sim": 0}


def publish_strings(ros_graph, rclpy_node, count, topic):
    """Publish ``count`` strings once the recorder's subscription is matched; return them.

    Each test has a topic of its own: a recorder of an earlier test can still count as matched
    for a moment after it exited, and messages published then would reach nobody.
    """
    publisher = rclpy_node.node.create_publisher(String, topic, DEEP)
    wait_for(lambda: publisher.get_subscription_count() >= 1, ros_graph, rclpy_node, 60,
             f"the recorder's subscription to {topic}")
    texts = [f"message {k} " + "x" * (k % 50) for k in range(count)]
    for text in texts:
        publisher.publish(String(data=text))
    return texts


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_recorder_finishes_the_bag_on_a_signal(ros_graph, rclpy_node, tmp_path, signum):
    recorder = start_recorder(ros_graph, tmp_path / "run", "use_sim_time:=false")
    topic = f"/chatter_{signal.Signals(signum).name.lower()}"
    texts = publish_strings(ros_graph, rclpy_node, 300, topic)
    wait_until_recorded(recorder, {topic: 300})
    recorder.signal(signum)
    recorder.popen.wait(timeout=30)
    assert recorder.returncode == 0, recorder.output()
    got, reader = recorded(tmp_path / "run", [topic])
    assert reader.damage is None and (tmp_path / "run" / "metadata.yaml").is_file()
    assert [deserialize_message(data, String).data for data in got[topic]] == texts
    assert f"recorder:   {topic}: 300 recorded" in recorder.output()


def test_after_sigkill_every_complete_chunk_is_readable(ros_graph, rclpy_node, tmp_path):
    chunk_size = 4096
    recorder = start_recorder(ros_graph, tmp_path / "run", "use_sim_time:=false",
                              f"chunk_size:={chunk_size}", node_name="recorder_to_be_killed")
    texts = publish_strings(ros_graph, rclpy_node, 600, "/chatter_sigkill")
    wait_until_recorded(recorder, {"/chatter_sigkill": 600})  # then only the last chunk is open
    os.kill(recorder.pid, signal.SIGKILL)
    recorder.popen.wait(timeout=30)
    assert recorder.returncode == -signal.SIGKILL
    assert not (tmp_path / "run" / "metadata.yaml").exists()
    got, reader = recorded(tmp_path / "run", ["/chatter_sigkill"])
    strings = [deserialize_message(data, String).data for data in got["/chatter_sigkill"]]
    assert strings == texts[:len(strings)]  # a prefix, every message whole
    assert "did not finish" in reader.damage and "\n" not in reader.damage
    lost = sum(len(String(data=t).data) + 8 + MESSAGE_RECORD_OVERHEAD
               for t in texts[len(strings):])
    assert lost <= chunk_size + 200, (len(strings), lost)
    assert len(strings) >= 400


@pytest.mark.parametrize("parameter, words", [
    ("chunk_size:=1", "chunk_size"),
    ("compression:=gzip", "compression"),
    ("exclude_regex:=(", "exclude_regex"),
])
def test_recorder_refuses_bad_parameters(ros_graph, tmp_path, parameter, words):
    recorder = start_recorder(ros_graph, tmp_path / "run", parameter)
    recorder.popen.wait(timeout=60)
    lines = recorder.output().strip().splitlines()
    assert recorder.returncode == 2, recorder.output()
    assert len(lines) == 1 and lines[0].startswith("recorder: error:") and words in lines[0]
    assert not (tmp_path / "run").exists()


def test_recorder_refuses_a_used_output_directory(ros_graph, tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "keep.txt").write_text("not ours")
    recorder = start_recorder(ros_graph, tmp_path / "run")
    recorder.popen.wait(timeout=60)
    assert recorder.returncode == 2
    assert "not empty" in recorder.output() and "Traceback" not in recorder.output()
    assert (tmp_path / "run" / "keep.txt").read_text() == "not ours"
