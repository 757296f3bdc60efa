"""What any estimator can know from the cameras: the Cramér-Rao and Van Trees bounds of a
flight, and the observers who are handed all but what they infer."""

from dataclasses import replace

import numpy as np

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.experiments.information import (
    _endpoints_read,
    _fit_flight,
    _frame_log_likelihood,
    flight_position_bound,
    grid_about,
    largest_disk_mass,
    position_posteriors_knowing_the_rest,
    shape_posterior_knowing_the_pose,
    shape_posterior_knowing_the_serves,
    shape_posterior_knowing_the_spin,
    shape_posterior_knowing_the_start,
)

WORLD, SHAPES = WorldConfig(), ShapeCatalog()
SIDE = WORLD.camera("side")
START = np.array([4.0, 5.0, 0.3, 0.2, 0.1, 0.5, 0])


def with_cameras(*cameras, noise=None, world=WORLD):
    """The world seen by ``cameras`` only, each with endpoint noise ``noise`` if given."""
    if noise is not None:
        cameras = tuple(replace(c, noise_stddev=noise) for c in cameras)
    return replace(world, cameras=tuple(cameras))


def test_bound_scales_with_the_noise_variance_and_shrinks_with_time():
    loud = flight_position_bound(WORLD, SHAPES, START, 2.0, sigma=0.1)
    quiet = flight_position_bound(WORLD, SHAPES, START, 2.0, sigma=0.05)
    assert np.allclose(quiet, loud / 4.0, rtol=1e-6)
    short = flight_position_bound(WORLD, SHAPES, START, 1.0, sigma=0.1)
    assert np.trace(loud) < np.trace(short)


def test_one_camera_sees_range_along_its_line_of_sight_worst():
    bound = flight_position_bound(with_cameras(SIDE), SHAPES, START, 2.0)
    values, vectors = np.linalg.eigh(bound)
    weak = vectors[:, -1]
    end = START[:2] + 2.0 * START[3:5] + 0.5 * np.asarray(WORLD.gravity) * 4.0
    sight = (end - SIDE.center) / np.linalg.norm(end - SIDE.center)
    assert abs(weak @ sight) > 0.95  # range, not bearing, is what the camera barely sees
    assert np.sqrt(values[-1]) > 10 * np.sqrt(values[0])


def test_a_second_camera_at_right_angles_pins_the_range_down():
    """The informations of the cameras add: side and overhead together bound the position far
    below the side camera alone (whose weak direction the overhead camera sees across), and
    below the overhead camera alone."""
    both = np.sqrt(np.trace(flight_position_bound(WORLD, SHAPES, START, 2.0)))
    side = np.sqrt(np.trace(flight_position_bound(with_cameras(SIDE), SHAPES, START, 2.0)))
    overhead = np.sqrt(np.trace(flight_position_bound(
        with_cameras(WORLD.camera("overhead")), SHAPES, START, 2.0)))
    assert both < side / 5 and both < overhead
    values = np.linalg.eigvalsh(flight_position_bound(WORLD, SHAPES, START, 2.0))
    assert np.sqrt(values[-1]) < 3 * np.sqrt(values[0])  # no weak direction left


def test_after_an_impact_the_bound_lies_between_the_cameras_and_the_impact_noise_alone():
    """The Van Trees bound with the impact noise as the velocity prior: never above what the
    prior alone leaves (t^2 s^2 per axis), near it when the cameras see little, and far below
    it when they see well."""
    t, prior = 0.5, 0.05
    alone = t ** 2 * prior ** 2
    seen = flight_position_bound(WORLD, SHAPES, START, t, velocity_prior_stddev=prior)
    blind = flight_position_bound(WORLD, SHAPES, START, t, sigma=100.0,
                                  velocity_prior_stddev=prior)
    assert np.all(np.linalg.eigvalsh(seen) > 0)
    assert np.trace(seen) < 0.5 * 2 * alone
    assert np.isclose(np.trace(blind), 2 * alone, rtol=1e-3)


def _flight_readings(world, shape: int, frames: int, seed: int, angle=0.3, spin=0.8):
    """Noisy readings (one list per frame, one reading per camera) of a spinning body's
    flight, and its true rows."""
    times = np.arange(frames) / world.cameras[0].rate
    track = BodyState.from_arrays(4.0, 5.0, angle, 0.2, 0.1, spin, np.full(frames, shape))
    Simulator(world, SHAPES).fly(track, times)
    rng = np.random.default_rng(seed)
    images = [camera_model.project(SHAPES, track, camera) for camera in world.cameras]
    readings = [[camera_model.observe(lo[k], hi[k], front[k], camera, rng)
                 for camera, (lo, hi, front) in zip(world.cameras, images)]
                for k in range(frames)]
    return track.as_matrix(), readings


def test_knowing_the_pose_the_silhouettes_tell_the_shape_when_the_noise_is_small():
    precise = with_cameras(*WORLD.cameras, noise=1e-3)
    for shape in range(len(SHAPES)):
        truths, readings = _flight_readings(precise, shape, 100, seed=shape)
        posterior = shape_posterior_knowing_the_pose(precise, SHAPES, truths, readings)
        assert np.allclose(posterior.sum(axis=1), 1.0)
        assert posterior[-1, shape] > 0.99, (shape, posterior[-1])
    # The paper's camera (side alone, noise 0.1) leaves the near-round shapes confusable.
    paper = with_cameras(SIDE, noise=0.1)
    truths, readings = _flight_readings(paper, 0, 100, seed=1)
    posterior = shape_posterior_knowing_the_pose(paper, SHAPES, truths, readings)
    assert posterior[-1, 0] < 0.9


def test_a_camera_whose_reading_did_not_come_adds_nothing():
    truths, readings = _flight_readings(WORLD, 2, 20, seed=3)
    side_only = shape_posterior_knowing_the_pose(with_cameras(SIDE), SHAPES, truths,
                                                 [[r[0]] for r in readings])
    missing = shape_posterior_knowing_the_pose(WORLD, SHAPES, truths,
                                               [[r[0], None] for r in readings])
    assert np.allclose(side_only, missing)


TRIANGLE, DISK = SHAPES.names.index("rounded_triangle"), SHAPES.names.index("disk")


def _still_bat():
    bat = JointTrack()
    bat.add(0.0, 0.0, 0.0)
    bat.add(10.0, 0.0, 0.0)
    return bat


def test_knowing_the_angle_and_spin_but_not_where_a_still_triangle_passes_for_round_ones():
    """Two cameras see each silhouette's middle and width; a near-round outline that does not
    turn matches a disk (or an egg) whose centre of mass is moved, so the observer who must
    infer the centre of mass cannot name a still rounded triangle in a second of flight,
    while the one who knows the pose can (its 0.04 m offset from the centre of mass)."""
    frames = 50
    for angle in (0.0, 1.0):
        truths, readings = _flight_readings(WORLD, TRIANGLE, frames, seed=1, angle=angle,
                                            spin=0.0)
        times = np.arange(frames) / WORLD.cameras[0].rate
        knowing_pose = shape_posterior_knowing_the_pose(WORLD, SHAPES, truths, readings)
        knowing_spin, effective = shape_posterior_knowing_the_spin(
            Simulator(WORLD, SHAPES), WORLD, truths[0], 0.0, times, readings, _still_bat(),
            frames, np.random.default_rng(2), samples=256)
        assert np.allclose(knowing_spin.sum(axis=1), 1.0)
        assert knowing_pose[-1, TRIANGLE] > 0.99, knowing_pose[-1]
        assert knowing_spin[-1, TRIANGLE] < 0.8, knowing_spin[-1]
        assert knowing_spin[-1, DISK] > 0.1, knowing_spin[-1]
        assert effective.min() > 0.25 * 256


def _log_quadrature(simulator, shape, start, times, readings, free):
    """log of the frames' likelihood integrated over the flight's unknowns ``free`` (indices
    of x0, y0, vx0, vy0, phi0, omega), in units of the flat prior's density: a grid of 7 points
    a dimension over five standard errors either side of the shape's fit (the trapezoid rule
    of a Gaussian at 1.7 standard errors a step is exact to 0.2 % a dimension)."""
    measured = _endpoints_read(WORLD.cameras, readings)
    centre, covariance, _ = _fit_flight(simulator, WORLD.cameras, measured, start, shape,
                                        times, np.full(len(free), 1e3), free)
    axis = np.linspace(-5.0, 5.0, 7)
    grid = np.stack(np.meshgrid(*[axis] * len(free), indexing="ij"), -1).reshape(-1, len(free))
    factor = np.linalg.cholesky(covariance)
    params = np.repeat([[start[0], start[1], start[3], start[4], start[2], start[5]]],
                       len(grid), axis=0)
    params[:, list(free)] = centre + grid @ factor.T
    bodies = BodyState.from_arrays(params[:, 0], params[:, 1], params[:, 4], params[:, 2],
                                   params[:, 3], params[:, 5], shape)
    total = np.zeros(len(grid))
    for elapsed, frame in zip(times, readings):
        moved = bodies.copy()
        simulator.fly(moved, elapsed)
        total += _frame_log_likelihood(SHAPES, moved, WORLD.cameras, frame, 1e-3)
    total[np.abs(params[:, 5]) > WORLD.serve.spin_range] = -np.inf  # the serve's spins only
    top = total.max()
    cell = (axis[1] - axis[0]) ** len(free)
    return top + np.log(np.exp(total - top).sum() * cell) + np.log(np.diag(factor)).sum()


def test_knowing_the_angle_and_spin_a_shape_s_evidence_is_the_integral_over_the_flight():
    """The observer's evidence ratio of two shapes matches a quadrature of the frames'
    likelihood over the flight's four unknowns (:func:`_log_quadrature`, the prior flat),
    within the importance draws' noise."""
    frames = 40
    truths, readings = _flight_readings(WORLD, TRIANGLE, frames, seed=5, spin=0.6)
    times = np.arange(frames) / WORLD.cameras[0].rate
    simulator = Simulator(WORLD, SHAPES)
    posterior, _ = shape_posterior_knowing_the_spin(
        simulator, WORLD, truths[0], 0.0, times, readings, _still_bat(), frames,
        np.random.default_rng(3), samples=2048)
    log_evidence = {shape: _log_quadrature(simulator, shape, truths[0], times, readings,
                                           range(4))
                    for shape in (TRIANGLE, DISK, SHAPES.names.index("egg"))}
    for shape in (DISK, SHAPES.names.index("egg")):
        observed = np.log(posterior[-1, TRIANGLE] / posterior[-1, shape])
        expected = log_evidence[TRIANGLE] - log_evidence[shape]
        assert abs(observed - expected) < 0.3, (SHAPES.names[shape], observed, expected)


def test_knowing_only_the_serves_a_turning_shape_pays_for_the_angles_and_spins_it_rules_out():
    """The observer knowing only the serve's distribution weighs the squircle by its
    likelihood integrated over all six unknowns of the flight under the serve's prior (the
    angle uniform over the turn, where the outline has four modes; the spin uniform in the
    serve's range), and the disk, which looks the same at any angle and spin, by the integral
    over four: their evidence ratio matches quadratures of both within the draws' noise, and
    is below the one of the observer who knows the angle and spin by the squircle's Occam
    factor (the share of the prior's angles and spins the readings leave it, some 3 nats)."""
    frames = 40
    squircle = SHAPES.names.index("squircle_0.46")
    truths, readings = _flight_readings(WORLD, squircle, frames, seed=5, spin=0.6)
    times = np.arange(frames) / WORLD.cameras[0].rate
    simulator = Simulator(WORLD, SHAPES)
    posterior, effective = shape_posterior_knowing_the_serves(
        simulator, WORLD, truths[0], 0.0, times, readings, _still_bat(), frames,
        np.random.default_rng(4), samples=2048)
    knowing_spin, _ = shape_posterior_knowing_the_spin(
        simulator, WORLD, truths[0], 0.0, times, readings, _still_bat(), frames,
        np.random.default_rng(4), samples=2048)
    assert np.allclose(posterior.sum(axis=1), 1.0)
    modes = 2.0 * np.pi / SHAPES.symmetry_period[squircle]
    spin_density = 1.0 / (2.0 * WORLD.serve.spin_range)
    expected = (_log_quadrature(simulator, squircle, truths[0], times, readings, range(6))
                + np.log(modes * spin_density / (2.0 * np.pi))
                - _log_quadrature(simulator, DISK, truths[0], times, readings, range(4)))
    observed = np.log(posterior[-1, squircle] / posterior[-1, DISK])
    assert abs(observed - expected) < 0.3, (observed, expected)
    occam = np.log(knowing_spin[-1, squircle] / knowing_spin[-1, DISK]) - observed
    assert 2.0 < occam < 5.0, occam
    assert effective[[squircle, DISK]].min() > 0.1 * 2048, effective


def _readings_through_a_bounce(world, simulator, start, times, rng, noise_stddev=None):
    """Readings (per frame, per camera) of a body started at ``start`` (7,) at t = 0 over the
    bat held level, which it meets at about 0.9 s (the start below); the bat's track; whether
    it bounced; the body at the end."""
    bat = _still_bat()
    truth = BodyState.from_matrix(start)
    readings, t, bounced = [], 0.0, False
    for frame_time in times:
        while t < frame_time - 1e-12:
            bounced |= bool(len(simulator.step(truth, bat.motion(t, t + 0.005), rng,
                                               noise_stddev).impacts))
            t += 0.005
        frame = []
        for camera in world.cameras:
            u_low, u_high, in_front = camera_model.project(SHAPES, truth, camera)
            frame.append(camera_model.observe(u_low[0], u_high[0], in_front[0], camera, rng))
        readings.append(frame)
    return readings, bat, bounced, truth


BOUNCING_START = np.array([4.0, 1.4, 0.4, 0.1, 0.0, 0.5, 0])


def test_knowing_the_start_the_readings_through_a_bounce_tell_the_shape():
    """The observer that follows every shape from the known start (bounces and their noise
    included) puts its belief on the true shape when the readings are precise, and stays a
    distribution."""
    world = with_cameras(*WORLD.cameras, noise=1e-3)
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
                                                      samples=32)
        assert np.allclose(posterior.sum(axis=1), 1.0)
        assert posterior[-1, shape] > 0.99, (shape, posterior[-1])


def _knowing_the_rest(world, box, duration: float, spacing: float):
    """The position posterior of the observer knowing all but the position, after
    ``duration`` s of readings of BOUNCING_START (a world without impact noise)."""
    world = replace(world, impulse_noise_stddev=0.0)
    simulator = Simulator(world, SHAPES)
    times = np.arange(0, round(duration / 0.02) + 1) * 0.02
    readings, bat, bounced, truth = _readings_through_a_bounce(
        world, simulator, BOUNCING_START, times, np.random.default_rng(4))
    *_, (positions, weights, edge) = position_posteriors_knowing_the_rest(
        simulator, world, BOUNCING_START, 0.0, times, readings, bat, box, spacing)
    return positions, weights, edge, truth.position[0], bounced


def test_knowing_all_but_the_position_two_cameras_pin_it_through_a_bounce():
    """The default rig, a grid local to the start: after 1.5 s and a bounce the posterior (of
    about 0.01 m) is centred within 0.03 m of the truth, its heaviest 0.05 m disk holds nearly
    all of it, and the box's edge holds none (so the local box is as good as the serve's)."""
    box = grid_about(BOUNCING_START[:2], 0.1, 0.002)
    positions, weights, edge, truth, bounced = _knowing_the_rest(WORLD, box, 1.5, 0.002)
    assert bounced
    assert np.isclose(weights.sum(), 1.0)
    assert np.hypot(*(weights @ positions - truth)) < 0.03
    lower, upper = largest_disk_mass(positions, weights, 0.05)
    assert 0.9 < lower <= upper <= 1.0
    assert edge < 1e-6


def test_knowing_all_but_the_position_the_papers_camera_leaves_it_uncertain():
    """The paper's camera (side alone, noise 0.1) and the serve's prior: 1.5 s of readings,
    a bounce among them, leave no 0.1 m disk with half the posterior."""
    paper = with_cameras(SIDE, noise=0.1)
    box = paper.serve.x_range + paper.serve.y_range
    positions, weights, _, truth, bounced = _knowing_the_rest(paper, box, 1.5, 0.02)
    assert bounced
    lower, upper = largest_disk_mass(positions, weights, 0.1)
    assert lower <= upper < 0.5


def test_a_box_that_cuts_the_posterior_shows_weight_on_its_edge():
    box = grid_about(BOUNCING_START[:2] + [0.3, 0.0], 0.25, 0.01)  # the truth outside
    *_, edge, _, _ = _knowing_the_rest(WORLD, box, 0.1, 0.01)
    assert edge > 0.1


def test_largest_disk_mass_brackets_the_heaviest_disk_about_every_cell_centre():
    """Over random clouds: the heaviest 0.1 m disk about the histogram's cell centres lies
    between the bounds (the lower one is never above the best of them, the upper never
    below), and the bracket is narrow."""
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
