"""world_sim paced by the planner's status: sim time runs at most one camera frame ahead of the
newest stamp the planner has handled, so that a decision takes no sim time (as in Table I's
lockstep runs). Here the test is the pacer, over real DDS, so that it can hold and release the
clock at will; test_batting_graph.py paces a real graph with the real planner. A pacer that is
idle without catching up (a frame lost on its way to it) lets sim time go on a frame per
grace period: with the test as the pacer, and with the real planner and no estimator."""

import time

import pytest
from planar_batting_msgs.msg import PlannerStatus
from rosgraph_msgs.msg import Clock

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.common import CLOCK_QOS, EVENT_QOS
from planar_batting_ros.nodes.planner import IDLE_STATUS_PERIOD
from planar_batting_ros.nodes.world_sim import IDLE_PACER_GRACE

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

    def repeat(stamp, idle, until, timeout):
        """Publish the pacer's status of ``stamp`` as an idle planner does; the wall time
        until ``until()`` held."""
        started = time.monotonic()
        while not until():
            assert time.monotonic() - started < timeout, (clocks[-1], ros_graph.report())
            status.publish(conversions.planner_status(stamp, 0.0, idle))
            rclpy_node.spin_until(lambda: False, timeout=IDLE_STATUS_PERIOD)
        return time.monotonic() - started

    # The frame of 53 LEAD never handled: a busy pacer's repeated statuses keep the hold...
    busy_until = time.monotonic() + 2 * IDLE_PACER_GRACE
    repeat(52 * LEAD, False, lambda: time.monotonic() > busy_until, timeout=30)
    assert clocks[-1] <= 53 * LEAD + REACHED, clocks[-1]
    # ... an idle one's let sim time go on, a frame per grace period.
    waited = repeat(52 * LEAD, True, lambda: clocks[-1] >= 55 * LEAD - REACHED, timeout=30)
    assert waited >= 2 * IDLE_PACER_GRACE, waited
    held_at(55 * LEAD, wall=2 * IDLE_PACER_GRACE)  # silent, it holds again
    status.publish(conversions.planner_status(55 * LEAD, 0.0))  # and paces as before
    held_at(56 * LEAD)
    assert ros_graph.stop() == {"world_sim": 0}, ros_graph.report()


@pytest.mark.timeout(180)
def test_an_idle_planner_without_beliefs_lets_sim_time_go_on_a_frame_at_a_time(ros_graph,
                                                                               rclpy_node):
    node = rclpy_node.node
    clocks, statuses = [], []
    node.create_subscription(Clock, "/clock",
                             lambda m: clocks.append(conversions.to_seconds(m.clock)), CLOCK_QOS)
    node.create_subscription(PlannerStatus, "planner/status", statuses.append, EVENT_QOS)
    # No estimator: no belief ever reaches the planner, as when a frame is lost on its way.
    ros_graph.start_executable("planner", ["--ros-args", "-p", "use_sim_time:=true",
                                           "-p", "strategy:=B"])
    ros_graph.start_executable("world_sim", [
        "--ros-args", "-p", "paced_by:=planner/status", "-p", "real_time_factor:=20.0",
        "-p", "wait_for_subscribers:=[/clock=2]"])
    assert rclpy_node.spin_until(lambda: clocks and clocks[-1] >= LEAD - REACHED,
                                 timeout=120), ros_graph.report()
    # Four releases, a grace period each, the first of them begun before this process saw
    # sim time at the lead (as much as 0.45 s before on a loaded machine): at least three
    # whole ones. Two frames a release, or a release after half the grace, take two.
    started = time.monotonic()
    assert rclpy_node.spin_until(lambda: clocks[-1] >= 5 * LEAD - REACHED, timeout=60), (
        clocks[-1], ros_graph.report())
    assert time.monotonic() - started >= 3 * IDLE_PACER_GRACE
    # The statuses that released the clock may still wait in this node's queue behind the
    # clock's messages (CI once found none taken yet when the clock had got there).
    assert rclpy_node.spin_until(lambda: statuses, timeout=10), ros_graph.report()
    assert all(m.idle and conversions.to_seconds(m.header.stamp) == 0.0 for m in statuses)
    codes = ros_graph.stop()
    assert codes == {"planner": 0, "world_sim": 0}, ros_graph.report()
    assert "frames gone on past an idle pacer" in ros_graph.processes["world_sim"].output()
