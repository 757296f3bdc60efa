"""The estimator node in-process: one message in, the right message out, bad data refused."""

import math

import pytest
import rclpy
from planar_batting_msgs.msg import Belief, CameraSegment
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

from planar_batting_ros.core.camera import CameraReading
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.estimator import Estimator


@pytest.fixture
def graph():
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    estimator = Estimator(context=context, parameter_overrides=[
        Parameter("particle_count", value=300), Parameter("random_seed", value=5)])
    probe = rclpy.create_node("estimator_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(estimator)
    executor.add_node(probe)
    try:
        yield estimator, probe, executor
    finally:
        executor.shutdown()
        probe.destroy_node()
        estimator.destroy_node()
        context.try_shutdown()


def test_segments_in_beliefs_out_bad_ones_counted(graph):
    estimator, probe, executor = graph
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    beliefs = []
    probe.create_subscription(Belief, "estimator/belief", beliefs.append, qos)
    segments = probe.create_publisher(CameraSegment, "camera/segment", qos)
    joints = probe.create_publisher(JointState, "joint_states", qos)

    def spin_until(predicate, timeout=20.0):
        for _ in range(int(timeout / 0.01)):
            if predicate():
                return True
            executor.spin_once(timeout_sec=0.01)
        return False

    assert spin_until(lambda: probe.count_subscribers("camera/segment") >= 1)
    for k in range(20):
        joints.publish(conversions.joint_state(0.0, 0.0, 0.005 * k))
    good = conversions.camera_segment(CameraReading(True, -0.2, -0.05), 0.02, 0.1)
    nan = conversions.camera_segment(CameraReading(True, math.nan, 0.1), 0.04, 0.1)
    nan.u_min = math.nan  # the conversion would keep it; make sure the field is NaN
    stale = conversions.camera_segment(CameraReading(True, -0.2, -0.05), 0.03, 0.1)
    after = conversions.camera_segment(CameraReading(False, math.nan, math.nan),
                                       0.08, 0.1)
    for msg in (good, nan, stale, after):
        segments.publish(msg)
    assert spin_until(lambda: len(beliefs) >= 3)
    spin_until(lambda: False, timeout=0.3)  # a belief for the stale segment would come now
    stamps = [conversions.to_seconds(b.header.stamp) for b in beliefs]
    assert stamps == pytest.approx([0.02, 0.04, 0.08])
    assert [b.rejected_measurement_count for b in beliefs] == [0, 1, 1]
    assert estimator.filter.dropped_count == 1
    for belief in beliefs:
        assert belief.particle_count == 300
        assert math.isfinite(belief.entropy) and math.isfinite(belief.best.x)
        assert sum(belief.shape_probability) == pytest.approx(1.0)
