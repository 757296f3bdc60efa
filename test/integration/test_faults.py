"""Faults in the running graph (issue 15, "Faults and bad input"), on sim time, as processes.

- The estimator killed (SIGKILL) mid-run and started again: the graph tracks again (a belief's
  mean within 0.1 m of the true position within 5 s of sim time after the new estimator is
  up), and while there is no belief the planner publishes no strike. Every process stops
  cleanly, but for a node whose DDS teardown hangs (as rclpy's destroy_node does at times
  after a peer was killed): it must have said so with its stacks.
- world_sim stopped and started again (sim time jumps back to 0): the camera, the estimator,
  the planner and the bat controller start afresh: beliefs, plans and setpoints of the new run
  come within 2 s of its sim time.

What flows, not how fast: sim time runs at a reduced real-time factor, deadlines are generous.
"""

import math
import re
import signal
import time

import pytest
from planar_batting_msgs.msg import BatPlan, Belief, CameraSegment, ObjectState
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.camera import segment_topic

WORLD = WorldConfig()
CAMERAS = [c.name for c in WORLD.cameras]
PARTICLES = 504
DEEP = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)
SIM = ["-p", "use_sim_time:=true"]


def _estimator_args():
    return ["--ros-args", *SIM, "-p", f"particle_count:={PARTICLES}", "-p", "random_seed:=2"]


def _start_cameras(ros_graph):
    for camera in CAMERAS:
        ros_graph.start_executable("camera", ["--ros-args", "-r", f"__node:=camera_{camera}",
                                              "-p", f"camera_name:={camera}"],
                                   name=f"camera_{camera}")


def _start_world(ros_graph, rate, readers, name="world_sim"):
    return ros_graph.start_executable("world_sim", [
        "--ros-args", "-p", "random_seed:=4", "-p", "impact_noise:=false",
        "-p", f"real_time_factor:={rate}", "-p", "wait_timeout:=120.0",
        "-p", f"wait_for_subscribers:=[{', '.join(readers)}]"], name=name)


class Watch:
    """The test's subscriptions: truth by stamp, beliefs (with the era they came in, and the
    publisher that sent them), plans, segments."""

    def __init__(self, rclpy_node):
        self.spinning = rclpy_node
        node = rclpy_node.node
        self.truth = {}  # stamp [ns] -> ObjectState
        self.truth_stamps = []
        self.beliefs = []  # (era, Belief)
        self.belief_sources = []  # the publisher's gid of each belief, in the same order
        self.plans = []  # (newest truth stamp when it came [s], BatPlan)
        self.plan_eras = []  # the era each plan came in
        self.plan_arrivals = []  # the wall-clock time [s since the epoch] each plan came
        self.segments = []
        self.commands = []
        self.era = 0
        node.create_subscription(JointState, "bat/joint_command", self.commands.append, DEEP)
        node.create_subscription(ObjectState, "world/object_state", self._on_truth, DEEP)
        node.create_subscription(Belief, "estimator/belief", self._on_belief, DEEP)
        node.create_subscription(BatPlan, "planner/bat_plan", self._on_plan, DEEP)
        for camera in CAMERAS:
            node.create_subscription(CameraSegment, segment_topic(camera),
                                     lambda m: self.segments.append((self.era, m)), DEEP)

    def _on_belief(self, msg, info):
        self.beliefs.append((self.era, msg))
        self.belief_sources.append(str(info["publisher_gid"]))

    def _on_plan(self, msg):
        self.plans.append((self.now(), msg))
        self.plan_eras.append(self.era)
        self.plan_arrivals.append(time.time())

    def _on_truth(self, msg):
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        self.truth[(self.era, stamp)] = msg
        self.truth_stamps.append(stamp)

    def now(self):
        """The newest true state's sim time [s] (0 before the first)."""
        return self.truth_stamps[-1] / 1e9 if self.truth_stamps else 0.0

    def spin_until(self, predicate, timeout, ros_graph):
        deadline = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < deadline, f"timed out\n{ros_graph.report()}"
            self.spinning.spin_until(lambda: False, timeout=0.1)
            ros_graph.raise_if_any_died()

    def error(self, era, belief):
        """Distance of the belief's mean from the true position at its stamp [m]; None when
        the object is not in play then."""
        stamp = belief.header.stamp.sec * 10**9 + belief.header.stamp.nanosec
        truth = self.truth.get((era, stamp))
        if truth is None or not truth.in_play:
            return None
        return math.hypot(belief.mean.x - truth.x, belief.mean.y - truth.y)


def _teardown_hung(code, output):
    """Whether a process was ended while hung in DDS's node teardown (doc/teardown.md: a peer
    killed with SIGKILL leaves when its lease runs out, at a time no stop can avoid, and
    rclpy's destroy_node then at times does not return; the process writes its stacks at
    SIGTERM and ends by the stop's SIGKILL or its own watchdog)."""
    return code in (1, -signal.SIGTERM, -signal.SIGKILL) and "in destroy_node" in output


def _wait_for_readers(rclpy_node, ros_graph, readers, timeout=180):
    node = rclpy_node.node
    assert rclpy_node.spin_until(lambda: all(
        node.count_subscribers(t) >= n for t, n in readers.items()), timeout=timeout), \
        ros_graph.report()


@pytest.mark.timeout(900)
def test_estimator_killed_and_restarted_tracks_again_and_the_planner_holds(ros_graph,
                                                                          rclpy_node):
    rate = 0.25
    watch = Watch(rclpy_node)
    ros_graph.start_executable("estimator", _estimator_args())
    _start_cameras(ros_graph)
    ros_graph.start_executable("planner", [
        "--ros-args", *SIM, "-p", "strategy:=A", "-p", "random_seed:=3",
        "-p", "lookahead:=1.5", "-p", "replan_lead:=0.0"])
    ros_graph.start_executable("bat_controller", ["--ros-args", *SIM])
    ros_graph.wait_for_nodes(["estimator", "planner", "bat_controller"]
                             + [f"camera_{c}" for c in CAMERAS], timeout=180)
    _wait_for_readers(rclpy_node, ros_graph, {
        "estimator/belief": 2, "estimator/particles": 1, "planner/bat_plan": 2,
        **{segment_topic(c): 2 for c in CAMERAS}})
    _start_world(ros_graph, rate, [f"world/object_state={len(CAMERAS) + 1}",
                                   "joint_states=3"])

    kill_at = 6.0
    watch.spin_until(lambda: watch.now() >= kill_at, 180 + kill_at / rate, ros_graph)
    estimator = ros_graph.processes.pop("estimator")  # out of the graph: it is to die
    estimator.signal(signal.SIGKILL)
    assert estimator.popen.wait(timeout=30) == -signal.SIGKILL
    # Whose beliefs are whose goes by their publisher, not by when they came: on a loaded
    # machine the killed estimator's last beliefs reach this process after the kill.
    killed = set(watch.belief_sources)
    restarted = ros_graph.start_executable("estimator", _estimator_args())
    # Up once its constructor is done (its last line); the graph still lists the killed
    # process's publishers until their lease runs out.
    watch.spin_until(lambda: "particles, cameras" in restarted.output(), 180, ros_graph)
    up_at = watch.now()
    watch.spin_until(lambda: watch.now() >= up_at + 5.5, 60 + 6.0 / rate, ros_graph)
    rclpy_node.spin_until(lambda: False, timeout=1.0)
    # The world first: the restarted estimator, the last started, would otherwise be interrupted
    # first, busy with frames (a SIGINT inside its compiled physics crashed it twice in 20 runs
    # before nodes took SIGINT as a shutdown alone; doc/teardown.md).
    codes = ros_graph.stop(["world_sim"], sigint_timeout=20)
    codes.update(ros_graph.stop(sigint_timeout=20))
    hung = [name for name, code in codes.items()
            if _teardown_hung(code, ros_graph.processes[name].output())]
    assert all(code == 0 or name in hung for name, code in codes.items()), (
        f"{codes}\n{ros_graph.report()}")

    before = [b for source, (_, b) in zip(watch.belief_sources, watch.beliefs)
              if source in killed]
    after = [b for source, (_, b) in zip(watch.belief_sources, watch.beliefs)
             if source not in killed]
    assert before and after, f"{len(before)} beliefs before the kill, {len(after)} after"
    # The killed estimator's last belief, as sim time (the test's own view of sim time lags
    # the graph's when the machine is loaded).
    killed_at = max(conversions.to_seconds(b.header.stamp) for b in before)
    first_new = min(conversions.to_seconds(b.header.stamp) for b in after)
    errors = [(conversions.to_seconds(b.header.stamp), watch.error(0, b)) for b in after]
    errors = [(t, e) for t, e in errors if e is not None and t <= up_at + 5.0]
    assert errors, f"no belief of an object in play within 5 s of the restart at {up_at:.2f} s"
    best = min(e for _, e in errors)
    assert best <= 0.1, (f"the restarted estimator's beliefs until {up_at + 5.0:.2f} s: at best "
                         f"{best:.3f} m from the truth\n{ros_graph.report()}")
    # No belief, no strike: no plan stamped after the killed estimator's last belief (a plan is
    # stamped with the belief it was decided on) and come before the new estimator was up is
    # a strike. "Up" is the wall-clock stamp of the new estimator's constructor's last line: it
    # publishes no belief before it. Sim time would not do: this process's view of it lags
    # the graph's on a loaded machine, and its subscription can match the new publisher after
    # the planner's has (a strike on the new estimator's first belief came 0.03 s of sim time
    # before this process's "up").
    up_wall = float(re.search(r"\[(\d+\.\d+)\] \[estimator\]: estimator: \d+ particles",
                              restarted.output()).group(1))
    gap = [p for arrival, p in zip(watch.plan_arrivals, (p for _, p in watch.plans))
           if arrival < up_wall and conversions.to_seconds(p.header.stamp) > killed_at]
    assert not [p for p in gap if p.mode == BatPlan.MODE_STRIKE], (
        f"last belief of the killed estimator {killed_at:.3f} s, the new one up at "
        f"{up_at:.3f} s: {gap}")
    no_estimator = min(first_new, up_at)
    # And the bat is held: once the last plan before the kill is done (a sinusoid's end, a
    # strike's time) and braked (1 s), every setpoint until the new belief is at rest.
    last = conversions.plan_from_message(max(
        (p for _, p in watch.plans if conversions.to_seconds(p.header.stamp) <= killed_at),
        key=lambda p: conversions.to_seconds(p.header.stamp)))
    done = {"sinusoid": last.end_time, "strike": last.strike_time}.get(last.mode, last.stamp)
    held = [c for c in watch.commands
            if done + 1.0 <= conversions.to_seconds(c.header.stamp) < no_estimator]
    assert all(abs(c.velocity[0]) < 1e-9 for c in held), [c.velocity[0] for c in held]
    assert len({c.position[0] for c in held}) <= 1
    print(f"\nkilled at {killed_at:.2f} s, up again at {up_at:.2f} s, first new belief at "
          f"{first_new:.2f} s, best error within 5 s {best:.3f} m "
          f"(first within 0.1 m at {min(t for t, e in errors if e <= 0.1):.2f} s), "
          f"{len(watch.plans)} plans, the last before the kill a {last.mode} done at "
          f"{done:.2f} s, {len(held)} setpoints at rest before the new belief")


@pytest.mark.timeout(900)
def test_world_sim_restarted_the_graph_starts_afresh(ros_graph, rclpy_node):
    rate = 0.5
    watch = Watch(rclpy_node)
    ros_graph.start_executable("estimator", _estimator_args())
    _start_cameras(ros_graph)
    ros_graph.start_executable("planner", [
        "--ros-args", *SIM, "-p", "strategy:=C", "-p", "lookahead:=1.0"])
    ros_graph.start_executable("bat_controller", ["--ros-args", *SIM])
    ros_graph.wait_for_nodes(["estimator", "planner", "bat_controller"]
                             + [f"camera_{c}" for c in CAMERAS], timeout=180)
    _wait_for_readers(rclpy_node, ros_graph, {
        "estimator/belief": 2, "estimator/particles": 1, "planner/bat_plan": 2,
        **{segment_topic(c): 2 for c in CAMERAS}})
    readers = [f"world/object_state={len(CAMERAS) + 1}", "joint_states=3"]
    _start_world(ros_graph, rate, readers)
    watch.spin_until(lambda: watch.now() >= 5.0, 180 + 5.0 / rate, ros_graph)
    assert ros_graph.stop(["world_sim"]) == {"world_sim": 0}, ros_graph.report()
    rclpy_node.spin_until(lambda: False, timeout=2.0)
    watch.era = 1
    first_run_end = watch.now()
    _start_world(ros_graph, rate, readers)
    watch.spin_until(lambda: watch.now() < first_run_end and watch.now() >= 4.0,
                     180 + 4.0 / rate, ros_graph)
    rclpy_node.spin_until(lambda: False, timeout=2.0)
    codes = ros_graph.stop(sigint_timeout=20)
    assert set(codes.values()) == {0}, f"{codes}\n{ros_graph.report()}"

    first = [b for era, b in watch.beliefs if era == 0]
    again = [conversions.to_seconds(b.header.stamp) for era, b in watch.beliefs if era == 1
             and conversions.to_seconds(b.header.stamp) < first_run_end - 0.5]
    segments = [conversions.to_seconds(s.header.stamp) for era, s in watch.segments if era == 1
                and conversions.to_seconds(s.header.stamp) < first_run_end - 0.5]
    assert first, "no belief before the restart"
    assert segments and min(segments) <= 2.0, f"the camera after the restart: {segments[:5]}"
    assert again and min(again) <= 2.0, (f"beliefs after the restart from {again[:1]} s\n"
                                         f"{ros_graph.report()}")
    assert again == sorted(again) and max(again) >= 3.0  # and they keep coming
    # The planner starts its cycle again (a plan of the new run's time within 2 s), and the
    # controller commands on the new time (its timer fires again after the jump).
    plans = [conversions.to_seconds(p.header.stamp) for (_, p), era in
             zip(watch.plans, watch.plan_eras) if era == 1]
    plans = [t for t in plans if t < first_run_end - 0.5]
    assert plans and min(plans) <= 2.0, (f"plans after the restart: {plans[:5]}\n"
                                         f"{ros_graph.report()}")
    commands = [conversions.to_seconds(c.header.stamp) for c in watch.commands]
    jump = next(k for k in range(1, len(commands)) if commands[k] < commands[k - 1] - 0.5)
    assert commands[jump] <= 2.0 and max(commands[jump:]) >= 3.0, commands[jump:jump + 5]
    print(f"\nfirst run to {first_run_end:.2f} s ({len(first)} beliefs); after the restart "
          f"segments from {min(segments):.2f} s, {len(again)} beliefs from {min(again):.2f} s, "
          f"plans from {min(plans):.2f} s, setpoints from {commands[jump]:.2f} s")
