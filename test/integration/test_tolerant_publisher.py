"""A sample the middleware refuses is counted and dropped; the node carries on.

The refusal is Fast DDS's (rclpy raises ``RCLError("cannot publish data")``); it could not be
provoked on demand (a reader stopped with SIGSTOP does not do it), so the wrapped publisher here
is a real one whose write the test makes fail the way rclpy reports it.
"""

import pytest
from rclpy.impl.implementation_singleton import rclpy_implementation
from std_msgs.msg import String

from planar_batting_ros.nodes.common import SENSOR_QOS, refusals, tolerant_publisher


class RefusingEveryOther:
    """A real publisher whose every second write is refused as Fast DDS refuses one."""

    def __init__(self, publisher):
        self._publisher = publisher
        self.writes = 0

    def publish(self, message):
        self.writes += 1
        if self.writes % 2 == 0:
            raise rclpy_implementation.RCLError(
                "Failed to publish: cannot publish data, at rmw_publish.cpp:68")
        self._publisher.publish(message)

    def __getattr__(self, name):
        return getattr(self._publisher, name)


def test_refused_samples_are_counted_and_the_node_goes_on(rclpy_node):
    node = rclpy_node.node
    publisher = tolerant_publisher(node, String, "refusal_probe", SENSOR_QOS)
    publisher._publisher = RefusingEveryOther(publisher._publisher)
    sent = [publisher.publish(String(data=str(i))) for i in range(6)]
    assert sent == [True, False] * 3
    assert publisher.refused == 3
    assert publisher.topic_name == "/refusal_probe"
    assert publisher.get_subscription_count() == 0  # the rest is the wrapped publisher's
    assert refusals([publisher]) == ", 3 samples refused (/refusal_probe 3)"
    assert refusals([]) == ", 0 samples refused"


def test_a_failure_during_shutdown_is_not_a_refusal(rclpy_node):
    node = rclpy_node.node
    publisher = tolerant_publisher(node, String, "refusal_probe", SENSOR_QOS)
    publisher._publisher = RefusingEveryOther(publisher._publisher)
    publisher.publish(String())
    node.context.try_shutdown()
    with pytest.raises(rclpy_implementation.RCLError):
        publisher.publish(String())
    assert publisher.refused == 0
