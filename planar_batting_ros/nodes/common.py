"""What every node shares: parameter declaration with descriptors, QoS, config lookup, main.

QoS per kind of topic (written down once, here):

- ``SENSOR_QOS`` for streams (joint states, object state, camera segments, particles, beliefs):
  reliable, volatile, keep last 100. On one host reliability costs little, and the estimator
  should see every camera frame the graph produced; a subscriber that falls behind by 100
  messages loses the oldest, which the filter treats as missing frames.
- ``EVENT_QOS`` for discrete records (world events, bat plans, commands): reliable, keep last
  1000, so bursts of impacts are not dropped.
- ``CLOCK_QOS`` for /clock: reliable, keep last 10 (rclpy's time source subscribes compatibly).

Every node publishes through :class:`TolerantPublisher`: a sample the middleware refuses is
counted and dropped, and the node carries on.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
from pathlib import Path

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    NotInitializedException,
)
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from planar_batting_ros.errors import ConfigError, PlanarBattingError

SENSOR_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                        reliability=ReliabilityPolicy.RELIABLE)
EVENT_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE)
CLOCK_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE)

PACKAGE = "planar_batting_ros"
#: [s] the middleware's share of a node's shut-down (destroying the node, shutting rclpy down,
#: the interpreter's exit) after the node's own ``close``: as long as ``make run`` waits for a
#: stopping node before it sends SIGTERM (run.STOP_WAITS), so that the watchdog never ends a
#: teardown that its caller would still wait for.
TEARDOWN_GRACE = 30.0


class TolerantPublisher:
    """A publisher that outlives a sample the middleware refuses.

    Fast DDS's write fails ("cannot publish data") when it cannot add the sample to the
    writer's history within the writer's blocking time. world_sim died of one, 14 s into a
    `make run` on a saturated 2-core machine, on world/pose, whose only reader was the recorder
    (a reader stopped with SIGSTOP does not cause it: the keep-last history drops its oldest).
    The sample is lost to every reader either way; here it is counted, the topic's first
    refusal is logged, and the node goes on. Everything else is the wrapped publisher's.
    """

    def __init__(self, node, publisher):
        self._node = node
        self._publisher = publisher
        self.refused = 0

    def publish(self, message) -> bool:
        """Publish ``message``; False if the middleware refused it (counted)."""
        try:
            self._publisher.publish(message)
            return True
        except rclpy_implementation.RCLError as error:
            if not self._node.context.ok():
                raise  # the node is shutting down: not a refusal
            if not self.refused:
                self._node.get_logger().warning(
                    f"{self._publisher.topic_name}: the middleware refused a sample, dropped "
                    f"(a reader is not keeping up; the count is in the closing line): {error}")
            self.refused += 1
            return False

    def __getattr__(self, name):
        return getattr(self._publisher, name)


def tolerant_publisher(node, msg_type, topic: str, qos) -> TolerantPublisher:
    """``node.create_publisher(msg_type, topic, qos)``, as a :class:`TolerantPublisher`."""
    return TolerantPublisher(node, node.create_publisher(msg_type, topic, qos))


def refusals(publishers) -> str:
    """The closing line's account of refused samples: ``", 0 samples refused"`` or
    ``", 3 samples refused (/world/pose 3)"``."""
    counts = [(p.topic_name, p.refused) for p in publishers if p.refused]
    total = sum(n for _, n in counts)
    detail = " (" + ", ".join(f"{t} {n}" for t, n in counts) + ")" if counts else ""
    return f", {total} samples refused{detail}"


# How a parameter's type reads in an error. A double may be given as an integer (`rate:=50`,
# as users type it): ROS would refuse that, so doubles are declared with dynamic typing and an
# integer is converted here.
KINDS = {float: "a number", int: "an integer", bool: "true or false", str: "a string",
         list: "a list"}


def default_config_path(name: str) -> str:
    """``share/planar_batting_ros/config/<name>`` of the installed package, else the source's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = Path(get_package_share_directory(PACKAGE)) / "config" / name
        if installed.is_file():
            return str(installed)
    except (ImportError, LookupError, ValueError):
        pass
    return str(Path(__file__).resolve().parents[2] / "config" / name)


def declare(node, name: str, default, description: str, *, low=None, high=None,
            read_only: bool = False):
    """Declare one parameter with a descriptor (description with units, range) and return it.

    A value outside the range, or of the wrong type, raises :class:`ConfigError` naming the
    parameter and what is allowed.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                     dynamic_typing=isinstance(default, float))
    if low is not None and isinstance(default, float):
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                              to_value=float(high), step=0.0)]
    elif low is not None and isinstance(default, int) and not isinstance(default, bool):
        descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                 step=1)]
    kind = KINDS.get(type(default), type(default).__name__)
    allowed = f"{kind} in [{low}, {high}]" if low is not None else kind
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except (InvalidParameterValueException, InvalidParameterTypeException, TypeError,
            ValueError) as error:
        given = getattr(node, "_parameter_overrides", {}).get(name)
        got = f", got {given.value!r}" if given is not None else ""
        raise ConfigError(f"parameter {name!r} must be {allowed}{got} ({description})"
                          ) from error
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if type(value) is not type(default):
        raise ConfigError(f"parameter {name!r} must be {allowed}, got {value!r}")
    if low is not None and not low <= value <= high:
        raise ConfigError(f"parameter {name!r} must be {allowed}, got {value!r}")
    return value


def wait_entries(entries: list[str]) -> dict[str, int]:
    """{topic: subscribers needed} from 'topic' and 'topic=count' entries (blank ones skipped).

    The form of world_sim's and replay's ``wait_for_subscribers``.
    """
    wanted = {}
    for entry in (e.strip() for e in entries):
        if not entry:
            continue
        topic, _, count = entry.partition("=")
        if not topic.strip() or (count and not (count.strip().isdigit() and int(count) >= 1)):
            raise ConfigError(f"parameter 'wait_for_subscribers' entries must be 'topic' or "
                              f"'topic=count' with count >= 1, got {entry!r}")
        wanted[topic.strip()] = int(count) if count else 1
    return wanted


def seeded_sequence(seed: int):
    """The node's random source: ``-1`` draws the seed from entropy, else reproducible."""
    import numpy as np
    return np.random.SeedSequence(None if seed == -1 else seed)


# A stamp this far before its stream's newest means sim time went back, not a late message [s].
JUMP_BACK = 0.5


class TimeJumps:
    """Sim time going back (world_sim restarted, a looping replay, an arm driver rebooting),
    seen in the stamps of a node's input streams: each stream arrives in order, but one may lag
    the others by seconds on a loaded machine, so each is compared with its own newest stamp.
    A node that sees a jump starts afresh what depends on time, as tf2 buffers do."""

    def __init__(self):
        self.newest: dict[str, float] = {}

    def went_back(self, stream: str, stamp: float) -> float | None:
        """The newest stamp of ``stream`` [s] if ``stamp`` is more than ``JUMP_BACK`` before it
        (sim time went back from there), else None; on a jump every stream is forgotten (they
        all start again)."""
        newest = self.newest.get(stream, -float("inf"))
        if stamp < newest - JUMP_BACK:
            self.newest.clear()
            self.newest[stream] = stamp
            return newest
        self.newest[stream] = max(newest, stamp)
        return None


SHUTDOWN_GRACE = 1.0  # [s] a take interrupted by a signal waits this long for the shutdown
# [s] the longest a node's spin waits before it looks again whether the context is shut down
# (see _spin_until_shutdown)
SHUTDOWN_POLL = 0.25


def _shut_down_within(seconds: float) -> bool:
    """True once rclpy's context is shut down, waiting at most ``seconds`` for it."""
    import time

    deadline = time.monotonic() + seconds
    while rclpy.ok():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def run(node_class, args=None, teardown_grace: float = TEARDOWN_GRACE) -> None:
    """Spin ``node_class()`` until Ctrl-C or an external shutdown; exit quietly.

    A :class:`PlanarBattingError` at start-up (a bad parameter, an unreadable config file)
    prints one line naming the node and the culprit and exits with status 2, once the node's own
    ``close`` (if it got that far) is done, and without the middleware's teardown: that can
    hang as below, and then the one line would become a 30 s wait, stacks and status 1. Four
    nodes refusing their files at the same moment did that in CI, each deleting its participant
    while the others' goodbyes arrived. Peers drop the participant when its lease runs out.

    Once the node's own ``close`` is done (its logs closed, its summary printed), what is left is
    the middleware's teardown, which can hang in rclpy's ``destroy_node``: Fast DDS's
    participant deletion waits without end for a discovery callback under way, a peer's
    departure (eProsima/Fast-DDS #6513, doc/teardown.md). Graphs we start are stopped one
    process at a time, which avoids it; a graph interrupted all at once, or a peer killed, can
    still meet it. A SIGTERM then (its caller has waited long enough) first writes every
    thread's stack to stderr; past ``teardown_grace`` the process writes them ("Timeout" and the
    frames) and exits with status 1. Either way a hang says where it is, and so does a crash
    (SIGSEGV, SIGABRT: every thread's stack, then the signal's own end).
    """
    faulthandler.enable(file=sys.stderr, all_threads=True)
    # rclpy's handler shuts the context down on SIGINT and then calls the one it replaced.
    # Python's default raises KeyboardInterrupt at the next bytecode, which can be inside numba's
    # callback into the interpreter from a running kernel (``_numba_unpickle``): the kernel
    # then failed (a SystemError) or crashed the process (SIGSEGV, doc/teardown.md). The
    # shutdown alone stops the node: spin returns, and a constructor's next call to rclpy fails.
    signal.signal(signal.SIGINT, _interrupt_is_a_shutdown)
    rclpy.init(args=args)
    node = None
    refused = False
    try:
        node = node_class()
        _spin_until_shutdown(node)
    except PlanarBattingError as error:
        name = getattr(node_class, "NODE_NAME", node_class.__name__)
        print(f"{name}: error: {error}", file=sys.stderr)
        refused = True
    except ExternalShutdownException:  # SIGINT and SIGTERM end here (or below)
        pass
    except (NotInitializedException, RuntimeError) as error:
        if not _is_the_interrupt(error):
            raise
    finally:
        if node is not None and hasattr(node, "close"):
            node.close()
        if refused:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(2)
        # Neither is undone: they also cover the interpreter's exit, and die with the process.
        # The SIGTERM dump chains to rclpy's own handler.
        faulthandler.register(signal.SIGTERM, file=sys.stderr, all_threads=True, chain=True)
        faulthandler.dump_traceback_later(teardown_grace, exit=True, file=sys.stderr)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def _spin_until_shutdown(node) -> None:
    """``rclpy.spin(node)``, each wait bounded by SHUTDOWN_POLL.

    On SIGINT rclpy's handler thread wakes the executors (their SIGINT guard condition) and then
    shuts the contexts down. A wait that wakes between the two finds the context still up and
    waits again, and nothing wakes it once the shutdown comes: a node Ctrl-C'd a moment after
    it started hung in its spin (1 in 40 in test_node_teardown's setting). Python's default
    handler covered the window with its KeyboardInterrupt, which _interrupt_is_a_shutdown must
    not raise. The bound costs one timer a wait, not a callback, as the executor's generator
    of ready callbacks is kept across spin_once calls with the same timeout.
    """
    executor = rclpy.get_global_executor()
    executor.add_node(node)
    try:
        while executor.context.ok():
            executor.spin_once(timeout_sec=SHUTDOWN_POLL)
    finally:
        executor.remove_node(node)


def _interrupt_is_a_shutdown(signum, frame) -> None:
    """SIGINT's Python handler: nothing to do, rclpy's own has shut the context down."""


def _is_the_interrupt(error: Exception) -> bool:
    """Whether ``error`` is how a stopping signal surfaced, not a failure of the node."""
    if isinstance(error, NotInitializedException):
        # A signal during the constructor (compiling kernels takes seconds) shuts the context
        # down before the node is made.
        return not rclpy.ok()
    # A SIGINT or SIGTERM can shut the context down while the executor is taking a message;
    # rclpy then raises RuntimeError from the take ("Unable to convert call argument"), at times
    # a moment before the context reads as shut down (seen once in `make run`'s Ctrl-C test).
    # After a shutdown that is the shutdown; before one it is a real error.
    return _shut_down_within(SHUTDOWN_GRACE)
