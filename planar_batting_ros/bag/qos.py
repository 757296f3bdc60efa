"""Offered QoS profiles as rosbag2 (metadata version 9) writes them, without rclpy.

rosbag2 keeps, for every topic, the QoS profiles its publishers offered, so that ``ros2 bag
play`` republishes with compatible settings. Version 9 writes the policies as lower-case names
(``keep_last``, ``reliable``, ``volatile``, ``automatic``) and each duration as
``{sec, nsec}``; an infinite duration is ``{sec: 9223372036, nsec: 854775807}`` (INT64_MAX
nanoseconds). In ``metadata.yaml`` the profiles are a YAML list; in the MCAP channel metadata
(``offered_qos_profiles``) they are that list dumped to a YAML string.
"""

from __future__ import annotations

from dataclasses import dataclass

import yaml

INFINITE_NS = 2**63 - 1
HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
LIVELINESS = ("system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown",
              "best_available")


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile; policies by their rosbag2 names, durations in nanoseconds."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = "automatic"
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def as_dict(self) -> dict:
        """The profile as rosbag2 version 9 writes it."""
        return {
            "history": self.history,
            "depth": int(self.depth),
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": _duration(self.deadline_ns),
            "lifespan": _duration(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": _duration(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions),
        }

    @classmethod
    def from_dict(cls, entry: dict) -> QosProfile:
        """Read a profile written by rosbag2 (names, or the integers of versions before 9)."""
        def policy(key: str, names: tuple[str, ...]) -> str:
            value = entry.get(key, "unknown")
            if isinstance(value, int) and 0 <= value < len(names):
                return names[value]
            return str(value).lower()

        def nanoseconds(key: str) -> int:
            value = entry.get(key) or {}
            return int(value.get("sec", 0)) * 10**9 + int(value.get("nsec", 0))

        return cls(policy("history", HISTORY), int(entry.get("depth", 0)),
                   policy("reliability", RELIABILITY), policy("durability", DURABILITY),
                   nanoseconds("deadline"), nanoseconds("lifespan"),
                   policy("liveliness", LIVELINESS), nanoseconds("liveliness_lease_duration"),
                   bool(entry.get("avoid_ros_namespace_conventions", False)))


def _duration(nanoseconds: int) -> dict:
    return {"sec": int(nanoseconds) // 10**9, "nsec": int(nanoseconds) % 10**9}


def profiles_as_list(profiles: list[QosProfile]) -> list[dict]:
    """The ``offered_qos_profiles`` value of ``metadata.yaml``."""
    return [profile.as_dict() for profile in profiles]


def profiles_as_yaml(profiles: list[QosProfile]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (``""`` for none, as rosbag2)."""
    if not profiles:
        return ""
    return yaml.safe_dump(profiles_as_list(profiles), default_flow_style=False,
                          sort_keys=False).rstrip("\n")


def profiles_from(value) -> list[QosProfile]:
    """Profiles from either form (a YAML string or a list), as a reader meets them."""
    if isinstance(value, str):
        value = yaml.safe_load(value) if value.strip() else []
    return [QosProfile.from_dict(entry) for entry in value or [] if isinstance(entry, dict)]

