"""``planar-batting replay LOG``: republish a recorded bag into the graph (the replay node, here).

Usage::

    planar-batting replay LOG [--rate R] [--topics T ...] [--start-offset S] [--loop]
                              [--no-clock] [--wait-for-subscribers T[=N] ...] [--domain-id ID]

``LOG`` is a bag directory (as the recorder writes it) or one of its ``.mcap`` files. The
replay runs in this process, as the ``replay`` node (:mod:`planar_batting_ros.nodes.replay`)
with the options as its parameters, on ROS domain ``--domain-id`` (else ``ROS_DOMAIN_ID``, else
one derived from the pid), discovery limited to this host. A path that is no bag is one line
and exit status 2, before anything joins the graph; a damaged bag is replayed as far as it is
readable, and the damage is one line.
"""

from __future__ import annotations

import argparse

from planar_batting_ros import launching
from planar_batting_ros.bag import BagReader
from planar_batting_ros.run import choose_domain_id


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="planar-batting replay",
                                     description="Republish a recorded bag's topics with their "
                                                 "original timing, and /clock.")
    parser.add_argument("log", help="bag directory or .mcap file")
    parser.add_argument("--rate", type=float, default=1.0,
                        help="bag seconds per wall second (default 1)")
    parser.add_argument("--topics", nargs="+", default=[], metavar="TOPIC",
                        help="replay only these topics (default: all)")
    parser.add_argument("--start-offset", type=float, default=0.0, metavar="SECONDS",
                        help="skip this much of the bag's start (default 0)")
    parser.add_argument("--loop", action="store_true", help="play again until Ctrl-C")
    parser.add_argument("--no-clock", action="store_true",
                        help="do not publish /clock (a recorded /clock is then replayed)")
    parser.add_argument("--wait-for-subscribers", nargs="+", default=[], metavar="TOPIC[=N]",
                        help="start once these topics have N (default 1) subscribers")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else from the pid)")
    args = parser.parse_args(argv)
    if not 0.01 <= args.rate <= 1000.0 or args.start_offset < 0:
        parser.error("--rate must be in [0.01, 1000] and --start-offset >= 0")
    return args


def ros_arguments(args: argparse.Namespace) -> list[str]:
    """The replay node's command line for these options."""
    def as_list(items: list[str]) -> str:
        return "[" + ", ".join(f"'{item}'" for item in items) + "]" if items else "['']"

    parameters = {"bag": f"'{args.log}'", "rate": repr(float(args.rate)),
                  "start_offset": repr(float(args.start_offset)),
                  "loop": str(args.loop).lower(), "publish_clock": str(not args.no_clock).lower(),
                  "topics": as_list(args.topics),
                  "wait_for_subscribers": as_list(args.wait_for_subscribers)}
    ros_args = ["replay", "--ros-args"]
    for name, value in parameters.items():
        ros_args += ["-p", f"{name}:={value}"]
    return ros_args


def main(argv: list[str]) -> int:
    args = parse_args(argv)
    BagReader(args.log)  # a missing path or a file that is no bag: one line, before ROS starts
    env = launching.ros_environment(choose_domain_id(args.domain_id))
    launching.apply_to_current_process(env)
    from planar_batting_ros.nodes import replay  # rclpy only once the environment is set

    replay.main(ros_arguments(args))
    return 0
