"""``planar-batting run`` (``make run``): one trial of the whole graph, recorded, summarised.

    planar-batting run [--strategy B] [--duration 60] [--world FILE] [--particles N]
                       [--seed S] [--real-time-factor F] [--namespace NS]
                       [--remap FROM:=TO ...] [--output DIR] [--parameters FILE]

What ``ros2 launch`` is on a full ROS install, for the PyPI path that has none: it starts
world_sim, one camera process per camera of the world file, the estimator, the planner, the
bat_controller and the recorder as separate processes (:mod:`planar_batting_ros.bringup` says
which, with which parameters; a node whose executable is not declared is skipped and named),
every node but world_sim on sim time. world_sim holds sim time at 0 until every node is
subscribed, then runs the trial (``duration`` s of sim time at ``real_time_factor``) and stops.
Meanwhile a progress line shows the sim time reached; then every process is stopped (SIGINT;
the recorder last, so it finishes its bag with everything) and a summary is printed: goal
passes per delta, drains and impacts, the planner's plans, the estimator's error per 10 s of
sim time (the tally of :mod:`planar_batting_ros.trial_summary`, fed by an observer node in this
process), the bag, and each node's own closing line.

The real-time factor is 1.0 unless asked (config/run.yaml): world_sim paces by the wall clock
and nothing pushes back, so a clock faster than the estimator keeps up with drops camera frames
and makes strikes late. At 1.0 the estimator kept up with 2,000 particles on a busy 2-core
machine (README); the planner's strategy B took seconds per decision on this machine under
heavy load (its closing line counts strikes decided too late), where a factor below 1 helps.

The run's directory (``--output``, default ``runs/<UTC date-time>``) holds ``parameters.yaml``
(what every node was given), ``logs/<process>.log`` and the bag (``bag/``).

Exit status: 0 when the trial ran and every process stopped cleanly; 1 when a process died
(its last lines are printed) or would not stop; 2 for bad input (one line); 130 after Ctrl-C
or SIGTERM, which stop the graph cleanly first. Discovery stays on this host, in the domain
``--domain-id``, else ``ROS_DOMAIN_ID``, else one derived from the pid (DESIGN §8).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from planar_batting_ros import bringup, launching
from planar_batting_ros.core.config import load_world_config
from planar_batting_ros.errors import ConfigError
from planar_batting_ros.trial_summary import NANOSECONDS, TrialTally, summary_lines

UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"  # rmw's name for an endpoint's node not yet known
PROGRESS_PERIOD = 0.5  # [s of wall time] between progress lines on a terminal
PROGRESS_SIM_STEP = 10.0  # [s of sim time] between progress lines in a log (not a terminal)
DRAIN_WAIT = 10.0  # [s of wall time] at most, for the last beliefs after the trial's end
DRAIN_QUIET = 1.0  # [s of wall time] without a belief after which the estimator is done
TAIL_LINES = 15  # a dead process's last lines shown
STOP_WAITS = {"sigint_timeout": 30.0, "sigterm_timeout": 10.0}  # [s of wall time]


class OptionParser(argparse.ArgumentParser):
    """argparse whose errors are one line (a :class:`ConfigError`), not usage and exit."""

    def error(self, message):
        raise ConfigError(message)


def parse_args(argv):
    parser = OptionParser(prog="planar-batting run",
                          description="One trial of the whole node graph on sim time, "
                                      "recorded to MCAP, with a summary.")
    parser.add_argument("--strategy", help="Table I's strategy, A..J (default: config/run.yaml, B)")
    parser.add_argument("--duration", type=float, help="sim seconds of the trial (default 60)")
    parser.add_argument("--world", help="world file (default: config/world.yaml)")
    parser.add_argument("--particles", type=int, help="the estimator's particle count (2000)")
    parser.add_argument("--seed", type=int,
                        help="seed of every node (-1: from entropy; default: config/run.yaml)")
    parser.add_argument("--real-time-factor", type=float,
                        help="sim seconds per wall second (default 1.0: what the graph was "
                             "measured to keep up with)")
    parser.add_argument("--paced", action=argparse.BooleanOptionalAction, default=None,
                        help="sim time waits for the planner's decisions, as in Table I's "
                             "lockstep runs (default: config/run.yaml, paced); --no-paced: "
                             "by the wall clock alone, decisions take sim time")
    parser.add_argument("--namespace", default="", help="namespace of the whole graph, e.g. /rig1")
    parser.add_argument("--remap", action="append", default=[], metavar="FROM:=TO",
                        help="remap a topic in every node (repeatable), e.g. "
                             "joint_states:=/arm/joint_states")
    parser.add_argument("--output", help="the run's directory (default runs/<date-time>)")
    parser.add_argument("--parameters", help="ROS parameter file (default config/run.yaml)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else from the pid)")
    parser.add_argument("--startup-timeout", type=float, default=300.0,
                        help="wall seconds for the graph to start sim time (default 300)")
    args = parser.parse_args(argv)
    remaps = []
    for entry in args.remap:
        source, separator, target = entry.partition(":=")
        if not separator:
            raise ConfigError(f"--remap takes FROM:=TO, got {entry!r}")
        remaps.append((source.strip(), target.strip()))
    options = bringup.TrialOptions(
        strategy=args.strategy, duration=args.duration, world=args.world,
        particles=args.particles, seed=args.seed, real_time_factor=args.real_time_factor,
        paced=args.paced, namespace=args.namespace, remaps=remaps, parameters_file=args.parameters,
        output=args.output or default_output()).validate()
    if not args.startup_timeout > 0:
        raise ConfigError(f"--startup-timeout must be > 0, got {args.startup_timeout:g}")
    return options, args


def default_output() -> str:
    return str(Path("runs") / datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S"))


def choose_domain_id(requested):
    if requested is not None:
        return requested
    from_env = os.environ.get("ROS_DOMAIN_ID", "")
    if from_env:
        try:
            return int(from_env)
        except ValueError as error:
            raise launching.LaunchError(f"ROS_DOMAIN_ID={from_env!r} is not an integer") from error
    return launching.session_domain_id()


def check_nodes_installed() -> None:
    """Refuse a trial unless every node of the graph has its executable declared and its
    module importable: a graph without its estimator or its planner would run, record and
    summarise a trial in which nothing bats."""
    declared = launching.node_executables()
    missing = [node for node in bringup.NODE_ORDER
               if node not in declared or not launching.entry_module_exists(declared[node])]
    if missing:
        raise ConfigError(f"not installed: {', '.join(missing)} (run make install); a trial "
                          f"needs every node of {', '.join(bringup.NODE_ORDER)}")


def prepare_output(path: Path) -> None:
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise ConfigError(f"output directory {path} exists and is not empty")
    try:
        (path / "logs").mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ConfigError(f"cannot make output directory {path}: {error.strerror}") from None


class TrialObserver:
    """A node in this process that feeds a :class:`TrialTally` (its executor in a thread)."""

    def __init__(self, domain_id: int, namespace: str, tally: TrialTally, cameras=()):
        import rclpy
        from planar_batting_msgs.msg import (
            BatPlan,
            Belief,
            CameraSegment,
            ObjectState,
            WorldEvent,
        )
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        from planar_batting_ros.nodes.camera import segment_topic
        from planar_batting_ros.nodes.common import CLOCK_QOS, EVENT_QOS
        from planar_batting_ros.nodes.conversions import to_nanoseconds as stamp_ns

        # The summary wants every message: a deep history, so a busy machine that delays this
        # process's executor drops nothing (the nodes' sensor streams keep 100).
        deep = EVENT_QOS

        kinds = {WorldEvent.KIND_IMPACT_BAT: "impact_bat", WorldEvent.KIND_IMPACT_WALL:
                 "impact_wall", WorldEvent.KIND_GOAL_PASS: "goal_pass",
                 WorldEvent.KIND_DRAIN: "drain", WorldEvent.KIND_SERVE: "serve"}
        self.tally = tally
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"run_observer_{os.getpid()}", namespace=namespace or "/",
                                      context=self.context, enable_rosout=False,
                                      start_parameter_services=False)
        node = self.node
        node.create_subscription(Clock, "/clock", lambda m: tally.on_clock(
            stamp_ns(m.clock) / NANOSECONDS), CLOCK_QOS)
        node.create_subscription(WorldEvent, "world/events", lambda m: tally.on_event(
            kinds.get(m.kind, str(m.kind)), m.detail), deep)
        node.create_subscription(ObjectState, "world/object_state", lambda m: tally.on_truth(
            stamp_ns(m.header.stamp), m.x, m.y, m.in_play), deep)
        node.create_subscription(Belief, "estimator/belief", lambda m: tally.on_belief(
            stamp_ns(m.header.stamp), m.mean.x, m.mean.y), deep)
        modes = {BatPlan.MODE_HOLD: "HOLD", BatPlan.MODE_SINUSOID: "SINUSOID",
                 BatPlan.MODE_STRIKE: "STRIKE"}
        node.create_subscription(BatPlan, "planner/bat_plan", lambda m, info: tally.on_plan(
            modes.get(m.mode, str(m.mode)), stamp_ns(m.header.stamp),
            info["source_timestamp"] / NANOSECONDS), deep)
        for camera in cameras:
            node.create_subscription(CameraSegment, segment_topic(camera), lambda m, info:
                                     tally.on_segment(stamp_ns(m.header.stamp),
                                                      info["source_timestamp"] / NANOSECONDS),
                                     deep)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(node)
        self.thread = threading.Thread(target=self._spin, name="run observer", daemon=True)
        self.thread.start()

    def missing_subscribers(self, entries) -> list[str]:
        """The ``topic=count`` entries world_sim waits for that the graph does not show yet,
        as ``topic have/want``."""
        missing = []
        for entry in entries:
            topic, _, count = entry.partition("=")
            have = self.node.count_subscribers(topic)
            if have < int(count or 1):
                missing.append(f"{topic} {have}/{count or 1}")
        return missing

    def _spin(self):
        from rclpy.executors import ExternalShutdownException
        with contextlib.suppress(ExternalShutdownException, RuntimeError):
            self.executor.spin()

    def close(self):
        self.context.try_shutdown()
        self.thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()


class Progress:
    """The progress line: rewritten in place on a terminal, a line per 10 s of sim in a log."""

    def __init__(self, duration: float, stream=sys.stdout):
        self.duration, self.stream = duration, stream
        self.on_terminal = stream.isatty()
        self.next_sim = 0.0
        self.last = 0.0
        self.width = 0

    def show(self, tally: TrialTally, started: float | None, missing=()) -> None:
        now = time.monotonic()
        if started is None:
            text = ("waiting for subscribers before sim time starts: "
                    f"{', '.join(missing) or 'all there'}")
        else:
            # The factor achieved, once a second of wall time makes it mean something.
            rate = (f" ({tally.sim_time / (now - started):.2f}x real time)"
                    if now - started > 1.0 else "")
            error = tally.latest_error()
            text = (f"sim time {tally.sim_time:6.1f} / {self.duration:g} s{rate}  beliefs "
                    f"{len(tally.beliefs)}"
                    f"{f', error {error:.3f} m' if error is not None else ''}  goal passes "
                    f"(largest delta) {tally.goal_passes.get(f'{max(tally.deltas):.2f}', 0)}  "
                    f"drains {tally.events['drain']}  bat impacts {tally.events['impact_bat']}")
        if self.on_terminal:
            if now - self.last >= PROGRESS_PERIOD:
                self.stream.write("\r" + text.ljust(self.width))
                self.width, self.last = len(text), now
                self.stream.flush()
        elif started is not None and tally.sim_time >= self.next_sim:
            print(text, file=self.stream, flush=True)
            self.next_sim = tally.sim_time + PROGRESS_SIM_STEP
        elif started is None and now - self.last >= PROGRESS_SIM_STEP:
            print(text, file=self.stream, flush=True)
            self.last = now

    def end(self) -> None:
        """End the line being rewritten, if any."""
        if self.on_terminal and self.width:
            self.stream.write("\n")
            self.stream.flush()
            self.width = 0


def refuse_a_busy_domain(observer, domain_id: int, namespace: str) -> None:
    """Raise LaunchError if a /clock publisher other than this trial's world_sim is there.

    Its clock would drive this trial's observer and nodes (seen: a test session whose
    pid-derived domain was ours). Checked until sim time starts, as discovery allows.
    """
    ours = (namespace or "/", "world_sim")
    # An endpoint can be discovered before the node that owns it (its name is then unknown,
    # for a moment): such a one is looked at again at the next check, not taken for foreign.
    # Seen on a loaded machine: this trial's own world_sim, nameless, refused its own trial.
    clocks = [(info.node_namespace, info.node_name)
              for info in observer.node.get_publishers_info_by_topic("/clock")
              if info.node_name != UNKNOWN_NODE_NAME]
    if len(clocks) > 1 or any(clock != ours for clock in clocks):
        raise launching.LaunchError(
            f"ROS domain {domain_id} already has a /clock publisher (another graph is running "
            "there): choose another with --domain-id or ROS_DOMAIN_ID")


def run_trial(graph, processes, observer, duration, wait_entries, startup_timeout):
    """Start the processes and follow the trial to its end; raise LaunchError if one dies."""
    tally = observer.tally
    for process in processes:
        started = graph.start_executable(process.executable, ["--ros-args",
                                                              *process.ros_arguments],
                                         name=process.name)
        print(f"started {process.name} (pid {started.pid})", flush=True)
    progress = Progress(duration)
    began, sim_started = time.monotonic(), None
    try:
        while tally.sim_time < duration - 1e-6:
            graph.raise_if_any_died()
            if sim_started is None and tally.sim_time > 0:
                sim_started = time.monotonic()
                progress.end()
                print(f"sim time started after {sim_started - began:.1f} s", flush=True)
            if sim_started is None:
                refuse_a_busy_domain(observer, graph.domain_id, observer.node.get_namespace())
            missing = observer.missing_subscribers(wait_entries) if sim_started is None else ()
            if sim_started is None and time.monotonic() - began > startup_timeout:
                raise launching.LaunchError(f"sim time did not start within "
                                            f"{startup_timeout:g} s; missing subscribers: "
                                            f"{', '.join(missing) or 'none'}")
            progress.show(tally, sim_started, missing)
            time.sleep(0.1)
        wait_for_last_beliefs(graph, tally)
    finally:
        progress.end()


def wait_for_last_beliefs(graph, tally):
    """After the trial's end the estimator may still be working on its last frames."""
    deadline = time.monotonic() + DRAIN_WAIT
    count, quiet_since = len(tally.beliefs), time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - quiet_since < DRAIN_QUIET:
        graph.raise_if_any_died()
        time.sleep(0.1)
        if len(tally.beliefs) != count:
            count, quiet_since = len(tally.beliefs), time.monotonic()


def stop_graph(graph):
    """Stop every process, the recorder last (it must see the others' last messages).

    The waits are generous: on a loaded 2-core machine a node's shutdown (destroying its DDS
    entities, ending its threads) has taken more than 15 s after its closing line, when nodes
    were still interrupted all at once (doc/teardown.md).
    """
    first = [name for name in graph.processes if name != "recorder"]
    codes = graph.stop(first, **STOP_WAITS) if first else {}
    if "recorder" in graph.processes:
        codes.update(graph.stop(["recorder"], **STOP_WAITS))
    return codes


def dead_process_report(graph) -> str:
    lines = []
    for process in graph.processes.values():
        if not process.running() and process.returncode not in (0, None):
            tail = process.output().splitlines()[-TAIL_LINES:]
            lines.append(f"{process.name} exited with code {process.returncode}; its last lines:")
            lines += [f"  | {line}" for line in tail] or ["  | (no output)"]
    return "\n".join(lines)


@contextlib.contextmanager
def signals_as_interrupt():
    """SIGINT and SIGTERM end the trial as Ctrl-C does: the graph is stopped cleanly either way.

    SIGINT is taken explicitly: a shell that is not interactive starts its background jobs
    with SIGINT ignored, and Python then leaves it ignored, so a `kill -INT` (or a test's) would
    not stop a trial started from a script (seen: the Ctrl-C test failed whenever the suite was
    started in the background)."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = {signum: signal.signal(signum, interrupt)
                for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def main(argv=None) -> int:
    options, args = parse_args(sys.argv[1:] if argv is None else argv)
    env = launching.ros_environment(choose_domain_id(args.domain_id))
    # rcutils buffers its console stream when it is a file: a node killed by a signal would
    # take its last lines with it, and those are what a user is shown when a node dies.
    env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
    launching.apply_to_current_process(env)  # before the ament index is asked for config/
    world = load_world_config(options.world_path())
    cameras = [camera.name for camera in world.cameras]
    output = Path(options.output)
    check_nodes_installed()
    sections = bringup.node_parameters(options, cameras, observers=1)
    duration = bringup.trial_duration(sections)
    if not duration > 0:  # 0 is world_sim's "forever", which a trial cannot end on
        raise ConfigError(f"world_sim's duration must be > 0 for a trial, got {duration:g}")
    prepare_output(output)
    parameters_path = output / "parameters.yaml"
    parameters_path.write_text(bringup.parameter_file_text(sections), encoding="utf-8")
    processes = bringup.graph_processes(options, cameras, bringup.NODE_ORDER,
                                        parameters_path.resolve())
    print(f"trial: strategy {sections['planner'].get('strategy', '?')}, {duration:g} s of sim "
          f"time at {sections['world_sim'].get('real_time_factor', 1.0):g}x real time"
          f"{' at most, paced by the planner' if sections['world_sim'].get('paced_by') else ''}"
          f", world "
          f"{sections['world_sim']['world_config']}, ROS domain {env['ROS_DOMAIN_ID']}"
          f"{', namespace ' + options.namespace if options.namespace else ''}; run directory "
          f"{output}")
    trial = Trial(processes, options.namespace, output, world, duration,
                  sections["world_sim"].get("wait_for_subscribers", []))
    return run_and_report(env, trial, args.startup_timeout)


@dataclass
class Trial:
    """What :func:`run_and_report` starts and follows."""

    processes: list
    namespace: str
    output: Path
    world: object  # WorldConfig
    duration: float  # [s of sim time]
    wait_entries: list  # world_sim's wait_for_subscribers


def run_and_report(env, trial: Trial, startup_timeout: float) -> int:
    output, duration = trial.output, trial.duration
    tally = TrialTally(deltas=tuple(trial.world.goal.deltas))
    shm_before = launching.shm_files()
    problem, status = None, 0
    wall_start = time.monotonic()
    with signals_as_interrupt(), launching.ProcessGraph(env, log_dir=output / "logs") as graph:
        observer = TrialObserver(int(env["ROS_DOMAIN_ID"]), trial.namespace, tally,
                                 [camera.name for camera in trial.world.cameras])
        try:
            run_trial(graph, trial.processes, observer, duration, trial.wait_entries,
                      startup_timeout)
        except KeyboardInterrupt:
            print("\ninterrupted: stopping the graph", flush=True)
            status = 130
        except launching.LaunchError as error:
            problem, status = str(error).splitlines()[0], 1
        finally:
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # let the stop finish
            try:
                codes = stop_graph(graph)
            finally:
                observer.close()
    launching.remove_stale_shm(shm_before)
    wall = time.monotonic() - wall_start
    if graph.processes:
        print_summary(tally, trial.world, duration, wall, output, codes,
                      list(graph.processes.values()))
    if status == 1 or any(code != 0 for code in codes.values()):
        report = dead_process_report(graph)
        unclean = [f"{name} ({code})" for name, code in codes.items() if code != 0]
        print(f"error: {problem or 'not every process stopped cleanly: ' + ', '.join(unclean)}"
              f" (logs in {output / 'logs'})", file=sys.stderr)
        if report:
            print(report, file=sys.stderr)
        return 1
    return status


def print_summary(tally, world, duration, wall, output, codes, processes):
    print(f"summary: {tally.sim_time:.1f} of {duration:g} s of sim time in {wall:.1f} s of wall "
          f"time")
    frames = round(duration * min(c.rate for c in world.cameras))
    for line in summary_lines(tally, duration, frames):
        print(line)
    bags = sorted(bringup.bag_directory(output).glob("*.mcap"))
    if bags:
        print(f"recording: {bags[0]} ({bags[0].stat().st_size / 1e6:.1f} MB)")
    else:
        print("recording: none (no recorder ran, or it wrote no bag)")
    print("processes: " + ", ".join(f"{name} exit {code}" for name, code in codes.items()))
    for line in node_reports(processes):
        print(f"  {line}")


def node_reports(processes) -> list[str]:
    """Each node's own summary of its run: the last line it printed as ``<node>: ...`` (the
    estimator's update times, the planner's planning times, the recorder's message count)."""
    reports = []
    for process in processes:
        prefix = f"{process.name}: "
        lines = [line for line in process.output().splitlines()
                 if line.startswith(prefix) and not line.startswith(prefix + " ")]
        if lines:
            reports.append(lines[-1])
    return reports


if __name__ == "__main__":
    from planar_batting_ros import cli
    sys.exit(cli.main(["run", *sys.argv[1:]]))
