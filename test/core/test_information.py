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


def _flight_readings(shape: int, noise: float, frames: int, seed: int):
    """Noisy readings of a spinning body's flight, and its true rows."""
    from dataclasses import replace

    from planar_batting_ros.core import camera as camera_model
    from planar_batting_ros.core.physics import Simulator
    from planar_batting_ros.core.state import BodyState

    world = replace(WORLD, camera=replace(WORLD.camera, noise_stddev=noise))
    times = np.arange(frames) / world.camera.rate
    track = BodyState.from_arrays(4.0, 5.0, 0.3, 0.2, 0.1, 0.8, np.full(frames, shape))
    Simulator(world, SHAPES).fly(track, times)
    u_low, u_high, in_front = camera_model.project(SHAPES, track, world.camera)
    rng = np.random.default_rng(seed)
    readings = [camera_model.observe(lo, hi, front, world.camera, rng)
                for lo, hi, front in zip(u_low, u_high, in_front)]
    return world, track.as_matrix(), readings


def test_knowing_the_pose_the_silhouettes_tell_the_shape_when_the_noise_is_small():
    from planar_batting_ros.experiments.information import shape_posterior_knowing_the_pose

    for shape in range(len(SHAPES)):
        world, truths, readings = _flight_readings(shape, 1e-3, 100, seed=shape)
        posterior = shape_posterior_knowing_the_pose(world, SHAPES, truths, readings)
        assert np.allclose(posterior.sum(axis=1), 1.0)
        assert posterior[-1, shape] > 0.99, (shape, posterior[-1])
    # At the world's noise the near-round shapes stay confusable for the same 2 s.
    world, truths, readings = _flight_readings(0, 0.1, 100, seed=1)
    posterior = shape_posterior_knowing_the_pose(world, SHAPES, truths, readings)
    assert posterior[-1, 0] < 0.9


def test_knowing_the_start_the_readings_through_a_bounce_tell_the_shape():
    """The observer that simulates every shape from the known start (bounces included) puts
    its belief on the true shape when the readings are precise, and stays a distribution."""
    from dataclasses import replace

    from planar_batting_ros.core import camera as camera_model
    from planar_batting_ros.core.joint_track import JointTrack
    from planar_batting_ros.core.physics import Simulator
    from planar_batting_ros.core.state import BodyState
    from planar_batting_ros.experiments.information import shape_posterior_knowing_the_start

    world = replace(WORLD, camera=replace(WORLD.camera, noise_stddev=1e-3))
    simulator = Simulator(world, SHAPES)
    bat = JointTrack()
    bat.add(0.0, 0.0, 0.0)
    bat.add(10.0, 0.0, 0.0)  # the bat held level
    times = np.arange(1, 76) * 0.02  # 1.5 s: the body meets the bat at about 0.9 s
    for shape in (0, 2, 5):
        start = np.array([4.0, 1.4, 0.4, 0.1, 0.0, 0.5, shape])
        truth = BodyState.from_matrix(start)
        rng = np.random.default_rng(shape)
        readings, t, bounced = [], 0.0, False
        for frame_time in times:
            while t < frame_time - 1e-12:
                bounced |= bool(len(simulator.step(truth, bat.motion(t, t + 0.005), rng).impacts))
                t += 0.005
            u_low, u_high, in_front = camera_model.project(SHAPES, truth, world.camera)
            readings.append(camera_model.observe(u_low[0], u_high[0], in_front[0],
                                                 world.camera, rng))
        assert bounced
        posterior = shape_posterior_knowing_the_start(simulator, world, start, 0.0, times,
                                                      readings, bat, np.random.default_rng(9),
                                                      samples=16)
        assert np.allclose(posterior.sum(axis=1), 1.0)
        assert posterior[-1, shape] > 0.99, (shape, posterior[-1])
