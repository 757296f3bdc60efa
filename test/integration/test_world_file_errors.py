"""A bad world file given to a node is one line on stderr and exit status 2, never a traceback.

Four of issue 13's files that ended in a traceback or were accepted, given to ``world_sim`` (which
reads its world file at start-up) as ``ros2 run`` would start it. The processes run side by side:
each loads the compiled kernels (3 s of CPU) before it reads its file, and on a busy two-core
machine four took a minute. Every key's checks are tested without processes in
``test/core/test_world_files.py``.
"""

import subprocess
import time

import pytest

from planar_batting_ros import launching

BAD_FILES = {
    "walls": ("walls: 3\n", "walls"),
    "bat_length": ("bat: {length: \"x\"}\n", "bat.length"),
    "goal_deltas": ("goal: {deltas: [0.1, \"a\"]}\n", "goal.deltas[1]"),
    "friction": ("friction: .inf\n", "friction"),
}
START_UP_TIMEOUT = 150.0  # [s] for all of them together, on a loaded two-core machine
pytestmark = pytest.mark.timeout(START_UP_TIMEOUT + 30)  # the first test waits for them all


@pytest.fixture(scope="module")
def world_sim_runs(ros_env, tmp_path_factory):
    """{case: CompletedProcess} of world_sim started on each bad file, all at once."""
    directory = tmp_path_factory.mktemp("bad_worlds")
    processes = {}
    try:
        for case, (text, _) in BAD_FILES.items():
            path = directory / f"{case}.yaml"
            path.write_text(text)
            processes[case] = subprocess.Popen(
                [launching.executable_path("world_sim"), "--ros-args", "-p",
                 f"world_config:={path}"], env=ros_env, stdout=subprocess.PIPE,
                stderr=subprocess.PIPE, text=True)
        runs = {}
        deadline = time.monotonic() + START_UP_TIMEOUT
        for case, process in processes.items():
            try:
                stdout, stderr = process.communicate(
                    timeout=max(deadline - time.monotonic(), 1.0))
            except subprocess.TimeoutExpired:  # the file was taken: the node runs on
                process.kill()
                stdout, stderr = process.communicate()
                stderr += f"\n(still running after {START_UP_TIMEOUT:g} s: killed)"
            runs[case] = subprocess.CompletedProcess(process.args, process.returncode, stdout,
                                                     stderr)
        return runs
    finally:
        for process in processes.values():  # still running only if this fixture failed
            if process.poll() is None:
                process.kill()
                process.wait()


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_world_file_is_one_line_and_exit_2(world_sim_runs, case):
    run = world_sim_runs[case]
    key = BAD_FILES[case][1]
    assert "Traceback" not in run.stderr + run.stdout, run.stderr
    assert run.returncode == 2, run.stderr
    lines = run.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("world_sim: error: "), run.stderr
    assert f"{key} must be" in lines[0], lines[0]
