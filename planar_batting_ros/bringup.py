"""The graph of one trial: which processes, with which arguments and parameters (ROS-free).

One plan serves both ways of bringing the graph up: ``planar-batting run`` (``make run``, the
PyPI path, where ``ros2 launch`` does not exist) starts its processes, and
``launch/planar_batting.launch.py`` (a real ROS 2 install) turns it into launch_ros ``Node``
actions. Neither decides anything on its own: the node list, one camera process per camera of
the world file, the parameters and the topics world_sim waits for all come from here.

Parameters come from one ROS parameter file, ``config/run.yaml`` (sections ``/**/<node>``),
with the estimator's filter parameters from ``config/estimator.yaml`` under it and the trial's
options (:class:`TrialOptions`) over both. :func:`node_parameters` resolves them into one
section per process, which the bring-up writes to ``<output>/parameters.yaml`` and hands to
every process with ``--params-file``, so a run's log directory says exactly what ran.

Sim time: world_sim is the clock; it holds sim time at 0 until the subscribers listed by
:func:`wait_for_subscribers` are there (DESIGN §8: a message written before the match is lost),
so the recorder and every node see the trial from its first message.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from planar_batting_ros.core.config import load_world_config
from planar_batting_ros.errors import ConfigError

PACKAGE = "planar_batting_ros"
# Table I's strategies (DESIGN §6); the planner node checks the name again.
STRATEGIES = tuple("ABCDEFGHIJ")
# The graph of DESIGN §4 in start order: the world last, so the others are subscribed by the
# time it looks (it waits for them anyway).
NODE_ORDER = ("camera", "estimator", "planner", "bat_controller", "recorder", "world_sim")
CLOCK_NODE = "world_sim"
LARGEST_DURATION = 1e7  # [s] world_sim's own bound on its duration parameter
PACER_TOPIC = "planner/status"  # what a paced world_sim waits for
BAG_DIRECTORY = "bag"


def source_config_path(name: str) -> Path:
    """``config/<name>``: the installed copy (``share/planar_batting_ros/config``), else the
    source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = Path(get_package_share_directory(PACKAGE)) / "config" / name
        if installed.is_file():
            return installed
    except (ImportError, LookupError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
        pass
    return Path(__file__).resolve().parents[1] / "config" / name


@dataclass
class TrialOptions:
    """What a user chooses about one trial; ``None`` keeps the value of the parameter file."""

    strategy: str | None = None
    duration: float | None = None
    world: str | None = None
    particles: int | None = None
    seed: int | None = None
    real_time_factor: float | None = None
    paced: bool | None = None  # world_sim waits for the planner's decisions (run.yaml: yes)
    namespace: str = ""
    remaps: list = field(default_factory=list)  # [(from, to)], applied to every node
    parameters_file: str | None = None  # default config/run.yaml
    output: str | None = None  # the run's directory; the recorder writes <output>/bag

    def validate(self) -> TrialOptions:
        """Raise :class:`ConfigError` (one line) for a value no node would accept."""
        if self.strategy is not None and self.strategy not in STRATEGIES:
            raise ConfigError(f"unknown strategy {self.strategy!r}; allowed: "
                              f"{', '.join(STRATEGIES)}")
        if self.duration is not None and not (math.isfinite(self.duration)
                                              and 0 < self.duration <= LARGEST_DURATION):
            raise ConfigError(f"duration must be a number of seconds in (0, "
                              f"{LARGEST_DURATION:g}], got {self.duration:g}")
        if self.particles is not None and not 10 <= self.particles <= 1_000_000:
            raise ConfigError(f"particle count must be in [10, 1000000], got {self.particles}")
        if self.seed is not None and not -1 <= self.seed <= 2**31 - 1:
            raise ConfigError(f"seed must be -1 (from entropy) or in [0, 2^31 - 1], "
                              f"got {self.seed}")
        if self.real_time_factor is not None and not (
                math.isfinite(self.real_time_factor) and 0.01 <= self.real_time_factor <= 1000):
            raise ConfigError(f"real-time factor must be in [0.01, 1000], "
                              f"got {self.real_time_factor:g}")
        self.namespace = normalized_namespace(self.namespace)
        for source, target in self.remaps:
            if not source or not target or ":=" in source + target:
                raise ConfigError(f"a remapping is FROM:=TO with both names given, got "
                                  f"{source}:={target}")
        return self

    def world_path(self) -> Path:
        return Path(self.world) if self.world else source_config_path("world.yaml")


def normalized_namespace(namespace: str) -> str:
    """``''`` or ``/a/b`` (a leading slash added, a trailing one dropped); checked like rcl."""
    name = (namespace or "").strip()
    if name in ("", "/"):
        return ""
    name = "/" + name.strip("/")
    for part in name[1:].split("/"):
        if not part or not (part[0].isalpha() or part[0] == "_") or not all(
                c.isalnum() or c == "_" for c in part):
            raise ConfigError(f"namespace {namespace!r} must be names of letters, digits and "
                              "underscores (not starting with a digit) separated by '/'")
    return name


def camera_names(world_path) -> list[str]:
    """The cameras of a world file, in its order (a bad file: one-line :class:`ConfigError`)."""
    return [camera.name for camera in load_world_config(world_path).cameras]


def camera_process(camera: str) -> str:
    """Node (and process) name of a camera's process."""
    return f"camera_{camera}"


def _sections(path: Path) -> dict:
    """``{node: ros__parameters}`` of a ROS parameter file, keys without their ``/**/``."""
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise ConfigError(f"cannot read parameter file {path}: {error.strerror}") from None
    except (yaml.YAMLError, UnicodeDecodeError, ValueError):
        raise ConfigError(f"{path} is not a YAML parameter file") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path} is not a ROS parameter file (node: ros__parameters: ...)")
    sections = {}
    for key, value in data.items():
        parameters = value.get("ros__parameters") if isinstance(value, dict) else None
        if not isinstance(parameters, dict):
            raise ConfigError(f"{path}: section {key!r} has no ros__parameters mapping")
        sections[str(key).removeprefix("/**/").lstrip("/")] = parameters
    return sections


def node_parameters(options: TrialOptions, cameras: list[str], nodes=NODE_ORDER,
                    observers: int = 0) -> dict[str, dict]:
    """``{process name: parameters}`` of every node of the trial, resolved.

    run.yaml's section of each node, the estimator's filter parameters beneath it, the
    options over both; ``world_config`` everywhere; each camera's section from ``camera``
    with its ``camera_name``; world_sim's ``wait_for_subscribers`` for a graph of ``nodes``
    (kinds) and ``observers`` (see :func:`wait_for_subscribers`); the recorder's ``output``.
    """
    run_file = Path(options.parameters_file) if options.parameters_file else \
        source_config_path("run.yaml")
    given = _sections(run_file)
    estimator = _sections(source_config_path("estimator.yaml")).get("estimator", {})
    sections = {node: copy.deepcopy(given.get(node, {})) for node in NODE_ORDER}
    sections["estimator"] = {**estimator, **sections["estimator"]}
    chosen = {
        "world_sim": {"duration": options.duration, "real_time_factor": options.real_time_factor,
                      "random_seed": options.seed},
        "camera": {"random_seed": options.seed},
        "estimator": {"particle_count": options.particles, "random_seed": options.seed},
        "planner": {"strategy": options.strategy, "random_seed": options.seed},
    }
    for node, values in chosen.items():
        sections[node].update({k: v for k, v in values.items() if v is not None})
    if sections["planner"].get("strategy") == "A":  # Table I: A's world has no impact noise
        sections["world_sim"]["impact_noise"] = False
    if options.paced is not None:
        sections["world_sim"]["paced_by"] = PACER_TOPIC if options.paced else ""
    if "planner" not in set(nodes):  # nothing would answer: the clock would never move
        sections["world_sim"]["paced_by"] = ""
    sections["world_sim"]["use_sim_time"] = False  # it is the clock
    entries = wait_for_subscribers(nodes, cameras, observers)
    if entries:
        sections["world_sim"]["wait_for_subscribers"] = entries
    if options.output:
        sections["recorder"]["output"] = str(bag_directory(Path(options.output).resolve()))
    world = str(options.world_path().resolve())
    for values in sections.values():
        values["world_config"] = world
    camera_section = sections.pop("camera")
    for name in cameras:
        sections[camera_process(name)] = {**camera_section, "camera_name": name}
    return sections


def parameter_file_text(sections: dict[str, dict]) -> str:
    """A ROS parameter file of resolved sections, keyed ``/**/<node>`` (any namespace)."""
    data = {f"/**/{node}": {"ros__parameters": values} for node, values in sections.items()}
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def trial_duration(sections: dict[str, dict]) -> float:
    """The trial's sim seconds (world_sim's duration)."""
    return float(sections[CLOCK_NODE].get("duration", 0.0))


def wait_for_subscribers(nodes, cameras: list[str], observers: int = 0) -> list[str]:
    """world_sim's ``wait_for_subscribers`` entries for a graph of ``nodes`` (kinds).

    Counts are the subscriptions each node is known to make (DESIGN §4), so sim time starts
    once all of them exist; ``observers`` extra processes (the bring-up's own) subscribe
    ``world/object_state``, ``world/events``, ``estimator/belief`` and ``planner/bat_plan``.
    The recorder subscribes every topic that has a publisher. A count too high would hold sim
    time until world_sim's ``wait_timeout``: only certain subscriptions are counted.
    """
    nodes = set(nodes)
    recorder = int("recorder" in nodes)
    sim_time_nodes = len(cameras) * ("camera" in nodes) + sum(
        node in nodes for node in ("estimator", "planner", "bat_controller", "recorder"))
    wanted = {
        "/clock": sim_time_nodes,
        "world/object_state": len(cameras) * ("camera" in nodes) + observers + recorder,
        "world/events": observers + recorder,
        "joint_states": sum(node in nodes for node in ("estimator", "planner",
                                                        "bat_controller", "recorder")),
    }
    if "estimator" in nodes:
        for name in cameras:
            wanted[f"camera/{name}/segment"] = 1 + recorder
        wanted["estimator/belief"] = ("planner" in nodes) + observers + recorder
        # The planner decides on a belief and the particle set of its stamp (and, paced, sim
        # time waits for that decision).
        wanted["estimator/particles"] = ("planner" in nodes) + recorder
    if "planner" in nodes:
        wanted["planner/bat_plan"] = ("bat_controller" in nodes) + observers + recorder
    return [f"{topic}={count}" for topic, count in wanted.items() if count > 0]


@dataclass
class NodeProcess:
    """One process of the graph: its name, executable and ROS arguments."""

    name: str
    executable: str
    ros_arguments: list


def graph_members(cameras: list[str], nodes=NODE_ORDER) -> list[tuple[str, str]]:
    """``(process name, executable)`` of a graph of ``nodes`` (kinds available), in start
    order: one ``camera_<name>`` per camera."""
    members = []
    for node in (n for n in NODE_ORDER if n in set(nodes)):
        if node == "camera":
            members += [(camera_process(name), "camera") for name in cameras]
        else:
            members.append((node, node))
    return members


def graph_processes(options: TrialOptions, cameras: list[str], nodes,
                    parameters_path) -> list[NodeProcess]:
    """The processes of :func:`graph_members`, each with its ROS arguments: the resolved
    parameter file (:func:`parameter_file_text`), the namespace, the remappings, its name."""
    common = ["--params-file", str(parameters_path)]
    if options.namespace:
        common += ["-r", f"__ns:={options.namespace}"]
    for source, target in options.remaps:
        common += ["-r", f"{source}:={target}"]
    return [NodeProcess(name, executable, [*common, "-r", f"__node:={name}"])
            for name, executable in graph_members(cameras, nodes)]


def bag_directory(output: Path) -> Path:
    """Where the recorder writes the trial's bag (``<output>/bag``)."""
    return Path(output) / BAG_DIRECTORY
