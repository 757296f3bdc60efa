"""world_sim paced by the planner's status: sim time runs at most one camera frame ahead of the
newest stamp the planner has handled, so that a decision takes no sim time (as in Table I's
lockstep runs). Here the test is the pacer, over real DDS, so that it can hold and release the
clock at will; test_batting_graph.py paces a real graph with the real planner."""

import time

import pytest
from planar_batting_msgs.msg import PlannerStatus
from rosgraph_msgs.msg import Clock

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.common import CLOCK_QOS, EVENT_QOS

WORLD = WorldConfig()
LEAD = max(1.0 / c.rate for c in WORLD.cameras)  # pace_frames 1: one frame of the slowest
REACHED = 1e-6  # [s] rounding of sim time's sum of physics periods


@pytest.mark.timeout(180)
def test_paced_sim_time_waits_for_the_planner_and_ignores_another_runs_stamps(ros_graph,
                                                                             rclpy_node):
    node = rclpy_node.node
    clocks = []
    node.create_subscription(Clock, "/clock",
                             lambda m: clocks.append(conversions.to_seconds(m.clock)), CLOCK_QOS)
    status = node.create_publisher(PlannerStatus, "planner/status", EVENT_QOS)
    # Twenty times real time unpaced: any hold below is the pacing's, not the wall clock's.
    ros_graph.start_executable("world_sim", [
        "--ros-args", "-p", "paced_by:=planner/status", "-p", "real_time_factor:=20.0",
        "-p", "wait_for_subscribers:=[/clock]"])
    assert rclpy_node.spin_until(lambda: status.get_subscription_count() >= 1 and clocks,
                                 timeout=120), ros_graph.report()

    def held_at(expected, wall=1.0):
        """Sim time reaches ``expected`` and stays there for ``wall`` seconds."""
        assert rclpy_node.spin_until(lambda: clocks[-1] >= expected - REACHED, timeout=30), (
            clocks[-1], expected, ros_graph.report())
        rclpy_node.spin_until(lambda: False, timeout=wall)
        assert clocks[-1] <= expected + REACHED, (clocks[-1], expected)

    held_at(LEAD)  # nothing handled yet: one frame past the start
    status.publish(conversions.planner_status(0.5, 0.0))  # a stamp it has not reached yet
    held_at(LEAD)
    status.publish(conversions.planner_status(LEAD, 0.0))
    held_at(2 * LEAD)
    status.publish(conversions.planner_status(2 * LEAD, 0.0))
    held_at(3 * LEAD)
    started, before = time.monotonic(), clocks[-1]
    for k in range(3, 53):  # fifty frames handled as fast as they come
        status.publish(conversions.planner_status(k * LEAD, 0.0))
        assert rclpy_node.spin_until(lambda: clocks[-1] >= (k + 1) * LEAD - REACHED,
                                     timeout=30), ros_graph.report()
    assert clocks[-1] - before >= 49 * LEAD, (before, clocks[-1])
    print(f"\n50 paced frames in {time.monotonic() - started:.2f} s of wall time")
    assert ros_graph.stop() == {"world_sim": 0}, ros_graph.report()
