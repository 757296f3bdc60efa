"""estimator: the particle filter. ``camera/<name>/segment`` of every camera of the world file,
and ``joint_states`` -> the belief.

The segments of one stamp, one per camera, are one filter update
(:class:`~planar_batting_ros.core.estimator.ParticleFilter`): the particles are moved by the
shared simulator with the bat's motion taken from the joint states received so far, weighted by
every camera's segment with that camera's model, and summarised. The segments are gathered by
stamp (:class:`~planar_batting_ros.core.stamp_sync.StampSynchronizer`): a stamp is fused as soon
as every camera's segment of it is in, or the cameras missing from it have moved past it or
gone silent (no segment for ``camera_silence`` seconds of wall time); a camera that stops
costs its information and that latency. A stamp also waits until a joint state of it or later
is in (or the joint states have been silent as long), so that the update never extrapolates
the bat's motion: the belief is then a function of the messages alone, and a replay of a run's
segments and joint states with its seed reproduces the run's beliefs exactly. When sim time
jumps back (world_sim restarted, a looping replay) by more than ``common.JUMP_BACK`` the filter, the
bat's track and the pending segments start afresh, as tf2 buffers do. Per update it
publishes, stamped with the segments' stamp, the belief first and then, once the set is
resampled for the frames after it
(:meth:`~planar_batting_ros.core.estimator.ParticleFilter.refine`), the set:

- ``estimator/belief`` (Belief, the frame's weighed set before its resampling) and
  ``estimator/best_pose`` (geometry_msgs/PoseWithCovarianceStamped: the best particle with the
  set's position covariance), which wait for no resampling;
- ``estimator/particles`` (ParticleSet, every particle, after the frame's resampling: the set
  the planner forks its look-ahead from, as the headless experiment's planner does) and
  ``estimator/particle_poses`` (geometry_msgs/PoseArray, at most ``pose_array_size`` of them,
  for RViz and Foxglove, at most ``pose_array_rate`` times per second of sim time: 500 Pose
  objects take ~8 ms to build and serialize, as long as a 2,000-particle update); both only
  while someone subscribes;
- ``estimator/markers`` (visualization_msgs/MarkerArray: the best particle's outline and the
  shown particles as points), at the same rate, only while someone subscribes.

Parameters: every field of :class:`EstimatorConfig` (see ``config/estimator.yaml``, a ROS
parameter file for this node), declared with descriptors and validated at start-up, plus
``world_config``. QoS: see :mod:`planar_batting_ros.nodes.common` (sensor streams in and out).
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np
from geometry_msgs.msg import PoseArray, PoseWithCovarianceStamped
from planar_batting_msgs.msg import Belief, CameraSegment, ParticleSet
from rclpy.clock import Clock
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from planar_batting_ros.core.config import load_world_config
from planar_batting_ros.core.estimator import PARAMETERS, EstimatorConfig, ParticleFilter
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.stamp_sync import NANOSECONDS, StampSynchronizer
from planar_batting_ros.core.warm_up import compile_kernels
from planar_batting_ros.nodes import conversions, markers
from planar_batting_ros.nodes.camera import segment_topic
from planar_batting_ros.nodes.common import (
    SENSOR_QOS,
    TimeJumps,
    declare,
    default_config_path,
    refusals,
    run,
    seeded_sequence,
    tolerant_publisher,
)

STRUCTURAL = {"particle_count", "max_prediction_step", "random_seed"}
DESCRIPTIONS = {
    "resampling": "resampling scheme: systematic or multinomial",
    "roughening_floor": "roughening floors: x, y [m], phi [rad], vx, vy [m/s], omega [rad/s]",
}


def declare_estimator_parameters(node: Node) -> EstimatorConfig:
    """One ROS parameter per EstimatorConfig field; returns the validated config."""
    defaults = EstimatorConfig()
    values = {}
    for field in dataclasses.fields(EstimatorConfig):
        default = getattr(defaults, field.name)
        if isinstance(default, tuple):
            default = [float(v) for v in default]
        if field.name in PARAMETERS:
            description, low, high = PARAMETERS[field.name]
            value = declare(node, field.name, default, description, low=low, high=high,
                            read_only=field.name in STRUCTURAL)
        else:
            value = declare(node, field.name, default, DESCRIPTIONS[field.name])
        values[field.name] = tuple(value) if isinstance(value, list) else value
    return EstimatorConfig(**values).validate()


class Estimator(Node):
    NODE_NAME = "estimator"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        path = declare(self, "world_config", default_config_path("world.yaml"),
                       "path of the world YAML (the filter's physics and camera)",
                       read_only=True)
        self.pose_array_size = declare(self, "pose_array_size", 500,
                                       "particles shown in estimator/particle_poses",
                                       low=0, high=1_000_000)
        rate = declare(self, "pose_array_rate", 10.0,
                       "most estimator/particle_poses messages per second of sim time [Hz]",
                       low=0.1, high=1000.0)
        self.pose_array_period = 1.0 / rate
        self.next_pose_array = -float("inf")
        silence = declare(self, "camera_silence", 0.25,
                          "wall seconds without a message after which a camera (or the "
                          "joint states) counts as stopped and stamps are fused without it "
                          "[s]", low=0.001,
                          high=60.0, read_only=True)
        config = declare_estimator_parameters(self)
        world = load_world_config(path)
        # Compiled (or loaded) once the parameters and the world file are good (a bad one
        # fails at once) and before any subscription, not at the first frame or contact: a
        # node matched but busy in its constructor overflows its inputs' history.
        compile_kernels()
        self.config, self.world = config, world
        self.simulator = Simulator(world, ShapeCatalog(density=world.density))
        self.seeds = seeded_sequence(config.random_seed)
        self.cameras = [camera.name for camera in world.cameras]
        self.sync = StampSynchronizer(len(self.cameras), silence, paced=True)
        self.jumps = TimeJumps()
        self._start_afresh()
        self.latencies: list[tuple[float, float]] = []  # (to the belief, whole) [s]
        self.particles_pub = tolerant_publisher(self, ParticleSet, "estimator/particles",
                                                SENSOR_QOS)
        self.poses_pub = tolerant_publisher(self, PoseArray, "estimator/particle_poses",
                                            SENSOR_QOS)
        self.belief_pub = tolerant_publisher(self, Belief, "estimator/belief", SENSOR_QOS)
        self.best_pub = tolerant_publisher(self, PoseWithCovarianceStamped,
                                           "estimator/best_pose", SENSOR_QOS)
        self.marker_pub = tolerant_publisher(self, MarkerArray, "estimator/markers", SENSOR_QOS)
        self._outputs = (self.particles_pub, self.poses_pub, self.belief_pub, self.best_pub,
                         self.marker_pub)
        self.create_subscription(JointState, "joint_states", self._on_joint, SENSOR_QOS)
        for index, name in enumerate(self.cameras):
            self.create_subscription(CameraSegment, segment_topic(name),
                                     lambda msg, k=index: self._on_segment(k, msg), SENSOR_QOS)
        # On the wall clock: a camera's silence is wall time, whatever sim time does.
        self.create_timer(silence / 4, self._expire, clock=Clock())
        self.get_logger().info(f"estimator: {config.particle_count} particles, cameras "
                               f"{', '.join(self.cameras)}, seed {config.random_seed}")

    def _start_afresh(self) -> None:
        """A new filter (its draws from the next stream of the seed), bat track and
        synchronizer: at start-up, and when sim time jumps back."""
        rng = np.random.default_rng(self.seeds.spawn(1)[0])
        self.filter = ParticleFilter(self.config, self.world, self.simulator, rng)
        self.track = JointTrack()
        self.sync.reset()

    def _saw(self, stream: str, stamp: float) -> None:
        """Start afresh if ``stamp`` says sim time went back in ``stream`` (the joint states or
        one camera's segments)."""
        newest = self.jumps.went_back(stream, stamp)
        if newest is not None:
            self.get_logger().warning(f"sim time went back from {newest:.3f} s to "
                                      f"{stamp:.3f} s ({stream}): starting the filter afresh")
            self._start_afresh()

    def _on_joint(self, msg: JointState) -> None:
        joint = conversions.bat_joint(msg)
        if joint is not None:
            stamp = conversions.to_seconds(msg.header.stamp)
            self._saw("joint_states", stamp)
            self.track.add(stamp, *joint)
            for released in self.sync.pace(conversions.to_nanoseconds(msg.header.stamp),
                                           time.monotonic()):
                self._update(*released)

    def _on_segment(self, camera: int, msg: CameraSegment) -> None:
        self._saw(self.cameras[camera], conversions.to_seconds(msg.header.stamp))
        for released in self.sync.add(camera, conversions.to_nanoseconds(msg.header.stamp),
                                      conversions.camera_reading(msg), time.monotonic()):
            self._update(*released)

    def _expire(self) -> None:
        for released in self.sync.expire(time.monotonic()):
            self._update(*released)

    def _update(self, stamp_ns: int, readings: list) -> None:
        received = time.perf_counter()
        stamp = stamp_ns / NANOSECONDS
        summary = self.filter.weigh(readings, stamp, self.track)
        if summary is None:
            self.get_logger().warning(f"dropped a segment stamped {stamp:.3f} s, not after the "
                                   f"last ({self.filter.dropped_count} so far)",
                                   throttle_duration_sec=5.0)
            return
        self.belief_pub.publish(conversions.belief(summary, stamp))
        self.best_pub.publish(conversions.pose_with_covariance(
            summary.best.as_matrix()[0], summary.position_covariance, stamp))
        published = time.perf_counter()
        # The set as the next frame meets it, which the planner forks its look-ahead from.
        self.filter.refine()
        particles, weights = self.filter.particles, self.filter.weights
        if self.particles_pub.get_subscription_count():
            self.particles_pub.publish(conversions.particle_set(particles, weights, stamp))
        viewers = (self.poses_pub.get_subscription_count()
                   + self.marker_pub.get_subscription_count())
        if self.pose_array_size and stamp >= self.next_pose_array and viewers:
            # Less a microsecond: stamps are sums of steps that carry rounding errors.
            self.next_pose_array = stamp + self.pose_array_period - 1e-6
            shown = slice(None, None, max(1, len(weights) // self.pose_array_size))
            if self.poses_pub.get_subscription_count():
                self.poses_pub.publish(conversions.pose_array(
                    particles.position[shown], particles.angle[shown], stamp))
            if self.marker_pub.get_subscription_count():
                self.marker_pub.publish(markers.estimator_markers(
                    self.simulator.shapes, summary.best.as_matrix()[0],
                    particles.position[shown], stamp))
        self.latencies.append((published - received, time.perf_counter() - received))

    def close(self) -> None:
        if self.latencies:
            to_belief, whole = 1e3 * np.asarray(self.latencies).T
            # Printed, not logged: at shutdown the logging context may already be gone.
            print(f"estimator: {len(whole)} updates, to the belief p50 "
                  f"{np.median(to_belief):.1f} ms, p95 {np.percentile(to_belief, 95):.1f} ms; "
                  f"with the resampling after it p50 {np.median(whole):.1f} ms, "
                  f"p95 {np.percentile(whole, 95):.1f} ms, max {whole.max():.1f} ms, "
                  f"{self.filter.rejected_count} readings rejected, "
                  f"{self.filter.dropped_count} stamps dropped, {self.sync.late_count} "
                  f"segments too late to fuse{refusals(self._outputs)}",
                  file=sys.stderr, flush=True)


def main(args=None):
    run(Estimator, args)


if __name__ == "__main__":
    main()
