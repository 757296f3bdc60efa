"""The bat_controller node in-process: defaults, parameters, plans in and setpoints out."""

import math

import pytest
import rclpy
from planar_batting_msgs.msg import BatPlan
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from planar_batting_ros.core.config import BatConfig
from planar_batting_ros.errors import ConfigError
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.bat_controller import BatController
from planar_batting_ros.planning.plan import STRIKE
from planar_batting_ros.planning.plan import BatPlan as CorePlan

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LIMITS = BatConfig()


class Rig:
    """The node, a probe that plays the arm (and the clock), one executor."""

    def __init__(self, context, overrides=()):
        self.node = BatController(context=context, parameter_overrides=list(overrides))
        self.probe = rclpy.create_node("bat_controller_probe", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.commands = []
        self.probe.create_subscription(JointState, "bat/joint_command", self.commands.append,
                                       QOS)
        self.joints = self.probe.create_publisher(JointState, "joint_states", QOS)
        self.plans = self.probe.create_publisher(BatPlan, "planner/bat_plan", QOS)
        self.clock = self.probe.create_publisher(Clock, "/clock", QOS)
        assert self.spin_until(lambda: self.joints.get_subscription_count() >= 1
                               and self.plans.get_subscription_count() >= 1
                               and (self.probe.count_publishers("bat/joint_command")
                                    or self.probe.count_publishers("bat/joint_trajectory")))

    def spin_until(self, predicate, timeout=20.0):
        for _ in range(int(timeout / 0.005)):
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.005)
        return False

    def close(self):
        self.executor.shutdown()
        self.probe.destroy_node()
        self.node.destroy_node()


@pytest.fixture
def rig(context, request):
    rig = Rig(context, getattr(request, "param", ()))
    try:
        yield rig
    finally:
        rig.close()


def _setpoint(msg):
    assert list(msg.name) == ["bat_joint"]
    return msg.position[0], msg.velocity[0]


def _within_limits(setpoint):
    theta, rate = setpoint
    return (math.isfinite(theta) and math.isfinite(rate)
            and LIMITS.angle_min <= theta <= LIMITS.angle_max
            and abs(rate) <= LIMITS.velocity_limit)


def test_defaults(rig):
    node = rig.node
    assert node.get_parameter("rate").value == 200.0
    assert node.get_parameter("stale_after").value == 0.05
    assert node.core.config == LIMITS  # world.yaml's bat
    assert node.get_parameter("use_sim_time").value is False


@pytest.mark.parametrize("name, value, words", [
    ("rate", 10.0, "'rate' must be a number in [50.0, 2000.0], got 10.0"),
    ("stale_after", -1.0, "'stale_after' must be"),
    ("world_config", "/nonexistent/world.yaml", "cannot read world config"),
])
def test_bad_parameters_are_refused_with_one_line(context, name, value, words):
    with pytest.raises(ConfigError) as error:
        BatController(context=context, parameter_overrides=[Parameter(name, value=value)])
    assert words in str(error.value) and "\n" not in str(error.value)


def test_no_setpoint_before_a_joint_state_then_it_holds_it(rig):
    rig.spin_until(lambda: False, timeout=0.1)
    assert rig.commands == []
    rig.joints.publish(conversions.joint_state(0.2, 0.0, 0.0))
    assert rig.spin_until(lambda: len(rig.commands) >= 5)
    assert all(_setpoint(c) == pytest.approx((0.2, 0.0)) for c in rig.commands)


def test_a_strike_plan_in_strike_setpoints_out_and_a_bad_plan_is_refused(rig):
    rig.joints.publish(conversions.joint_state(-0.2, 0.0, 0.0))
    assert rig.spin_until(lambda: len(rig.commands) >= 1)
    now = rig.node.get_clock().now().nanoseconds * 1e-9
    plan = CorePlan(mode=STRIKE, strategy="C", strike_time=now + 1.0, strike_angle=0.3,
                    strike_rate=0.8, stamp=now)
    rig.plans.publish(conversions.bat_plan(plan))
    assert rig.spin_until(lambda: rig.node.plans_received == 1)
    first = len(rig.commands)
    # The arm does not move in this test, so the node plans from -0.2 at rest: it winds up
    # (moves towards theta* - v^2 / 2a) first.
    assert rig.spin_until(lambda: len(rig.commands) >= first + 20)
    wind_up = 0.3 - 0.8 ** 2 / (2 * rig.node.core.strike_config.acceleration_limit)
    angles = [_setpoint(c)[0] for c in rig.commands[first:]]
    assert angles[-1] > angles[0] and angles[-1] <= wind_up + 1e-9
    bad = conversions.bat_plan(plan)
    bad.mode = 9
    rig.plans.publish(bad)
    assert rig.spin_until(lambda: rig.node.plans_received == 2)
    assert rig.node.plans_refused == 1
    assert "unknown mode 9" in rig.node.core.warning
    count = len(rig.commands)
    assert rig.spin_until(lambda: len(rig.commands) >= count + 10)
    assert all(_within_limits(_setpoint(c)) for c in rig.commands)


@pytest.mark.parametrize("rig", [[Parameter("use_sim_time", value=True)]], indirect=True)
def test_on_sim_time_setpoints_follow_the_clock(rig):
    rig.joints.publish(conversions.joint_state(0.0, 0.0, 0.0))
    assert rig.spin_until(lambda: rig.node.joint is not None)
    rig.spin_until(lambda: False, timeout=0.2)
    assert rig.commands == []  # no /clock yet: sim time stands still at 0
    for k in range(1, 41):  # 0.2 s of sim time in 5 ms steps
        rig.clock.publish(Clock(clock=conversions.to_time(0.005 * k)))
        rig.spin_until(lambda: False, timeout=0.01)
    assert rig.spin_until(lambda: len(rig.commands) >= 10)
    stamps = [conversions.to_seconds(c.header.stamp) for c in rig.commands]
    assert all(0.0 < s <= 0.2 + 1e-9 for s in stamps)
    assert stamps == sorted(stamps)


@pytest.mark.parametrize("rig", [[Parameter("output", value="joint_trajectory")]],
                         indirect=True)
def test_trajectory_output_sends_the_plan_ahead(rig):
    from trajectory_msgs.msg import JointTrajectory
    trajectories = []
    rig.probe.create_subscription(JointTrajectory, "bat/joint_trajectory", trajectories.append,
                                  QOS)
    assert rig.spin_until(lambda: rig.probe.count_publishers("bat/joint_trajectory") >= 1)
    rig.joints.publish(conversions.joint_state(0.1, 0.0, 0.0))
    assert rig.spin_until(lambda: len(trajectories) >= 1)
    now = rig.node.get_clock().now().nanoseconds * 1e-9
    plan = CorePlan(mode=STRIKE, strike_time=now + 1.0, strike_angle=0.3, strike_rate=0.8)
    rig.plans.publish(conversions.bat_plan(plan))
    assert rig.spin_until(lambda: len(trajectories) >= 2)
    strike = trajectories[1]
    assert list(strike.joint_names) == ["bat_joint"]
    offsets = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in strike.points]
    assert offsets[0] == 0.0 and offsets[-1] == pytest.approx(2.0)
    assert all(b > a for a, b in zip(offsets, offsets[1:]))
    assert all(_within_limits((p.positions[0], p.velocities[0])) for p in strike.points)
    # At the strike time (about 1 s after the trajectory's start) it is at the target.
    start = conversions.to_seconds(strike.header.stamp)
    at_strike = min(strike.points, key=lambda p: abs(
        start + p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec - plan.strike_time))
    assert at_strike.positions[0] == pytest.approx(0.3, abs=0.02)
    assert rig.commands == []  # no setpoints on bat/joint_command with this output


def test_an_unknown_output_is_refused(context):
    with pytest.raises(ConfigError) as error:
        BatController(context=context, parameter_overrides=[Parameter("output", value="ros")])
    assert "'output' must be one of joint_state, joint_trajectory, both" in str(error.value)


@pytest.mark.parametrize("executable, assignment, message", [
    ("bat_controller", "rate:=10.0", "'rate' must be a number in [50.0, 2000.0], got 10.0"),
    ("bat_controller", "output:=ros", "'output' must be one of"),
    ("planner", "strategy:=K", "unknown strategy 'K'"),
])
def test_the_executables_refuse_a_bad_parameter_with_one_line_and_exit_2(
        ros_env, executable, assignment, message):
    import subprocess

    from planar_batting_ros import launching
    result = subprocess.run([launching.executable_path(executable), "--ros-args", "-p",
                             assignment], env=ros_env, capture_output=True, text=True,
                            timeout=120)
    errors = [line for line in result.stderr.splitlines() if "error" in line]
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert len(errors) == 1 and errors[0].startswith(f"{executable}: error: "), result.stderr
    assert message in errors[0]
