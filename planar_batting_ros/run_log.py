"""A recorded run as arrays: the truth, the belief, the events, the bat, particle sets on demand.

Topics are chosen by type, not by name, so a namespaced graph (``/rig1/...``) reads the same:
ObjectState is the truth (``world/object_state``), Belief the estimate, WorldEvent the events,
ParticleSet the particles, and the JointState topic ending in ``joint_states`` the bat. A log
from hardware has no world topics; those fields are then None and everything else still reads.
Times are the messages' header stamps (sim time of the state they describe) in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from rclpy.serialization import deserialize_message

from planar_batting_ros.bag import BagReader
from planar_batting_ros.nodes.bag_conversions import message_class

OBJECT_STATE = "planar_batting_msgs/msg/ObjectState"
BELIEF = "planar_batting_msgs/msg/Belief"
WORLD_EVENT = "planar_batting_msgs/msg/WorldEvent"
PARTICLE_SET = "planar_batting_msgs/msg/ParticleSet"
JOINT_STATE = "sensor_msgs/msg/JointState"


def stamp_seconds(header) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


@dataclass
class ParticleSnapshot:
    """One particle set: positions (N, 2) [m], shapes (N,), weights (N,), at ``time`` [s]."""

    time: float
    position: np.ndarray
    shape: np.ndarray
    weight: np.ndarray


@dataclass
class RunLog:
    """Arrays of a recorded run; a field is None when the log has no such topic.

    ``truth``: t, x, y, phi, shape, in_play; ``belief``: t, best (T, 3: x, y, phi), mean
    (T, 2), entropy, shape_probability (T, S), ess; ``events``: t, kind, x, y, detail (a list
    of str: ``delta=0.07`` for a goal pass, which world_sim reports once per delta);
    ``bat``: t, theta.
    """

    path: str
    topics: dict[str, tuple[str, int]]  # name: (type, messages)
    damage: str | None
    truth: dict | None = None
    belief: dict | None = None
    events: dict | None = None
    bat: dict | None = None
    particle_topic: str | None = None
    particle_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    _reader: BagReader | None = None

    @property
    def is_simulated(self) -> bool:
        return self.truth is not None

    def particles_near(self, times) -> list[ParticleSnapshot]:
        """The particle sets whose log times are nearest ``times`` [s] (one pass over the bag)."""
        if self.particle_topic is None or not len(self.particle_times):
            return []
        wanted = sorted({int(np.abs(self.particle_times - t).argmin()) for t in times})
        kind = message_class(PARTICLE_SET)
        snapshots, index = [], 0
        for message in self._reader.messages([self.particle_topic]):
            if index in wanted:
                msg = deserialize_message(message.data, kind)
                snapshots.append(ParticleSnapshot(
                    stamp_seconds(msg.header), np.column_stack([msg.x, msg.y]),
                    np.asarray(msg.shape_id, dtype=int), np.asarray(msg.weight)))
            index += 1
        return snapshots


def topic_of(topics: dict[str, tuple[str, int]], type_name: str, suffix: str = "") -> str | None:
    """The first topic (by name) of that type, and with that name ending if given."""
    names = sorted(name for name, (kind, _) in topics.items()
                   if kind == type_name and name.endswith(suffix))
    return names[0] if names else None


def load_run(path) -> RunLog:
    """Read a bag (directory or .mcap) into a :class:`RunLog` (particle sets stay in the bag)."""
    reader = BagReader(path)
    topics = {name: (record.type_name, record.message_count)
              for name, record in reader.topics.items()}
    chosen = {"truth": topic_of(topics, OBJECT_STATE), "belief": topic_of(topics, BELIEF),
              "events": topic_of(topics, WORLD_EVENT),
              "bat": topic_of(topics, JOINT_STATE, "joint_states")}
    particle_topic = topic_of(topics, PARTICLE_SET)
    rows = {key: [] for key in chosen}
    classes = {key: message_class(topics[name][0]) for key, name in chosen.items() if name}
    by_topic = {name: key for key, name in chosen.items() if name}
    particle_times = []
    for message in reader.messages():
        if message.topic == particle_topic:
            particle_times.append(message.log_time_ns / 1e9)
            continue
        key = by_topic.get(message.topic)
        if key is not None:
            rows[key].append(ROW_OF[key](deserialize_message(message.data, classes[key])))
    log = RunLog(str(path), topics, reader.damage, particle_topic=particle_topic,
                 particle_times=np.array(particle_times), _reader=reader)
    for key, values in rows.items():
        if values:
            setattr(log, key, _columns(values))
    return log


def _truth_row(msg) -> dict:
    return {"t": stamp_seconds(msg.header), "x": msg.x, "y": msg.y, "phi": msg.phi,
            "shape": msg.shape_id, "in_play": msg.in_play}


def _belief_row(msg) -> dict:
    return {"t": stamp_seconds(msg.header), "best": (msg.best.x, msg.best.y, msg.best.phi),
            "best_shape": msg.best.shape_id, "mean": (msg.mean.x, msg.mean.y),
            "entropy": msg.entropy, "shape_probability": tuple(msg.shape_probability),
            "ess": msg.effective_sample_size}


def _event_row(msg) -> dict:
    return {"t": stamp_seconds(msg.header), "kind": msg.kind, "x": msg.x, "y": msg.y,
            "detail": msg.detail}


def _bat_row(msg) -> dict:
    index = list(msg.name).index("bat_joint") if "bat_joint" in msg.name else 0
    theta = msg.position[index] if len(msg.position) > index else np.nan
    return {"t": stamp_seconds(msg.header), "theta": theta}


ROW_OF = {"truth": _truth_row, "belief": _belief_row, "events": _event_row, "bat": _bat_row}


def _columns(rows: list[dict]) -> dict:
    """Rows of scalars or tuples -> a dict of arrays (a ragged tuple column stays a list)."""
    columns = {}
    for key in rows[0]:
        values = [row[key] for row in rows]
        try:
            columns[key] = np.array(values, dtype=float)
        except ValueError:
            columns[key] = values
    return columns
