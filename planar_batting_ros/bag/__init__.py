"""Bags as rosbag2 writes them (a directory with ``metadata.yaml`` and one MCAP file), ROS-free.

- :mod:`~planar_batting_ros.bag.writer`: :class:`BagWriter`, what ``ros2 bag record -s mcap``
  writes (profile ``ros2``, ``ros2msg`` schemas, CDR payloads, offered QoS and type hashes,
  zstd chunks, ``metadata.yaml`` version 9).
- :mod:`~planar_batting_ros.bag.reader`: :class:`BagReader`, every complete message of a bag,
  also of a truncated or corrupt one, with the damage in one line.
- :mod:`~planar_batting_ros.bag.schema`, :mod:`~planar_batting_ros.bag.qos`,
  :mod:`~planar_batting_ros.bag.metadata`: the schema text and type hashes from the installed
  interface files, offered QoS profiles, and ``metadata.yaml``.

Nothing here imports rclpy: the recorder and replay nodes convert between ROS and this layer.
"""

from planar_batting_ros.bag.errors import BagError
from planar_batting_ros.bag.qos import QosProfile
from planar_batting_ros.bag.reader import BagMessage, BagReader
from planar_batting_ros.bag.writer import BagWriter

__all__ = ["BagError", "BagMessage", "BagReader", "BagWriter", "QosProfile"]
