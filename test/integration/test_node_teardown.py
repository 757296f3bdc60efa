"""A node whose middleware teardown hangs still ends, and says where it hung.

The hang is DDS's (world_sim once stayed up after its summary, in CI, after a peer had been
killed with SIGKILL) and cannot be provoked on demand, so the node here is a real rclpy node
whose ``destroy_node`` blocks the way that teardown did; everything else is ``common.run``.
"""

import signal
import sys
import time

from planar_batting_ros.nodes.common import TEARDOWN_GRACE

HANGING_NODE = """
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

run(HangingTeardown)
"""


def test_a_hung_teardown_ends_the_process_with_its_stacks(ros_graph):
    process = ros_graph.start("hanging_teardown", [sys.executable, "-c", HANGING_NODE])
    deadline = time.monotonic() + 60
    while "up" not in process.output():
        assert process.running() and time.monotonic() < deadline, process.output()
        time.sleep(0.05)
    process.signal(signal.SIGINT)
    asked = time.monotonic()
    code = process.popen.wait(timeout=TEARDOWN_GRACE + 30)
    took = time.monotonic() - asked
    output = process.output()
    assert code == 1, output
    assert TEARDOWN_GRACE <= took < TEARDOWN_GRACE + 20, took
    assert "hanging_teardown: closed" in output  # the node's own close came first
    assert "Timeout" in output and "in destroy_node" in output, output
