"""Replay as a process over DDS: timing, /clock, rate, topic selection, offset, loop, damage.

Bags are written here with the bag layer (payloads serialized by rosbags, exact CDR); the test's
node receives what the replay node (or ``planar-batting replay``) publishes. Timing is checked
from below (never early), which load cannot break, and the rate by a generous upper bound.
"""

import time

from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from planar_batting_ros.bag import BagReader, BagWriter, QosProfile
from planar_batting_ros.launching import executable_path

DEEP = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
STRING = "std_msgs/msg/String"
START_NS = 10 * 10**9  # the bag's first log time: 10 s of sim time
STEP_NS = 250 * 10**6
COUNT = 9


def write_bag(path, count=COUNT, chunk_size=1024 * 1024):
    """/chatter 'chatter k' at 10 s + k * 0.25 s, /other 'other k' 1 ms later."""
    store = get_typestore(Stores.ROS2_KILTED)
    kind = store.types[STRING]
    with BagWriter(path, chunk_size=chunk_size) as bag:
        for topic in ("/chatter", "/other"):
            bag.add_topic(topic, STRING, [QosProfile(depth=100)])
        for k in range(count):
            t = START_NS + k * STEP_NS
            bag.write("/chatter", store.serialize_cdr(kind(data=f"chatter {k}"), STRING), t)
            bag.write("/other", store.serialize_cdr(kind(data=f"other {k}"), STRING), t + 10**6)
    return path


class Listener:
    """The test's subscriptions: strings with the time they were sent, and /clock values.

    The send time is the publisher's DDS source timestamp (wall clock): the time of arrival
    would add the delivery's latency, which is larger for the first message.
    """

    def __init__(self, rclpy_node, topics=("/chatter", "/other")):
        self.node = rclpy_node
        self.got = {topic: [] for topic in topics}
        self.clock_ns = []
        self.clock_sent = []  # the source timestamp of each /clock [s]
        self.subscriptions = [
            rclpy_node.node.create_subscription(
                String, topic, lambda m, info, topic=topic: self.got[topic].append(
                    (info["source_timestamp"] / 1e9, m.data)), DEEP) for topic in topics]
        rclpy_node.node.create_subscription(Clock, "/clock", self._on_clock, DEEP)

    def _on_clock(self, msg, info):
        self.clock_ns.append(msg.clock.sec * 10**9 + msg.clock.nanosec)
        self.clock_sent.append(info["source_timestamp"] / 1e9)

    def texts(self, topic):
        return [text for _, text in self.got[topic]]

    def spin_until_exit(self, process, timeout=60.0):
        deadline = time.monotonic() + timeout
        while process.running() and time.monotonic() < deadline:
            self.node.spin_until(lambda: False, timeout=0.05)
        assert not process.running(), f"{process.name} did not finish\n{process.output()}"
        self.node.spin_until(lambda: False, timeout=0.5)  # what is still in flight


def assert_eventually(predicate, process, timeout=120.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline and process.running(), process.output()
        time.sleep(0.2)


def start_replay(ros_graph, bag, *parameters, waits="[/chatter, /other, /clock]"):
    args = ["--ros-args", "-p", f"bag:={bag}", "-p", f"wait_for_subscribers:={waits}",
            "-p", "wait_timeout:=60.0"]
    for parameter in parameters:
        args += ["-p", parameter]
    return ros_graph.start_executable("replay", args)


def test_replay_keeps_the_timing_at_the_rate_and_publishes_clock(ros_graph, rclpy_node,
                                                                 tmp_path):
    bag = write_bag(tmp_path / "run")
    listener = Listener(rclpy_node)
    rate = 2.0
    replay = start_replay(ros_graph, bag, f"rate:={rate}")
    listener.spin_until_exit(replay)
    assert replay.returncode == 0, replay.output()
    assert listener.texts("/chatter") == [f"chatter {k}" for k in range(COUNT)]
    assert listener.texts("/other") == [f"other {k}" for k in range(COUNT)]
    # /clock: each message's log time, once, in order
    times = sorted([START_NS + k * STEP_NS for k in range(COUNT)]
                   + [START_NS + k * STEP_NS + 10**6 for k in range(COUNT)])
    assert listener.clock_ns == times
    # never early: message k is sent at least (t_k - t_0) / rate after the pass's first
    # /clock, which goes out the moment the pacing starts (message 0 itself follows it, and on
    # a loaded machine its publish may take a few milliseconds: no anchor for the schedule)
    sent = [at for at, _ in listener.got["/chatter"]]
    for k, at in enumerate(sent):
        assert at - listener.clock_sent[0] >= k * STEP_NS / 1e9 / rate - 0.001
    # and the rate counts: the bag's 2 s take about 1 s, well under 2 s even on a loaded machine
    assert sent[-1] - sent[0] < (COUNT - 1) * STEP_NS / 1e9
    assert "replay: replayed 18 messages on 2 topics" in replay.output()


def test_command_replays_selected_topics_from_an_offset(ros_graph, rclpy_node, tmp_path):
    bag = write_bag(tmp_path / "run")
    listener = Listener(rclpy_node)
    replay = ros_graph.start("planar-batting replay", [
        executable_path("planar-batting"), "replay", str(bag), "--rate", "4",
        "--topics", "/chatter", "--start-offset", "1.0",
        "--wait-for-subscribers", "/chatter", "/clock"])
    listener.spin_until_exit(replay)
    assert replay.returncode == 0, replay.output()
    assert listener.texts("/chatter") == [f"chatter {k}" for k in range(4, COUNT)]
    assert listener.texts("/other") == []
    assert listener.clock_ns == [START_NS + k * STEP_NS for k in range(4, COUNT)]


def test_replay_loops_until_stopped(ros_graph, rclpy_node, tmp_path):
    bag = write_bag(tmp_path / "run")
    listener = Listener(rclpy_node)
    replay = start_replay(ros_graph, bag, "rate:=20.0", "loop:=true")
    assert rclpy_node.spin_until(lambda: len(listener.got["/chatter"]) >= 2 * COUNT + 1,
                                 timeout=60), replay.output()
    assert ros_graph.stop(["replay"]) == {"replay": 0}
    texts = listener.texts("/chatter")
    assert texts[:2 * COUNT] == [f"chatter {k}" for k in range(COUNT)] * 2
    first_jump = listener.clock_ns.index(START_NS, 1)  # sim time jumps back at the second pass
    assert listener.clock_ns[first_jump - 1] == START_NS + (COUNT - 1) * STEP_NS + 10**6


def test_truncated_bag_replays_every_complete_message(ros_graph, rclpy_node, tmp_path):
    count = 200
    bag = write_bag(tmp_path / "run", count=count, chunk_size=1024)
    mcap = bag / "run_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size * 2 // 3])
    (bag / "metadata.yaml").unlink()
    everything = list(BagReader(bag).messages())
    readable = [m for m in everything if m.topic == "/chatter"]
    assert 0 < len(readable) < count
    listener = Listener(rclpy_node)
    replay = start_replay(ros_graph, bag, "rate:=50.0")
    listener.spin_until_exit(replay)
    assert replay.returncode == 0, replay.output()
    assert listener.texts("/chatter") == [f"chatter {k}" for k in range(len(readable))]
    damage = [line for line in replay.output().splitlines() if "damaged bag" in line]
    assert len(damage) == 2  # the ROS log line and the printed one, the same text
    assert "did not finish" in damage[-1]
    assert f"{len(everything)} complete messages read" in damage[-1]


def test_bad_logs_are_one_line_and_a_non_zero_exit(ros_graph, tmp_path):
    (tmp_path / "notes.txt").write_text("not a bag\n")
    cases = {"missing": tmp_path / "missing", "text": tmp_path / "notes.txt",
             "empty": tmp_path}
    for name, path in cases.items():
        command = ros_graph.start(f"command {name}", [
            executable_path("planar-batting"), "replay", str(path)])
        node = ros_graph.start_executable("replay", ["--ros-args", "-p", f"bag:={path}"],
                                          name=f"node {name}")
        for process, prefix in ((command, "planar-batting replay: error:"),
                                (node, "replay: error:")):
            process.popen.wait(timeout=60)
            lines = process.output().strip().splitlines()
            assert process.returncode == 2, process.output()
            assert len(lines) == 1 and lines[0].startswith(prefix), lines


def test_replay_refuses_bad_parameters(ros_graph, tmp_path):
    bag = write_bag(tmp_path / "run")
    cases = {"rate:=0.0": "rate", "topics:=[/nope]": "not in the bag",
             "wait_for_subscribers:=[/chatter=0]": "wait_for_subscribers"}
    for k, (parameter, words) in enumerate(cases.items()):
        process = ros_graph.start_executable(
            "replay", ["--ros-args", "-p", f"bag:={bag}", "-p", parameter], name=f"replay {k}")
        process.popen.wait(timeout=60)
        lines = process.output().strip().splitlines()
        assert process.returncode == 2, process.output()
        assert len(lines) == 1 and lines[0].startswith("replay: error:") and words in lines[0]


def test_a_recorded_bag_replays_the_recorded_bytes(ros_graph, rclpy_node, tmp_path):
    """recorder -> bag -> replay: a raw subscriber gets back exactly what was published."""
    node = rclpy_node.node
    publisher = node.create_publisher(String, "/round_trip", DEEP)
    recorder = ros_graph.start_executable(
        "recorder", ["--ros-args", "-p", f"output:={tmp_path / 'recorded'}",
                     "-p", "topics:=[/round_trip]", "-p", "status_period:=0.2"])
    assert rclpy_node.spin_until(lambda: publisher.get_subscription_count() >= 1,
                                 timeout=60), recorder.output()
    for k in range(50):
        publisher.publish(String(data=f"round trip {k}"))
    assert_eventually(lambda: "recorded 50 messages: /round_trip 50" in recorder.output(),
                      recorder)
    assert ros_graph.stop(["recorder"]) == {"recorder": 0}, recorder.output()
    sent = [m.data for m in BagReader(tmp_path / "recorded").messages(["/round_trip"])]
    assert len(sent) == 50
    node.destroy_publisher(publisher)
    got = []
    node.create_subscription(String, "/round_trip", got.append, DEEP, raw=True)
    replay = start_replay(ros_graph, tmp_path / "recorded", "rate:=10.0",
                          waits="[/round_trip]")
    listener = Listener(rclpy_node, topics=())
    listener.spin_until_exit(replay)
    assert replay.returncode == 0, replay.output()
    assert got == sent
