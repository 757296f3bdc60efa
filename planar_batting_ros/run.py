"""``make run``: bring the node graph up, let it run, bring it down cleanly, say what happened.

Usage::

    python -m planar_batting_ros.run [--duration SECONDS] [--domain-id ID] [--log-dir DIR]

For now it starts every declared node executable whose module exists (``world_sim``, ``camera``,
``estimator`` once they are written), waits until each node has joined the graph, lists the
topics it sees, lets the graph run for ``--duration`` seconds (Ctrl-C ends it early), then stops
every process (SIGINT, then SIGTERM, then SIGKILL) and reports each exit code. Exit status 0 when
every node came up and exited with code 0; 1 with a one-line error otherwise.

The ROS domain is ``--domain-id``, else ``ROS_DOMAIN_ID`` from the environment, else one derived
from this process's pid; discovery is always limited to localhost (see
:func:`planar_batting_ros.launching.ros_environment`).
"""

import argparse
import os
import shutil
import sys
import time

from planar_batting_ros import launching
from planar_batting_ros.errors import PlanarBattingError


def parse_args(argv):
    parser = argparse.ArgumentParser(prog='python -m planar_batting_ros.run',
                                     description='Bring the planar batting node graph up and '
                                                 'down, and report what happened.')
    parser.add_argument('--duration', type=float, default=3.0,
                        help='seconds to keep the graph running once it is up (default 3)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else derived from the pid)')
    parser.add_argument('--startup-timeout', type=float, default=30.0,
                        help='seconds to wait for every node to join the graph (default 30)')
    parser.add_argument('--log-dir', default=None,
                        help='directory for each process output (default: a temporary one)')
    args = parser.parse_args(argv)
    if args.duration < 0 or args.startup_timeout <= 0:
        parser.error('--duration must be >= 0 and --startup-timeout > 0')
    return args


def choose_domain_id(requested):
    if requested is not None:
        return requested
    from_env = os.environ.get('ROS_DOMAIN_ID', '')
    if from_env:
        try:
            return int(from_env)
        except ValueError as error:
            raise launching.LaunchError(f'ROS_DOMAIN_ID={from_env!r} is not an integer') from error
    return launching.session_domain_id()


def available_nodes():
    """Declared node executables split into (startable, not yet written)."""
    startable, missing = [], []
    for name, target in sorted(launching.node_executables().items()):
        (startable if launching.entry_module_exists(target) else missing).append((name, target))
    return startable, missing


def run_graph(graph, names, args):
    """Start ``names``, wait for them, hold for the duration; return True if all came up."""
    for name in names:
        process = graph.start_executable(name)
        print(f'started {name} (pid {process.pid})')
    graph.wait_for_nodes(names, timeout=args.startup_timeout)
    print(f'all {len(names)} node(s) joined ROS domain {graph.domain_id}: {", ".join(names)}')
    for topic, types in sorted(graph.topic_names().items()):
        print(f'  topic {topic} [{", ".join(types)}]')
    deadline = time.monotonic() + args.duration
    while time.monotonic() < deadline:
        graph.raise_if_any_died()
        time.sleep(0.1)


def main(argv=None):
    args = parse_args(argv)
    try:
        env = launching.ros_environment(choose_domain_id(args.domain_id))
        launching.apply_to_current_process(env)
        startable, missing = available_nodes()
        for name, target in missing:
            print(f'skipped {name}: its module {target.split(":")[0]} does not exist yet')
        if not startable:
            print('no node executable exists yet: nothing to run')
            return 0
        return run_and_report(env, [name for name, _ in startable], args)
    except PlanarBattingError as error:
        print(f'error: {str(error).splitlines()[0]}', file=sys.stderr)
        return 1


def run_and_report(env, names, args):
    """Run the graph, stop it, print exit codes; keep the process logs only on failure."""
    shm_before = launching.shm_files()
    problem = None
    with launching.ProcessGraph(env, log_dir=args.log_dir) as graph:
        try:
            run_graph(graph, names, args)
        except KeyboardInterrupt:
            print('interrupted: stopping the graph')
        except launching.LaunchError as error:
            problem = str(error).splitlines()[0]
        codes = graph.close()
    launching.remove_stale_shm(shm_before)
    for name, code in codes.items():
        print(f'stopped {name}: exit code {code}')
    failed = [name for name, code in codes.items() if code != 0]
    if failed and not problem:
        problem = f'not every node exited cleanly: {", ".join(failed)}'
    if problem:
        print(f'error: {problem} (process output in {graph.log_dir})', file=sys.stderr)
        return 1
    if args.log_dir is None:
        shutil.rmtree(graph.log_dir, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
