"""The planner and the bat controller bat in the real graph: world_sim, every camera, the
estimator, the planner and the bat controller as processes, on sim time, paced by the planner
(``make run``'s default).

What is asserted is what flows, not how fast (the machine may be loaded): the planner holds,
then alternates information-gain sinusoids and strikes; sim time waits for every decision (a
plan arrives before sim time has run past its stamp by more than the pacing's lead, and no
strike is decided too late); every setpoint the controller sends is within the joint's limits
and stamped on sim time; the arm is where every strike plan in force asked at its strike time;
and the object meets the bat during a planned strike.

Strategy B, the default of ``make run``, with the planner's default settings: the pacing, not a
slow clock or a shortened look-ahead, is what keeps a decision of a second or two of wall time
on a loaded machine from coming too late. The run stops once the evidence is in (a strike the
object met, its time half a second past), or after ``SIM_SECONDS``.
"""

import math
import re
import time

import pytest
from planar_batting_msgs.msg import BatPlan, WorldEvent
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.camera import segment_topic
from planar_batting_ros.planning import strike

WORLD = WorldConfig()
CAMERAS = [c.name for c in WORLD.cameras]
PARTICLES = 504  # 72 pose hypotheses of seven shapes
SIM_SECONDS = 30.0
REAL_TIME_FACTOR = 1.0  # at most: paced, the graph runs as fast as its slowest node allows
LEAD = max(1.0 / c.rate for c in WORLD.cameras)  # world_sim's pace_frames 1
STRIKE_WINDOW = 0.3  # [s] a bat impact this close to a strike's time is that strike's
ARRIVAL_SLACK = 0.05  # [s] the controller may take a plan this much later than this test
# [rad] where the arm is at a strike's time, against the plan: in lockstep it is within 2e-5
# (test/core/test_strike.py); in the graph each period a setpoint comes late costs up to
# 0.005 rad at 1 rad/s, and a starved controller on a loaded machine was seen 7 periods late.
ARM_TOLERANCE = 0.05


def _start_graph(ros_graph):
    ros_graph.start_executable("estimator", [
        "--ros-args", "-p", "use_sim_time:=true", "-p", f"particle_count:={PARTICLES}",
        "-p", "random_seed:=2"])
    for camera in CAMERAS:
        ros_graph.start_executable("camera", ["--ros-args", "-r", f"__node:=camera_{camera}",
                                              "-p", f"camera_name:={camera}"],
                                   name=f"camera_{camera}")
    ros_graph.start_executable("planner", [
        "--ros-args", "-p", "use_sim_time:=true", "-p", "strategy:=B", "-p", "random_seed:=3"])
    ros_graph.start_executable("bat_controller", ["--ros-args", "-p", "use_sim_time:=true"])
    ros_graph.wait_for_nodes(["estimator", "planner", "bat_controller"]
                             + [f"camera_{c}" for c in CAMERAS], timeout=120)


@pytest.mark.timeout(600)
def test_planner_and_controller_bat_in_the_graph(ros_graph, rclpy_node):
    node = rclpy_node.node
    deep = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)
    plans, commands, joints, events = [], [], [], []
    arrivals = []  # sim time (the newest joint state's) at which each plan arrived here

    def on_plan(msg):
        plans.append(msg)
        arrivals.append(conversions.to_seconds(joints[-1].header.stamp) if joints else 0.0)

    subscriptions = [node.create_subscription(BatPlan, "planner/bat_plan", on_plan, deep),
                     node.create_subscription(JointState, "bat/joint_command", commands.append,
                                              deep)]
    node.create_subscription(JointState, "joint_states", joints.append, deep)
    node.create_subscription(WorldEvent, "world/events", events.append, deep)
    _start_graph(ros_graph)
    # Every reader must be there before sim time starts (world_sim checks its own topics'
    # matches itself); ours of the running nodes' topics matched to their publishers.
    readers = {"estimator/belief": 1, "estimator/particles": 1, "planner/bat_plan": 2,
               "world/object_state": len(CAMERAS), "joint_states": 3,
               **{segment_topic(c): 1 for c in CAMERAS}}
    assert rclpy_node.spin_until(lambda: all(
        node.count_subscribers(t) >= n for t, n in readers.items()) and all(
        s.get_publisher_count() >= 1 for s in subscriptions), timeout=120), ros_graph.report()
    ros_graph.start_executable("world_sim", [
        "--ros-args", "-p", "random_seed:=4", "-p", "paced_by:=planner/status",
        "-p", f"duration:={SIM_SECONDS}", "-p", f"real_time_factor:={REAL_TIME_FACTOR}",
        "-p", "wait_for_subscribers:="
              f"[world/object_state={len(CAMERAS)}, joint_states=4, world/events]"])

    def sim_time():
        return conversions.to_seconds(joints[-1].header.stamp) if joints else 0.0

    def met_strikes():
        strikes = [conversions.plan_from_message(p) for p in plans
                   if p.mode == BatPlan.MODE_STRIKE]
        bat_impacts = [conversions.to_seconds(e.header.stamp) for e in events
                       if e.kind == WorldEvent.KIND_IMPACT_BAT]
        return strikes, bat_impacts, [s for s in strikes if any(
            abs(t - s.strike_time) <= STRIKE_WINDOW for t in bat_impacts)]

    def done():
        met = met_strikes()[2]
        return sim_time() >= SIM_SECONDS - 0.01 or (
            met and sim_time() >= met[0].strike_time + 0.5)

    deadline = time.monotonic() + SIM_SECONDS / REAL_TIME_FACTOR + 240
    while not done() and time.monotonic() < deadline:
        rclpy_node.spin_until(lambda: False, timeout=0.1)
        ros_graph.raise_if_any_died()
    assert done(), ros_graph.report()
    rclpy_node.spin_until(lambda: False, timeout=2.0)  # the last plans and commands
    codes = ros_graph.stop(sigint_timeout=20)
    assert set(codes.values()) == {0}, (codes, ros_graph.report())

    end = sim_time()
    _assert_plans(plans)
    # Sim time waited for each decision: none arrived after sim time had run on by more than
    # the lead (this test's own view of sim time can only lag), and none came too late.
    waited = [a - conversions.to_seconds(p.header.stamp) for p, a in zip(plans[1:], arrivals[1:])]
    assert max(waited) <= LEAD + 1e-6, (waited, ros_graph.report())
    late = re.findall(r", (\d+) strikes decided too late", ros_graph.processes["planner"].output())
    assert late == ["0"], ros_graph.report()
    _assert_commands(commands, end)
    strikes, bat_impacts, met = met_strikes()
    followed = _assert_the_arm_struck(plans, arrivals, joints, end, ros_graph)
    assert met, (f"no bat impact within {STRIKE_WINDOW} s of a planned strike: strikes at "
                 f"{[round(s.strike_time, 2) for s in strikes]}, bat impacts at "
                 f"{[round(t, 2) for t in bat_impacts]}\n{ros_graph.report()}")
    # What happened, for whoever reads the log (pytest -s).
    print(f"\n{len(plans)} plans ({len(strikes)} strikes), {len(commands)} setpoints, bat "
          f"impacts at {[round(t, 2) for t in bat_impacts]}, strikes at "
          f"{[round(s.strike_time, 2) for s in strikes]}, {len(met)} met; arm's angle error at "
          f"the strikes in force and reachable on arrival {[round(e, 4) for e in followed]} rad")


def _assert_plans(plans):
    assert plans, "the planner published nothing"
    assert plans[0].mode == BatPlan.MODE_HOLD  # no belief yet
    assert {p.strategy for p in plans} == {"B"}
    modes = [p.mode for p in plans]
    assert BatPlan.MODE_SINUSOID in modes and BatPlan.MODE_STRIKE in modes, modes
    for plan in plans[1:]:
        assert plan.planning_time > 0.0 and math.isfinite(plan.planning_time)


def _assert_commands(commands, end):
    limits = WORLD.bat
    assert commands, "the bat controller sent nothing"
    stamps = [conversions.to_seconds(c.header.stamp) for c in commands]
    assert stamps == sorted(stamps) and stamps[-1] <= end + 0.5  # sim time
    # 200 Hz of sim time; a quarter of that is enough to show the timer runs on it.
    assert len(commands) >= 0.25 * 200 * end
    for command in commands:
        theta, rate = command.position[0], command.velocity[0]
        assert limits.angle_min <= theta <= limits.angle_max
        assert abs(rate) <= limits.velocity_limit


def _joint_at(joints, when):
    return min(joints, key=lambda j: abs(conversions.to_seconds(j.header.stamp) - when))


def _assert_the_arm_struck(plans, arrivals, joints, end, ros_graph):
    """Every strike plan in force at its strike time (not replaced before it) that the arm
    could still reach when it arrived found the arm at its angle then; returns the errors."""
    plan_times = sorted(conversions.to_seconds(p.header.stamp) for p in plans)
    limits = strike.planning_limits(WORLD.bat)
    followed = []
    for msg, arrival in zip(plans, arrivals):
        if msg.mode != BatPlan.MODE_STRIKE:
            continue
        plan = conversions.plan_from_message(msg)
        replaced = [t for t in plan_times if plan.stamp < t <= plan.strike_time]
        if replaced or plan.strike_time > end:
            continue
        taken = _joint_at(joints, arrival + ARRIVAL_SLACK)
        start = conversions.to_seconds(taken.header.stamp)
        if not strike.is_feasible(limits, start, taken.position[0], taken.velocity[0],
                                  plan.strike_time, plan.strike_angle, plan.strike_rate):
            continue
        joint = _joint_at(joints, plan.strike_time)
        followed.append(abs(joint.position[0] - plan.strike_angle))
    assert followed, f"no strike in force at its time could be reached when it arrived\n" \
                     f"{ros_graph.report()}"
    assert all(error <= ARM_TOLERANCE for error in followed), (followed, ros_graph.report())
    return followed
