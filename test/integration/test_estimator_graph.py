"""The estimator node in the rig's graph with every camera: one belief per frame (the frame's
segments of both cameras fused), consistent contents."""

import math
import time

import numpy as np
from geometry_msgs.msg import PoseArray, PoseWithCovarianceStamped
from planar_batting_msgs.msg import Belief, CameraSegment, ObjectState, ParticleSet
from rclpy.qos import QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.camera import segment_topic

CAMERAS = [c.name for c in WorldConfig().cameras]
PARTICLES = 504  # 72 pose hypotheses of seven shapes
SIM_SECONDS = 4.0


def test_estimator_follows_the_camera(ros_graph, rclpy_node):
    node = rclpy_node.node
    deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
    got = {name: [] for name in ("segments", "beliefs", "particles", "poses", "best", "truth",
                                 "world_markers", "estimator_markers")}
    subscriptions = {}
    for topic, kind, name in [(segment_topic(CAMERAS[0]), CameraSegment, "segments"),
                              ("estimator/belief", Belief, "beliefs"),
                              ("estimator/particles", ParticleSet, "particles"),
                              ("estimator/particle_poses", PoseArray, "poses"),
                              ("estimator/best_pose", PoseWithCovarianceStamped, "best"),
                              ("world/object_state", ObjectState, "truth"),
                              ("world/markers", MarkerArray, "world_markers"),
                              ("estimator/markers", MarkerArray, "estimator_markers")]:
        subscriptions[topic] = node.create_subscription(kind, topic, got[name].append, deep)
    ros_graph.start_executable("estimator", [
        "--ros-args", "-p", f"particle_count:={PARTICLES}", "-p", "random_seed:=2",
        "-p", "pose_array_size:=50"])
    for camera in CAMERAS:
        ros_graph.start_executable("camera", ["--ros-args", "-r", f"__node:=camera_{camera}",
                                              "-p", f"camera_name:={camera}"],
                                   name=f"camera_{camera}")
    ros_graph.wait_for_nodes(["estimator"] + [f"camera_{c}" for c in CAMERAS], timeout=60)
    # Every reader (ours and the nodes') must be there before sim time starts, and ours of the
    # running nodes' topics matched to their publishers (a message written before the match is
    # lost); world_sim waits for its own topics' matches itself.
    readers = {segment_topic(CAMERAS[0]): 2, "world/object_state": 1 + len(CAMERAS),
               "joint_states": 1, **{segment_topic(c): 1 for c in CAMERAS[1:]}}
    running = [t for t in subscriptions if t.startswith(("camera/", "estimator/"))]
    assert rclpy_node.spin_until(lambda: all(
        node.count_subscribers(t) >= n for t, n in readers.items()) and all(
        subscriptions[t].get_publisher_count() >= 1 for t in running), timeout=60), \
        ros_graph.report()
    ros_graph.start_executable("world_sim", [
        "--ros-args", "-p", "random_seed:=4", "-p", f"duration:={SIM_SECONDS}",
        "-p", "wait_for_subscribers:="
              f"[estimator/belief, world/object_state={1 + len(CAMERAS)}, joint_states]"])

    def last_segment_answered():
        if not got["segments"] or not got["beliefs"]:
            return False
        outputs = {len(got[k]) for k in ("beliefs", "particles", "best")}
        return (got["beliefs"][-1].header.stamp == got["segments"][-1].header.stamp
                and conversions.to_seconds(got["segments"][-1].header.stamp)
                >= SIM_SECONDS - 0.03 and len(outputs) == 1)

    deadline = time.monotonic() + 90
    while not last_segment_answered() and time.monotonic() < deadline:
        rclpy_node.spin_until(lambda: False, timeout=0.1)
        ros_graph.raise_if_any_died()
    assert last_segment_answered(), ros_graph.report()
    codes = ros_graph.stop()
    assert set(codes.values()) == {0}, (codes, ros_graph.report())

    segment_stamps = [conversions.to_seconds(m.header.stamp) for m in got["segments"]]
    belief_stamps = [conversions.to_seconds(m.header.stamp) for m in got["beliefs"]]
    # One belief per frame, in order, with the frame's stamp (both cameras image the same
    # instants, and the estimator fuses them). This process may be starved on a loaded
    # machine and miss some of the camera's segments (the camera keeps the last 100 for a
    # slow reader), never the estimator's fusion of them.
    assert np.all(np.diff(belief_stamps) > 0)
    assert set(segment_stamps) <= set(belief_stamps), ros_graph.report()
    frames = SIM_SECONDS * WorldConfig().cameras[0].rate
    assert len(belief_stamps) >= frames - 2, ros_graph.report()
    assert len(got["particles"]) == len(got["beliefs"]) == len(got["best"])
    # The PoseArray (for viewers) comes at its default 10 Hz of sim time.
    pose_stamps = np.array([conversions.to_seconds(m.header.stamp) for m in got["poses"]])
    # One per 0.1 s at most, and none skipped: the next frame after 0.1 s has one.
    gaps = np.diff(pose_stamps)
    assert pose_stamps[0] == segment_stamps[0]
    assert gaps.min() >= 0.1 - 1e-6 and gaps.max() < 0.1 + 0.03
    assert segment_stamps[-1] - pose_stamps[-1] < 0.1 + 0.03
    for belief in got["beliefs"]:
        assert belief.particle_count == PARTICLES
        assert math.isclose(sum(belief.shape_probability), 1.0, rel_tol=1e-9)
        assert 1.0 <= belief.effective_sample_size <= PARTICLES + 1e-6
        assert math.isfinite(belief.entropy)
    rows, weights = conversions.particle_rows(got["particles"][-1])
    assert rows.shape == (PARTICLES, 7) and math.isclose(weights.sum(), 1.0, rel_tol=1e-9)
    # Each set comes after its frame's resampling, the belief before it: they agree where the
    # frame resampled nothing, and a sharp frame (the first ones, on the uniform prior) moves
    # the set away from what its belief summarised.
    sets = {conversions.to_seconds(m.header.stamp): m for m in got["particles"]}
    agree = []
    for belief in got["beliefs"]:
        rows, weights = conversions.particle_rows(
            sets[conversions.to_seconds(belief.header.stamp)])
        agree.append(np.allclose(weights @ rows[:, :2], conversions.object_row(belief.mean)[:2],
                                 rtol=0.0, atol=1e-9))
    assert 0.5 * len(agree) <= sum(agree) < len(agree), agree
    assert len(got["poses"][-1].poses) <= 50 + 1
    # Viewers get the scene from both nodes, at most 10 Hz of sim time each.
    assert 0.5 * 10 * SIM_SECONDS <= len(got["world_markers"]) <= 10 * SIM_SECONDS + 1
    assert {m.ns for m in got["world_markers"][-1].markers} >= {"walls", "bat", "goal", "truth"}
    assert len(got["estimator_markers"]) == len(got["poses"])
    # The filter converges in flight: the set's spread shrinks from the first frames.
    entropy = np.array([b.entropy for b in got["beliefs"]])
    assert entropy[-25:].mean() < entropy[:5].mean()
