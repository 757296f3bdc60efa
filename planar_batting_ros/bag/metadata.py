"""``metadata.yaml`` of a rosbag2 bag directory, version 9 (Jazzy, Kilted).

rosbag2 (and rosbags, and ``ros2 bag info``/``play``) find a bag's files, topics and counts in
this file. Its fields, as rosbag2 writes them for one MCAP file::

    rosbag2_bagfile_information:
      version: 9
      storage_identifier: mcap
      duration: {nanoseconds: ...}
      starting_time: {nanoseconds_since_epoch: ...}
      message_count: ...
      topics_with_message_count:
        - topic_metadata: {name, type, serialization_format: cdr,
                           offered_qos_profiles: [...], type_description_hash: RIHS01_...}
          message_count: ...
      compression_format: ''       # chunks are compressed inside the MCAP, not the file
      compression_mode: ''
      relative_file_paths: [run_0.mcap]
      files: [{path, starting_time, duration, message_count}]
      custom_data: ~
      ros_distro: kilted

Times are those of the messages (the ROS clock of the recorder: sim time in simulation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from planar_batting_ros.bag.errors import BagError
from planar_batting_ros.bag.qos import QosProfile, profiles_as_list, profiles_from

METADATA_FILE = "metadata.yaml"
VERSION = 9
ROS_DISTRO = "kilted"


class MetadataError(BagError):
    """A ``metadata.yaml`` that cannot be read as rosbag2 metadata."""


@dataclass
class TopicRecord:
    """One topic of a bag: what rosbag2 keeps about it, and how many messages it has."""

    name: str
    type_name: str
    offered_qos: list[QosProfile] = field(default_factory=list)
    type_hash: str = ""
    message_count: int = 0
    serialization_format: str = "cdr"


@dataclass
class BagSummary:
    """The contents of ``metadata.yaml``: times in integer nanoseconds of the recorder's clock."""

    files: list[str]
    topics: list[TopicRecord]
    starting_time_ns: int = 0
    duration_ns: int = 0
    storage_identifier: str = "mcap"

    @property
    def message_count(self) -> int:
        return sum(topic.message_count for topic in self.topics)

    def as_dict(self) -> dict:
        """The mapping rosbag2 writes (one file: its times and counts are the bag's)."""
        files = [{"path": name,
                  "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
                  "duration": {"nanoseconds": self.duration_ns},
                  "message_count": self.message_count} for name in self.files]
        topics = [{"topic_metadata": {
                       "name": topic.name,
                       "type": topic.type_name,
                       "serialization_format": topic.serialization_format,
                       "offered_qos_profiles": profiles_as_list(topic.offered_qos),
                       "type_description_hash": topic.type_hash},
                   "message_count": topic.message_count} for topic in self.topics]
        return {"rosbag2_bagfile_information": {
            "version": VERSION,
            "storage_identifier": self.storage_identifier,
            "duration": {"nanoseconds": self.duration_ns},
            "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
            "message_count": self.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": list(self.files),
            "files": files,
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }}

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.as_dict(), default_flow_style=False, sort_keys=False)


def write_metadata(directory: Path, summary: BagSummary) -> Path:
    """Write ``directory/metadata.yaml`` (through a temporary file, so it is never half there)."""
    path = Path(directory) / METADATA_FILE
    partial = path.with_suffix(".yaml.partial")
    partial.write_text(summary.to_yaml())
    partial.replace(path)
    return path


def read_metadata(path: Path) -> BagSummary:
    """Read a rosbag2 ``metadata.yaml`` (version 9 or earlier).

    Raises
    ------
    MetadataError
        If the file is not YAML or lacks the fields every version has.
    """
    try:
        info = yaml.safe_load(Path(path).read_text())["rosbag2_bagfile_information"]
        topics = [TopicRecord(
            name=entry["topic_metadata"]["name"],
            type_name=entry["topic_metadata"]["type"],
            offered_qos=profiles_from(entry["topic_metadata"].get("offered_qos_profiles")),
            type_hash=entry["topic_metadata"].get("type_description_hash", ""),
            message_count=int(entry.get("message_count", 0)),
            serialization_format=entry["topic_metadata"].get("serialization_format", "cdr"))
            for entry in info.get("topics_with_message_count") or []]
        return BagSummary(files=[str(name) for name in info["relative_file_paths"]],
                          topics=topics,
                          starting_time_ns=int(info["starting_time"]["nanoseconds_since_epoch"]),
                          duration_ns=int(info["duration"]["nanoseconds"]),
                          storage_identifier=str(info.get("storage_identifier", "")))
    except OSError as error:
        raise MetadataError(f"cannot read {path}: {error.strerror}") from error
    except (yaml.YAMLError, KeyError, TypeError, ValueError, AttributeError) as error:
        raise MetadataError(f"{path} is not rosbag2 metadata ({type(error).__name__}: "
                            f"{str(error).splitlines()[0] if str(error) else error!r})"
                            ) from error
