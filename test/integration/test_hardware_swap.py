"""The hardware swap: estimator, planner and bat_controller against replayed camera segments and
a stand-in arm driver, with no world_sim and no camera node.

The bag is made here from a headless run (``run_lockstep``, bat held at 0): every camera's
``camera/<name>/segment`` at 50 Hz and ``/clock`` at 200 Hz, as world_sim and the cameras
publish them. ``replay`` plays it (its recorded /clock, ``publish_clock:=false``); the stand-in
arm (``standin_arm.py``, its own process, nothing of this package) implements only the arm
contract: ``joint_states`` at 200 Hz of the replay's clock, following ``bat/joint_command``
setpoints, or ``bat/joint_trajectory``, with 20 ms of latency and a 50 ms first-order lag.

Asserted, for both of the controller's outputs: nothing of the simulator is in the graph; the
estimator believes; the planner plans (more than HOLD, since the object is seen); every setpoint
or trajectory point the controller sends is within the joint's limits; and the stand-in arm
moves, within the limits, stamped on the replay's clock. What flows, not how fast: the graph is
stopped once all of it has been seen (the arm moved twice as far as asserted), or the replay
ends.
"""

import math
import sys
import time
from pathlib import Path

import pytest
from planar_batting_msgs.msg import BatPlan, Belief
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from planar_batting_ros.bag import BagWriter, QosProfile
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.experiments.lockstep import run_lockstep
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.camera import segment_topic

WORLD = WorldConfig()
CAMERAS = [c.name for c in WORLD.cameras]
LIMITS = WORLD.bat
PARTICLES = 504
SIM_SECONDS = 8.0
REPLAY_RATE = 0.1  # a decision of seconds on a loaded machine still comes in time
CLOCK_PERIOD = 0.005
STANDIN_ARM = Path(__file__).with_name("standin_arm.py")
DEEP = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)
EPS = 1e-9
MOVED = 0.02  # [rad] the arm has followed the controller once it moved this far


def write_segments_bag(path, seconds=SIM_SECONDS, seed=5):
    """A headless run's camera segments (every camera) and /clock, as the simulated rig's."""
    run = run_lockstep(WORLD, None, seconds, seed, command=lambda t: (0.0, 0.0))
    with BagWriter(path) as bag:
        bag.add_topic("/clock", "rosgraph_msgs/msg/Clock", [QosProfile(depth=10)])
        for name in CAMERAS:
            bag.add_topic("/" + segment_topic(name), "planar_batting_msgs/msg/CameraSegment",
                          [QosProfile(depth=100)])
        frames = iter(run.frames)
        frame = next(frames, None)
        for k in range(1, round(seconds / CLOCK_PERIOD) + 1):
            t_ns = k * round(CLOCK_PERIOD * 1e9)
            clock = Clock()
            clock.clock = conversions.to_time(t_ns / 1e9)
            bag.write("/clock", serialize_message(clock), t_ns)
            while frame is not None and round(frame.time * 1e9) <= t_ns:
                for name, reading in zip(CAMERAS, frame.readings):
                    camera = WORLD.camera(name)
                    msg = conversions.camera_segment(reading, frame.time, camera.noise_stddev,
                                                     name)
                    bag.write("/" + segment_topic(name), serialize_message(msg), t_ns)
                frame = next(frames, None)
    seen = sum(any(r.visible for r in f.readings) for f in run.frames)
    assert seen > 0.5 * len(run.frames), "the headless run hardly saw the object"
    return path


@pytest.mark.timeout(900)
@pytest.mark.parametrize("output", ["joint_state", "joint_trajectory"])
def test_graph_plans_and_commands_a_standin_arm(ros_graph, rclpy_node, tmp_path, output):
    bag = write_segments_bag(tmp_path / "segments")
    node = rclpy_node.node
    plans, beliefs, joints, commands, trajectories = [], [], [], [], []
    node.create_subscription(BatPlan, "planner/bat_plan", plans.append, DEEP)
    node.create_subscription(Belief, "estimator/belief", beliefs.append, DEEP)
    node.create_subscription(JointState, "joint_states", joints.append, DEEP)
    node.create_subscription(JointState, "bat/joint_command", commands.append, DEEP)
    node.create_subscription(JointTrajectory, "bat/joint_trajectory", trajectories.append, DEEP)

    sim = ["-p", "use_sim_time:=true"]
    ros_graph.start("standin_arm", [sys.executable, STANDIN_ARM, "--ros-args", *sim,
                                    "-p", f"angle_min:={LIMITS.angle_min}",
                                    "-p", f"angle_max:={LIMITS.angle_max}",
                                    "-p", f"velocity_limit:={LIMITS.velocity_limit}"])
    ros_graph.start_executable("estimator", ["--ros-args", *sim,
                                             "-p", f"particle_count:={PARTICLES}",
                                             "-p", "random_seed:=2"])
    ros_graph.start_executable("planner", ["--ros-args", *sim, "-p", "strategy:=A",
                                           "-p", "random_seed:=3", "-p", "lookahead:=1.5",
                                           "-p", "replan_lead:=0.0"])
    ros_graph.start_executable("bat_controller", ["--ros-args", *sim, "-p", f"output:={output}"])
    ros_graph.wait_for_nodes(["standin_arm", "estimator", "planner", "bat_controller"],
                             timeout=180)
    command_topic = "bat/joint_command" if output == "joint_state" else "bat/joint_trajectory"
    # Every reader matched before the clock starts: joint states (estimator, planner,
    # controller, this test), the controller's output (the arm, this test), beliefs, plans.
    readers = {"joint_states": 4, command_topic: 2, "planner/bat_plan": 1,
               "estimator/belief": 2, "estimator/particles": 1}
    assert rclpy_node.spin_until(lambda: all(
        node.count_subscribers(t) >= n for t, n in readers.items()) and all(
        node.count_publishers(t) >= 1 for t in readers), timeout=120), ros_graph.report()
    segments = [f"/{segment_topic(c)}" for c in CAMERAS]
    replay = ros_graph.start_executable("replay", [
        "--ros-args", "-p", f"bag:={bag}", "-p", "publish_clock:=false",
        "-p", f"rate:={REPLAY_RATE}", "-p", "wait_timeout:=120.0",
        "-p", f"wait_for_subscribers:=[/clock=4, {', '.join(segments)}]"])

    def evidence_in():
        """Beliefs, a plan beyond HOLD, the controller's output and the arm moved by it."""
        out = commands if output == "joint_state" else trajectories
        return (beliefs and out and len(joints) > 1 and any(p.mode != BatPlan.MODE_HOLD
                                                            for p in plans)
                and _moved(joints) > 2 * MOVED)

    deadline = time.monotonic() + SIM_SECONDS / REPLAY_RATE + 300
    while replay.running() and not evidence_in() and time.monotonic() < deadline:
        rclpy_node.spin_until(lambda: False, timeout=0.1)
        alive = [p for p in ros_graph.processes.values() if p.name != "replay"]
        assert all(p.running() for p in alive), ros_graph.report()
    assert replay.running() or replay.returncode == 0, ros_graph.report()
    rclpy_node.spin_until(lambda: False, timeout=2.0)  # what is still in flight
    topics = set(ros_graph.topic_names())
    codes = ros_graph.stop(sigint_timeout=20)
    assert set(codes.values()) == {0}, f"{codes}\n{ros_graph.report()}"

    # No simulator: nothing of world/* and no camera node in the graph.
    assert not [t for t in topics if t.startswith("/world/")], sorted(topics)
    assert beliefs, f"the estimator believed nothing\n{ros_graph.report()}"
    _assert_arm(joints)
    _assert_plans(plans)
    if output == "joint_state":
        _assert_setpoints(commands)
        assert not trajectories
    else:
        _assert_trajectories(trajectories)
        assert not commands
    moved = _moved(joints)
    assert moved > MOVED, f"the stand-in arm moved {moved:.4f} rad\n{ros_graph.report()}"
    print(f"\n{output}: {len(beliefs)} beliefs, {len(plans)} plans "
          f"({[p.mode for p in plans]}), {len(commands)} setpoints, {len(trajectories)} "
          f"trajectories, {len(joints)} joint states, the arm moved over {moved:.3f} rad")


def _moved(joints):
    return max(j.position[0] for j in joints) - min(j.position[0] for j in joints)


def _within(theta, rate):
    return (LIMITS.angle_min - EPS <= theta <= LIMITS.angle_max + EPS
            and abs(rate) <= LIMITS.velocity_limit + EPS)


def _assert_arm(joints):
    assert joints, "the stand-in arm published nothing"
    stamps = [conversions.to_seconds(j.header.stamp) for j in joints]
    assert stamps == sorted(stamps) and 0.0 < stamps[0] and stamps[-1] <= SIM_SECONDS + EPS
    # 200 Hz of the replay's clock; half of it is enough to show it runs on that clock.
    assert len(joints) >= 0.5 * 200 * (stamps[-1] - stamps[0])
    assert all(j.name == ["bat_joint"] and _within(j.position[0], j.velocity[0])
               for j in joints)


def _assert_plans(plans):
    assert plans, "the planner published nothing"
    assert plans[0].mode == BatPlan.MODE_HOLD  # before the first belief
    modes = {p.mode for p in plans}
    assert modes & {BatPlan.MODE_SINUSOID, BatPlan.MODE_STRIKE}, [p.mode for p in plans]


def _assert_setpoints(commands):
    assert commands, "the bat controller sent no setpoint"
    for command in commands:
        assert command.name == ["bat_joint"]
        assert _within(command.position[0], command.velocity[0]), command
        assert 0.0 < conversions.to_seconds(command.header.stamp) <= SIM_SECONDS + EPS


def _assert_trajectories(trajectories):
    assert trajectories, "the bat controller sent no trajectory"
    for trajectory in trajectories:
        assert trajectory.joint_names == ["bat_joint"] and trajectory.points
        offsets = [conversions.to_seconds(p.time_from_start) for p in trajectory.points]
        assert offsets == sorted(offsets)
        for point in trajectory.points:
            assert _within(point.positions[0], point.velocities[0]), point
            assert all(math.isfinite(v) for v in (*point.positions, *point.velocities))
