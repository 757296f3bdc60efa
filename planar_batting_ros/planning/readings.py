"""The one place that simulates camera readings and folds them into the filter.

The headless experiment (the world's true readings) and the information-gain look-ahead (readings
simulated from a hypothesised truth) both go through these two functions, so a change of the
camera model or of :meth:`ParticleFilter.update`'s signature (one reading per camera of the
world) is adapted here alone.
"""

from __future__ import annotations

import math

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.camera import CameraReading
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import Belief, ParticleFilter
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState


def camera_readings(shapes: ShapeCatalog, body: BodyState | None, world: WorldConfig,
                    rngs) -> list[CameraReading]:
    """The noisy readings of one body (None: no object on the table) by every camera of the
    world, in its order; camera i draws its noise from ``rngs[i]``.

    Returns what :func:`fold_in` takes.
    """
    readings = []
    for camera, rng in zip(world.cameras, rngs, strict=True):
        if body is None:
            readings.append(CameraReading(False, math.nan, math.nan))
            continue
        u_low, u_high, in_front = camera_model.project(shapes, body, camera)
        readings.append(camera_model.observe(u_low[0], u_high[0], in_front[0], camera, rng))
    return readings


def fold_in(pf: ParticleFilter, readings, stamp: float, track: JointTrack,
            predicted: bool = False) -> Belief | None:
    """One filter update with the readings of one stamp (from :func:`camera_readings`);
    ``predicted``: the set is already at ``stamp``
    (:func:`~planar_batting_ros.core.estimator.predict_together`)."""
    return pf.update(readings, stamp, track, predicted)
