"""A node whose middleware teardown hangs still ends, and says where it hung.

The hang is DDS's (in rclpy's destroy_node: world_sim and the camera, in CI and under load)
and cannot be provoked on demand, so the node here is a real rclpy node whose
``destroy_node`` blocks the way that teardown did; everything else is ``common.run``, with a
grace of a few seconds instead of make run's 30.
"""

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
