"""Benchmark: messages recorded against messages published, per topic, in a live graph.

``python -m planar_batting_ros.bench.recorder_counts [--seconds 10] [--particles 2000]
[--real-time-factor 1.0] [--exclude REGEX]``

world_sim, camera, estimator and recorder run as real processes (their own ROS domain,
localhost-only discovery) on sim time; world_sim holds sim time at 0 until the recorder and
the nodes are matched, runs ``--seconds`` of sim time and stops. Once the recorder has gone
idle (it has taken everything queued for it) every process is stopped with SIGINT and the
recorder's own counters (its last lines) are compared with what was published: world_sim's
streams are known exactly (``seconds x 200 + 1`` joint states and clock ticks, one event per
impact), the camera's and the estimator's are counted by a probe node of this process that
subscribes to every topic with a deep reliable queue. A topic the probe has more of than the
recorder lost messages in the recorder.
"""

from __future__ import annotations

import argparse
import re
import tempfile
import time
from collections import Counter
from pathlib import Path

from planar_batting_ros import launching

PHYSICS_RATE = 200  # [Hz] world_sim's default
WORLD_TOPICS = {"/joint_states": "sensor_msgs/msg/JointState", "/clock": "rosgraph_msgs/msg/Clock",
                "/world/object_state": "planar_batting_msgs/msg/ObjectState",
                "/world/events": "planar_batting_msgs/msg/WorldEvent",
                "/world/pose": "geometry_msgs/msg/PoseStamped"}


def cpu_ticks(pid: int) -> int:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])


def wait_until_idle(process, timeout: float = 300.0) -> None:
    deadline, before = time.monotonic() + timeout, cpu_ticks(process.pid)
    while time.monotonic() < deadline:
        time.sleep(1.0)
        now = cpu_ticks(process.pid)
        if now - before <= 5:
            return
        before = now


def probe(domain_id: int):
    """A node counting every message of every topic it finds (raw, reliable, deep)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    from planar_batting_ros.nodes.bag_conversions import message_class

    context = Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("recorder_counts_probe", context=context)
    counts: Counter = Counter()
    subscriptions = {}

    def subscribe(topic: str, type_name: str) -> None:
        subscriptions[topic] = node.create_subscription(
            message_class(type_name), topic, lambda _, topic=topic: counts.update([topic]),
            QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE), raw=True)

    def discover():
        for topic, types in node.get_topic_names_and_types():
            if topic not in subscriptions and not topic.startswith(("/rosout", "/parameter")):
                subscribe(topic, types[0])

    # world_sim's topics before it starts, so that its wait for subscribers counts the probe
    for topic, type_name in WORLD_TOPICS.items():
        subscribe(topic, type_name)
    return context, node, counts, discover


def measure(args) -> dict:
    import rclpy

    domain_id = launching.session_domain_id()
    env = launching.ros_environment(domain_id)
    launching.apply_to_current_process(env)
    bag = Path(tempfile.mkdtemp(prefix="pbr-recorder-counts-")) / "run"
    context, node, counts, discover = probe(domain_id)
    spin = rclpy.executors.SingleThreadedExecutor(context=context)
    spin.add_node(node)

    def spin_for(seconds: float) -> None:
        end, next_discovery = time.monotonic() + seconds, 0.0
        while time.monotonic() < end:
            if time.monotonic() >= next_discovery:  # a graph query costs ms: not per message
                discover()
                next_discovery = time.monotonic() + 0.5
            spin.spin_once(timeout_sec=0.05)

    def drain() -> None:
        """Spin until no message came for a second: the probe has taken its whole queue."""
        while True:
            before = sum(counts.values())
            spin_for(1.0)
            if sum(counts.values()) == before:
                return

    with launching.ProcessGraph(env) as graph:
        recorder_args = ["--ros-args", "-p", f"output:={bag}", "-p", "use_sim_time:=true"]
        if args.exclude:
            recorder_args += ["-p", f"exclude_regex:={args.exclude}"]
        recorder = graph.start_executable("recorder", recorder_args)
        graph.start_executable("camera")
        graph.start_executable("estimator", ["--ros-args", "-p",
                                             f"particle_count:={args.particles}"])
        graph.wait_for_nodes(["recorder", "camera", "estimator"], timeout=120)
        spin_for(3.0)
        graph.start_executable("world_sim", [
            "--ros-args", "-p", f"duration:={args.seconds}", "-p", "wait_timeout:=60.0",
            "-p", f"real_time_factor:={args.real_time_factor}",
            "-p", "wait_for_subscribers:=[joint_states=3, world/object_state=3, "
                  "world/events=2, world/pose=2, /clock=3]"])
        while "reached" not in graph.processes["world_sim"].output():
            graph.raise_if_any_died()
            spin_for(0.5)
        wait_until_idle(recorder)
        drain()
        graph.stop()
        recorded = {m.group(1): int(m.group(2)) for m in re.finditer(
            r"recorder:   (\S+): (\d+) recorded", recorder.output())}
    node.destroy_node()
    context.try_shutdown()
    known = {"/joint_states": int(args.seconds * PHYSICS_RATE) + 1,
             "/clock": int(args.seconds * PHYSICS_RATE) + 1}
    return {topic: (known.get(topic), counts.get(topic, 0), recorded.get(topic, 0))
            for topic in sorted(set(counts) | set(recorded))
            if not topic.startswith(("/rosout", "/parameter"))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--particles", type=int, default=2000)
    parser.add_argument("--real-time-factor", type=float, default=1.0)
    parser.add_argument("--exclude", default="", help="the recorder's exclude_regex")
    args = parser.parse_args(argv)
    rows = measure(args)
    print(f"{args.seconds:g} s of sim time at {args.real_time_factor:g}x, "
          f"{args.particles} particles, exclude {args.exclude!r}")
    print(f"{'topic':32} {'published':>10} {'probe got':>10} {'recorded':>10}")
    for topic, (known, probed, recorded) in rows.items():
        published = str(known) if known is not None else "-"
        print(f"{topic:32} {published:>10} {probed:>10} {recorded:>10}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
