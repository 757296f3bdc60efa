"""The estimator node in-process: segments of every camera in, fused beliefs out; bad data
refused; the belief does not depend on the order in which the segments arrive; a camera that
goes silent costs its information, not the belief."""

import math

import numpy as np
import pytest
import rclpy
from planar_batting_msgs.msg import Belief, CameraSegment
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.camera import segment_topic
from planar_batting_ros.nodes.estimator import Estimator

WORLD = WorldConfig()
CAMERAS = [c.name for c in WORLD.cameras]
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
PERIOD = 1.0 / WORLD.cameras[0].rate


class Graph:
    """An estimator and a probe node on one executor in a private context."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.estimator = Estimator(context=self.context, parameter_overrides=[
            Parameter("particle_count", value=350), Parameter("random_seed", value=5)])
        self.probe = rclpy.create_node("estimator_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.estimator)
        self.executor.add_node(self.probe)
        self.beliefs = []
        self.probe.create_subscription(Belief, "estimator/belief", self.beliefs.append, QOS)
        self.segments = {name: self.probe.create_publisher(CameraSegment, segment_topic(name),
                                                           QOS) for name in CAMERAS}
        self.joints = self.probe.create_publisher(JointState, "joint_states", QOS)
        assert self.spin_until(lambda: all(
            self.probe.count_subscribers(segment_topic(n)) >= 1 for n in CAMERAS)
            and self.probe.count_subscribers("joint_states") >= 1)

    def spin_until(self, predicate, timeout=30.0):
        for _ in range(int(timeout / 0.01)):
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return False

    def close(self):
        self.executor.shutdown()
        self.probe.destroy_node()
        self.estimator.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def graph():
    """Makes graphs one at a time: making one closes the last (in one domain, two estimators
    would both hear each probe)."""
    made = []

    def make():
        if made:
            made.pop().close()
        made.append(Graph())
        return made[-1]

    yield make
    for g in made:
        g.close()


def flight_segments(frames):
    """Noise-free segments of both cameras of an object in flight, frame by frame."""
    shapes = ShapeCatalog(density=WORLD.density)
    out = []
    for k in range(1, frames + 1):
        t = k * PERIOD
        body = BodyState.from_arrays(3.0 + 0.2 * t, 5.0 - 0.5 * t * t, 0.3 + 0.5 * t, 0.2,
                                     -t, 0.5, 2)
        readings = {}
        for camera in WORLD.cameras:
            images = camera_model.project(shapes, body, camera)
            readings[camera.name] = camera_model.CameraReading(True, float(images[0][0]),
                                                               float(images[1][0]))
        out.append((t, readings))
    return out


def publish_joints(g, until, since=0.0):
    """The bat swinging (stamps in [since, until], every 5 ms)."""
    for k in range(math.ceil(since / 0.005 - 1e-9), int(until / 0.005 + 1e-9) + 1):
        t = 0.005 * k
        g.joints.publish(conversions.joint_state(0.4 + 0.3 * math.sin(2 * t),
                                                 0.6 * math.cos(2 * t), t))


def test_segments_in_beliefs_out_bad_ones_counted(graph):
    g = graph()
    publish_joints(g, 0.2)
    good, nan, stale, after = ((0.02, CameraReading(True, -0.2, -0.05)),
                               (0.04, CameraReading(True, math.nan, 0.1)),
                               (0.03, CameraReading(True, -0.2, -0.05)),
                               (0.08, CameraReading(False, math.nan, math.nan)))
    for stamp, reading in (good, nan, stale, after):
        for name in CAMERAS:
            g.segments[name].publish(conversions.camera_segment(reading, stamp, 0.01, name))
    assert g.spin_until(lambda: len(g.beliefs) >= 3)
    g.spin_until(lambda: False, timeout=0.3)  # a belief for the stale stamp would come now
    stamps = [conversions.to_seconds(b.header.stamp) for b in g.beliefs]
    assert stamps == pytest.approx([0.02, 0.04, 0.08])
    # The NaN reading of each camera is rejected; the stale stamp's segments are too late.
    assert [b.rejected_measurement_count for b in g.beliefs] == [0, 2, 2]
    assert g.estimator.sync.late_count == len(CAMERAS)
    for belief in g.beliefs:
        assert belief.particle_count == 350 // 7 * 7
        assert math.isfinite(belief.entropy) and math.isfinite(belief.best.x)
        assert sum(belief.shape_probability) == pytest.approx(1.0)


CameraReading = camera_model.CameraReading


def run_segments(g, frames, order, expected=None):
    """Publish each frame's segments in the cameras' ``order(k)``; the contents of the
    ``expected`` beliefs (default one a frame)."""
    publish_joints(g, frames[-1][0] + 0.05)
    for k, (t, readings) in enumerate(frames):
        for name in order(k):
            g.segments[name].publish(conversions.camera_segment(readings[name], t, 0.01,
                                                                name))
    expected = len(frames) if expected is None else expected
    assert g.spin_until(lambda: len(g.beliefs) >= expected)
    return [(conversions.to_seconds(b.header.stamp), b.best.x, b.best.y, b.entropy,
             tuple(b.shape_probability)) for b in g.beliefs]


def test_the_belief_does_not_depend_on_the_order_segments_arrive_in(graph):
    frames = flight_segments(12)
    rng = np.random.default_rng(0)
    orders = [list(rng.permutation(CAMERAS)) for _ in frames]
    forwards = run_segments(graph(), frames, lambda k: CAMERAS)
    shuffled = run_segments(graph(), frames, lambda k: orders[k])
    assert any(order != CAMERAS for order in orders)
    assert forwards == shuffled
    # And the fusion uses both cameras: one camera alone gives other beliefs (the newest
    # stamp stays pending until its deadline).
    alone = run_segments(graph(), frames, lambda k: CAMERAS[:1], len(frames) - 1)
    assert [a[0] for a in alone] == [f[0] for f in forwards[:-1]]
    assert alone != forwards[:-1]


def test_the_belief_waits_for_the_joint_states_of_its_instant(graph):
    """Segments that come before the joint states of their instant are fused once those are
    in: the beliefs are those of joint states that came first (the bat is never
    extrapolated, so a replay gives the run's beliefs whatever the arrival order)."""
    frames = flight_segments(10)
    first = run_segments(graph(), frames, lambda k: CAMERAS)
    g = graph()
    for k, (t, readings) in enumerate(frames):
        for name in CAMERAS:
            g.segments[name].publish(conversions.camera_segment(readings[name], t, 0.01,
                                                                name))
        g.spin_until(lambda: False, timeout=0.05)  # the segments are taken first
        publish_joints(g, t, since=frames[k - 1][0] + 1e-3 if k else 0.0)
    publish_joints(g, frames[-1][0] + 0.05, since=frames[-1][0] + 1e-3)
    assert g.spin_until(lambda: len(g.beliefs) >= len(frames))
    late = [(conversions.to_seconds(b.header.stamp), b.best.x, b.best.y, b.entropy,
             tuple(b.shape_probability)) for b in g.beliefs]
    assert late == first


def test_a_camera_that_goes_silent_costs_latency_not_beliefs(graph):
    g = graph()
    frames = flight_segments(20)
    publish_joints(g, 0.5)
    for k, (t, readings) in enumerate(frames):
        names = CAMERAS if k < 10 else CAMERAS[:1]  # the second camera stops after 10 frames
        for name in names:
            g.segments[name].publish(conversions.camera_segment(readings[name], t, 0.01,
                                                                name))
    # Every frame but the newest is fused: a silent camera's stamp is released by the next
    # frame of the other (past the deadline), so the belief lags by a frame and never stalls.
    assert g.spin_until(lambda: len(g.beliefs) >= len(frames) - 1)
    stamps = [conversions.to_seconds(b.header.stamp) for b in g.beliefs]
    assert stamps == pytest.approx([t for t, _ in frames[:-1]])
    assert all(math.isfinite(b.best.x) for b in g.beliefs)
