"""ros2 launch file for a real ROS 2 install: one trial of the whole graph, on sim time.

    ros2 launch planar_batting_ros planar_batting.launch.py [world:=FILE] [strategy:=B]
        [duration:=60.0] [particles:=2000] [seed:=0] [real_time_factor:=1.0] [paced:=true]
        [namespace:=/rig1] [output:=DIR] [parameters:=FILE]

The same graph as ``planar-batting run`` (``make run``, the PyPI path without ``ros2 launch``),
from the same plan (:mod:`planar_batting_ros.bringup`): world_sim (the clock), one camera
process per camera of the world file (read at launch time, hence the OpaqueFunction), the
estimator, the planner, the bat_controller and the recorder (its bag in ``output``/bag;
without ``output``, planar_batting_<date>_<time> in the working directory), with the
parameters of ``config/run.yaml`` under the arguments. An argument left empty keeps the file's
value. world_sim stops stepping after ``duration``; stop the launch with Ctrl-C. Remap topics
for hardware with the usual launch means, or use ``planar-batting run --remap``.
"""

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch_ros.actions import Node

from launch import LaunchDescription

# name: (description); '' keeps config/run.yaml's value. The bring-up's options, same names.
ARGUMENTS = {
    "world": "world file (default: the installed config/world.yaml)",
    "strategy": "Table I's strategy, A..J (run.yaml: B)",
    "duration": "sim seconds of the trial (run.yaml: 60)",
    "particles": "the estimator's particle count (run.yaml: 2000)",
    "seed": "seed of every node; -1: from entropy (run.yaml: each node its own)",
    "real_time_factor": "sim seconds per wall second (run.yaml: 1.0)",
    "paced": "true: sim time waits for the planner's decisions; false: the wall clock alone "
             "(run.yaml: true)",
    "namespace": "namespace of the whole graph, e.g. /rig1",
    "output": "the run's directory; the recorder writes its bag in output/bag",
    "parameters": "ROS parameter file (default: the installed config/run.yaml)",
}


def trial_options(values):
    """:class:`TrialOptions` from the launch arguments' strings (empty: not given)."""
    from planar_batting_ros.bringup import TrialOptions
    from planar_batting_ros.errors import ConfigError

    def number(name, kind):
        text = values.get(name, "")
        try:
            return kind(text) if text != "" else None
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise ConfigError(f"launch argument {name} must be {what}, got {text!r}") from None

    paced = values.get("paced", "").strip().lower()
    if paced not in ("", "true", "false"):
        raise ConfigError(f"launch argument paced must be true or false, got {paced!r}")
    return TrialOptions(
        strategy=values.get("strategy") or None, duration=number("duration", float),
        world=values.get("world") or None, particles=number("particles", int),
        seed=number("seed", int), real_time_factor=number("real_time_factor", float),
        paced={"": None, "true": True, "false": False}[paced],
        namespace=values.get("namespace", ""), parameters_file=values.get("parameters") or None,
        output=values.get("output") or None).validate()


def graph_nodes(context, *args, **kwargs):
    """The Node actions, once the arguments (and so the world file's cameras) are known."""
    from planar_batting_ros import bringup

    options = trial_options({name: context.launch_configurations.get(name, "")
                             for name in ARGUMENTS})
    cameras = bringup.camera_names(options.world_path())
    sections = bringup.node_parameters(options, cameras)
    return [Node(package=bringup.PACKAGE, executable=executable, name=name,
                 namespace=options.namespace or None, parameters=[sections[name]],
                 output="screen")
            for name, executable in bringup.graph_members(cameras)]


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value="", description=text)
         for name, text in ARGUMENTS.items()]
        + [OpaqueFunction(function=graph_nodes)])
