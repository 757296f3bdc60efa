"""A stand-in arm driver for the hardware-swap tests: the arm contract and nothing else.

Run as its own process (``sys.executable standin_arm.py --ros-args ...``). It knows no
planar_batting_ros code: only the driver contract of the README (DESIGN §4):

- publishes ``joint_states`` (sensor_msgs/JointState, joint ``bat_joint``, position [rad] and
  velocity [rad/s]) every ``1 / rate`` seconds of its ROS clock, stamped with that clock's
  time (with ``use_sim_time:=true``, at the first /clock message of each period);
- follows ``bat/joint_command`` (sensor_msgs/JointState setpoints: position, optional velocity)
  and ``bat/joint_trajectory`` (trajectory_msgs/JointTrajectory of ``bat_joint``: the points'
  positions, interpolated linearly, from the header stamp, or at once when it is zero) like a
  servo: what it is told reaches the joint ``latency`` seconds later, through a first-order lag
  of time constant ``tau``, its rate clipped to ``velocity_limit`` and its angle to
  [``angle_min``, ``angle_max``].

At shutdown it prints one line: how many setpoints and trajectories it took, and how many
joint states it sent.
"""

import bisect
import math
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

JOINT = "bat_joint"
QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                 reliability=ReliabilityPolicy.RELIABLE)


def _seconds(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


class StandinArm(Node):
    def __init__(self):
        super().__init__("standin_arm")
        p = {name: self.declare_parameter(name, default).value for name, default in (
            ("rate", 200.0), ("latency", 0.02), ("tau", 0.05), ("angle_min", -math.pi / 6),
            ("angle_max", math.pi / 6), ("velocity_limit", 1.0), ("initial_angle", 0.0))}
        self.period, self.latency, self.tau = 1.0 / p["rate"], p["latency"], p["tau"]
        self.low, self.high, self.vmax = p["angle_min"], p["angle_max"], p["velocity_limit"]
        self.theta, self.rate = float(p["initial_angle"]), 0.0
        self.target = self.theta
        self.setpoints = []  # (time it takes effect [s], position)
        self.trajectory = None  # (start [s], times [s], positions)
        self.last_time = None
        self.taken_setpoints = self.taken_trajectories = self.sent = 0
        self.pub = self.create_publisher(JointState, "joint_states", QOS)
        self.create_subscription(JointState, "bat/joint_command", self._on_setpoint, QOS)
        self.create_subscription(JointTrajectory, "bat/joint_trajectory", self._on_trajectory,
                                 QOS)
        self.next_tick = None
        if self.get_parameter("use_sim_time").value:
            # Stepped by the clock itself: each /clock message that reaches the next period is a
            # tick (a timer on sim time, under load, fires once for several periods).
            self.create_subscription(Clock, "/clock", self._on_clock, QOS)
        else:
            self.create_timer(self.period, self._on_tick)

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_setpoint(self, msg):
        if msg.name and JOINT not in msg.name:
            return
        i = list(msg.name).index(JOINT) if msg.name else 0
        if len(msg.position) <= i or not math.isfinite(msg.position[i]):
            return
        self.setpoints.append((self._now() + self.latency, float(msg.position[i])))
        self.taken_setpoints += 1

    def _on_trajectory(self, msg):
        if JOINT not in msg.joint_names or not msg.points:
            return
        i = list(msg.joint_names).index(JOINT)
        start = _seconds(msg.header.stamp) or self._now()
        times = [start + _seconds(pt.time_from_start) for pt in msg.points]
        positions = [float(pt.positions[i]) for pt in msg.points]
        # A new trajectory replaces the old one when it reaches the joint.
        self.setpoints.append((self._now() + self.latency, (start, times, positions)))
        self.taken_trajectories += 1

    def _on_clock(self, msg):
        now = _seconds(msg.clock)
        if self.next_tick is None or now >= self.next_tick - 1e-6 or now < self.last_time:
            self.next_tick = now + self.period
            self._on_tick(now)

    def _trajectory_target(self, t):
        _, times, positions = self.trajectory
        if t <= times[0]:
            return positions[0] if t >= self.trajectory[0] else self.target
        if t >= times[-1]:
            return positions[-1]
        k = bisect.bisect_right(times, t)
        t0, t1, q0, q1 = times[k - 1], times[k], positions[k - 1], positions[k]
        return q0 + (q1 - q0) * (t - t0) / (t1 - t0)

    def _on_tick(self, now=None):
        now = self._now() if now is None else now
        if now <= 0.0:
            return
        if self.last_time is not None and now < self.last_time:
            # The clock went back (a replay looped, the graph restarted): start afresh.
            self.setpoints, self.trajectory = [], None
        dt = 0.0 if self.last_time is None or now < self.last_time else now - self.last_time
        self.last_time = now
        while self.setpoints and self.setpoints[0][0] <= now:
            _, what = self.setpoints.pop(0)
            if isinstance(what, tuple):
                self.trajectory = what
            else:
                self.trajectory, self.target = None, what
        if self.trajectory is not None:
            self.target = self._trajectory_target(now - self.latency)
        target = min(max(self.target, self.low), self.high)
        step = (target - self.theta) * (1.0 - math.exp(-dt / self.tau)) if dt else 0.0
        step = max(-self.vmax * dt, min(self.vmax * dt, step))
        theta = min(max(self.theta + step, self.low), self.high)
        self.rate = (theta - self.theta) / dt if dt else 0.0
        self.theta = theta
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(round(now * 1e9), 10**9)
        msg.name, msg.position, msg.velocity = [JOINT], [self.theta], [self.rate]
        self.pub.publish(msg)
        self.sent += 1

    def close(self):
        print(f"standin_arm: {self.taken_setpoints} setpoints, {self.taken_trajectories} "
              f"trajectories, {self.sent} joint states", file=sys.stderr, flush=True)


def main():
    rclpy.init(args=sys.argv)
    node = None
    try:
        node = StandinArm()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # A SIGINT can shut the context down while the executor takes a message; rclpy then
        # raises from the take ("Unable to convert call argument"), at times a moment before
        # the context reads as shut down (CI saw it once). After a shutdown it is the shutdown.
        deadline = time.monotonic() + 1.0
        while rclpy.ok() and time.monotonic() < deadline:
            time.sleep(0.01)
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
