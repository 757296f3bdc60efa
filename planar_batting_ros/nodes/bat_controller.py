"""bat_controller: ``planner/bat_plan`` + ``joint_states`` -> ``bat/joint_command``.

Every ``1 / rate`` seconds of the node's clock (sim time when ``use_sim_time`` is true: an
rclpy timer on the node's clock fires on /clock's time) it publishes one setpoint on
``bat/joint_command``: sensor_msgs/JointState, joint ``bat_joint``, position [rad] and velocity
[rad/s], stamped with the clock's time. The setpoints come from a core
:class:`~planar_batting_ros.planning.controller.BatController`: HOLD brakes to rest and holds,
SINUSOID follows Eq. (10) until its end, STRIKE reaches the plan's (angle, rate) at its strike
time and brakes. Whatever the plan (malformed, stale, out of range, NaN, unknown mode), the
setpoints stay within the world's joint limits (``world_config``'s ``bat`` section); a refused
or changed plan is logged once, as a warning, and the bat holds.

With ``output`` ``joint_trajectory`` (or ``both``) it publishes, instead of (or next to) the
setpoints, trajectory_msgs/JointTrajectory on ``bat/joint_trajectory`` for a ros2_control
joint_trajectory_controller: the plan's setpoints from now over ``trajectory_horizon`` seconds,
a point every ``trajectory_step``, stamped now (when the trajectory starts); sent when a plan
is taken and again every half horizon, so that a new one always replaces the old before it
runs out.

Before the first ``joint_states`` message it publishes nothing: there is no state to hold. A
plan that arrives before it waits for it. When sim time jumps back (the joint states' stamps,
:class:`~planar_batting_ros.nodes.common.TimeJumps`) the plan is dropped and the bat holds
until the next plan; a plan stamped more than ``JUMP_BACK`` after the node's clock was made
before the jump, and is refused.

QoS: plans, commands and trajectories are events (``EVENT_QOS``), joint states a sensor stream.
"""

from __future__ import annotations

import sys

from planar_batting_msgs.msg import BatPlan
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from planar_batting_ros.core.config import load_world_config
from planar_batting_ros.errors import ConfigError
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.common import (
    EVENT_QOS,
    JUMP_BACK,
    SENSOR_QOS,
    TimeJumps,
    declare,
    default_config_path,
    refusals,
    run,
    tolerant_publisher,
)
from planar_batting_ros.planning.controller import BatController as ControllerCore

OUTPUTS = ("joint_state", "joint_trajectory", "both")


class BatController(Node):
    NODE_NAME = "bat_controller"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        path = declare(self, "world_config", default_config_path("world.yaml"),
                       "path of the world YAML (its bat section: the joint's limits)",
                       read_only=True)
        rate = declare(self, "rate", 200.0, "setpoints per second of the node's clock [Hz]",
                       low=50.0, high=2000.0, read_only=True)
        stale_after = declare(self, "stale_after", 0.05,
                              "how late a strike may arrive and still be taken as due now [s]",
                              low=0.0, high=10.0)
        self.output = declare(self, "output", "joint_state",
                              f"what to publish: {', '.join(OUTPUTS)} (bat/joint_command, "
                              f"bat/joint_trajectory, both)", read_only=True)
        if self.output not in OUTPUTS:
            raise ConfigError(f"parameter 'output' must be one of {', '.join(OUTPUTS)}, "
                              f"got {self.output!r}")
        self.trajectory_horizon = declare(self, "trajectory_horizon", 2.0,
                                          "span of each joint trajectory [s]", low=0.05,
                                          high=60.0, read_only=True)
        self.trajectory_step = declare(self, "trajectory_step", 0.02,
                                       "time between a joint trajectory's points [s]",
                                       low=0.001, high=1.0, read_only=True)
        world = load_world_config(path)
        self.period = 1.0 / rate
        self.core = ControllerCore(world.bat, stale_after=stale_after, period=self.period)
        self.joint: tuple[float, float] | None = None
        self.pending_plan = None
        self.plans_received = self.plans_refused = self.commands_sent = 0
        self.command_pub = self.trajectory_pub = None
        if self.output in ("joint_state", "both"):
            self.command_pub = tolerant_publisher(self, JointState, "bat/joint_command", EVENT_QOS)
        if self.output in ("joint_trajectory", "both"):
            self.trajectory_pub = tolerant_publisher(self, JointTrajectory,
                                                     "bat/joint_trajectory", EVENT_QOS)
        self.next_trajectory = None  # when the next trajectory is due [s]; None: at once
        self.jumps = TimeJumps()
        self.create_subscription(BatPlan, "planner/bat_plan", self._on_plan, EVENT_QOS)
        self.create_subscription(JointState, "joint_states", self._on_joint, SENSOR_QOS)
        # On the node's clock: with use_sim_time it fires on /clock's time.
        self.timer = self.create_timer(self.period, self._on_tick)
        self.get_logger().info(f"bat_controller: {rate:g} Hz, output {self.output}, "
                               f"limits from {path}")

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_joint(self, msg: JointState) -> None:
        joint = conversions.bat_joint(msg)
        if joint is None:
            return
        stamp = conversions.to_seconds(msg.header.stamp)
        newest = self.jumps.went_back("joint_states", stamp)
        if newest is not None:
            self.get_logger().warning(f"bat_controller: sim time went back from {newest:.3f} s "
                                      f"to {stamp:.3f} s: dropping the plan, holding")
            self.core.reset()
            self.pending_plan, self.next_trajectory = None, None
        self.joint = joint
        if self.pending_plan is not None:
            plan, self.pending_plan = self.pending_plan, None
            self._take(plan)

    def _on_plan(self, msg: BatPlan) -> None:
        self.plans_received += 1
        plan = conversions.plan_from_message(msg)
        if self.joint is None:
            self.pending_plan = plan  # taken with the first joint state
            return
        self._take(plan)

    def _take(self, plan) -> None:
        now = self._now()
        if plan.stamp > now + JUMP_BACK:
            self.plans_refused += 1
            self.get_logger().warning(f"bat_controller: ignored a plan made at {plan.stamp:.3f} "
                                      f"s, after the clock's {now:.3f} s (before sim time went "
                                      f"back)")
            return
        warning = self.core.set_plan(plan, now, *self.joint)
        if warning is not None:
            self.plans_refused += warning.startswith("refused")
            self.get_logger().warning(f"bat_controller: {warning}")
        self.next_trajectory = None  # the new plan's trajectory goes out at the next tick

    def _on_tick(self) -> None:
        if self.joint is None:
            return
        now = self._now()
        theta, rate = self.core.command(now, *self.joint)
        if self.command_pub is not None:
            self.command_pub.publish(conversions.joint_state(theta, rate, now))
        if self.trajectory_pub is not None and (self.next_trajectory is None
                                                or now >= self.next_trajectory):
            self.next_trajectory = now + 0.5 * self.trajectory_horizon
            self.trajectory_pub.publish(conversions.joint_trajectory(
                *self.core.preview(now, self.trajectory_horizon, self.trajectory_step), now))
        self.commands_sent += 1

    def close(self) -> None:
        # Printed, not logged: at shutdown the logging context may already be gone.
        print(f"bat_controller: {self.commands_sent} setpoints, {self.plans_received} plans, "
              f"{self.plans_refused} refused"
              f"{refusals(p for p in (self.command_pub, self.trajectory_pub) if p)}",
              file=sys.stderr, flush=True)


def main(args=None):
    run(BatController, args)


if __name__ == "__main__":
    main()
