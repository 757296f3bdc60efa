"""camera: the planar pinhole camera. ``world/object_state`` -> ``camera/segment`` at its rate.

Each camera frame k (sim time k / rate) is taken from the first object state stamped at or after
it: the exact outline of the object is projected (tangent rays from the camera centre), noise is
added to both endpoints, the pair is sorted and clipped to the screen, and a CameraSegment is
published with the object state's stamp. With no object on the table (``in_play`` false) the
segment is "not visible". On hardware a camera driver publishes ``camera/segment`` instead.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from planar_batting_msgs.msg import CameraSegment, ObjectState
from rclpy.node import Node

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.config import load_world_config
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.core.warm_up import compile_kernels
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.common import (
    SENSOR_QOS,
    declare,
    default_config_path,
    run,
    seeded_sequence,
)


class Camera(Node):
    NODE_NAME = "camera"

    def __init__(self, **kwargs):
        # Compiled (or loaded) before the node joins the graph, not at its first frame or
        # contact: a node matched but busy in its constructor overflows its inputs' history.
        compile_kernels()
        super().__init__(self.NODE_NAME, **kwargs)
        path = declare(self, "world_config", default_config_path("world.yaml"),
                       "path of the world YAML (its camera section and the shapes)",
                       read_only=True)
        world = load_world_config(path)
        seed = declare(self, "random_seed", 1, "seed of the endpoint noise; -1: entropy",
                       low=-1, high=2**31 - 1, read_only=True)
        rate = declare(self, "rate", float(world.camera.rate), "frames per sim second [Hz]",
                       low=1.0, high=1000.0, read_only=True)
        noise = declare(self, "noise_stddev", float(world.camera.noise_stddev),
                        "Gaussian noise on each endpoint [screen units]", low=0.0, high=10.0,
                        read_only=True)
        self.config = replace(world.camera, rate=rate, noise_stddev=noise)
        self.shapes = ShapeCatalog(density=world.density)
        self.rng = np.random.default_rng(seeded_sequence(seed))
        self.next_frame = 0
        self.publisher = self.create_publisher(CameraSegment, "camera/segment", SENSOR_QOS)
        self.create_subscription(ObjectState, "world/object_state", self._on_state, SENSOR_QOS)
        self.get_logger().info(f"camera: {rate:g} Hz, endpoint noise {noise:g}, seed {seed}")

    def _on_state(self, msg: ObjectState) -> None:
        stamp = conversions.to_seconds(msg.header.stamp)
        frame = stamp * self.config.rate
        if frame + 1e-6 < self.next_frame:
            return
        self.next_frame = math.floor(frame + 1e-6) + 1
        if msg.in_play:
            body = BodyState.from_matrix(conversions.object_row(msg))
            u_low, u_high, in_front = camera_model.project(self.shapes, body, self.config)
            reading = camera_model.observe(u_low[0], u_high[0], in_front[0], self.config,
                                           self.rng)
        else:
            reading = camera_model.CameraReading(False, math.nan, math.nan)
        self.publisher.publish(
            conversions.camera_segment(reading, stamp, self.config.noise_stddev))


def main(args=None):
    run(Camera, args)


if __name__ == "__main__":
    main()
