"""Between rclpy and the ROS-free bag layer: QoS profiles, message classes, clock times.

The recorder turns the QoS a publisher offers (as discovery reports it) into a bag
:class:`~planar_batting_ros.bag.QosProfile`, and picks the QoS it subscribes with as rosbag2
does: reliable only if every publisher is, transient-local only if every publisher is (so it
matches them all). Replay publishes with the QoS that was recorded.
"""

from __future__ import annotations

import importlib
import struct

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from planar_batting_ros.bag import BagError, QosProfile
from planar_batting_ros.bag.qos import DURABILITY, HISTORY, LIVELINESS, RELIABILITY

#: Messages a recorder or replay keeps queued per topic; enough for a second of every stream
#: of the graph at its rates, so a busy moment loses nothing.
QUEUE_DEPTH = 1000


def bag_profile(qos: QoSProfile) -> QosProfile:
    """The bag form of an rclpy QoS profile (policy names by rmw's numbering)."""
    return QosProfile(
        history=_name(HISTORY, qos.history), depth=int(qos.depth),
        reliability=_name(RELIABILITY, qos.reliability),
        durability=_name(DURABILITY, qos.durability),
        deadline_ns=int(qos.deadline.nanoseconds), lifespan_ns=int(qos.lifespan.nanoseconds),
        liveliness=_name(LIVELINESS, qos.liveliness),
        liveliness_lease_duration_ns=int(qos.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))


def _name(names: tuple[str, ...], policy) -> str:
    value = int(policy)
    return names[value] if 0 <= value < len(names) else "unknown"


def recording_qos(offered: list[QosProfile], depth: int = QUEUE_DEPTH) -> QoSProfile:
    """The subscription QoS that matches every offered profile and loses the least."""
    reliable = bool(offered) and all(p.reliability == "reliable" for p in offered)
    latched = bool(offered) and all(p.durability == "transient_local" for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def replay_qos(offered: list[QosProfile], depth: int = QUEUE_DEPTH) -> QoSProfile:
    """The publisher QoS of a replayed topic: the first recorded profile's reliability and
    durability (reliable and volatile when unknown), a deep queue, the recorded deadline and
    lifespan only when they were set."""
    profile = offered[0] if offered else QosProfile()
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=max(depth, profile.depth),
        reliability=(ReliabilityPolicy.BEST_EFFORT if profile.reliability == "best_effort"
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if profile.durability == "transient_local"
                    else DurabilityPolicy.VOLATILE),
        liveliness=LivelinessPolicy.AUTOMATIC)
    infinite = 2**63 - 1
    if 0 < profile.lifespan_ns < infinite:
        qos.lifespan = Duration(nanoseconds=profile.lifespan_ns)
    if 0 < profile.deadline_ns < infinite:
        qos.deadline = Duration(nanoseconds=profile.deadline_ns)
    return qos


def message_class(type_name: str):
    """The Python class of ``pkg/msg/Type`` (its package must be installed)."""
    package, _, name = type_name.partition("/msg/")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError, ValueError) as error:
        raise BagError(f"message type {type_name!r} is not installed here") from error


def clock_message_nanoseconds(data: bytes) -> int:
    """The time in a serialized rosgraph_msgs/Clock (CDR: 4-byte header, int32 s, uint32 ns)."""
    byte_order = "<" if data[1] & 1 else ">"  # encapsulation CDR_LE is 0x0001, CDR_BE 0x0000
    seconds, nanoseconds = struct.unpack_from(f"{byte_order}iI", data, 4)
    return seconds * 10**9 + nanoseconds


def clock_nanoseconds(clock) -> int:
    """Integer nanoseconds of an rclpy clock now (sim time when ``use_sim_time``)."""
    return int(clock.now().nanoseconds)
