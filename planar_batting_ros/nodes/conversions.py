"""Messages <-> core objects. Nothing here computes: it only copies fields."""

from __future__ import annotations

import array
import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, PoseWithCovarianceStamped
from planar_batting_msgs.msg import (
    BatPlan,
    Belief,
    CameraSegment,
    ObjectState,
    ParticleSet,
    PlannerStatus,
    WorldEvent,
)
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from planar_batting_ros.core import estimator as filtering
from planar_batting_ros.core import rig
from planar_batting_ros.core.camera import CameraReading
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.planning import plan as bat_plans

BAT_JOINT = "bat_joint"
WORLD_FRAME = "world"

EVENT_KINDS = {rig.IMPACT_BAT: WorldEvent.KIND_IMPACT_BAT,
               rig.IMPACT_WALL: WorldEvent.KIND_IMPACT_WALL,
               rig.GOAL_PASS: WorldEvent.KIND_GOAL_PASS,
               rig.DRAIN: WorldEvent.KIND_DRAIN,
               rig.SERVE: WorldEvent.KIND_SERVE}


def to_time(seconds: float) -> Time:
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def to_seconds(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def to_nanoseconds(stamp: Time) -> int:
    """A stamp as integer nanoseconds (exact, for matching stamps)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def object_state(row, stamp: float, in_play: bool = True) -> ObjectState:
    """ObjectState from a (7,) row (x, y, phi, vx, vy, omega, shape)."""
    msg = ObjectState()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = WORLD_FRAME
    msg.in_play = bool(in_play)
    msg.shape_id = int(row[6])
    msg.x, msg.y, msg.phi, msg.vx, msg.vy, msg.omega = (float(v) for v in row[:6])
    return msg


def object_row(msg: ObjectState) -> np.ndarray:
    return np.array([msg.x, msg.y, msg.phi, msg.vx, msg.vy, msg.omega, msg.shape_id], float)


def planar_pose(x: float, y: float, phi: float) -> Pose:
    """A planar pose as a 3-D Pose: z = 0, yaw = phi."""
    pose = Pose()
    pose.position.x, pose.position.y = float(x), float(y)
    pose.orientation.z, pose.orientation.w = math.sin(phi / 2), math.cos(phi / 2)
    return pose


def pose_stamped(row, stamp: float) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = WORLD_FRAME
    msg.pose = planar_pose(*row[:3])
    return msg


def pose_array(positions: np.ndarray, angles: np.ndarray, stamp: float) -> PoseArray:
    msg = PoseArray()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = WORLD_FRAME
    msg.poses = [planar_pose(x, y, a) for (x, y), a in zip(positions, angles)]
    return msg


def pose_with_covariance(row, covariance: np.ndarray, stamp: float
                         ) -> PoseWithCovarianceStamped:
    msg = PoseWithCovarianceStamped()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = WORLD_FRAME
    msg.pose.pose = planar_pose(*row[:3])
    full = np.zeros((6, 6))
    full[:2, :2] = covariance
    msg.pose.covariance = [float(v) for v in full.ravel()]
    return msg


def joint_state(theta: float, rate: float, stamp: float) -> JointState:
    msg = JointState()
    msg.header.stamp = to_time(stamp)
    msg.name = [BAT_JOINT]
    msg.position = [float(theta)]
    msg.velocity = [float(rate)]
    return msg


def joint_trajectory(times: np.ndarray, angles: np.ndarray, rates: np.ndarray,
                     start: float) -> JointTrajectory:
    """JointTrajectory of the bat joint: points at ``times`` [s] (on the clock), measured from
    ``start`` (the header stamp, when a trajectory controller starts it)."""
    msg = JointTrajectory()
    msg.header.stamp = to_time(start)
    msg.joint_names = [BAT_JOINT]
    for t, theta, rate in zip(times, angles, rates):
        point = JointTrajectoryPoint()
        point.positions, point.velocities = [float(theta)], [float(rate)]
        offset = to_time(max(float(t) - start, 0.0))
        point.time_from_start.sec, point.time_from_start.nanosec = offset.sec, offset.nanosec
        msg.points.append(point)
    return msg


def bat_joint(msg: JointState) -> tuple[float, float] | None:
    """(position, velocity) of the bat joint in a JointState; None if it is not there.

    A message without names is taken to be about the bat joint alone; a missing velocity is 0.
    """
    if msg.name:
        if BAT_JOINT not in msg.name:
            return None
        i = list(msg.name).index(BAT_JOINT)
    else:
        i = 0
    if len(msg.position) <= i:
        return None
    velocity = msg.velocity[i] if len(msg.velocity) > i else 0.0
    return float(msg.position[i]), float(velocity)


def camera_segment(reading: CameraReading, stamp: float, noise_stddev: float,
                   camera_name: str) -> CameraSegment:
    """A segment of the camera called ``camera_name`` (its ``header.frame_id``)."""
    msg = CameraSegment()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = camera_name
    msg.visible = bool(reading.visible)
    msg.u_min = float(reading.u_min) if msg.visible else math.nan
    msg.u_max = float(reading.u_max) if msg.visible else math.nan
    msg.noise_stddev = float(noise_stddev)
    return msg


def camera_reading(msg: CameraSegment) -> CameraReading:
    return CameraReading(bool(msg.visible), float(msg.u_min), float(msg.u_max))


def world_event(event: rig.WorldEvent) -> WorldEvent:
    msg = WorldEvent()
    msg.header.stamp = to_time(event.time)
    msg.header.frame_id = WORLD_FRAME
    msg.kind = EVENT_KINDS[event.kind]
    msg.x, msg.y = float(event.x), float(event.y)
    msg.detail = event.detail
    return msg


def _array(typecode: str, values: np.ndarray) -> array.array:
    """A message sequence field from a numpy array in one copy (element-wise is ~1000x slower)."""
    out = array.array(typecode)
    out.frombytes(np.ascontiguousarray(values, dtype=_NUMPY_TYPES[typecode]).tobytes())
    return out


_NUMPY_TYPES = {"d": np.float64, "B": np.uint8}


def particle_set(particles, weights: np.ndarray, stamp: float) -> ParticleSet:
    msg = ParticleSet()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = WORLD_FRAME
    msg.x = _array("d", particles.position[:, 0])
    msg.y = _array("d", particles.position[:, 1])
    msg.phi = _array("d", particles.angle)
    msg.vx = _array("d", particles.velocity[:, 0])
    msg.vy = _array("d", particles.velocity[:, 1])
    msg.omega = _array("d", particles.angular_velocity)
    msg.weight = _array("d", weights)
    msg.shape_id = _array("B", particles.shape)
    return msg


def particle_rows(msg: ParticleSet) -> tuple[np.ndarray, np.ndarray]:
    """(N, 7) particle rows and (N,) weights of a ParticleSet."""
    columns = [np.frombuffer(getattr(msg, f), dtype=np.float64)
               for f in ("x", "y", "phi", "vx", "vy", "omega")]
    shape = np.frombuffer(msg.shape_id, dtype=np.uint8).astype(np.float64)
    return np.column_stack(columns + [shape]), np.frombuffer(msg.weight, dtype=np.float64)


def belief_summary(msg: Belief) -> filtering.Belief:
    """Core :class:`~planar_batting_ros.core.estimator.Belief` from a Belief message (the
    message carries no count of dropped segments: 0)."""
    return filtering.Belief(
        stamp=to_seconds(msg.header.stamp), best=BodyState.from_matrix(object_row(msg.best)),
        mean=object_row(msg.mean),
        position_covariance=np.asarray(msg.position_covariance, dtype=float).reshape(2, 2),
        entropy=float(msg.entropy),
        shape_probability=np.asarray(msg.shape_probability, dtype=float),
        effective_sample_size=float(msg.effective_sample_size),
        particle_count=int(msg.particle_count),
        rejected_count=int(msg.rejected_measurement_count), dropped_count=0)


def belief(summary, stamp: float) -> Belief:
    """Belief message from a core :class:`~planar_batting_ros.core.estimator.Belief`."""
    msg = Belief()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = WORLD_FRAME
    msg.best = object_state(summary.best.as_matrix()[0], stamp)
    msg.mean = object_state(summary.mean, stamp)
    msg.position_covariance = [float(v) for v in summary.position_covariance.ravel()]
    msg.entropy = float(summary.entropy)
    msg.shape_probability = _array("d", summary.shape_probability)
    msg.effective_sample_size = float(summary.effective_sample_size)
    msg.particle_count = int(summary.particle_count)
    msg.rejected_measurement_count = int(summary.rejected_count)
    return msg


# BatPlan's modes, both ways; a message's unknown mode becomes a mode name the controller
# refuses (with a warning), not an exception in a callback.
PLAN_MODES = {bat_plans.HOLD: BatPlan.MODE_HOLD, bat_plans.SINUSOID: BatPlan.MODE_SINUSOID,
              bat_plans.STRIKE: BatPlan.MODE_STRIKE}
_PLAN_MODE_NAMES = {code: name for name, code in PLAN_MODES.items()}
# builtin_interfaces/Time has an int32 second: "no end" (inf) travels as its largest value.
TIME_NEVER = Time(sec=2**31 - 1, nanosec=999_999_999)


def _plan_time(seconds: float) -> Time:
    """A plan's time as a Time: inf as TIME_NEVER; NaN (a field the mode does not use) as 0."""
    if math.isinf(seconds) and seconds > 0:
        return TIME_NEVER
    if not math.isfinite(seconds) or seconds < 0:
        return Time()
    return to_time(min(seconds, to_seconds(TIME_NEVER)))


def _plan_seconds(stamp: Time) -> float:
    return math.inf if stamp.sec >= TIME_NEVER.sec else to_seconds(stamp)


def bat_plan(plan: bat_plans.BatPlan) -> BatPlan:
    """BatPlan message from a core plan; its header stamp is the plan's ``stamp``."""
    msg = BatPlan()
    msg.header.stamp = _plan_time(plan.stamp)
    msg.header.frame_id = WORLD_FRAME
    msg.mode = PLAN_MODES[plan.mode]
    msg.strategy = plan.strategy
    msg.amplitude, msg.angular_frequency = float(plan.amplitude), float(plan.frequency)
    msg.start_time, msg.end_time = _plan_time(plan.start_time), _plan_time(plan.end_time)
    msg.strike_time = _plan_time(plan.strike_time)
    msg.strike_angle = float(plan.strike_angle)
    msg.strike_angular_velocity = float(plan.strike_rate)
    msg.expected_cost, msg.planning_time = float(plan.expected_cost), float(plan.planning_time)
    return msg


def plan_from_message(msg: BatPlan) -> bat_plans.BatPlan:
    """Core plan from a BatPlan message (an unknown mode keeps its number in the name)."""
    return bat_plans.BatPlan(
        mode=_PLAN_MODE_NAMES.get(msg.mode, f"unknown mode {msg.mode}"),
        strategy=msg.strategy, amplitude=msg.amplitude, frequency=msg.angular_frequency,
        start_time=_plan_seconds(msg.start_time), end_time=_plan_seconds(msg.end_time),
        strike_time=_plan_seconds(msg.strike_time), strike_angle=msg.strike_angle,
        strike_rate=msg.strike_angular_velocity, expected_cost=msg.expected_cost,
        planning_time=msg.planning_time, stamp=_plan_seconds(msg.header.stamp))


def planner_status(stamp: float, planning_time: float, idle: bool = False) -> PlannerStatus:
    msg = PlannerStatus()
    msg.header.stamp = to_time(stamp)
    msg.planning_time = float(planning_time)
    msg.idle = bool(idle)
    return msg
