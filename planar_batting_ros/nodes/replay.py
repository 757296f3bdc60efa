"""replay: republish a bag's topics with their recorded timing, and /clock, as ``ros2 bag play``.

Each recorded message goes out, as its exact recorded bytes, when ``(log time - start) / rate``
of wall time has passed since the pass began, where ``start`` is the bag's first message time
plus ``start_offset`` (messages before it are skipped). With ``publish_clock`` (the default)
the node is the graph's clock: before each message it publishes /clock = the message's log time
(whenever that advances the clock), so nodes with ``use_sim_time:=true`` run on the bag's time;
a recorded /clock is then not replayed. Without it, a recorded /clock is replayed as any topic.

``topics`` selects what is replayed (empty: everything); each replayed topic gets a publisher
with the QoS its publishers offered when it was recorded. ``wait_for_subscribers`` holds the
start until the named topics have that many matched subscriptions (``topic`` or
``topic=count``), or ``wait_timeout`` passes, so a graph started alongside misses nothing.
With ``loop`` the bag plays again from the start (sim time jumps back, as with ``ros2 bag play
--loop``) until the node is stopped; otherwise the node exits when the bag is done, once every
subscriber has acknowledged what it was sent.

A truncated or corrupt bag replays every complete message; the damage is reported in one
line. A path that is no bag stops the node at start-up with one line and exit status 2.
"""

from __future__ import annotations

import threading
import time

from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from planar_batting_ros.bag import BagError, BagReader
from planar_batting_ros.errors import ConfigError
from planar_batting_ros.nodes.bag_conversions import message_class, replay_qos
from planar_batting_ros.nodes.common import (
    CLOCK_QOS,
    declare,
    refusals,
    run,
    tolerant_publisher,
    wait_entries,
)

CLOCK_TOPIC = "/clock"
SLEEP_SLICE = 0.05  # [s] longest sleep between checks for a stop request
ACK_TIMEOUT = 5.0  # [s] wait at the end for subscribers to acknowledge what they were sent


class Replay(Node):
    NODE_NAME = "replay"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        path = declare(self, "bag", "", "the bag to replay: a bag directory or an .mcap file",
                       read_only=True)
        self.rate = declare(self, "rate", 1.0, "bag seconds per wall second", low=0.01,
                            high=1000.0, read_only=True)
        topics = declare(self, "topics", [""],
                         "recorded topics to replay (full names); empty: all", read_only=True)
        self.start_offset = declare(self, "start_offset", 0.0,
                                    "bag time skipped from its first message [s]", low=0.0,
                                    high=1e9, read_only=True)
        self.loop = declare(self, "loop", False, "play the bag again and again until stopped",
                            read_only=True)
        self.publish_clock = declare(self, "publish_clock", True,
                                     "publish /clock from the messages' log times",
                                     read_only=True)
        self.wait_topics = wait_entries(declare(
            self, "wait_for_subscribers", [""],
            "replayed topics that need subscribers before the replay starts: 'topic' (one) or "
            "'topic=count'", read_only=True))
        self.wait_timeout = declare(self, "wait_timeout", 10.0,
                                    "longest wait for those subscribers [s]", low=0.0,
                                    high=3600.0, read_only=True)
        if not path:
            raise ConfigError("parameter 'bag' must name a bag directory or an .mcap file")
        if self.publish_clock and self.get_parameter("use_sim_time").value:
            raise ConfigError("parameter 'use_sim_time' must be false for replay with "
                              "publish_clock: it is the clock")
        self.reader = BagReader(path)
        self.topic_publishers = self._make_publishers({t.strip() for t in topics if t.strip()})
        self.clock_pub = (tolerant_publisher(self, Clock, CLOCK_TOPIC, CLOCK_QOS)
                          if self.publish_clock else None)
        self.replayed = 0
        self._stop = threading.Event()
        self._failure: Exception | None = None
        self._player = threading.Thread(target=self._play, name="replay", daemon=True)
        self._player.start()
        self.get_logger().info(
            f"replay: {path}, {len(self.topic_publishers)} topics at {self.rate:g}x"
            f"{', looping' if self.loop else ''}"
            f"{f', from {self.start_offset:g} s' if self.start_offset else ''}")

    def _make_publishers(self, selected: set[str]) -> dict:
        recorded = self.reader.topics
        unknown = selected - set(recorded)
        if unknown:
            raise ConfigError(f"parameter 'topics': not in the bag: {sorted(unknown)}; "
                              f"it has {sorted(recorded)}")
        publishers = {}
        for name, topic in sorted(recorded.items()):
            if (selected and name not in selected) or (name == CLOCK_TOPIC
                                                      and self.publish_clock):
                continue
            try:
                kind = message_class(topic.type_name)
            except BagError as error:
                self.get_logger().warning(f"not replaying {name}: {error}")
                continue
            publishers[name] = tolerant_publisher(self, kind, name, replay_qos(topic.offered_qos))
        return publishers

    # -- the replay thread ---------------------------------------------------------------

    def _play(self) -> None:
        try:
            if self._wait_for_subscribers():
                self._play_passes()
        except Exception as error:  # noqa: BLE001 - handed to the main thread by close()
            if not self._stop.is_set() and self.context.ok():
                self._failure = error
        if not self._stop.is_set() and self.context.ok():
            self.context.try_shutdown()  # done: let spin() return

    def _wait_for_subscribers(self) -> bool:
        deadline = time.monotonic() + self.wait_timeout
        own = {self.resolve_topic_name(t): n for t, n in self.wait_topics.items()}
        while time.monotonic() < deadline and not self._stop.is_set():
            if all(self._matched(topic) >= count for topic, count in own.items()):
                return True
            time.sleep(SLEEP_SLICE)
        return not self._stop.is_set()

    def _matched(self, topic: str) -> int:
        publisher = self.topic_publishers.get(topic) or (self.clock_pub if topic == CLOCK_TOPIC
                                                   else None)
        return publisher.get_subscription_count() if publisher else self.count_subscribers(topic)

    def _play_passes(self) -> None:
        first_pass = True
        while not self._stop.is_set():
            before = self.replayed
            self._play_once()
            if first_pass and self.reader.damage:
                self.get_logger().warning(f"damaged bag: {self.reader.damage}")
                print(f"replay: damaged bag: {self.reader.damage}", flush=True)
            first_pass = False
            if not self.loop or self.replayed == before:  # an empty pass would loop hot
                break
        if self._stop.is_set():
            return
        for publisher in self.topic_publishers.values():
            publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT))
        own = [*self.topic_publishers.values(), *([self.clock_pub] if self.clock_pub else [])]
        print(f"replay: replayed {self.replayed} messages on {len(self.topic_publishers)} topics"
              f"{refusals(own)}", flush=True)

    def _play_once(self) -> None:
        start_ns = wall_start = last_clock = None
        for message in self.reader.messages():
            if start_ns is None:
                start_ns = message.log_time_ns + int(round(self.start_offset * 1e9))
            publisher = self.topic_publishers.get(message.topic)
            if publisher is None or message.log_time_ns < start_ns:
                continue
            if wall_start is None:
                # Paced from the first message out, not from the start of the pass: reading
                # the file up to it takes time, and message 1 would then go out early.
                wall_start = time.monotonic() - (message.log_time_ns - start_ns) / 1e9 / self.rate
            due = wall_start + (message.log_time_ns - start_ns) / 1e9 / self.rate
            if not self._sleep_until(due):
                return
            if self.clock_pub is not None and (last_clock is None
                                               or message.log_time_ns > last_clock):
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = divmod(message.log_time_ns, 10**9)
                self.clock_pub.publish(clock)
                last_clock = message.log_time_ns
            self.replayed += publisher.publish(message.data)

    def _sleep_until(self, due: float) -> bool:
        """Sleep until ``due`` (monotonic); False if the node is being stopped."""
        while True:
            if self._stop.is_set() or not self.context.ok():
                return False
            left = due - time.monotonic()
            if left <= 0:
                return True
            time.sleep(min(left, SLEEP_SLICE))

    def close(self) -> None:
        """Stop the replay thread (before the node is destroyed); raise what failed in it."""
        self._stop.set()
        self._player.join(timeout=ACK_TIMEOUT + 5.0)
        if self._failure is not None:
            raise self._failure


def main(args=None):
    run(Replay, args)


if __name__ == "__main__":
    main()
