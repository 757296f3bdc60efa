"""``planar-batting run`` (``make run``) as a user runs it: a short trial of the whole graph as
real processes, Ctrl-C, a node that dies, and bad input. What flows is asserted (processes
started, the summary's sections, exit codes, nothing left running), never how fast."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from planar_batting_ros import launching

COMMAND = [str(Path(sys.prefix) / "bin" / "planar-batting"), "run"]
START_DEADLINE = 120.0  # [s of wall time] for every node to be up on a loaded 2-core machine
TRIAL_DEADLINE = 100.0  # [s of wall time] for a 5 s trial, start-up and stop included


def processes_of(run_directory: Path):
    """Pids of live processes started with this run's parameter file."""
    marker = str(run_directory.resolve() / "parameters.yaml").encode()
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                if marker in (proc / "cmdline").read_bytes():
                    pids.append(int(proc.name))
            except OSError:
                pass
    return pids


def log_tails(run_directory: Path, lines: int = 15) -> str:
    """The last lines of every node's log of the run, for a failure's message."""
    tails = []
    for log in sorted((run_directory / "logs").glob("*.log")):
        tail = log.read_text(errors="replace").splitlines()[-lines:]
        tails += [f"--- {log.name}", *tail]
    return "\n".join(tails)


def start_run(ros_env, run_directory, *options):
    return subprocess.Popen([*COMMAND, "--output", str(run_directory), *options], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def wait_for_line(run_log: Path, text: str, process, timeout: float):
    """Wait until the process's output file holds ``text``."""
    deadline = time.monotonic() + timeout
    while text not in (run_log.read_text() if run_log.exists() else ""):
        assert process.poll() is None, f"the run ended early ({process.returncode})"
        assert time.monotonic() < deadline, f"no {text!r} within {timeout:g} s"
        time.sleep(0.2)


@pytest.fixture
def run_directory(tmp_path):
    directory = tmp_path / "run"
    yield directory
    left = processes_of(directory)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"processes of the run were left running: {left}"


@pytest.mark.timeout(300)
def test_a_short_trial_runs_end_to_end(ros_env, run_directory):
    declared = launching.node_executables()
    run = start_run(ros_env, run_directory, "--duration", "5", "--seed", "4",
                    "--particles", "200")
    try:
        out, err = run.communicate(timeout=START_DEADLINE + TRIAL_DEADLINE)
    except subprocess.TimeoutExpired:
        run.send_signal(signal.SIGINT)  # the run stops its graph and prints what it saw
        try:
            out, err = run.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            run.kill()
            out, err = run.communicate()
        raise AssertionError(f"the run did not end within {START_DEADLINE + TRIAL_DEADLINE:g} "
                             f"s\n{out}\n{err}\n{log_tails(run_directory)}") from None
    assert run.returncode == 0, f"{out}\n{err}"
    assert "Traceback" not in out + err
    for name in ("world_sim", "camera_side", "camera_overhead", "estimator"):
        assert f"started {name} (pid" in out
    for name in ("planner", "bat_controller", "recorder"):
        assert (f"started {name} (pid" in out) == (name in declared)
    assert "sim time started after" in out
    assert "summary: 5.0 of 5 s of sim time" in out
    assert "goal passes per delta [m]: 0.07: " in out
    assert "drains: " in out and "bat impacts: " in out
    beliefs = next(line for line in out.splitlines() if line.startswith("estimator: "))
    assert int(beliefs.split()[1]) > 50, beliefs  # 50 Hz for 5 s, some frames may queue
    assert "      0-5     s" in out  # the error table's one row
    assert "camera-to-plan latency: p50 " in out  # B's plans are decided on beliefs
    assert "recording: " in out
    if "recorder" in declared:
        assert ".mcap" in out.split("recording: ")[1].splitlines()[0]
    assert all(f"{name} exit 0" in out for name in ("world_sim", "estimator"))
    assert "  estimator: " in out  # the node's own closing line
    parameters = (run_directory / "parameters.yaml").read_text()
    assert "particle_count: 200" in parameters
    assert (run_directory / "logs" / "world_sim.log").is_file()


@pytest.mark.timeout(480)
def test_ctrl_c_stops_the_graph_cleanly(ros_env, run_directory, tmp_path):
    log = tmp_path / "run.log"
    with open(log, "w") as output:
        run = subprocess.Popen([*COMMAND, "--output", str(run_directory), "--duration", "600",
                                "--particles", "200"], env=ros_env, stdout=output,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        wait_for_line(log, "sim time started after", run, START_DEADLINE)
        run.send_signal(signal.SIGINT)
        # A hang guard, not a speed test: on a loaded machine the planner may be seconds into
        # a decision (compiled code, not interruptible) when the signal comes.
        try:
            code = run.wait(timeout=150)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"the run did not stop\n{log.read_text()[-3000:]}") from None
        assert code == 130, log.read_text()[-3000:]
    finally:
        if run.poll() is None:
            run.kill()
    text = log.read_text()
    assert "interrupted: stopping the graph" in text
    assert "goal passes per delta" in text
    assert "world_sim exit 0" in text and "Traceback" not in text


@pytest.mark.timeout(240)
def test_a_node_that_dies_ends_the_run_with_its_last_lines(ros_env, run_directory, tmp_path):
    log = tmp_path / "run.log"
    with open(log, "w") as output:  # namespaced: sim time starts only if the waits resolve
        run = subprocess.Popen([*COMMAND, "--output", str(run_directory), "--duration", "600",
                                "--particles", "200", "--namespace", "rig1"], env=ros_env,
                               stdout=output,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        wait_for_line(log, "sim time started after", run, START_DEADLINE)
        # Its start-up line written: the node was up and working when it was killed.
        wait_for_line(run_directory / "logs" / "estimator.log", "particles", run, 60)
        estimator = next(pid for pid in processes_of(run_directory)
                         if b"__node:=estimator" in Path(f"/proc/{pid}/cmdline").read_bytes())
        os.kill(estimator, signal.SIGKILL)
        assert run.wait(timeout=60) == 1
    finally:
        if run.poll() is None:
            run.kill()
    text = log.read_text()
    assert "process exited early: estimator (exit code -9)" in text
    assert "estimator exited with code -9; its last lines:" in text
    assert "  | [INFO]" in text and "particles, cameras side, overhead" in text
    assert "[rig1.estimator]" in text
    assert "world_sim exit 0" in text


def test_a_domain_with_another_clock_is_refused(ros_env, rclpy_node, run_directory):
    from rosgraph_msgs.msg import Clock

    rclpy_node.node.create_publisher(Clock, "/clock", 10)  # another graph's clock
    result = subprocess.run([*COMMAND, "--output", str(run_directory), "--duration", "5"],
                            env=ros_env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 1
    # The first line says why; the trial's processes, stopped while starting, may follow with
    # their last lines (a node stopped in its imports prints Python's KeyboardInterrupt).
    assert result.stderr.splitlines()[0].startswith(
        f"error: ROS domain {ros_env['ROS_DOMAIN_ID']} already has a /clock publisher")


@pytest.mark.parametrize("options, message", [
    (["--strategy", "K"], "unknown strategy 'K'; allowed: A, B"),
    (["--world", "/no/such/world.yaml"], "cannot read world config /no/such/world.yaml"),
    (["--duration", "-5"], "duration must be"),
    (["--no-such-option"], "unrecognized arguments: --no-such-option"),
    (["--duration", "ten"], "argument --duration: invalid float value: 'ten'"),
    (["--remap", "joint_states"], "--remap takes FROM:=TO"),
])
def test_bad_input_is_one_line_and_starts_nothing(ros_env, tmp_path, options, message):
    result = subprocess.run([*COMMAND, "--output", str(tmp_path / "run"), *options],
                            env=ros_env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.count("\n") == 1, result.stderr
    assert result.stderr.startswith("planar-batting run: error: ")
    assert message in result.stderr
    assert not (tmp_path / "run").exists()


def test_an_output_directory_in_use_is_refused(ros_env, tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "something").write_text("")
    result = subprocess.run([*COMMAND, "--output", str(tmp_path / "run")], env=ros_env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip() == (f"planar-batting run: error: output directory "
                                     f"{tmp_path / 'run'} exists and is not empty")
