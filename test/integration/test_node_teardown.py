"""A node whose middleware teardown hangs still ends, and says where it hung; a SIGINT that
lands inside compiled physics stops a node as a shutdown, not as an exception in the kernel.

The hang is DDS's (in rclpy's destroy_node: world_sim and the camera, in CI and under load)
and cannot be provoked on demand, so the node here is a real rclpy node whose
``destroy_node`` blocks the way that teardown did; everything else is ``common.run``, with a
grace of a few seconds instead of make run's 30.
"""

import random
import signal
import sys
import time

GRACE = 3

HANGING_NODE = f"""
import sys, time
from rclpy.node import Node
from planar_batting_ros.nodes.common import run

class HangingTeardown(Node):
    def __init__(self):
        super().__init__("hanging_teardown")
        print("hanging_teardown: up", file=sys.stderr, flush=True)

    def close(self):
        print("hanging_teardown: closed", file=sys.stderr, flush=True)

    def destroy_node(self):
        time.sleep(600)

run(HangingTeardown, teardown_grace={GRACE})
"""


def _wait_for(process, text, seconds=60):
    deadline = time.monotonic() + seconds
    while text not in process.output():
        assert process.running() and time.monotonic() < deadline, process.output()
        time.sleep(0.05)


def test_a_hung_teardown_says_where_at_sigterm_and_ends_after_its_grace(ros_graph):
    process = ros_graph.start("hanging_teardown", [sys.executable, "-c", HANGING_NODE])
    _wait_for(process, "up")
    process.signal(signal.SIGINT)
    asked = time.monotonic()
    _wait_for(process, "closed")  # the node's own close comes first
    process.signal(signal.SIGTERM)  # what a caller sends once it has waited long enough
    _wait_for(process, "Current thread")
    assert process.running(), "a SIGTERM in the teardown only dumps the stacks"
    code = process.popen.wait(timeout=GRACE + 30)
    took = time.monotonic() - asked
    output = process.output()
    assert code == 1, output
    assert GRACE <= took < GRACE + 20, took
    at_sigterm, after_grace = output.split(f"Timeout (0:00:0{GRACE})!")
    assert "in destroy_node" in at_sigterm.split("Current thread")[1]
    assert "in destroy_node" in after_grace, output


REFUSING_NODE = """
import time
from rclpy.node import Node
from planar_batting_ros.errors import ConfigError
from planar_batting_ros.nodes.common import run

class RefusingNode(Node):
    # Joins the graph, then refuses its file: the context's cleanup would destroy it.
    def __init__(self):
        super().__init__("refusing")
        raise ConfigError("friction must be a finite number >= 0, got inf")

    def destroy_node(self):
        time.sleep(600)

run(RefusingNode, teardown_grace=600)
"""


def test_a_refused_start_is_one_line_and_status_2_even_when_the_teardown_would_hang(ros_graph):
    """Four world_sims refusing their files at once hung in the teardown in CI, and each ended
    30 s later with status 1 and its stacks instead of its one line."""
    process = ros_graph.start("refusing", [sys.executable, "-c", REFUSING_NODE])
    code = process.popen.wait(timeout=60)
    lines = process.output().strip().splitlines()
    assert (code, lines) == (2, ["RefusingNode: error: friction must be a finite number >= 0, "
                                 "got inf"]), process.output()


STEPPING_NODE = """
import sys
import numpy as np
import rclpy
from rclpy.node import Node
from planar_batting_ros.core.bat import BatMotion
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.nodes.common import run

class Stepping(Node):
    # Steps 20,000 bodies by the bat until the context is shut down, as a node's warm-up or
    # a long update runs kernels outside spin.
    def __init__(self):
        super().__init__("stepping")
        simulator, rng = Simulator(WorldConfig(), ShapeCatalog()), np.random.default_rng(0)
        rows = np.column_stack([rng.uniform(0.5, 7.5, 20000), rng.uniform(0.3, 3, 20000),
                                rng.normal(0, 1, (20000, 4)), rng.integers(0, 7, 20000)])
        print("stepping: up", file=sys.stderr, flush=True)
        while rclpy.ok():
            try:
                simulator.step(BodyState.from_matrix(rows),
                               BatMotion(-0.3, 0.5, -0.29, 0.5, 0.005), rng, None)
            except BaseException as error:
                print("stepping: a kernel raised " + type(error).__name__, file=sys.stderr,
                      flush=True)
                raise

run(Stepping)
"""


def test_a_sigint_inside_compiled_physics_is_a_shutdown(ros_graph):
    """Interrupted at random moments of its kernels, the node ends with status 0 and no kernel
    ever raised: with Python's default SIGINT handler the KeyboardInterrupt surfaced inside
    numba's callback into the interpreter in 4 of 15 such runs (and, at times, as a SIGSEGV;
    doc/teardown.md)."""
    moments = random.Random(0)
    for round_ in range(8):
        process = ros_graph.start(f"stepping_{round_}", [sys.executable, "-c", STEPPING_NODE])
        _wait_for(process, "up")
        time.sleep(moments.uniform(0.05, 1.0))
        process.signal(signal.SIGINT)
        code = process.popen.wait(timeout=60)
        assert (code, "raised" in process.output()) == (0, False), process.output()
