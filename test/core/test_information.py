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


def _readings_through_a_bounce(world, simulator, start, times, rng, noise_stddev=None):
    """Readings of a body started at ``start`` (7,) at t = 0 over the bat held level, which it
    meets at about 0.9 s (the start below); the bat's track; whether it bounced."""
    from planar_batting_ros.core import camera as camera_model
    from planar_batting_ros.core.joint_track import JointTrack
    from planar_batting_ros.core.state import BodyState

    bat = JointTrack()
    bat.add(0.0, 0.0, 0.0)
    bat.add(10.0, 0.0, 0.0)
    truth = BodyState.from_matrix(start)
    readings, t, bounced = [], 0.0, False
    for frame_time in times:
        while t < frame_time - 1e-12:
            bounced |= bool(len(simulator.step(truth, bat.motion(t, t + 0.005), rng,
                                               noise_stddev).impacts))
            t += 0.005
        u_low, u_high, in_front = camera_model.project(SHAPES, truth, world.camera)
        readings.append(camera_model.observe(u_low[0], u_high[0], in_front[0], world.camera,
                                             rng))
    return readings, bat, bounced, truth


BOUNCING_START = np.array([4.0, 1.4, 0.4, 0.1, 0.0, 0.5, 0])


def test_knowing_the_start_the_readings_through_a_bounce_tell_the_shape():
    """The observer that simulates every shape from the known start (bounces included) puts
    its belief on the true shape when the readings are precise, and stays a distribution."""
    from dataclasses import replace

    from planar_batting_ros.core.physics import Simulator
    from planar_batting_ros.experiments.information import shape_posterior_knowing_the_start

    world = replace(WORLD, camera=replace(WORLD.camera, noise_stddev=1e-3))
    simulator = Simulator(world, SHAPES)
    times = np.arange(1, 76) * 0.02  # 1.5 s: the body meets the bat at about 0.9 s
    for shape in (0, 2, 5):
        start = BOUNCING_START.copy()
        start[6] = shape
        readings, bat, bounced, _ = _readings_through_a_bounce(
            world, simulator, start, times, np.random.default_rng(shape))
        assert bounced
        posterior = shape_posterior_knowing_the_start(simulator, world, start, 0.0, times,
                                                      readings, bat, np.random.default_rng(9),
                                                      samples=16)
        assert np.allclose(posterior.sum(axis=1), 1.0)
        assert posterior[-1, shape] > 0.99, (shape, posterior[-1])


def _knowing_the_rest(noise_stddev: float, box_half_width: float | None, duration: float):
    """The position posterior of the observer knowing all but the position, after
    ``duration`` s of readings of BOUNCING_START (a world without impact noise); its prior is
    the box of ``box_half_width`` about the start, or the serve's box (None)."""
    from dataclasses import replace

    from planar_batting_ros.core.physics import Simulator
    from planar_batting_ros.experiments.information import position_posteriors_knowing_the_rest

    world = replace(WORLD, impulse_noise_stddev=0.0,
                    camera=replace(WORLD.camera, noise_stddev=noise_stddev))
    simulator = Simulator(world, SHAPES)
    times = np.arange(0, round(duration / 0.02) + 1) * 0.02
    readings, bat, bounced, truth = _readings_through_a_bounce(
        world, simulator, BOUNCING_START, times, np.random.default_rng(4))
    x, y = BOUNCING_START[:2]
    box = ((world.serve.x_range + world.serve.y_range) if box_half_width is None else
           (x - box_half_width, x + box_half_width, y - box_half_width, y + box_half_width))
    *_, (positions, weights) = position_posteriors_knowing_the_rest(
        simulator, world, BOUNCING_START, 0.0, times, readings, bat, box)
    return positions, weights, truth.position[0], bounced


def test_knowing_all_but_the_position_a_precise_camera_pins_it_through_a_bounce():
    from planar_batting_ros.experiments.information import largest_disk_mass

    positions, weights, truth, bounced = _knowing_the_rest(1e-3, 0.5, 1.5)
    assert bounced
    assert np.isclose(weights.sum(), 1.0)
    assert np.hypot(*(weights @ positions - truth)) < 0.03
    lower, upper = largest_disk_mass(positions, weights, 0.1)
    assert 0.9 < lower <= upper <= 1.0


def test_knowing_all_but_the_position_this_camera_leaves_it_uncertain_after_a_bounce():
    """The world's camera (noise 0.1) and the serve's prior: 1.5 s of readings, a bounce among
    them, leave no 0.1 m disk with half the posterior."""
    from planar_batting_ros.experiments.information import largest_disk_mass

    positions, weights, truth, bounced = _knowing_the_rest(0.1, None, 1.5)
    assert bounced
    lower, upper = largest_disk_mass(positions, weights, 0.1)
    assert lower <= upper < 0.5


def test_largest_disk_mass_brackets_the_heaviest_disk_about_every_cell_centre():
    """Over random clouds: the heaviest 0.1 m disk about the histogram's cell centres lies
    between the bounds (the lower one is never above the best of them, the upper never
    below), and the bracket is narrow."""
    from planar_batting_ros.experiments.information import largest_disk_mass

    radius, cell = 0.1, 0.01
    for seed in range(5):
        rng = np.random.default_rng(seed)
        positions = (rng.normal(size=(400, 2)) * [0.3, 0.05]
                     + rng.integers(0, 3, (400, 1)) * 0.15)
        weights = rng.random(400)
        weights /= weights.sum()
        lower, upper = largest_disk_mass(positions, weights, radius, cell)
        low = positions.min(axis=0)
        counts = np.floor((positions.max(axis=0) - low) / cell) + 1
        centres = low + (np.stack(np.meshgrid(*map(np.arange, counts)), -1).reshape(-1, 2)
                         + 0.5) * cell
        distance = np.hypot(*(positions[None, :, :] - centres[:, None, :]).transpose(2, 0, 1))
        best = ((distance <= radius) * weights).sum(axis=1).max()
        assert lower <= best + 1e-12 and best <= upper + 1e-12
        assert upper - lower < 0.5 * best
    point = largest_disk_mass(np.array([[1.0, 2.0]]), np.array([1.0]), radius)
    assert point == (1.0, 1.0)
