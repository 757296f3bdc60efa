"""The planner node in-process: defaults, parameters, beliefs and particles in, plans out."""

import math

import numpy as np
import pytest
import rclpy
from planar_batting_msgs.msg import BatPlan, Belief, ParticleSet
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from planar_batting_ros.core.estimator import Belief as CoreBelief
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.errors import ConfigError
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.planner import Planner

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


class Graph:
    def __init__(self, context, strategy):
        self.node = Planner(context=context, parameter_overrides=[
            Parameter("strategy", value=strategy), Parameter("random_seed", value=3)])
        self.probe = rclpy.create_node("planner_probe", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.plans = []
        self.probe.create_subscription(BatPlan, "planner/bat_plan", self.plans.append, QOS)
        self.joints = self.probe.create_publisher(JointState, "joint_states", QOS)
        self.beliefs = self.probe.create_publisher(Belief, "estimator/belief", QOS)
        self.particles = self.probe.create_publisher(ParticleSet, "estimator/particles", QOS)
        assert self.spin_until(lambda: self.particles.get_subscription_count() >= 1
                               and self.joints.get_subscription_count() >= 1
                               and self.probe.count_publishers("planner/bat_plan") >= 1)

    def spin_until(self, predicate, timeout=30.0):
        for _ in range(int(timeout / 0.01)):
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return False

    def close(self):
        self.executor.shutdown()
        self.node.close()
        self.probe.destroy_node()
        self.node.destroy_node()


@pytest.fixture
def graph(context, request):
    graph = Graph(context, request.param)
    try:
        yield graph
    finally:
        graph.close()


@pytest.mark.parametrize("graph", ["C"], indirect=True)
def test_defaults_and_hold_until_the_first_belief(graph):
    node = graph.node
    assert node.get_parameter("strategy").value == "C"
    assert node.core.strategy.name == "C" and node.core.needs_filter
    assert node.get_parameter("amplitude").value == pytest.approx(math.pi / 6)
    graph.joints.publish(conversions.joint_state(0.0, 0.0, 0.5))
    graph.joints.publish(conversions.joint_state(0.0, 0.0, 0.505))
    assert graph.spin_until(lambda: len(graph.plans) >= 1)
    graph.spin_until(lambda: False, timeout=0.2)
    assert len(graph.plans) == 1  # HOLD once, not per joint state
    hold = graph.plans[0]
    assert hold.mode == BatPlan.MODE_HOLD and hold.strategy == "C"


@pytest.mark.parametrize("graph", ["E"], indirect=True)
def test_open_loop_publishes_its_one_sinusoid(graph):
    graph.joints.publish(conversions.joint_state(0.0, 0.0, 0.0))
    assert graph.spin_until(lambda: len(graph.plans) >= 1)
    plan = conversions.plan_from_message(graph.plans[0])
    assert plan.mode == "sinusoid" and plan.strategy == "E"
    assert plan.frequency == pytest.approx(0.2) and plan.amplitude == pytest.approx(math.pi / 6)
    assert plan.start_time == 0.0 and plan.end_time == math.inf


@pytest.mark.parametrize("name, value, words", [
    ("strategy", "K", "unknown strategy 'K'"),
    ("lookahead", -1.0, "planner.lookahead"),
    ("random_seed", -2, "'random_seed' must be an integer in [-1, 2147483647]"),
])
def test_bad_parameters_are_refused_with_one_line(context, name, value, words):
    with pytest.raises(ConfigError) as error:
        Planner(context=context, parameter_overrides=[Parameter(name, value=value)]).close()
    assert words in str(error.value) and "\n" not in str(error.value)


def _particles_and_belief(stamp, poses=28, seed=0):
    """A particle set about an object falling towards the bat, and its belief; laid out as the
    filter's: every pose hypothesis with each of the 7 shapes (row = pose * 7 + shape)."""
    rng = np.random.default_rng(seed)
    pose_rows = np.column_stack([rng.normal(4.0, 0.05, poses), rng.normal(2.5, 0.05, poses),
                                 rng.uniform(-math.pi, math.pi, poses),
                                 rng.normal(0.0, 0.02, poses), rng.normal(-0.5, 0.02, poses),
                                 np.zeros(poses)])
    rows = np.column_stack([np.repeat(pose_rows, 7, axis=0), np.tile(np.arange(7), poses)])
    count = len(rows)
    weights = np.full(count, 1.0 / count)
    particles = BodyState.from_matrix(rows)
    summary = CoreBelief(stamp=stamp, best=BodyState.from_matrix(rows[0]), mean=rows.mean(0),
                         position_covariance=np.cov(rows[:, :2].T), entropy=-3.0,
                         shape_probability=np.eye(7)[0], effective_sample_size=count,
                         particle_count=count, rejected_count=0, dropped_count=0)
    return (conversions.particle_set(particles, weights, stamp),
            conversions.belief(summary, stamp))


@pytest.mark.parametrize("graph", ["C"], indirect=True)
def test_a_belief_and_its_particles_in_a_timed_plan_out(graph):
    graph.joints.publish(conversions.joint_state(0.0, 0.0, 1.0))
    assert graph.spin_until(lambda: len(graph.plans) >= 1)  # the HOLD
    particles, belief = _particles_and_belief(1.0)
    graph.beliefs.publish(belief)  # either order: the node pairs them by stamp
    graph.particles.publish(particles)
    assert graph.spin_until(lambda: len(graph.plans) >= 2, timeout=120.0)
    plan = conversions.plan_from_message(graph.plans[1])
    assert plan.mode in ("sinusoid", "strike") and plan.strategy == "C"
    assert plan.stamp == pytest.approx(1.0)
    assert plan.planning_time > 0.0
    assert graph.node.planning_times[-1] == plan.planning_time


@pytest.mark.parametrize("graph", ["C"], indirect=True)
def test_a_strike_decided_after_its_time_is_not_published(graph):
    from planar_batting_ros.planning.plan import BatPlan as CorePlan
    now = graph.node.get_clock().now().nanoseconds * 1e-9
    late = CorePlan(mode="strike", strategy="C", strike_time=now - 0.1, strike_angle=0.1,
                    strike_rate=0.5, planning_time=0.8, stamp=now - 0.9)
    graph.node._publish(late, now - 0.9)
    graph.node._publish(late, now - 0.9)  # the same decision again: one warning
    in_time = CorePlan(mode="strike", strategy="C", strike_time=now + 5.0, strike_angle=0.1,
                       strike_rate=0.5, planning_time=0.1, stamp=now)
    graph.node._publish(in_time, now)
    assert graph.spin_until(lambda: len(graph.plans) >= 1)
    graph.spin_until(lambda: False, timeout=0.2)
    assert graph.node.late_decisions == 1
    assert [conversions.plan_from_message(p).strike_time for p in graph.plans] == \
        pytest.approx([now + 5.0])
