"""camera: one planar pinhole camera of the world. ``world/object_state`` ->
``camera/<camera_name>/segment`` at its rate.

One process per camera: ``camera_name`` picks the camera of the world file (default its first),
whose pose, focal length, screen, noise and rate make the model; the segments say which camera
took them (``header.frame_id`` is the name). Each camera frame k (sim time k / rate) is taken
from the first object state stamped at or after it: the exact outline of the object is
projected (tangent rays from the camera centre), noise is added to both endpoints, the pair is
sorted and clipped to the screen, and a CameraSegment is published with the object state's
stamp. With no object on the table (``in_play`` false) the segment is "not visible". When sim
time jumps back (world_sim restarted, a looping replay), the frame count starts again from the
new time. On hardware a camera driver publishes ``camera/<name>/segment`` instead.
"""

from __future__ import annotations

import math
import sys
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
    refusals,
    run,
    seeded_sequence,
    tolerant_publisher,
)


def segment_topic(camera_name: str) -> str:
    """The relative topic of a camera's segments."""
    return f"camera/{camera_name}/segment"


class Camera(Node):
    NODE_NAME = "camera"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        path = declare(self, "world_config", default_config_path("world.yaml"),
                       "path of the world YAML (its cameras and the shapes)", read_only=True)
        world = load_world_config(path)
        name = declare(self, "camera_name", world.cameras[0].name,
                       f"which camera of the world file: one of "
                       f"{', '.join(c.name for c in world.cameras)}", read_only=True)
        camera = world.camera(name)
        seed = declare(self, "random_seed", 1,
                       "seed of the endpoint noise (mixed with the camera's index); -1: entropy",
                       low=-1, high=2**31 - 1, read_only=True)
        rate = declare(self, "rate", float(camera.rate), "frames per sim second [Hz]",
                       low=1.0, high=1000.0, read_only=True)
        noise = declare(self, "noise_stddev", float(camera.noise_stddev),
                        "Gaussian noise on each endpoint [screen units]", low=0.0, high=10.0,
                        read_only=True)
        self.config = replace(camera, rate=rate, noise_stddev=noise)
        self.shapes = ShapeCatalog(density=world.density)
        # Each camera its own stream: two cameras started with one seed draw different noise.
        index = [c.name for c in world.cameras].index(name)
        self.rng = np.random.default_rng(seeded_sequence(seed).spawn(index + 1)[index])
        # Compiled (or loaded) once the parameters and the world file are good (a bad one
        # fails at once) and before any subscription, not at the first frame or contact: a
        # node matched but busy in its constructor overflows its inputs' history.
        compile_kernels()
        self.next_frame = 0
        self.frames = 0
        self.publisher = tolerant_publisher(self, CameraSegment, segment_topic(name), SENSOR_QOS)
        self.create_subscription(ObjectState, "world/object_state", self._on_state, SENSOR_QOS)
        self.get_logger().info(f"camera {name}: {rate:g} Hz, endpoint noise {noise:g}, "
                               f"seed {seed}")

    def _on_state(self, msg: ObjectState) -> None:
        stamp = conversions.to_seconds(msg.header.stamp)
        frame = stamp * self.config.rate
        if frame + 1e-6 < self.next_frame - 1:
            # Sim time went back by more than a frame: start counting frames from now.
            self.next_frame = math.ceil(frame - 1e-6)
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
        self.publisher.publish(conversions.camera_segment(
            reading, stamp, self.config.noise_stddev, self.config.name))
        self.frames += 1

    def close(self) -> None:
        # Printed, not logged: at shutdown the logging context may already be gone.
        print(f"{self.get_name()}: {self.frames} frames{refusals([self.publisher])}",
              file=sys.stderr, flush=True)


def main(args=None):
    run(Camera, args)


if __name__ == "__main__":
    main()
