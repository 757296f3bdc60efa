"""A real process for the message round-trip test: echo messages back over DDS.

Usage: ``python msg_echo.py TYPE [TYPE ...]`` with TYPE a message of planar_batting_msgs
(e.g. ``Belief``). For each, it subscribes to ``roundtrip/in/TYPE`` and republishes every message
unchanged on ``roundtrip/out/TYPE``. Exits 0 on SIGINT or SIGTERM.
"""

import sys

import planar_batting_msgs.msg
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy


class MessageEcho(Node):
    def __init__(self, type_names, **kwargs):
        super().__init__('msg_echo', **kwargs)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.echo_pubs = []
        self.echo_subs = []
        for name in type_names:
            msg_type = getattr(planar_batting_msgs.msg, name)
            pub = self.create_publisher(msg_type, f'roundtrip/out/{name}', qos)
            self.echo_pubs.append(pub)
            self.echo_subs.append(self.create_subscription(msg_type, f'roundtrip/in/{name}',
                                                           pub.publish, qos))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    unknown = [n for n in argv if not hasattr(planar_batting_msgs.msg, n)]
    if not argv or unknown:
        print(f'msg_echo: unknown or missing message types {unknown}', file=sys.stderr)
        return 2
    rclpy.init()
    node = MessageEcho(argv)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
