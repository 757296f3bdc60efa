"""planar_batting_ros.launching: the environment every process gets, and process handling
(start, output, early death, SIGINT -> SIGTERM -> SIGKILL escalation, nothing left behind)."""

import os
import signal
import sys
import time

import pytest

from planar_batting_ros import launching

STUBBORN = '''
import signal, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
print('stubborn ready', flush=True)
while True:
    time.sleep(1)
'''

POLITE = '''
import signal, sys, time
def bye(signum, frame):
    print('got', signal.Signals(signum).name, time.monotonic(), flush=True)
    time.sleep(0.1)  # a node's teardown
    print('left', time.monotonic(), flush=True)
    sys.exit(0)
signal.signal(signal.SIGINT, bye)
print('polite ready', flush=True)
while True:
    time.sleep(1)
'''


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f'/proc/{pid}/stat') as stat:  # a zombie is not alive
        return stat.read().split(')')[-1].split()[0] != 'Z'


def test_environment_is_localhost_only_with_explicit_domain():
    base = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_LOCALHOST_ONLY': '0',
            'ROS_STATIC_PEERS': '192.0.2.1', 'AMENT_PREFIX_PATH': '/opt/other:/p'}
    env = launching.ros_environment(42, prefix='/p', base=base)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID'] == '42'
    assert env['ROS_STATIC_PEERS'] == ''
    assert 'ROS_LOCALHOST_ONLY' not in env
    assert env['AMENT_PREFIX_PATH'] == '/p:/opt/other'
    assert base['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'  # the input is not modified


@pytest.mark.parametrize('bad', [-1, 102, '3', None, 1.5])
def test_environment_rejects_bad_domain_ids(bad):
    with pytest.raises(launching.LaunchError, match='ROS_DOMAIN_ID'):
        launching.ros_environment(bad, prefix='/p', base={})


def test_session_domain_ids_are_valid_and_differ_between_neighbouring_pids():
    ids = [launching.session_domain_id(pid) for pid in range(1000, 1100)]
    assert all(1 <= i <= 100 for i in ids)
    assert len(set(ids)) == 100


def test_this_process_runs_in_the_session_environment(ros_env):
    for key in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'AMENT_PREFIX_PATH'):
        assert os.environ[key] == ros_env[key]
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0] == sys.prefix


def test_graph_refuses_an_environment_that_leaves_the_host(ros_env):
    with pytest.raises(launching.LaunchError, match='localhost'):
        launching.ProcessGraph({**ros_env, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})


def test_child_gets_the_environment_and_default_sigint(ros_graph):
    code = ('import os, signal; print(os.environ["ROS_DOMAIN_ID"], '
            'os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"], '
            'signal.getsignal(signal.SIGINT) is signal.default_int_handler)')
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # as in a non-interactive shell
    try:
        process = ros_graph.start('env', [sys.executable, '-c', code])
    finally:
        signal.signal(signal.SIGINT, previous)
    assert process.popen.wait(timeout=30) == 0
    assert process.output().split() == [ros_graph.env['ROS_DOMAIN_ID'], 'LOCALHOST', 'True']


def test_stop_escalates_to_sigkill_and_leaves_nothing(ros_graph):
    stubborn = ros_graph.start('stubborn', [sys.executable, '-c', STUBBORN])
    polite = ros_graph.start('polite', [sys.executable, '-c', POLITE])
    deadline = time.monotonic() + 30
    while not all('ready' in p.output() for p in (stubborn, polite)):
        assert time.monotonic() < deadline, ros_graph.report()
        time.sleep(0.05)
    codes = ros_graph.stop(sigint_timeout=0.5, sigterm_timeout=0.5)
    assert codes == {'stubborn': -signal.SIGKILL, 'polite': 0}
    assert 'got SIGINT' in polite.output()
    assert not alive(stubborn.pid) and not alive(polite.pid)


def test_stop_interrupts_one_process_at_a_time_the_last_started_first(ros_graph):
    """Each process is interrupted only once the one before it has left (Fast DDS's participant
    deletion can wait without end on a peer's departure under way, doc/teardown.md)."""
    processes = [ros_graph.start(f'p{k}', [sys.executable, '-c', POLITE]) for k in range(3)]
    deadline = time.monotonic() + 30
    while not all('ready' in p.output() for p in processes):
        assert time.monotonic() < deadline, ros_graph.report()
        time.sleep(0.05)
    assert ros_graph.stop() == {'p0': 0, 'p1': 0, 'p2': 0}

    def moment(process, word):
        return next(float(line.split()[-1]) for line in process.output().splitlines()
                    if line.startswith(word))

    last_first = processes[::-1]
    for leaving, next_one in zip(last_first, last_first[1:]):
        assert moment(next_one, 'got') > moment(leaving, 'left'), ros_graph.report()


def test_wait_fails_fast_with_the_output_of_a_process_that_died(ros_graph):
    ros_graph.start('crasher', [sys.executable, '-c', 'print("boom here"); raise SystemExit(3)'])
    # Fails fast: well before its timeout, which is far longer than any loaded machine's
    # start-up (the bound is not a speed test).
    started = time.monotonic()
    with pytest.raises(launching.LaunchError) as info:
        ros_graph.wait_for_nodes(['never_there'], timeout=600)
    assert time.monotonic() - started < 100
    assert 'crasher (exit code 3)' in str(info.value)
    assert 'boom here' in str(info.value)


def test_wait_times_out_naming_what_is_missing(ros_graph):
    ros_graph.start('sleeper', [sys.executable, '-c', 'import time; time.sleep(60)'])
    with pytest.raises(launching.LaunchError, match=r"timed out .* \['/no_such_topic'\]"):
        ros_graph.wait_for_topics(['no_such_topic'], timeout=0.5)
    assert ros_graph.stop() == {'sleeper': -signal.SIGINT}


def test_start_executable_rejects_unknown_names(ros_graph):
    with pytest.raises(launching.LaunchError, match='not an executable file'):
        ros_graph.start_executable('no_such_node')


def test_stale_shared_memory_files_are_removed(ros_graph):
    echo = os.path.join(os.path.dirname(__file__), 'integration', 'msg_echo.py')
    before = launching.shm_files()
    ros_graph.start('msg_echo', [sys.executable, echo, 'Belief'])
    ros_graph.wait_for_nodes(['msg_echo'], timeout=30)
    assert launching.shm_files() - before, 'Fast DDS made no /dev/shm files: nothing to test'
    # Stopped either way: a SIGINT that lands before the node spins ends it by the signal.
    assert ros_graph.stop()['msg_echo'] in (0, -signal.SIGINT)
    launching.remove_stale_shm(before)
    left = launching.shm_files() - before
    assert not left - launching.shm_files_in_use(), 'stale files were left behind'
