"""The simulated rig as a graph: world_sim and camera as real processes over DDS.

The test commands the bat for several seconds of sim time, then checks, from what the nodes
published, that the joint follows within its limits, that the object's trajectory is exact
flight between events and obeys the impact law at wall and bat impacts, and that every camera
segment is the projection of the object state with the same stamp.
"""

import math
import time

import numpy as np
import pytest
import yaml
from planar_batting_msgs.msg import CameraSegment, ObjectState, WorldEvent
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.config import load_world_config
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.camera import segment_topic
from planar_batting_ros.nodes.common import EVENT_QOS

SIM_SECONDS = 7.0


@pytest.fixture
def world_file(tmp_path):
    """The default world, served next to the left wall so both kinds of impact come soon."""
    path = tmp_path / "world.yaml"
    path.write_text(yaml.safe_dump({"serve": {"x_range": [0.3, 0.6], "y_range": [1.6, 2.2]}}))
    return path


class Recorder:
    """Everything the rig publishes; deep queues so a slow test process loses nothing."""

    def __init__(self, node, cameras):
        self.joints, self.states, self.events = [], [], []
        self.segments = {name: [] for name in cameras}
        deep = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(JointState, "joint_states", self.joints.append, deep)
        node.create_subscription(ObjectState, "world/object_state", self.states.append, deep)
        node.create_subscription(WorldEvent, "world/events", self.events.append, deep)
        self.segment_subscriptions = [node.create_subscription(
            CameraSegment, segment_topic(name), self.segments[name].append, deep)
            for name in cameras]

    def sim_time(self):
        return conversions.to_seconds(self.joints[-1].header.stamp) if self.joints else 0.0


def command_at(t):
    """Beyond the upper limit for 1.5 s, then a sinusoid inside the limits."""
    if t < 1.5:
        return 1.0, 0.0
    return 0.4 * math.sin(2.0 * (t - 1.5)), 0.8 * math.cos(2.0 * (t - 1.5))


def run_graph(ros_graph, rclpy_node, world_file):
    cameras = [c.name for c in load_world_config(world_file).cameras]
    recorder = Recorder(rclpy_node.node, cameras)
    commands = rclpy_node.node.create_publisher(JointState, "bat/joint_command", EVENT_QOS)
    for name in cameras:
        ros_graph.start_executable("camera", [
            "--ros-args", "-r", f"__node:=camera_{name}", "-p", f"world_config:={world_file}",
            "-p", f"camera_name:={name}", "-p", "noise_stddev:=0.0"], name=f"camera_{name}")
    # world_sim waits for subscribers, but any one will do: make sure the cameras' are there,
    # and that this node's segment subscriptions are matched to the cameras (a segment written
    # before the match is lost).
    assert rclpy_node.spin_until(
        lambda: rclpy_node.node.count_subscribers("world/object_state") >= 1 + len(cameras)
        and all(s.get_publisher_count() >= 1 for s in recorder.segment_subscriptions),
        timeout=60), ros_graph.report()
    ros_graph.start_executable("world_sim", [
        "--ros-args", "-p", f"world_config:={world_file}", "-p", "random_seed:=5",
        "-p", "impact_noise:=false", "-p", "real_time_factor:=0.5",
        "-p", "wait_for_subscribers:=[world/events, joint_states, "
              f"world/object_state={1 + len(cameras)}]",
        "-p", f"duration:={SIM_SECONDS}"])
    deadline = time.monotonic() + 60.0
    while recorder.sim_time() < SIM_SECONDS - 0.01 and time.monotonic() < deadline:
        t = recorder.sim_time()
        commands.publish(conversions.joint_state(*command_at(t), t))
        rclpy_node.spin_until(lambda: False, timeout=0.01)
        ros_graph.raise_if_any_died()
    rclpy_node.spin_until(lambda: False, timeout=0.5)
    assert recorder.sim_time() >= SIM_SECONDS - 0.01, ros_graph.report()
    codes = ros_graph.stop()
    assert all(code == 0 for code in codes.values()), (codes, ros_graph.report())
    return recorder


def test_world_sim_and_camera_graph(ros_graph, rclpy_node, world_file):
    world = load_world_config(world_file)
    recorder = run_graph(ros_graph, rclpy_node, world_file)
    check_joint(world, recorder.joints)
    rows, stamps = check_flight(world, recorder)
    check_impacts(world, recorder, rows, stamps)
    check_segments(world, recorder, rows, stamps)


def check_joint(world, joints):
    t = np.array([conversions.to_seconds(m.header.stamp) for m in joints])
    theta = np.array([m.position[0] for m in joints])
    rate = np.array([m.velocity[0] for m in joints])
    bat = world.bat
    assert len(t) > 0.9 * 200 * SIM_SECONDS, "joint_states below 200 Hz of sim time"
    assert np.all(np.diff(t) > 0)
    assert theta.max() <= bat.angle_max + 1e-12 and theta.min() >= bat.angle_min - 1e-12
    assert np.abs(rate).max() <= bat.velocity_limit + 1e-12
    assert np.abs(np.diff(rate) / np.diff(t)).max() <= bat.acceleration_limit + 1e-6
    # The command beyond the limit drives the joint to the limit, and it stays there.
    held = (t > 1.2) & (t < 1.5)
    assert np.allclose(theta[held], bat.angle_max, atol=1e-6)
    # Then it follows the sinusoid (which is within the limits): the setpoints come from
    # another process in wall time, late by whatever a loaded machine makes them, so what is
    # asserted is that it leaves the limit and swings through most of the sinusoid's range
    # (how closely it tracks is a benchmark's figure, not a test's).
    late = t > 3.5
    assert theta[late].min() < bat.angle_max - 0.2 and np.ptp(theta[late]) > 0.2


def check_flight(world, recorder):
    """Between consecutive states with no impact in between, flight is an exact parabola."""
    states = [m for m in recorder.states if m.in_play]
    stamps = np.array([conversions.to_seconds(m.header.stamp) for m in states])
    rows = np.array([conversions.object_row(m) for m in states])
    impact_times = np.array([conversions.to_seconds(e.header.stamp) for e in recorder.events
                             if e.kind in (WorldEvent.KIND_IMPACT_BAT,
                                           WorldEvent.KIND_IMPACT_WALL)])
    g = np.asarray(world.gravity)
    checked = 0
    for i in range(len(rows) - 1):
        t0, t1 = stamps[i], stamps[i + 1]
        if np.any((impact_times > t0) & (impact_times <= t1)):
            continue
        dt = t1 - t0
        # Resting contacts (no event) change velocity too; they are slower than resting_speed.
        expected_v = rows[i, 3:5] + g * dt
        if np.abs(rows[i + 1, 3:5] - expected_v).max() > 1e-9:
            assert np.hypot(*(rows[i + 1, 3:5] - expected_v)) < 3 * world.resting_speed
            continue
        expected_p = rows[i, :2] + rows[i, 3:5] * dt + 0.5 * g * dt * dt
        assert np.allclose(rows[i + 1, :2], expected_p, atol=1e-9)
        assert rows[i + 1, 2] == pytest.approx(rows[i, 2] + rows[i, 5] * dt, abs=1e-9)
        checked += 1
    assert checked > 0.5 * len(rows)
    return rows, stamps


def _fly(row, dt, g):
    out = row.copy()
    out[:2] = row[:2] + row[3:5] * dt + 0.5 * g * dt * dt
    out[3:5] = row[3:5] + g * dt
    out[2] = row[2] + row[5] * dt
    return out


def _point_velocity(row, point):
    r = point - row[:2]
    return row[3:5] + row[5] * np.array([-r[1], r[0]])


def check_impacts(world, recorder, rows, stamps):
    """At each isolated impact the contact's normal velocity becomes -e times what it was."""
    g = np.asarray(world.gravity)
    walls = {w.name: w.inward_normal for w in world.walls}
    joint_t = np.array([conversions.to_seconds(m.header.stamp) for m in recorder.joints])
    joint_theta = np.array([m.position[0] for m in recorder.joints])
    joint_rate = np.array([m.velocity[0] for m in recorder.joints])
    impacts = [e for e in recorder.events if e.kind in (WorldEvent.KIND_IMPACT_BAT,
                                                        WorldEvent.KIND_IMPACT_WALL)]
    times = np.array([conversions.to_seconds(e.header.stamp) for e in impacts])
    seen = {WorldEvent.KIND_IMPACT_BAT: 0, WorldEvent.KIND_IMPACT_WALL: 0}
    for event, t in zip(impacts, times):
        i = np.searchsorted(stamps, t) - 1  # the state at the start of the impact's step
        if i < 0 or i + 1 >= len(stamps):
            continue
        if np.sum((times > stamps[i]) & (times <= stamps[i + 1])) != 1:
            continue  # two impacts in one step: the states do not isolate either
        before = _fly(rows[i], t - stamps[i], g)
        after = _fly(rows[i + 1], t - stamps[i + 1], g)
        point = np.array([event.x, event.y])
        if event.kind == WorldEvent.KIND_IMPACT_WALL:
            normal = walls[event.detail.split()[0].split("=")[1]]
            surface = np.zeros(2)
        else:
            theta = np.interp(t, joint_t, joint_theta)
            rate = np.interp(t, joint_t, joint_rate)
            along = np.array([math.cos(theta), math.sin(theta)])
            reach = point @ along
            if not 0.05 < reach < world.bat.length - 0.05:
                continue  # a tip contact: its normal is the body's, not the bat's
            normal = np.array([-along[1], along[0]])
            normal *= np.sign((before[:2] - point) @ normal)
            surface = rate * np.array([-point[1], point[0]])
        v_before = (_point_velocity(before, point) - surface) @ normal
        v_after = (_point_velocity(after, point) - surface) @ normal
        assert v_before < 0, (event, v_before)
        assert v_after == pytest.approx(-world.restitution * v_before, rel=1e-3, abs=1e-6)
        seen[event.kind] += 1
    assert seen[WorldEvent.KIND_IMPACT_BAT] >= 1 and seen[WorldEvent.KIND_IMPACT_WALL] >= 1, seen


def check_segments(world, recorder, rows, stamps):
    """With the noise off, each camera's segment is the clipped projection of the state it was
    taken of, by that camera, and says so; both cameras image the same instants."""
    instants = [{m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in segments}
                for segments in recorder.segments.values()]
    assert all(i == instants[0] for i in instants)
    for camera in world.cameras:
        check_camera_segments(camera, world, recorder.segments[camera.name], rows, stamps)


def check_camera_segments(camera, world, segments, rows, stamps):
    shapes = ShapeCatalog(density=world.density)
    assert len(segments) > 0.8 * camera.rate * SIM_SECONDS
    assert {s.header.frame_id for s in segments} == {camera.name}
    w = camera.screen_half_width
    by_stamp = {round(s, 6): r for s, r in zip(stamps, rows)}
    matched = 0
    for segment in segments:
        row = by_stamp.get(round(conversions.to_seconds(segment.header.stamp), 6))
        if row is None:
            continue
        u_low, u_high, in_front = camera_model.project(shapes, BodyState.from_matrix(row),
                                                       camera)
        visible = bool(in_front[0]) and u_high[0] >= -w and u_low[0] <= w
        assert segment.visible == visible
        if visible:
            assert segment.u_min == pytest.approx(max(u_low[0], -w), abs=1e-9)
            assert segment.u_max == pytest.approx(min(u_high[0], w), abs=1e-9)
        matched += 1
    assert matched > 0.8 * len(segments)
