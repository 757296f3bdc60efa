"""Start, watch and stop the package's executables as real processes (one copy, used everywhere).

``make run`` (through :mod:`planar_batting_ros.run`) and the graph-test harness
(``test/conftest.py``) both start nodes with this module; nothing else starts ROS processes.

Environment
    :func:`ros_environment` builds the environment of every process we start: discovery limited
    to this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, no static peers), an explicit
    ``ROS_DOMAIN_ID``, and ``AMENT_PREFIX_PATH`` naming the environment's prefix first (with the
    PyPI wheels of DESIGN §8, activating the venv does not set it, and ament_index lookups fail
    without it). A process that itself joins the graph (the test process, the ``run`` CLI) must
    put the same values into ``os.environ`` before ``rclpy.init``; :class:`ProcessGraph` refuses to
    observe the graph otherwise.

Processes
    :class:`ProcessGraph` starts executables with default signal dispositions (a non-interactive
    shell starts background jobs with SIGINT ignored), each in its own session, with its output
    kept in a log file; waits for node names or topics to appear, with a timeout, failing early
    with the output of any process that died; and stops every process with SIGINT (one at a
    time, doc/teardown.md), then SIGTERM, then SIGKILL, so that none is left behind. Children
    also get SIGKILL if the starting process dies (``PR_SET_PDEATHSIG``): start them from a
    thread that outlives them (the main thread).

Fast DDS leaves ``/dev/shm/fastdds_*`` files behind; :func:`shm_files` and
:func:`remove_stale_shm` let a session remove the ones it created that no live process uses.
"""

import contextlib
import ctypes
import importlib.metadata
import importlib.util
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from planar_batting_ros.errors import PlanarBattingError

PACKAGE = 'planar_batting_ros'
#: Largest ROS_DOMAIN_ID that is safe on Linux for any number of participants.
MAX_DOMAIN_ID = 101
SHM_DIR = Path('/dev/shm')
SHM_PATTERNS = ('fastdds_*', 'sem.fastdds_*')
_PR_SET_PDEATHSIG = 1


#: [s] how long :meth:`ProcessGraph.stop` waits for one interrupted process before the next.
STOP_TURN = 3.0
#: [s] after a process exits, for its peers to take in its departure.
DEPARTURE_SETTLE = 0.05


def _wait_for_exit(processes, deadline):
    """Wait until every one of ``processes`` has exited or ``deadline`` (monotonic) passes;
    whether they all exited."""
    while any(p.running() for p in processes):
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.02)
    return True


class LaunchError(PlanarBattingError):
    """A process could not be started, did not come up in time, or died."""


def session_domain_id(seed=None):
    """A ROS_DOMAIN_ID in 1..100 derived from ``seed`` (default: this process's pid).

    Parallel sessions (test runs, ``make run``) get different domains unless their pids agree
    modulo 100; with localhost-only discovery they could only ever meet on this machine.
    """
    seed = os.getpid() if seed is None else seed
    return 1 + seed % 100


def default_prefix():
    """The ament prefix of this interpreter's environment.

    ``sys.prefix`` when it holds an ament index (the project's venv, where the PyPI wheels and
    our packages are installed); otherwise the first entry of ``AMENT_PREFIX_PATH`` (a sourced
    ROS install or colcon workspace).
    """
    if (Path(sys.prefix) / 'share' / 'ament_index').is_dir():
        return str(Path(sys.prefix))
    entries = [e for e in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if e]
    if entries:
        return entries[0]
    raise LaunchError(f'no ament prefix: {sys.prefix} has no share/ament_index and '
                      'AMENT_PREFIX_PATH is empty')


def ros_environment(domain_id, prefix=None, base=None):
    """The environment for every ROS process we start (and for our own process).

    Parameters
    ----------
    domain_id : int
        ROS_DOMAIN_ID, 0..101.
    prefix : str, optional
        Ament prefix to put first on AMENT_PREFIX_PATH (default :func:`default_prefix`).
    base : mapping, optional
        Environment to start from (default ``os.environ``); it is not modified.

    Returns
    -------
    dict
        A new environment mapping.
    """
    if not isinstance(domain_id, int) or not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise LaunchError(f'ROS_DOMAIN_ID must be an integer in 0..{MAX_DOMAIN_ID}, '
                          f'got {domain_id!r}')
    env = dict(os.environ if base is None else base)
    prefix = str(prefix or default_prefix())
    others = [e for e in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if e and e != prefix]
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([prefix] + others)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_STATIC_PEERS'] = ''
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated; conflicts with the discovery range
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('OPENBLAS_NUM_THREADS', '1')  # see planar_batting_ros/__init__.py
    return env


def apply_to_current_process(env):
    """Put the ROS variables of ``env`` into ``os.environ`` (call before importing rclpy)."""
    for key in ('AMENT_PREFIX_PATH', 'ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                'ROS_STATIC_PEERS', 'RMW_IMPLEMENTATION', 'PYTHONUNBUFFERED'):
        os.environ[key] = env[key]
    os.environ.pop('ROS_LOCALHOST_ONLY', None)


def declared_executables(package=PACKAGE):
    """``{name: 'module:function'}`` of the console scripts in the installed package metadata."""
    try:
        entry_points = importlib.metadata.distribution(package).entry_points
    except importlib.metadata.PackageNotFoundError as error:
        raise LaunchError(f'package {package} is not installed (run make install)') from error
    return {ep.name: ep.value for ep in entry_points if ep.group == 'console_scripts'}


def node_executables(package=PACKAGE):
    """The declared executables whose entry point lives in ``<package>.nodes``."""
    return {name: target for name, target in declared_executables(package).items()
            if target.startswith(f'{package}.nodes.')}


def entry_module_exists(target):
    """True when the module of a ``'module:function'`` entry point can be imported."""
    module = target.split(':')[0]
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def executable_path(name, package=PACKAGE):
    """``<prefix>/lib/<package>/<name>`` (where ``ros2 run`` looks), checked to be executable."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError as error:
        raise LaunchError(f'package {package} is not in the ament index '
                          f'(AMENT_PREFIX_PATH={os.environ.get("AMENT_PREFIX_PATH", "")!r})'
                          ) from error
    path = Path(prefix) / 'lib' / package / name
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise LaunchError(f'{path} is not an executable file')
    return path


def _child_setup():
    """Run in the child between fork and exec: default signals, die with the parent."""
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGPIPE):
        signal.signal(signum, signal.SIG_DFL)
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


@dataclass
class ManagedProcess:
    """One process started by a :class:`ProcessGraph`."""

    name: str
    argv: list
    popen: subprocess.Popen
    log_path: Path
    started: float = field(default_factory=time.monotonic)

    @property
    def pid(self):
        return self.popen.pid

    @property
    def returncode(self):
        return self.popen.poll()

    def running(self):
        return self.popen.poll() is None

    def output(self):
        """Everything the process wrote to stdout and stderr so far."""
        try:
            return self.log_path.read_text(errors='replace')
        except FileNotFoundError:
            return ''

    def signal(self, signum):
        """Send ``signum`` to the process's whole process group (it leads its own session)."""
        if self.running():
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.popen.pid, signum)


class ProcessGraph:
    """A set of ROS processes started, watched and stopped together.

    Use it as a context manager (``with ProcessGraph(env) as graph: ...``); leaving the block
    stops every process, whatever happened inside it.

    Parameters
    ----------
    env : dict
        Environment of the processes, from :func:`ros_environment`.
    log_dir : path, optional
        Where each process's output is kept (``<name>.log``); default a fresh temporary directory.
    """

    def __init__(self, env, log_dir=None):
        self.env = dict(env)
        if self.env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST':
            raise LaunchError('refusing to start ROS processes whose discovery is not '
                              'limited to localhost (use ros_environment())')
        self.domain_id = int(self.env['ROS_DOMAIN_ID'])
        self.log_dir = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix='pbr-graph-'))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.processes = {}
        self._observer = None
        self._context = None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()

    # -- starting -------------------------------------------------------------------------

    def start(self, name, argv):
        """Start ``argv`` as the process called ``name``; returns its :class:`ManagedProcess`."""
        if name in self.processes and self.processes[name].running():
            raise LaunchError(f'a process named {name} is already running')
        log_path = self.log_dir / f'{name}.log'
        with open(log_path, 'wb') as log:
            try:
                popen = subprocess.Popen(
                    [str(a) for a in argv], env=self.env, stdin=subprocess.DEVNULL,
                    stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                    preexec_fn=_child_setup)
            except OSError as error:
                raise LaunchError(f'cannot start {name}: {error}') from error
        process = ManagedProcess(name, list(argv), popen, log_path)
        self.processes[name] = process
        return process

    def start_executable(self, executable, args=(), name=None, package=PACKAGE):
        """Start ``<prefix>/lib/<package>/<executable>`` (what ``ros2 run`` would start)."""
        path = executable_path(executable, package)
        return self.start(name or executable, [path, *args])

    # -- watching -------------------------------------------------------------------------

    def _observer_node(self):
        """A private rclpy context and node in this process, for graph queries."""
        if self._observer is None:
            if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST':
                raise LaunchError('this process must run with ROS_AUTOMATIC_DISCOVERY_RANGE='
                                  'LOCALHOST to observe the graph (apply_to_current_process)')
            import rclpy
            from rclpy.context import Context
            from rclpy.signals import SignalHandlerOptions

            self._context = Context()
            rclpy.init(context=self._context, domain_id=self.domain_id,
                       signal_handler_options=SignalHandlerOptions.NO)
            self._observer = rclpy.create_node(f'pbr_graph_observer_{os.getpid()}',
                                               context=self._context,
                                               enable_rosout=False,
                                               start_parameter_services=False)
        return self._observer

    def node_names(self):
        """Fully qualified names of the nodes now visible in the graph."""
        pairs = self._observer_node().get_node_names_and_namespaces()
        return {ns.rstrip('/') + '/' + name for name, ns in pairs}

    def topic_names(self):
        """``{topic: [types]}`` now visible in the graph."""
        return dict(self._observer_node().get_topic_names_and_types())

    def _wait(self, what, missing, timeout):
        deadline = time.monotonic() + timeout
        while True:
            left = missing()
            if not left:
                return
            self.raise_if_any_died()
            if time.monotonic() > deadline:
                raise LaunchError(f'timed out after {timeout:.1f} s waiting for {what} '
                                  f'{sorted(left)}\n{self.report()}')
            time.sleep(0.05)

    def wait_for_nodes(self, names, timeout=20.0):
        """Wait until every node name (``'camera'`` or ``'/ns/camera'``) is in the graph."""
        wanted = {n if n.startswith('/') else '/' + n for n in names}
        self._wait('nodes', lambda: wanted - self.node_names(), timeout)

    def wait_for_topics(self, topics, timeout=20.0):
        """Wait until every topic (``'camera/segment'`` or ``'/camera/segment'``) is advertised."""
        wanted = {t if t.startswith('/') else '/' + t for t in topics}
        self._wait('topics', lambda: wanted - set(self.topic_names()), timeout)

    def raise_if_any_died(self):
        """Raise :class:`LaunchError`, with its output, if a started process has exited."""
        dead = [p for p in self.processes.values() if not p.running()]
        if dead:
            names = ', '.join(f'{p.name} (exit code {p.returncode})' for p in dead)
            raise LaunchError(f'process exited early: {names}\n{self.report()}')

    def report(self, tail_lines=40):
        """Each process's state and the tail of its output, for failure messages."""
        parts = []
        for p in self.processes.values():
            state = 'running' if p.running() else f'exit code {p.returncode}'
            tail = '\n'.join(p.output().splitlines()[-tail_lines:])
            parts.append(f'--- {p.name} (pid {p.pid}, {state}) ---\n{tail}')
        return '\n'.join(parts)

    # -- stopping -------------------------------------------------------------------------

    def stop(self, names=None, sigint_timeout=10.0, sigterm_timeout=5.0):
        """Stop processes (default all) with SIGINT, then SIGTERM, then SIGKILL.

        SIGINT goes to one process at a time, the last started first, each given up to
        :data:`STOP_TURN` to exit and its peers :data:`DEPARTURE_SETTLE` to take in its
        departure before the next is interrupted; what is still running then is waited for up to
        ``sigint_timeout`` from its SIGINT. Interrupted all at once, the nodes deleted their DDS
        participants while each was being told of the others' departures, and Fast DDS's
        participant deletion can wait without end for such a discovery callback (its
        ``set_listener(nullptr)`` spins on the callback's mutex and starves it; eProsima/Fast-DDS
        #6513; native stacks in doc/teardown.md). A teardown with no discovery event under way
        cannot meet it.

        Returns ``{name: exit code}``; a negative code is the signal that ended the process.
        """
        chosen = [self.processes[n] for n in (names or list(self.processes))]
        interrupted = {}
        for p in sorted(chosen, key=lambda p: p.started, reverse=True):
            if not p.running():
                continue
            p.signal(signal.SIGINT)
            interrupted[p.name] = time.monotonic()
            if _wait_for_exit([p], interrupted[p.name] + min(STOP_TURN, sigint_timeout)):
                time.sleep(DEPARTURE_SETTLE)
        alive = [p for p in chosen if p.running()]
        if alive:
            _wait_for_exit(alive, max(interrupted[p.name] for p in alive) + sigint_timeout)
        for signum, timeout in ((signal.SIGTERM, sigterm_timeout), (signal.SIGKILL, 5.0)):
            alive = [p for p in chosen if p.running()]
            for p in alive:
                p.signal(signum)
            _wait_for_exit(alive, time.monotonic() + timeout)
        for p in chosen:  # reap, and make sure no other member of its group survives
            p.popen.wait()
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGKILL)
        return {p.name: p.returncode for p in chosen}

    def close(self):
        """Stop every process and shut down the observer node; safe to call twice."""
        codes = self.stop()
        if self._observer is not None:
            self._observer.destroy_node()
            self._observer = None
        if self._context is not None:
            self._context.try_shutdown()
            self._context = None
        return codes


def child_pids(parent=None):
    """Pids of the live (non-zombie) children of ``parent`` (default: this process)."""
    parent = os.getpid() if parent is None else parent
    children = []
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            fields = (proc / 'stat').read_text().rsplit(')', 1)[1].split()
            if int(fields[1]) == parent and fields[0] != 'Z':
                children.append(int(proc.name))
    return sorted(children)


def shm_files():
    """The Fast DDS shared-memory files now in ``/dev/shm``."""
    files = set()
    for pattern in SHM_PATTERNS:
        files.update(SHM_DIR.glob(pattern))
    return files


def shm_files_in_use():
    """``/dev/shm`` files that some live process has open or mapped."""
    used = set()
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            for fd in (proc / 'fd').iterdir():
                with contextlib.suppress(OSError):
                    used.add(os.readlink(fd))
        with contextlib.suppress(OSError):
            for line in (proc / 'maps').read_text().splitlines():
                if '/dev/shm/' in line:
                    used.add(line[line.index('/dev/shm/'):].replace(' (deleted)', ''))
    return {Path(p) for p in used if p.startswith('/dev/shm/')}


def remove_stale_shm(before):
    """Remove Fast DDS files that appeared since ``before`` (a :func:`shm_files` result) and that
    no live process uses; return the removed paths. Files of other sessions still in use stay."""
    stale = (shm_files() - set(before)) - shm_files_in_use()
    removed = []
    for path in sorted(stale):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
            removed.append(path)
    return removed
