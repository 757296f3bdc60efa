"""recorder: every topic of the graph into a bag, as ``ros2 bag record -a -s mcap`` would.

Every ``discovery_period`` (wall time, so it runs before sim time starts) the node looks at the
graph and subscribes, with ``raw=True`` (the exact CDR bytes, never re-serialized), to each new
topic that has a publisher, is not hidden (no name part starting with ``_``), is in ``topics``
(when that is not empty) and does not match ``exclude_regex``. The bag gets the type's schema
and hash and the QoS its publishers offered at that moment; the subscription's QoS matches all
of them (reliable only if every publisher is, transient-local only if every publisher is).

Each message is written with the node's ROS clock at reception (sim time with
``use_sim_time:=true``, as the graph runs) as log and publish time. A sim-time message can
arrive before the /clock tick of its own step: it is then logged one physics step early; the
file order is the order of arrival.

On SIGINT or SIGTERM the bag is finished (summary, footer, ``metadata.yaml``) and the messages
recorded per topic are printed. After SIGKILL the bag directory holds the MCAP file without its
end: every message of every complete chunk (``chunk_size`` bytes) is readable with
:class:`planar_batting_ros.bag.BagReader` (and ``planar-batting replay``).
"""

from __future__ import annotations

import re
import sys
from datetime import datetime
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from planar_batting_ros.bag import BagError, BagWriter
from planar_batting_ros.bag.writer import COMPRESSIONS, DEFAULT_CHUNK_SIZE
from planar_batting_ros.errors import ConfigError
from planar_batting_ros.nodes.bag_conversions import (
    QUEUE_DEPTH,
    bag_profile,
    clock_message_nanoseconds,
    clock_nanoseconds,
    message_class,
    recording_qos,
)
from planar_batting_ros.nodes.common import declare, run

CLOCK_TOPIC = "/clock"


class Recorder(Node):
    NODE_NAME = "recorder"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        output = declare(self, "output", "",
                         "bag directory to create (must not exist or be empty); "
                         "'': planar_batting_<date>_<time> in the working directory",
                         read_only=True)
        chunk_size = declare(self, "chunk_size", DEFAULT_CHUNK_SIZE,
                             "uncompressed bytes per MCAP chunk; at most this much is lost if "
                             "the recorder is killed [bytes]", low=256, high=2**30,
                             read_only=True)
        compression = declare(self, "compression", "zstd",
                              f"chunk compression, one of {sorted(COMPRESSIONS)}",
                              read_only=True)
        topics = declare(self, "topics", [""],
                         "topics to record (relative names in the node's namespace); "
                         "empty: every topic", read_only=True)
        exclude = declare(self, "exclude_regex", "",
                          "topics whose full name matches this regex are not recorded",
                          read_only=True)
        self.queue_depth = declare(self, "queue_depth", QUEUE_DEPTH,
                                   "messages queued per topic [messages]", low=1, high=1000000,
                                   read_only=True)
        period = declare(self, "discovery_period", 0.1,
                         "how often the graph is searched for new topics [s of wall time]",
                         low=0.01, high=60.0, read_only=True)
        status_period = declare(self, "status_period", 0.0,
                                "how often the messages recorded so far are logged, one line; "
                                "0: never [s of wall time]", low=0.0, high=3600.0,
                                read_only=True)
        if compression not in COMPRESSIONS:
            raise ConfigError(f"parameter 'compression' must be one of {sorted(COMPRESSIONS)}, "
                              f"got {compression!r}")
        try:
            self.exclude = re.compile(exclude) if exclude else None
        except re.error as error:
            raise ConfigError(f"parameter 'exclude_regex' is not a regular expression: "
                              f"{error}") from error
        self.wanted = {self.resolve_topic_name(t.strip()) for t in topics if t.strip()}
        path = Path(output or datetime.now().strftime("planar_batting_%Y%m%d_%H%M%S"))
        try:
            self.bag = BagWriter(path, chunk_size=chunk_size, compression=compression)
        except BagError as error:
            raise ConfigError(f"parameter 'output': {error}") from error
        self._recording: dict[str, object] = {}
        self._skipped: set[str] = set()
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        self._clock_ns: int | None = None  # sim time of the last /clock recorded
        self._discover()
        # A wall-clock timer: on sim time a ROS timer would not fire before the first /clock.
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(period, self._discover, clock=wall)
        if status_period:
            self.create_timer(status_period, self._log_status, clock=wall)
        self.get_logger().info(f"recorder: recording to {self.bag.mcap_path} "
                               f"({compression} chunks of {chunk_size} bytes)")

    def _wanted(self, topic: str) -> bool:
        if any(part.startswith("_") for part in topic.split("/")):
            return False
        if self.wanted and topic not in self.wanted:
            return False
        return not (self.exclude and self.exclude.search(topic))

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recording or topic in self._skipped or not self._wanted(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: nothing to record yet
            self._subscribe(topic, types)

    def _subscribe(self, topic: str, types: list[str]) -> None:
        if len(types) > 1:
            self.get_logger().warning(f"topic {topic} has several types {types}; "
                                      f"recording {types[0]}")
        try:
            kind = message_class(types[0])
            offered = [bag_profile(p.qos_profile) for p in self.get_publishers_info_by_topic(topic)
                       if p.topic_type == types[0]]
            self.bag.add_topic(topic, types[0], offered)
        except BagError as error:
            self._skipped.add(topic)
            self.get_logger().warning(f"not recording {topic}: {error}")
            return
        self._recording[topic] = self.create_subscription(
            kind, topic, lambda data, topic=topic: self._record(topic, data),
            recording_qos(offered, self.queue_depth), raw=True)
        self.get_logger().info(f"recording {topic} [{types[0]}]")

    def _record(self, topic: str, data: bytes) -> None:
        if topic == CLOCK_TOPIC and self.sim_time:
            self._clock_ns = clock_message_nanoseconds(data)
        now = self._clock_ns if self._clock_ns is not None else clock_nanoseconds(
            self.get_clock())
        self.bag.write(topic, data, now)

    def _log_status(self) -> None:
        counts = self.message_counts()
        listed = ", ".join(f"{topic} {count}" for topic, count in sorted(counts.items()))
        self.get_logger().info(f"recorded {sum(counts.values())} messages: {listed}")

    def message_counts(self) -> dict[str, int]:
        """Messages recorded so far per topic."""
        return {name: record.message_count for name, record in self.bag.topics.items()}

    def close(self) -> None:
        """Finish the bag (idempotent) and print what it holds, one line per topic."""
        if self.bag.finished:
            return
        summary = self.bag.finish()
        # print, not the ROS logger: after a shutdown by signal the context is gone.
        lines = [f"recorder: finished {self.bag.directory}: {summary.message_count} messages "
                 f"on {len(summary.topics)} topics"]
        lines += [f"recorder:   {topic.name}: {topic.message_count} recorded"
                  for topic in sorted(summary.topics, key=lambda t: t.name)]
        print("\n".join(lines), flush=True)


def main(args=None):
    try:
        run(Recorder, args)
    except BagError as error:  # the disk filled up, or similar, while recording
        print(f"recorder: error: {error}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
