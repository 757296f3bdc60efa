"""Test harness: an isolated ROS domain per test session, and real node processes.

At import (before any test module can import rclpy) this file picks the session's
ROS_DOMAIN_ID (``PBR_TEST_DOMAIN_ID`` if set, else derived from the pytest pid, so parallel runs
do not meet), limits discovery to localhost and sets AMENT_PREFIX_PATH, in ``os.environ``: rclpy
nodes created inside tests and the processes the fixtures start share one private graph.

Fixtures
    ``ros_env``      the environment dict every started process gets (session scope).
    ``ros_graph``    a :class:`planar_batting_ros.launching.ProcessGraph` for one test:
                     ``ros_graph.start_executable('camera', args=[...])`` starts what
                     ``ros2 run planar_batting_ros camera`` starts; ``ros_graph.start(name, argv)``
                     starts any command; ``wait_for_nodes``/``wait_for_topics`` wait with a
                     timeout; ``stop()`` returns exit codes. At teardown every process is stopped
                     (SIGINT one at a time, SIGTERM, SIGKILL), even when the test failed or
                     timed out, and the test fails if one was still alive.
    ``rclpy_node``   an rclpy node in a private context, for talking to the started processes;
                     ``spin_until(predicate, timeout)`` spins it until ``predicate()`` is true.
    ``context``      a private, initialised rclpy Context (no signal handlers), shut down at
                     teardown, for nodes built in-process (``Node(..., context=context)``).

The session removes the Fast DDS ``/dev/shm`` files it created once everything has stopped.
"""

import contextlib
import os
import signal
import time

import pytest

from planar_batting_ros import launching

SESSION_DOMAIN_ID = int(os.environ.get('PBR_TEST_DOMAIN_ID') or launching.session_domain_id())
SESSION_ENV = launching.ros_environment(SESSION_DOMAIN_ID)
launching.apply_to_current_process(SESSION_ENV)
_SHM_BEFORE = launching.shm_files()
_LIVE_GRAPHS = set()


def pytest_report_header(config):
    return (f'ROS_DOMAIN_ID={SESSION_DOMAIN_ID} (localhost only), '
            f'AMENT_PREFIX_PATH={SESSION_ENV["AMENT_PREFIX_PATH"]}')


def pytest_sessionfinish(session, exitstatus):
    for graph in list(_LIVE_GRAPHS):
        graph.close()
    leftovers = launching.child_pids()
    for pid in leftovers:  # a test started a process outside ros_graph and left it running
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    if leftovers:
        print(f'\nerror: the test session left processes running: {leftovers} (killed)')
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
    launching.remove_stale_shm(_SHM_BEFORE)


@pytest.fixture(scope='session')
def ros_env():
    """The environment of every process the harness starts (a copy; edit freely)."""
    return dict(SESSION_ENV)


@pytest.fixture
def ros_graph(ros_env, tmp_path):
    """Processes for one test, stopped at teardown; fails the test if one would not stop."""
    graph = launching.ProcessGraph(ros_env, log_dir=tmp_path / 'process_logs')
    _LIVE_GRAPHS.add(graph)
    try:
        yield graph
    finally:
        graph.close()
        _LIVE_GRAPHS.discard(graph)
    survivors = [p.name for p in graph.processes.values() if p.running()]
    assert not survivors, f'processes survived SIGKILL: {survivors}'


class SpinningNode:
    """An rclpy node in its own context with an executor; see :meth:`spin_until`."""

    def __init__(self, name):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.context = Context()
        rclpy.init(context=self.context, domain_id=SESSION_DOMAIN_ID,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout=10.0):
        """Spin until ``predicate()`` is true; returns False on timeout."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def rclpy_node(request):
    """A :class:`SpinningNode` (``.node`` is the rclpy node) in the session's domain."""
    safe = ''.join(c if c.isalnum() else '_' for c in request.node.name)[:40]
    spinning = SpinningNode(f'pbr_test_{safe}_{os.getpid()}')
    try:
        yield spinning
    finally:
        spinning.close()


@pytest.fixture
def context():
    """A private rclpy context for in-process node tests, shut down at teardown."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        context.try_shutdown()
