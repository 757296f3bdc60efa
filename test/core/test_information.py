"""The Cramer-Rao bound of a flight seen by the camera, used to judge the filter."""

import numpy as np

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.experiments.information import flight_position_bound

WORLD, SHAPES = WorldConfig(), ShapeCatalog()
START = np.array([4.0, 5.0, 0.3, 0.2, 0.1, 0.5, 0])


def test_bound_scales_with_the_noise_variance_and_shrinks_with_time():
    loud = flight_position_bound(WORLD, SHAPES, START, 2.0, sigma=0.1)
    quiet = flight_position_bound(WORLD, SHAPES, START, 2.0, sigma=0.05)
    assert np.allclose(quiet, loud / 4.0, rtol=1e-6)
    short = flight_position_bound(WORLD, SHAPES, START, 1.0)
    assert np.trace(loud) < np.trace(short)


def test_range_along_the_line_of_sight_is_the_weak_direction():
    bound = flight_position_bound(WORLD, SHAPES, START, 2.0)
    values, vectors = np.linalg.eigh(bound)
    weak = vectors[:, -1]
    end = START[:2] + 2.0 * START[3:5] + 0.5 * np.asarray(WORLD.gravity) * 4.0
    sight = (end - WORLD.camera.center) / np.linalg.norm(end - WORLD.camera.center)
    assert abs(weak @ sight) > 0.95  # range, not bearing, is what the camera barely sees
    assert np.sqrt(values[-1]) > 10 * np.sqrt(values[0])
