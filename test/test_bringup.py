"""The trial's plan (planar_batting_ros.bringup), its summary's tally, and the launch file that
shares the plan: no processes here (the command's graph test is test/integration/test_run.py)."""

import importlib.util
import math
import sys
import types
from pathlib import Path

import pytest
import yaml

from planar_batting_ros import bringup
from planar_batting_ros.errors import ConfigError
from planar_batting_ros.trial_summary import NANOSECONDS, TrialTally, error_rows, summary_lines

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / "launch" / "planar_batting.launch.py"
PAPER_WORLD = ROOT / "config" / "paper_world.yaml"


def test_one_camera_process_per_camera_of_the_world_file():
    options = bringup.TrialOptions().validate()
    cameras = bringup.camera_names(options.world_path())
    assert cameras == ["side", "overhead"]
    assert bringup.camera_names(PAPER_WORLD) == ["side"]
    members = bringup.graph_members(cameras)
    assert members == [("camera_side", "camera"), ("camera_overhead", "camera"),
                       ("estimator", "estimator"), ("planner", "planner"),
                       ("bat_controller", "bat_controller"), ("recorder", "recorder"),
                       ("world_sim", "world_sim")]
    assert bringup.graph_members(cameras, {"world_sim", "camera"})[-1] == ("world_sim",
                                                                          "world_sim")


def test_parameters_come_from_run_yaml_with_the_options_over_them(tmp_path):
    options = bringup.TrialOptions(strategy="E", duration=5.0, particles=300, seed=7,
                                   real_time_factor=2.0, output=str(tmp_path / "run"))
    sections = bringup.node_parameters(options.validate(), ["side", "overhead"])
    assert sections["world_sim"]["duration"] == 5.0
    assert sections["world_sim"]["real_time_factor"] == 2.0
    assert sections["world_sim"]["use_sim_time"] is False
    assert sections["world_sim"]["impact_noise"] is True
    assert sections["estimator"]["particle_count"] == 300
    assert sections["estimator"]["roughening"] == 0.6  # from config/estimator.yaml, beneath
    assert sections["planner"]["strategy"] == "E"
    assert sections["camera_overhead"]["camera_name"] == "overhead"
    assert {s["random_seed"] for name, s in sections.items() if "random_seed" in s} == {7}
    assert all(s["use_sim_time"] for name, s in sections.items() if name != "world_sim")
    assert len({s["world_config"] for s in sections.values()}) == 1
    assert sections["recorder"]["output"] == str((tmp_path / "run" / "bag").resolve())
    defaults = bringup.node_parameters(bringup.TrialOptions().validate(), ["side"])
    assert defaults["planner"]["strategy"] == "B"
    assert defaults["world_sim"]["duration"] == 60.0
    assert "output" not in defaults["recorder"]


def test_sim_time_waits_for_the_planner_unless_told_not_to_or_there_is_none():
    def paced_by(options, nodes=bringup.NODE_ORDER):
        return bringup.node_parameters(options.validate(), ["side"], nodes)["world_sim"].get(
            "paced_by")

    assert paced_by(bringup.TrialOptions()) == "planner/status"  # config/run.yaml
    assert paced_by(bringup.TrialOptions(paced=False)) == ""
    assert paced_by(bringup.TrialOptions(paced=True)) == "planner/status"
    assert paced_by(bringup.TrialOptions(), {"world_sim", "camera", "estimator"}) == ""


def test_strategy_a_runs_in_a_world_without_impact_noise():
    sections = bringup.node_parameters(bringup.TrialOptions(strategy="A").validate(), ["side"])
    assert sections["world_sim"]["impact_noise"] is False


def test_world_sim_waits_for_the_subscribers_of_the_nodes_started():
    full = bringup.wait_for_subscribers(bringup.NODE_ORDER, ["side", "overhead"], observers=1)
    assert "world/object_state=4" in full  # two cameras, the recorder, the observer
    assert "joint_states=4" in full
    assert "camera/side/segment=2" in full and "camera/overhead/segment=2" in full
    assert "planner/bat_plan=3" in full
    today = bringup.wait_for_subscribers({"world_sim", "camera", "estimator"}, ["side"])
    assert today == ["/clock=2", "world/object_state=1", "joint_states=1",
                     "camera/side/segment=1"]


def test_the_resolved_file_reaches_each_node_under_a_namespace(tmp_path):
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    options = bringup.TrialOptions(namespace="rig1/", strategy="C").validate()
    assert options.namespace == "/rig1"
    sections = bringup.node_parameters(options, ["side"])
    path = tmp_path / "parameters.yaml"
    path.write_text(bringup.parameter_file_text(sections))
    seen = {}
    for process in bringup.graph_processes(options, ["side"], {"camera", "planner"}, path):
        context = Context()
        rclpy.init(args=["x", "--ros-args", *process.ros_arguments], context=context,
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = rclpy.create_node("unnamed", context=context, enable_rosout=False,
                                     start_parameter_services=False)
            seen[node.get_fully_qualified_name()] = {
                k: v.value for k, v in node._parameter_overrides.items()}
            node.destroy_node()
        finally:
            context.try_shutdown()
    assert seen["/rig1/camera_side"]["camera_name"] == "side"
    assert seen["/rig1/planner"]["strategy"] == "C"
    assert seen["/rig1/planner"]["use_sim_time"] is True


@pytest.mark.parametrize("options, message", [
    (dict(strategy="K"), "unknown strategy 'K'"),
    (dict(duration=-1.0), "duration must be"),
    (dict(duration=math.inf), "duration must be"),
    (dict(particles=3), "particle count"),
    (dict(real_time_factor=0.0), "real-time factor"),
    (dict(namespace="/1rig"), "namespace"),
    (dict(remaps=[("joint_states", "")]), "remapping"),
])
def test_bad_options_are_one_line(options, message):
    with pytest.raises(ConfigError, match=message) as info:
        bringup.TrialOptions(**options).validate()
    assert "\n" not in str(info.value)


def test_bad_world_and_parameter_files_are_one_line(tmp_path):
    with pytest.raises(ConfigError, match="cannot read world config"):
        bringup.camera_names(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("world_sim: [1, 2]\n")
    with pytest.raises(ConfigError, match="no ros__parameters"):
        bringup.node_parameters(bringup.TrialOptions(parameters_file=str(broken)), ["side"])


def test_a_trial_is_refused_unless_every_node_is_installed(monkeypatch):
    from planar_batting_ros import launching, run

    run.check_nodes_installed()  # this tree's install has them all
    declared = launching.node_executables()
    for node in bringup.NODE_ORDER:  # as a broken install would lack it
        monkeypatch.setattr(launching, "node_executables",
                            lambda d=declared, n=node: {k: v for k, v in d.items() if k != n})
        with pytest.raises(ConfigError, match=rf"not installed: {node} \(run make install\)"
                           ) as info:
            run.check_nodes_installed()
        assert "\n" not in str(info.value)


def test_the_tally_counts_events_and_scores_beliefs_at_their_stamps():
    tally = TrialTally(deltas=(0.07, 0.15))
    for kind, detail in [("goal_pass", "delta=0.15"), ("goal_pass", "delta=0.15"),
                         ("drain", ""), ("impact_bat", ""), ("serve", "shape_id=2")]:
        tally.on_event(kind, detail)
    for k in range(300):  # 15 s of truth at 20 Hz, the object at (k, 0)
        tally.on_truth(k * NANOSECONDS // 20, float(k), 0.0, in_play=k < 280)
    for k in range(0, 300, 2):
        tally.on_belief(k * NANOSECONDS // 20, float(k) + 0.1 * (k >= 200), 0.0)
    tally.on_belief(123, 0.0, 0.0)  # a stamp without a true state is not scored
    tally.on_plan("HOLD")
    tally.on_plan("STRIKE")
    stamps, errors = tally.errors()
    assert len(errors) == 140 and stamps.max() < 14.0
    rows = error_rows(stamps, errors, duration=15.0)
    assert [(start, end, count) for start, end, count, _, _ in rows] == [(0, 10, 100),
                                                                       (10, 15, 40)]
    assert rows[0][3] == 0.0 and rows[1][4] == pytest.approx(0.1)
    lines = summary_lines(tally, duration=15.0)
    assert lines[0] == "goal passes per delta [m]: 0.07: 0  0.15: 2"
    assert lines[1].startswith("drains: 1   bat impacts: 1")
    assert lines[2] == "planner: 2 plans (HOLD 1, STRIKE 1)"
    assert any(line.strip().startswith("10-15") for line in lines)


def test_camera_to_plan_latency_runs_from_the_stamps_last_segment_to_the_plan():
    tally = TrialTally(deltas=(0.1,))
    tally.on_plan("HOLD", 0, 1.0)  # no segment of its stamp: no latency
    for k in range(1, 6):  # two cameras per stamp, the second 2 ms after the first
        tally.on_segment(k * 10**7, 100.0 + k)
        tally.on_segment(k * 10**7, 100.002 + k)
    tally.on_plan("SINUSOID", 3 * 10**7, 103.012)
    tally.on_plan("STRIKE", 5 * 10**7, 105.102)
    assert tally.plan_latencies == pytest.approx([0.010, 0.100])
    assert any(line.startswith("camera-to-plan latency: p50 55 ms") for line in
               summary_lines(tally, duration=1.0))


def fake_launch_modules():
    """Just enough of launch and launch_ros (not on PyPI) to run the launch file's logic."""
    class Action:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    modules = {name: types.ModuleType(name) for name in
               ("launch", "launch.actions", "launch_ros", "launch_ros.actions")}
    modules["launch"].LaunchDescription = lambda entities: list(entities)
    modules["launch.actions"].DeclareLaunchArgument = type("DeclareLaunchArgument", (Action,), {})
    modules["launch.actions"].OpaqueFunction = type("OpaqueFunction", (Action,), {})
    modules["launch_ros.actions"].Node = type("Node", (Action,), {})
    return modules


def load_launch_file(monkeypatch):
    """The launch file as a module, over :func:`fake_launch_modules`."""
    for name, module in fake_launch_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("planar_batting_launch", LAUNCH_FILE)
    launch_file = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_file)
    return launch_file


def test_the_launch_file_starts_the_same_graph_with_the_same_arguments(monkeypatch):
    launch_file = load_launch_file(monkeypatch)
    entities = launch_file.generate_launch_description()
    declared = [e.args[0] if e.args else e.kwargs["name"] for e in entities[:-1]]
    assert set(declared) == {"world", "strategy", "duration", "particles", "seed",
                             "real_time_factor", "paced", "namespace", "output", "parameters"}
    context = types.SimpleNamespace(launch_configurations={
        "world": str(PAPER_WORLD), "strategy": "D", "particles": "500",
        "real_time_factor": "2.0", "paced": "false", "namespace": "/rig1", "duration": "",
        "seed": ""})
    nodes = entities[-1].kwargs["function"](context)
    by_name = {node.kwargs["name"]: node.kwargs for node in nodes}
    assert list(by_name) == ["camera_side", "estimator", "planner", "bat_controller",
                             "recorder", "world_sim"]
    assert all(n["namespace"] == "/rig1" and n["package"] == "planar_batting_ros"
               for n in by_name.values())
    assert by_name["camera_side"]["executable"] == "camera"
    assert by_name["planner"]["parameters"][0]["strategy"] == "D"
    assert by_name["estimator"]["parameters"][0]["particle_count"] == 500
    world_sim = by_name["world_sim"]["parameters"][0]
    assert world_sim["real_time_factor"] == 2.0 and world_sim["duration"] == 60.0
    assert world_sim["paced_by"] == ""
    assert world_sim["world_config"] == str(PAPER_WORLD.resolve())
    assert "camera/side/segment=2" in world_sim["wait_for_subscribers"]


def test_package_xml_declares_what_the_launch_file_needs():
    text = (ROOT / "package.xml").read_text()
    for dependency in ("launch", "launch_ros"):
        assert f"<exec_depend>{dependency}</exec_depend>" in text


def test_run_yaml_is_a_ros_parameter_file_for_every_node():
    data = yaml.safe_load((ROOT / "config" / "run.yaml").read_text())
    assert {key.removeprefix("/**/") for key in data} == {
        "world_sim", "camera", "estimator", "planner", "bat_controller", "recorder"}


def test_the_launch_file_refuses_a_bad_number_in_one_line(monkeypatch):
    launch_file = load_launch_file(monkeypatch)
    with pytest.raises(ConfigError, match="launch argument particles must be an integer"):
        launch_file.trial_options({"particles": "many"})
    with pytest.raises(ConfigError, match="unknown strategy"):
        launch_file.trial_options({"strategy": "Z"})
    with pytest.raises(ConfigError, match="launch argument paced must be true or false"):
        launch_file.trial_options({"paced": "maybe"})


def test_the_strategy_names_are_the_planners():
    from planar_batting_ros.planning.strategies import STRATEGIES

    assert tuple(STRATEGIES) == bringup.STRATEGIES


class GraphAnswers:
    """What rclpy's graph query answers for /clock: (namespace, name) per publisher."""

    def __init__(self, *publishers):
        self.node = self
        self.publishers = [types.SimpleNamespace(node_namespace=ns, node_name=name)
                           for ns, name in publishers]

    def get_publishers_info_by_topic(self, topic):
        assert topic == "/clock"
        return self.publishers


def test_a_busy_domain_is_a_foreign_clock_not_a_nameless_endpoint_of_ours():
    from planar_batting_ros import launching, run

    nameless = ("_NODE_NAMESPACE_UNKNOWN_", run.UNKNOWN_NODE_NAME)
    for fine in [(), (("/", "world_sim"),), (nameless,), (("/", "world_sim"), nameless)]:
        run.refuse_a_busy_domain(GraphAnswers(*fine), 7, "/")
    for busy in [(("/", "world_sim"), ("/", "world_sim")), (("/other", "world_sim"),),
                 (("/", "replay"), nameless)]:
        with pytest.raises(launching.LaunchError, match="domain 7 already has a /clock"):
            run.refuse_a_busy_domain(GraphAnswers(*busy), 7, "/")
