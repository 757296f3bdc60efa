"""Every node refuses a bad parameter at start-up: one clear line, a non-zero exit, no trace."""

import subprocess

import pytest

from planar_batting_ros import launching

CASES = [
    ("world_sim", "physics_rate:=10.0", "'physics_rate' must be a number in [50.0, 2000.0], "
                                        "got 10.0"),
    ("world_sim", "physics_rate:=10", "'physics_rate' must be a number in [50.0, 2000.0], got 10"),
    ("world_sim", "real_time_factor:=abc", "'real_time_factor' must be a number"),
    ("world_sim", "use_sim_time:=true", "'use_sim_time' must be false"),
    ("world_sim", "world_config:=/nonexistent/world.yaml", "cannot read world config"),
    ("world_sim", "wait_for_subscribers:=[camera/segment=0]",
     "'wait_for_subscribers' entries must be 'topic' or 'topic=count' with count >= 1"),
    ("world_sim", "paced_by:='planner status'", "'paced_by' must be a topic name"),
    ("world_sim", "pace_frames:=0", "'pace_frames' must be an integer in [1, 1000], got 0"),
    ("camera", "rate:=0.0", "'rate' must be a number in [1.0, 1000.0]"),
    ("camera", "rate:=fast", "'rate' must be a number in [1.0, 1000.0]"),
    ("camera", "noise_stddev:=-0.1", "'noise_stddev' must be"),
    ("estimator", "particle_count:=3", "'particle_count' must be an integer in [7, 1000000]"),
    ("camera", "camera_name:=front", "no camera named 'front' in the world; its cameras: side"),
    ("estimator", "resampling:=stratified", "resampling must be one of"),
    ("estimator", "roughening_floor:=[1.0]", "roughening_floor must be six values"),
    ("estimator", "recovery_slow_rate:=0.5", "recovery_slow_rate must be below"),
]


@pytest.mark.parametrize("executable, assignment, message", CASES,
                         ids=[f"{c[0]}:{c[1].split(':=')[0]}" for c in CASES])
def test_bad_parameter_is_one_line_and_exit_2(ros_env, executable, assignment, message):
    path = launching.executable_path(executable)
    result = subprocess.run([path, "--ros-args", "-p", assignment], env=ros_env,
                            capture_output=True, text=True, timeout=60)
    errors = [line for line in result.stderr.splitlines() if "error" in line]
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert len(errors) == 1 and errors[0].startswith(f"{executable}: error: "), result.stderr
    assert message in errors[0]


def test_a_double_given_as_an_integer_is_accepted(ros_graph):
    """``rate:=50``, as users type it: the camera starts and joins the graph."""
    ros_graph.start_executable("camera", ["--ros-args", "-p", "rate:=50"])
    ros_graph.wait_for_nodes(["camera"], timeout=60)
    assert ros_graph.stop() == {"camera": 0}, ros_graph.report()
