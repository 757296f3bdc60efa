"""world_sim: the rig's plant. It is the arm (and the world) on a simulated clock.

Subscribes ``bat/joint_command`` (sensor_msgs/JointState setpoints: position, optional velocity,
joint ``bat_joint``) and follows the newest one within the joint's position, velocity and
acceleration limits: whatever it is told, it never exceeds them. Every physics period it
publishes ``/clock``, ``joint_states``, ``world/object_state`` (our ObjectState, ``in_play``
false between a drain and the next serve), ``world/pose`` (geometry_msgs/PoseStamped for RViz
and Foxglove), ``world/markers`` (visualization_msgs/MarkerArray: walls, bat, goal and deltas,
the true outline; at most 10 Hz of sim time) — both built only while they have a reader — and,
as they happen, ``world/events``.

The stepping runs in a thread of its own, every ``WALL_TICK`` of wall time; the executor is left
with the bat commands. As an executor timer, each 5 ms tick cost about 1.3 ms of rclpy's
wait-set machinery, more than the physics and the publishing together, on a machine whose other
nodes need the cores.

Sim time advances at ``real_time_factor`` times wall time (any factor: the node takes as many
physics steps per wall tick as the factor asks, up to ``max_steps_per_tick``). Paced
(``paced_by``, a PlannerStatus topic such as ``planner/status``), it also runs at most
``pace_frames`` frames of the world file's slowest camera ahead of the newest stamp the pacer
has handled: while the planner decides, sim time waits for it, as in Table I's lockstep runs,
instead of the bat striking late. A hold banks at most that lead of wall time, so the
real-time factor stays the speed limit; a hold of more than ``HELD_WARNING`` seconds is
reported (a pacer that never answers holds the clock for good). A pacer that says it is idle
(``PlannerStatus.idle``) for ``IDLE_PACER_GRACE`` seconds of wall time without catching up has
lost a frame on the way (a segment or a belief published before its subscription matched, a
camera or the estimator restarted): sim time then goes on a frame, with a warning, instead of
waiting for a stamp that will never come. Sim time starts once the
pacer's publisher is there (or ``wait_timeout`` has passed). Before the first
step it waits until each topic named in ``wait_for_subscribers`` has its subscribers (one, or
``count`` for an entry ``topic=count``; for its own topics, subscriptions matched to its
publisher) or ``wait_timeout`` passes, so a recorder or an estimator started alongside misses
nothing.

On hardware this node is replaced by the arm driver, which honours the same contract on
``joint_states`` and ``bat/joint_command``; nothing downstream reads ``world/*`` except scoring.
"""

from __future__ import annotations

import math
import sys
import threading
import time

from geometry_msgs.msg import PoseStamped
from planar_batting_msgs.msg import ObjectState, PlannerStatus, WorldEvent
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from planar_batting_ros.core.config import load_world_config
from planar_batting_ros.core.rig import SimulatedRig
from planar_batting_ros.core.warm_up import compile_kernels
from planar_batting_ros.errors import ConfigError
from planar_batting_ros.nodes import conversions, markers
from planar_batting_ros.nodes.common import (
    CLOCK_QOS,
    EVENT_QOS,
    SENSOR_QOS,
    declare,
    default_config_path,
    refusals,
    run,
    seeded_sequence,
    tolerant_publisher,
    wait_entries,
)

WALL_TICK = 0.005  # [s] wall-clock period of the stepping thread
MARKER_PERIOD = 0.1  # [s] of sim time between world/markers, for viewers
HELD_WARNING = 10.0  # [s] of wall time held by the pacer before a warning
# [s] of wall time a pacer may stay idle behind the clock before sim time goes on a frame: far
# longer than a frame takes from the camera to the planner, even on a loaded machine
IDLE_PACER_GRACE = 1.0


class WorldSim(Node):
    NODE_NAME = "world_sim"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        path = declare(self, "world_config", default_config_path("world.yaml"),
                       "path of the world YAML (table, bat, goal, camera, serve)", read_only=True)
        seed = declare(self, "random_seed", 0, "seed of serves and impact noise; -1: entropy",
                       low=-1, high=2**31 - 1, read_only=True)
        self.real_time_factor = declare(self, "real_time_factor", 1.0,
                                        "sim seconds per wall second", low=0.01, high=1000.0)
        physics_rate = declare(self, "physics_rate", 200.0,
                               "physics steps and joint_states per sim second [Hz]",
                               low=50.0, high=2000.0, read_only=True)
        impact_noise = declare(self, "impact_noise", True,
                               "apply the Eq. (6) impulse noise (off: strategy A's world)",
                               read_only=True)
        self.max_steps_per_tick = declare(self, "max_steps_per_tick", 200,
                                          "physics steps per wall tick at most", low=1,
                                          high=100000)
        self.wait_topics = wait_entries(declare(
            self, "wait_for_subscribers", [""],
            "topics that need subscribers before sim time starts: 'topic' (one) or "
            "'topic=count'", read_only=True))
        self.wait_timeout = declare(self, "wait_timeout", 10.0,
                                    "longest wait for those subscribers [s]", low=0.0,
                                    high=3600.0, read_only=True)
        self.duration = declare(self, "duration", 0.0,
                                "sim seconds to run, then stop stepping; 0: forever",
                                low=0.0, high=1e7, read_only=True)
        paced_by = declare(self, "paced_by", "",
                           "PlannerStatus topic that paces sim time (planner/status); '': "
                           "the wall clock alone", read_only=True)
        pace_frames = declare(self, "pace_frames", 1,
                              "camera frames sim time may run ahead of the pacer", low=1,
                              high=1000, read_only=True)
        if self.get_parameter("use_sim_time").value:
            raise ConfigError("parameter 'use_sim_time' must be false for world_sim: "
                              "it is the clock")
        config = load_world_config(path)
        # Compiled (or loaded) once the parameters and the world file are good (a bad one
        # fails at once) and before any subscription, not at the first frame or contact: a
        # node matched but busy in its constructor overflows its inputs' history.
        compile_kernels()
        self.rig = SimulatedRig(config, seed=seeded_sequence(seed), impact_noise=impact_noise,
                                physics_period=1.0 / physics_rate)
        self.command = (self.rig.joint.theta, 0.0)
        self.rejected_commands = 0
        self._last_row = None

        self.clock_pub = tolerant_publisher(self, Clock, "/clock", CLOCK_QOS)
        self.joint_pub = tolerant_publisher(self, JointState, "joint_states", SENSOR_QOS)
        self.object_pub = tolerant_publisher(self, ObjectState, "world/object_state", SENSOR_QOS)
        self.pose_pub = tolerant_publisher(self, PoseStamped, "world/pose", SENSOR_QOS)
        self.marker_pub = tolerant_publisher(self, MarkerArray, "world/markers", SENSOR_QOS)
        self._next_markers = 0.0
        self.event_pub = tolerant_publisher(self, WorldEvent, "world/events", EVENT_QOS)
        self._own_publishers = {p.topic_name: p for p in (self.clock_pub, self.joint_pub,
                                                          self.object_pub, self.pose_pub,
                                                          self.event_pub, self.marker_pub)}
        self.create_subscription(JointState, "bat/joint_command", self._on_command, EVENT_QOS)
        self.pace_lead = None  # [s] of sim time beyond the newest stamp handled; None: unpaced
        self.handled = 0.0  # the newest stamp the pacer has handled [s]
        self._held_since = None
        self._idle_since = None  # wall time of the first idle status of this hold [s]
        self.frames_released = 0  # frames sim time went on for an idle pacer
        if paced_by:
            try:
                self.resolve_topic_name(paced_by)
            except Exception:  # noqa: BLE001 - rclpy's exception for every malformed name
                raise ConfigError(f"parameter 'paced_by' must be a topic name, e.g. "
                                  f"planner/status, got {paced_by!r}") from None
            self.pace_lead = pace_frames * max(1.0 / c.rate for c in config.cameras)
            self._pacer = self.create_subscription(PlannerStatus, paced_by, self._on_status,
                                                   EVENT_QOS)
        self._wall_start = None
        self._wait_start = time.monotonic()
        self._finished = False
        self._stop = threading.Event()
        self._failure: Exception | None = None
        self._stepper = threading.Thread(target=self._step_loop, name="world_sim stepping",
                                         daemon=True)
        self._stepper.start()
        paced = (f", paced by {paced_by} (at most {pace_frames} camera "
                 f"frame{'s' if pace_frames > 1 else ''} ahead)") if paced_by else ""
        self.get_logger().info(
            f"world_sim: {physics_rate:g} Hz physics at {self.real_time_factor:g}x real time"
            f"{paced}, seed {seed}, impact noise {'on' if impact_noise else 'off'}, "
            f"config {path}")

    def _on_command(self, msg: JointState) -> None:
        command = conversions.bat_joint(msg)
        if command is None or not all(map(math.isfinite, command)):
            self.rejected_commands += 1
            self.get_logger().warning(
                f"ignored a bat command without a finite bat_joint position "
                f"({self.rejected_commands} so far)", throttle_duration_sec=5.0)
            return
        self.command = command

    def _on_status(self, msg: PlannerStatus) -> None:
        stamp = conversions.to_seconds(msg.header.stamp)
        # A stamp ahead of this clock is another run's (a pacer that outlived a restart).
        if stamp > self.rig.time + 1e-9:
            return
        if stamp > self.handled:
            self.handled, self._idle_since = stamp, None
        elif msg.idle and not self._finished and self._holding():
            now = time.monotonic()
            self._idle_since = self._idle_since or now
            if now - self._idle_since >= IDLE_PACER_GRACE:
                self._release(now - self._idle_since)

    def _holding(self) -> bool:
        """Sim time is at the pacer's limit: the next step waits for it."""
        return self.rig.time + 0.5 * self.rig.physics_period >= self.handled + self.pace_lead

    def _release(self, idle: float) -> None:
        """Let sim time go on a frame past an idle pacer, as though it had handled the frame
        it is held at."""
        behind = self.handled
        self.handled, self._idle_since = self.rig.time, None
        self.frames_released += 1
        self.get_logger().warning(
            f"world_sim: the pacer has been idle for {idle:.1f} s with {behind:.3f} s its "
            f"newest stamp, sim time {self.rig.time:.3f} s: a camera frame or a belief did not "
            f"reach it (published before a subscription matched, or a node restarted); sim "
            f"time goes on a frame ({self.frames_released} so far)",
            throttle_duration_sec=5.0)

    def _paced(self, target: float) -> float:
        """The wall clock's target, held to the pacer's lead (and the wall clock kept within
        one lead of the hold, so that after it sim time does not race to catch up)."""
        limit = self.handled + self.pace_lead
        ahead = target - (limit + self.pace_lead)
        if ahead > 0.0:
            self._wall_start += ahead / self.real_time_factor
        if target < limit or not self._holding():
            self._held_since = None
        else:
            now = time.monotonic()
            self._held_since = self._held_since or now
            if now - self._held_since > HELD_WARNING:
                self.get_logger().warning(
                    f"world_sim: sim time held at {self.rig.time:.3f} s for "
                    f"{now - self._held_since:.0f} s: the pacer's newest stamp is "
                    f"{self.handled:.3f} s (is the planner running?)",
                    throttle_duration_sec=10.0)
        return min(target, limit)

    def _ready(self) -> bool:
        waited = time.monotonic() - self._wait_start
        if waited >= self.wait_timeout:
            return True
        # Paced, the pacer's first answer must not be lost to discovery: it would never
        # come again, and the clock would wait for it for good.
        if self.pace_lead is not None and not self._pacer.get_publisher_count():
            return False
        if not self.wait_topics:
            return True
        # For its own topics the node waits until that many subscriptions are matched to its
        # publisher (discovered is not enough: a sample written before the match is lost); for
        # others, until the graph shows that many subscribers.
        def ready(topic: str, count: int) -> bool:
            publisher = self._own_publishers.get(self.resolve_topic_name(topic))
            if publisher is not None:
                return publisher.get_subscription_count() >= count
            return self.count_subscribers(topic) >= count

        return all(ready(t, n) for t, n in self.wait_topics.items())

    def _step_loop(self) -> None:
        try:
            while not self._stop.wait(WALL_TICK) and self.context.ok():
                self._tick()
        except Exception as error:  # noqa: BLE001 - handed to the main thread
            if self._stop.is_set() or not self.context.ok():
                return  # a publish interrupted by the shutdown
            # A failure of the stepping is the node's: shut down, and close() raises it.
            self._failure = error
            self.context.try_shutdown()

    def close(self) -> None:
        """Stop the stepping thread (before the node is destroyed); raise what failed in it."""
        self._stop.set()
        self._stepper.join(timeout=5.0)
        # Printed, not logged: at shutdown the logging context may already be gone.
        released = (f", {self.frames_released} frames gone on past an idle pacer"
                    if self.pace_lead is not None else "")
        print(f"world_sim: {self.rig.time:.3f} s of sim time{released}"
              f"{refusals(self._own_publishers.values())}", file=sys.stderr, flush=True)
        if self._failure is not None:
            raise self._failure

    def _tick(self) -> None:
        if self._finished:
            return
        if self._wall_start is None:
            if not self._ready():
                return
            self._wall_start = time.monotonic()
            self._publish_state()
        target = (time.monotonic() - self._wall_start) * self.real_time_factor
        if self.pace_lead is not None:
            target = self._paced(target)
        for _ in range(self.max_steps_per_tick):
            if self.rig.time + 0.5 * self.rig.physics_period > target:
                break
            if self.duration and self.rig.time >= self.duration - 1e-9:
                self._finished = True
                self.get_logger().info(f"world_sim: reached {self.duration:g} s of sim time")
                break
            for event in self.rig.step(*self.command):
                self.event_pub.publish(conversions.world_event(event))
            self._publish_state()

    def _publish_state(self) -> None:
        rig, now = self.rig, self.rig.time
        clock = Clock()
        clock.clock = conversions.to_time(now)
        self.clock_pub.publish(clock)
        self.joint_pub.publish(conversions.joint_state(rig.joint.theta, rig.joint.rate, now))
        if rig.in_play:
            self._last_row = rig.object.as_matrix()[0]
        row = self._last_row
        if row is None:
            return
        self.object_pub.publish(conversions.object_state(row, now, rig.in_play))
        # The standard-tools copy of the state is built only for a reader (RViz, a recorder):
        # at 200 Hz it was a fifth of the node's publishing.
        if self.pose_pub.get_subscription_count():
            self.pose_pub.publish(conversions.pose_stamped(row, now))
        if now >= self._next_markers and self.marker_pub.get_subscription_count():
            self._next_markers = now + MARKER_PERIOD - 1e-6
            self.marker_pub.publish(markers.world_markers(
                rig.config, rig.shapes, rig.joint.theta, row if rig.in_play else None, now))


def main(args=None):
    run(WorldSim, args)


if __name__ == "__main__":
    main()
