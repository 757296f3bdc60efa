"""Messages <-> core objects. Nothing here computes: it only copies fields."""

from __future__ import annotations

import array
import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, PoseWithCovarianceStamped
from planar_batting_msgs.msg import Belief, CameraSegment, ObjectState, ParticleSet, WorldEvent
from sensor_msgs.msg import JointState

from planar_batting_ros.core import rig
from planar_batting_ros.core.camera import CameraReading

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
