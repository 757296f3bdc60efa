"""A recorded run replayed into a fresh estimator with the run's seed gives the run's beliefs,
byte for byte.

Live: world_sim, both cameras, the estimator and the recorder. Replay: the bag's camera
segments and joint states (and /clock from their log times) into a new estimator process with
the same parameters. The estimator fuses a stamp only once every camera's segment and a joint
state of that instant are in, so its beliefs are a function of the messages, not of their
arrival order or of the machine's load. ``camera_silence`` is long here so that no stamp is
fused without a camera that is merely slow: the run and its replay must see the same sets.
"""

import time

from planar_batting_msgs.msg import Belief
from rclpy.qos import QoSProfile, ReliabilityPolicy

from planar_batting_ros.bag import BagReader
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.launching import executable_path
from planar_batting_ros.nodes.camera import segment_topic

CAMERAS = [c.name for c in WorldConfig().cameras]
SEGMENTS = [f"/{segment_topic(c)}" for c in CAMERAS]
ESTIMATOR = ["--ros-args", "-p", "particle_count:=140", "-p", "random_seed:=11",
             "-p", "camera_silence:=10.0", "-p", "use_sim_time:=true"]
SIM_SECONDS = 2.5
DEEP = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)


def spin_until(rclpy_node, ros_graph, predicate, timeout, what, running=None):
    """Spin until ``predicate``; every process started (or those named ``running``) must
    live meanwhile."""
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}\n{ros_graph.report()}"
        if running is None:
            ros_graph.raise_if_any_died()
        else:
            dead = [name for name in running if not ros_graph.processes[name].running()]
            assert not dead, f"{dead} exited while waiting for {what}\n{ros_graph.report()}"
        rclpy_node.spin_until(lambda: False, timeout=0.1)


def stamp_of(payload: bytes) -> bytes:
    """A serialized Belief's header stamp (CDR: 4 bytes of encapsulation, then sec, nanosec)."""
    return payload[4:12]


def test_replaying_a_run_into_the_estimator_reproduces_its_beliefs(ros_graph, rclpy_node,
                                                                    tmp_path):
    node = rclpy_node.node
    live = []
    beliefs = node.create_subscription(Belief, "/estimator/belief", live.append, DEEP, raw=True)
    ros_graph.start_executable("estimator", ESTIMATOR)
    for camera in CAMERAS:
        ros_graph.start_executable("camera", ["--ros-args", "-r", f"__node:=camera_{camera}",
                                              "-p", f"camera_name:={camera}"],
                                   name=f"camera_{camera}")
    ros_graph.start_executable("recorder", [
        "--ros-args", "-r", "__node:=recorder_of_beliefs", "-p", f"output:={tmp_path / 'run'}",
        "-p", "use_sim_time:=true", "-p", "status_period:=0.2"])
    # The recorder and the estimator must hold every subscription before sim time starts.
    spin_until(rclpy_node, ros_graph, lambda: all(
        node.count_subscribers(t) >= 2 for t in SEGMENTS)
        and node.count_subscribers("/estimator/belief") >= 2
        and beliefs.get_publisher_count() >= 1, 90, "the estimator's and recorder's readers")
    ros_graph.start_executable("world_sim", [
        "--ros-args", "-p", "random_seed:=5", "-p", f"duration:={SIM_SECONDS}",
        "-p", "real_time_factor:=0.5", "-p", "wait_timeout:=60.0",
        "-p", f"wait_for_subscribers:=[joint_states=2, world/object_state={len(CAMERAS) + 1}]"])
    frames = int(SIM_SECONDS * WorldConfig().cameras[0].rate)
    spin_until(rclpy_node, ros_graph, lambda: len(live) >= frames, 120, "the run's beliefs")
    rclpy_node.spin_until(lambda: False, timeout=0.5)
    spin_until(rclpy_node, ros_graph, lambda: f"/estimator/belief {len(live)}," in
               ros_graph.processes["recorder"].output(), 60, "the recorder",
               running=["recorder"])
    codes = ros_graph.stop()
    assert set(codes.values()) == {0}, (codes, ros_graph.report())
    recorded = [m.data for m in BagReader(tmp_path / "run").messages(["/estimator/belief"])]
    assert recorded == [bytes(p) for p in live] and len(recorded) >= frames

    replayed = []
    node.destroy_subscription(beliefs)
    replayed_beliefs = node.create_subscription(Belief, "/estimator/belief", replayed.append,
                                                DEEP, raw=True)
    ros_graph.start_executable("estimator", ESTIMATOR, name="estimator on the replay")
    # The replay waits for the estimator's readers; this reader of its beliefs must have matched
    # its publisher too, or the first beliefs go to no one (a CI run lost them so).
    spin_until(rclpy_node, ros_graph, lambda: replayed_beliefs.get_publisher_count() >= 1, 90,
               "the replayed estimator's publisher", running=["estimator on the replay"])
    waits = ", ".join([*(f"{t}=1" for t in SEGMENTS), "/joint_states=1"])
    replay = ros_graph.start("replay", [
        executable_path("planar-batting"), "replay", str(tmp_path / "run"), "--rate", "0.5",
        "--topics", *SEGMENTS, "/joint_states", "--wait-for-subscribers", *waits.split(", ")])
    spin_until(rclpy_node, ros_graph, lambda: not replay.running(), 180, "the replay",
               running=["estimator on the replay"])
    assert replay.returncode == 0, replay.output()
    # The last stamps wait for the joint states' silence (camera_silence) once the bag ends.
    spin_until(rclpy_node, ros_graph, lambda: len(replayed) >= len(recorded), 60,
               "the replayed beliefs", running=["estimator on the replay"])
    by_stamp = {stamp_of(bytes(p)): bytes(p) for p in replayed}
    differing = [k for k, payload in enumerate(recorded) if by_stamp.get(stamp_of(payload))
                 != payload]
    assert not differing, (f"{len(differing)} of {len(recorded)} beliefs differ on the replay, "
                           f"the first at belief {differing[0]}")
