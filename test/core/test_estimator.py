"""The particle filter: the posterior the long way (at once and in tempered steps), the first
prior, prediction through a swinging bat's impacts, roughening's bandwidth, summaries, bad data
and fresh hypotheses (its accuracy on the rig is test_estimator_on_the_rig.py)."""

import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.stats import multivariate_normal

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.bat import BatMotion
from planar_batting_ros.core.camera import CameraReading
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import (
    ENTROPY_EPSILON,
    IMAGE_TOLERANCE,
    SILHOUETTE_OFFSET,
    EstimatorConfig,
    ParticleFilter,
    _member_kernels,
    _pair_members,
    gaussian_entropy,
    plausible_motion,
)
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.rig import IMPACT_BAT, SimulatedRig
from planar_batting_ros.core.roughening import weighted_state_covariance
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.experiments.lockstep import sinusoid

WORLD = WorldConfig()
SHAPES = ShapeCatalog()


def make_filter(seed=0, **overrides):
    config = dataclasses.replace(EstimatorConfig(particle_count=400), **overrides)
    return ParticleFilter(config, WORLD, Simulator(WORLD, SHAPES), np.random.default_rng(seed))


def still_bat():
    track = JointTrack()
    for k in range(1000):
        track.add(0.005 * k, 0.0, 0.0)
    return track


def swinging_bat(command=sinusoid(WORLD.bat.angle_max, 0.6), seconds=5.0):
    """The joint's measured track of an open-loop swing, at the physics rate."""
    track = JointTrack(horizon=math.inf)
    for k in range(round(seconds / 0.005) + 1):
        track.add(0.005 * k, *command(0.005 * k))
    return track


def reading_of(row, camera, rng=None):
    u_low, u_high, in_front = camera_model.project(SHAPES, BodyState.from_matrix(row), camera)
    if rng is None:
        return CameraReading(True, float(u_low[0]), float(u_high[0]))
    return camera_model.observe(u_low[0], u_high[0], in_front[0], camera, rng)


def readings_of(row, rng=None):
    """One reading of the body ``row`` per camera of the world, in its order."""
    return [reading_of(row, camera, rng) for camera in WORLD.cameras]


FLYING = np.array([4.0, 5.0, 0.3, 0.2, 0.1, 0.5, 1])


def test_entropy_is_that_of_the_gaussian():
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = rng.normal(size=(2, 2))
        covariance = a @ a.T + 0.01 * np.eye(2)
        expected = multivariate_normal(cov=covariance + ENTROPY_EPSILON * np.eye(2)).entropy()
        assert gaussian_entropy(covariance) == pytest.approx(expected, rel=1e-12)
    assert math.isfinite(gaussian_entropy(np.zeros((2, 2))))


def flying_truth(track, stamps):
    """The state (7,) of the body FLYING at each of ``stamps`` [s], under the bat of ``track``."""
    body, rows, now = BodyState.from_matrix(FLYING), [], 0.0
    for stamp in stamps:
        Simulator(WORLD, SHAPES).step_through(body, track, now, stamp, 0.02, None, 0.0)
        now = stamp
        rows.append(body.as_matrix()[0])
    return rows


def expected_posterior(pf, prior_particles, prior_log_weights, start, stamp, track, readings):
    """The posterior the long way: predict a copy of the set with the world's simulator and the
    bat's measured motion, weigh it by every camera's likelihood of its reading."""
    moved = prior_particles.copy()
    Simulator(WORLD, SHAPES).step_through(moved, track, start, stamp,
                                          pf.config.max_prediction_step, None, 0.0)
    log_w = prior_log_weights.copy()
    for camera, reading, iterations in zip(WORLD.cameras, readings, pf.projection_iterations):
        log_w += camera_model.log_likelihood(
            reading, *camera_model.project(SHAPES, moved, camera, iterations=iterations),
            camera, pf.config.likelihood_floor)
    w = np.exp(log_w - log_w.max())
    return moved, w / w.sum()


def assert_belief_is_that_of(belief, moved, w):
    assert belief.shape_probability.sum() == pytest.approx(1.0)
    expected = np.bincount(moved.shape, weights=w, minlength=len(SHAPES))
    assert np.allclose(belief.shape_probability, expected, atol=1e-6), (
        f"shape posterior {belief.shape_probability.round(4)}, prior x likelihood gives "
        f"{expected.round(4)}")
    assert np.allclose(belief.best.position[0], moved.position[np.argmax(w)], atol=1e-6)
    assert belief.effective_sample_size == pytest.approx(1.0 / np.sum(w * w), rel=1e-6)
    mean = w @ moved.position
    assert np.allclose(belief.mean[:2], mean, atol=1e-9)
    covariance = ((moved.position - mean) * w[:, None]).T @ (moved.position - mean)
    assert np.allclose(belief.position_covariance, covariance, atol=1e-9)
    assert belief.entropy == pytest.approx(gaussian_entropy(covariance))


# The first update weighs the uniform prior, the 6th one a set resampled with fresh hypotheses
# among them (the first frames seed the set from the readings), the 16th one a set after them.
@pytest.mark.parametrize("tempering_stages", [1, EstimatorConfig().tempering_stages])
@pytest.mark.parametrize("frame", [1, 6, 16])
def test_an_update_weighs_the_predicted_prior_by_every_cameras_likelihood(frame,
                                                                        tempering_stages):
    """Posterior = prior x the product of the cameras' likelihoods, the prior predicted with the
    bat's measured motion (a swinging bat), checked against the same computation done here. The
    belief is that of the frame weighed before anything of it is resampled, with the law of the
    frame applied at once or in tempered steps (the first frame's is sharp enough for them):
    the steps resample the set for the frames after it."""
    pf = make_filter(process_noise_stddev=0.0, seed=frame, tempering_stages=tempering_stages)
    track = swinging_bat()
    stamps = 1.0 + 0.02 * np.arange(frame)  # the bat swings at 0.3-0.5 rad/s here
    truths = flying_truth(track, stamps)
    rng = np.random.default_rng(7)
    for stamp, truth in zip(stamps[:-1], truths[:-1]):
        pf.update(readings_of(truth, rng), stamp, track)
    readings = readings_of(truths[-1], rng)
    if frame == 1:
        twin = make_filter(process_noise_stddev=0.0, seed=frame,
                           tempering_stages=tempering_stages)
        twin.initialize(stamps[0], track.state_at(stamps[0])[0])
        prior, log_prior, start = twin.particles, twin.log_weights, stamps[0]
        assert np.allclose(np.exp(log_prior), 1.0 / len(prior))
    else:
        prior, log_prior, start = pf.particles.copy(), pf.log_weights.copy(), pf.time
        assert np.ptp(log_prior) > 1.0  # a prior that the posterior has to remember
    belief = pf.update(readings, stamps[-1], track)
    assert_belief_is_that_of(belief, *expected_posterior(pf, prior, log_prior, start,
                                                         stamps[-1], track, readings))
    if frame == 1:
        assert belief.resampled, "the first frame, on the uniform prior, is sharp"


def test_weighing_and_then_refining_is_an_update():
    """The node publishes the belief between :meth:`weigh` and :meth:`refine`; a caller who
    never refines gets it done at its next frame. Either way the beliefs and the set are the
    update's, bit for bit, over frames with impacts (a swinging bat) and resamplings."""
    track = swinging_bat()
    stamps = 0.5 + 0.02 * np.arange(60)
    truths = flying_truth(track, stamps)
    updated, weighed, lazy = (make_filter(seed=5) for _ in range(3))
    resampled = 0
    for k, (stamp, truth) in enumerate(zip(stamps, truths)):
        readings = readings_of(truth, np.random.default_rng(k))
        expected = updated.update(readings, stamp, track)
        beliefs = [weighed.weigh(readings, stamp, track), lazy.weigh(readings, stamp, track)]
        weighed.refine()
        resampled += expected.resampled
        for belief in beliefs:
            assert np.array_equal(belief.mean, expected.mean)
            assert np.array_equal(belief.shape_probability, expected.shape_probability)
        assert beliefs[0].resampled == expected.resampled
    lazy.refine()
    assert resampled >= 5
    for pf in (weighed, lazy):
        assert np.array_equal(pf.particles.as_matrix(), updated.particles.as_matrix())
        assert np.array_equal(pf.log_weights, updated.log_weights)


def resolution_at(point):
    """The coarsest of the cameras' single-reading resolutions across their lines of sight at
    ``point`` (2,) [m]: endpoint noise times depth over focal length."""
    return max(camera.noise_stddev * float(np.dot(np.subtract(point, camera.center), camera.axis))
               / camera.focal_length for camera in WORLD.cameras)


def shape_posterior(particles, w):
    return np.bincount(particles.shape, weights=w, minlength=len(SHAPES))


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_a_frame_applied_in_tempered_steps_still_weighs_the_prior(seed):
    """Progressive correction applies a frame too sharp for the set in steps, resampling
    between them: the shape evidence that earlier frames left in the prior survives the steps.
    The prior here favours a few shapes (Dirichlet weights within each hypothesis) and spreads
    its poses a few readings' resolution about the object, so that the frame leaves fewer than
    ``resample_threshold * G`` effective hypotheses; the likelihood alone would give another
    shape posterior. Without roughening a step copies poses by their weights and each shape's
    members by theirs, which preserves the shape posterior exactly but sets every member's
    weight to it: a member's angle then meets other poses, and the later steps weigh those
    pairs, not the prior's. So the posterior is prior x likelihood only approximately: over 285
    seeds the filter's shape posterior was within a third of the distance between prior x
    likelihood and the likelihood alone (total variation, at most 0.06), a filter that drops
    the prior at 0.98 of it or more."""
    rng = np.random.default_rng(seed)
    g, s = 1000, len(SHAPES)
    pf = make_filter(particle_count=g * s, seed=seed, roughening=0.0, centre_roughening=0.0,
                     process_noise_stddev=0.0, initial_injection=0.0)
    assert pf.config.tempering_stages > 1, "progressive correction is on by default"
    track = still_bat()
    truth = FLYING.copy()
    truth[2], truth[6] = rng.uniform(-np.pi, np.pi), rng.integers(0, s)
    spread = 2.0 * resolution_at(truth[:2])
    x, y = (truth[k] + spread * rng.standard_normal(g) for k in range(2))
    prior = BodyState.from_arrays(np.repeat(x, s), np.repeat(y, s),
                                  rng.uniform(-np.pi, np.pi, g * s), truth[3], truth[4],
                                  truth[5], np.tile(np.arange(s), g))
    log_prior = np.tile(np.log(rng.dirichlet(np.full(s, 0.5))), g) - math.log(g)
    pf.initialize(0.0, 0.0)
    pf.particles, pf.log_weights = prior.copy(), log_prior.copy()
    stamp = pf.config.max_prediction_step
    body = BodyState.from_matrix(truth)
    Simulator(WORLD, SHAPES).step_through(body, track, 0.0, stamp, stamp, None, 0.0)
    readings = readings_of(body.as_matrix()[0], rng)
    moved, w = expected_posterior(pf, prior, log_prior, 0.0, stamp, track, readings)
    _, likelihood_alone = expected_posterior(pf, prior, np.full(g * s, -math.log(g * s)), 0.0,
                                             stamp, track, readings)
    exact, forgetful = shape_posterior(moved, w), shape_posterior(moved, likelihood_alone)
    poses = w.reshape(g, s).sum(axis=1)
    assume(1.0 / np.sum(poses ** 2) < pf.config.resample_threshold * g)  # a sharp frame
    assume(0.5 * np.abs(forgetful - exact).sum() > 0.15)  # a prior that matters
    belief = pf.update(readings, stamp, track)
    assert belief.resampled, "a tempered step resamples"
    refined = shape_posterior(pf.particles, pf.weights)  # the set the next frames meet
    error = 0.5 * np.abs(refined - exact).sum()  # total variation
    assert error < 0.5 * (0.5 * np.abs(forgetful - exact).sum()), (
        f"shape posterior {refined.round(3)}, prior x likelihood gives "
        f"{exact.round(3)}, the likelihood alone {forgetful.round(3)}")


def test_the_first_prior_is_uniform_over_the_free_table_with_every_shape_on_each_pose():
    """The prior, drawn at the bat's measured angle (a swinging bat, far from level; the first
    update draws it so, as the test above checks): every pose clear of the walls and the bat
    for every shape, the velocities and spins within the prior's bounds, spread over the whole
    table."""
    track = swinging_bat()
    stamp = 2.6  # the bat near its upper limit
    angle = track.state_at(stamp)[0]
    assert angle > 0.8 * WORLD.bat.angle_max
    pf = make_filter(particle_count=7000, seed=3)
    pf.initialize(stamp, angle)
    prior = pf.particles
    s = len(SHAPES)
    poses = prior.as_matrix().reshape(-1, s, 7)
    shared = [0, 1, 3, 4]  # x, y, vx, vy: the centre of mass's track
    assert np.all(poses[:, :, shared] == poses[:, :1, shared]), \
        "a hypothesis's members differ in their centre of mass's track"
    assert not np.any(poses[:, 1:, 2] == poses[:, :1, 2]), \
        "a hypothesis's members share an angle (each outline has its own)"
    assert np.all(poses[:, :, 6] == np.arange(s)), "a hypothesis lacks a shape"
    assert not pf.simulator.overlapping(prior, angle).any()
    assert np.abs(prior.velocity).max() <= pf.config.prior_speed
    assert np.abs(prior.angular_velocity).max() <= pf.config.prior_spin
    x_lo, x_hi, y_lo, y_hi = WORLD.table_box()
    x, y = poses[:, 0, 0], poses[:, 0, 1]
    assert np.all((x_lo <= x) & (x <= x_hi) & (y_lo <= y) & (y <= y_hi))
    # Uniform over the free table: each quarter of the box holds the share that a uniform draw
    # keeps there once the poses where some shape would overlap the walls or bat are dropped.
    rng = np.random.default_rng(4)
    m = 20000
    reference = BodyState.from_arrays(
        np.repeat(rng.uniform(x_lo, x_hi, m), s), np.repeat(rng.uniform(y_lo, y_hi, m), s),
        np.repeat(rng.uniform(-np.pi, np.pi, m), s), 0.0, 0.0, 0.0, np.tile(np.arange(s), m))
    clear = ~pf.simulator.overlapping(reference, angle).reshape(m, s).any(axis=1)
    free = reference.position[::s][clear]
    for k, (low, high) in enumerate(((x_lo, x_hi), (y_lo, y_hi))):
        shares, expected = (np.histogram(v, bins=4, range=(low, high))[0] / len(v)
                            for v in ((x, y)[k], free[:, k]))
        assert np.all(np.abs(shares - expected) < 0.04), (shares, expected)


@pytest.mark.parametrize("reading", [
    CameraReading(True, math.nan, 0.1),
    CameraReading(True, -0.1, math.inf),
    CameraReading(True, -0.1, 1.5),
    CameraReading(True, 0.3, 0.1),
], ids=["nan", "inf", "off-screen", "inverted"])
@pytest.mark.parametrize("camera", range(len(WORLD.cameras)))
def test_bad_readings_are_rejected_counted_and_only_predicted(reading, camera):
    pf = make_filter(process_noise_stddev=0.0)
    track = swinging_bat()
    pf.update(readings_of(FLYING), 0.02, track)
    weights = pf.log_weights.copy()
    expected = pf.particles.copy()
    Simulator(WORLD, SHAPES).step(expected, track.motion(0.02, 0.04), None, noise_stddev=0.0)
    readings = [None] * len(WORLD.cameras)
    readings[camera] = reading
    belief = pf.update(readings, 0.04, track)
    assert not belief.measured and belief.rejected_count == 1
    assert np.array_equal(pf.log_weights, weights)
    assert np.allclose(pf.particles.position, expected.position, atol=1e-12)
    assert np.all(np.isfinite(pf.particles.as_matrix()))


def test_stale_and_non_finite_stamps_are_dropped():
    pf = make_filter()
    track = still_bat()
    pf.update(readings_of(FLYING), 0.10, track)
    state = pf.particles.copy()
    for stamp in (0.10, 0.08, math.nan):
        assert pf.update(readings_of(FLYING), stamp, track) is None
    assert pf.dropped_count == 3
    assert np.array_equal(pf.particles.position, state.position)


def test_a_long_gap_is_bridged_by_prediction_in_short_steps():
    pf = make_filter(process_noise_stddev=0.0)
    track = swinging_bat()
    pf.update(readings_of(FLYING), 0.02, track)
    expected = pf.particles.copy()
    simulator = Simulator(WORLD, SHAPES)
    for k in range(50):  # one second in the filter's 20 ms steps
        simulator.step(expected, track.motion(0.02 + 0.02 * k, 0.04 + 0.02 * k), None,
                       noise_stddev=0.0)
    pf.update([None] * len(WORLD.cameras), 1.02, track)
    assert pf.time == pytest.approx(1.02)
    assert np.allclose(pf.particles.position, expected.position, atol=1e-9)


def test_impacts_spread_a_converged_set():
    """Process noise enters at impacts: a tight set about to hit the bat spreads out."""
    pf = make_filter(seed=4)
    rng = np.random.default_rng(5)
    n = pf.config.particle_count
    falling = np.array([4.0, 1.2, 0.0, 0.0, -1.0, 0.0, 0])  # 0.7 m above the flat bat
    pf.initialize(0.0, 0.0)
    pf.particles = BodyState.from_matrix(np.tile(falling, (n, 1)))
    pf.particles.position += rng.normal(0, 1e-3, (n, 2))
    before = gaussian_entropy(np.cov(pf.particles.position.T))
    track = still_bat()
    for k in range(1, 60):  # 1.2 s: down onto the bat and back up
        pf.update([None] * len(WORLD.cameras), 0.02 * k, track)
    after = gaussian_entropy(np.cov(pf.particles.position.T))
    assert after > before + 1.0


@pytest.mark.parametrize("centre", [0.53, -0.2, 0.0])
def test_draws_from_one_cameras_reading_lie_on_its_ray_inside_the_table(centre):
    """Fresh hypotheses where one camera alone sees the object: clear of everything, on the
    table, their centres seen at the reading's centre with its spread (the noise, and the
    silhouette's offset from the centre of mass at the nearest depth its width allows), spread
    along the whole stretch of the ray on the table (at 0.53 the ray leaves through the
    ceiling, at -0.2 through the drain's height)."""
    pf = make_filter(seed=4)
    half = 0.06
    side = WORLD.cameras[0]
    readings = [CameraReading(True, centre - half, centre + half)] + [None] * (
        len(WORLD.cameras) - 1)
    bodies = pf.draw_from_readings(readings, 700, 0.2)
    x, y = bodies.position[::len(SHAPES)].T
    x_lo, x_hi, y_lo, y_hi = WORLD.table_box()
    assert np.all((x_lo <= x) & (x <= x_hi) & (y_lo <= y) & (y <= y_hi))
    assert not pf.simulator.overlapping(bodies, 0.2).any()
    u = side.focal_length * (y - side.center[1]) / (x - side.center[0])
    nearest = side.focal_length * SHAPES.min_width.min() / (2 * half)
    spread = math.hypot(side.noise_stddev / math.sqrt(2.0),
                        side.focal_length * SILHOUETTE_OFFSET / nearest)
    # (Draws that would overlap the bat or a wall are re-drawn, which shifts the mean a little.)
    assert abs(u.mean() - centre) < 0.25 * spread and abs(u.std() - spread) < 0.15 * spread
    # The stretch of the centre's ray on the table where every shape fits (at most the largest
    # bounding radius from the walls and edges), against the draws' extent along x.
    clearance = SHAPES.radius.max()
    ends = side.center[0] + (np.array([y_lo, y_hi - clearance]) - side.center[1]) \
        * side.focal_length / centre if centre else np.array([-np.inf, np.inf])
    reach = min(x_hi - clearance, ends.max()) - max(x_lo + clearance, ends.min())
    assert np.ptp(x) > 0.9 * reach


def test_readings_whose_rays_cross_off_the_table_still_draw_hypotheses_on_it():
    """Two readings that disagree: the side camera's ray and the overhead one's cross beyond
    the right wall, at (10, 5). Fresh hypotheses stay on the table, on the first ray."""
    pf = make_filter(seed=5)
    side, overhead = WORLD.cameras
    off_table = np.array([10.0, 5.0])
    centres = [side.focal_length * (off_table[1] - side.center[1])
               / (off_table[0] - side.center[0]),
               overhead.focal_length * (off_table[0] - overhead.center[0])
               / (overhead.center[1] - off_table[1])]
    readings = [CameraReading(True, c - 0.03, c + 0.03) for c in centres]
    x, y = pf.draw_from_readings(readings, 300, 0.0).position[::len(SHAPES)].T
    x_lo, x_hi, y_lo, y_hi = WORLD.table_box()
    assert np.all((x_lo <= x) & (x <= x_hi) & (y_lo <= y) & (y <= y_hi))
    u = side.focal_length * (y - side.center[1]) / (x - side.center[0])
    assert abs(np.median(u) - centres[0]) < 0.05


def test_every_draw_comes_from_the_seeded_generator():
    def run(seed):
        pf = make_filter(seed=seed)
        track = still_bat()
        rng = np.random.default_rng(1)
        for k in range(1, 20):
            belief = pf.update(readings_of(FLYING, rng), 0.02 * k, track)
        return pf.particles.as_matrix(), belief.entropy

    (a, ha), (b, hb), (c, _) = run(3), run(3), run(4)
    assert np.array_equal(a, b) and ha == hb
    assert not np.array_equal(a, c)


def test_bat_motion_between_stamps_comes_from_the_joint_track():
    track = JointTrack()
    for k in range(11):
        t = 0.005 * k
        track.add(t, 0.5 * t * t, t)  # constant acceleration 1 rad/s^2
    motion = track.motion(0.01, 0.04)
    exact = BatMotion.constant_acceleration(0.5 * 0.01 ** 2, 0.01, 1.0, 0.03)
    assert motion.angle(0.0) == pytest.approx(exact.angle(0.0))
    assert motion.angle(0.03) == pytest.approx(exact.angle(0.03))
    assert motion.rate(0.03) == pytest.approx(exact.rate(0.03))
    assert not track.add(0.02, 0.0, 0.0)  # stale samples are refused
    assert not track.add(1.0, math.nan, 0.0)


@pytest.mark.parametrize("noise", [0.1, 0.01, 1e-6])
def test_the_filter_projects_as_exactly_as_each_cameras_noise_needs(noise):
    """The likelihood's images are within IMAGE_TOLERANCE of each camera's noise anywhere on
    the table, with hardly more Newton steps than that takes (each costs ~0.7 ms an update at
    N = 20,000)."""
    world = dataclasses.replace(WORLD, cameras=tuple(
        dataclasses.replace(camera, noise_stddev=noise) for camera in WORLD.cameras))
    pf = ParticleFilter(EstimatorConfig(particle_count=20_000), world, Simulator(world, SHAPES),
                        np.random.default_rng(0))
    pf.initialize(0.0, 0.0)  # uniform over the table: every distance and shape
    for camera, steps in zip(world.cameras, pf.projection_iterations):
        exact = camera_model.project(SHAPES, pf.particles, camera, iterations=10)

        def error(iterations):
            fast = camera_model.project(SHAPES, pf.particles, camera, iterations=iterations)
            return max(np.nanmax(np.abs(a - b)) for a, b in zip(fast[:2], exact[:2]))

        assert error(steps) < IMAGE_TOLERANCE * noise, camera.name
        # One step fewer would come near the tolerance, or past it (the filter picks the count
        # on its own sample of the table).
        assert steps == 0 or error(steps - 1) >= 0.5 * IMAGE_TOLERANCE * noise, camera.name


def test_a_reading_impossible_for_every_particle_is_rejected_without_a_floor():
    pf = make_filter(likelihood_floor=0.0)
    track = still_bat()
    pf.update([None] * len(WORLD.cameras), 0.02, track)
    side = WORLD.cameras[0]
    # All drained (so they only fly) and behind the side camera: none can show it a segment.
    pf.particles.position[:] = (side.center[0] - 1.0, WORLD.drain_height - 50.0)
    readings = [reading_of(FLYING, side)] + [None] * (len(WORLD.cameras) - 1)
    belief = pf.update(readings, 0.04, track)
    assert not belief.measured and belief.rejected_count == 1
    assert np.all(np.isfinite(pf.log_weights))


def test_resampling_beside_hypotheses_whose_weight_underflowed_is_silent_and_finite():
    """Hypotheses a reading has ruled out by hundreds of nats weigh exactly zero; resampling
    never draws them, and must neither take their logarithm (a RuntimeWarning on the user's
    console) nor carry an infinite weight."""
    pf = make_filter()
    track = still_bat()
    pf.update([None] * len(WORLD.cameras), 0.02, track)
    log_weights = np.full(len(pf.particles), -1000.0)
    log_weights[: 3 * len(SHAPES)] = 0.0  # three hypotheses keep all the weight
    pf.log_weights = log_weights - np.logaddexp.reduce(log_weights)
    gone = [CameraReading(False, math.nan, math.nan)] * len(WORLD.cameras)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        belief = pf.update(gone, 0.04, track)
    assert belief.resampled
    assert np.all(np.isfinite(pf.log_weights))


def test_the_filter_step_benchmark_runs_at_tiny_size():
    from planar_batting_ros.bench import filter_step

    figures = filter_step.measure(count=20, warmup=0.2, repeats=1, loop_subset=4)
    assert figures["count"] == 20 // 7 * 7  # the particles the set holds
    assert figures["rate"] > 0 and figures["loop_rate"] > 0 and figures["floor_rate"] > 0
    assert 0 < figures["run_p50_s"] <= figures["run_p95_s"] <= figures["run_max_s"]


def fast_swing():
    """An open-loop swing over 80 % of the bat's range at 80 % of its rate limit (inside its
    acceleration limit: the joint follows it exactly)."""
    bat = WORLD.bat
    amplitude = 0.8 * bat.angle_max
    frequency = 0.8 * bat.velocity_limit / amplitude
    assert amplitude * frequency ** 2 < bat.acceleration_limit
    return sinusoid(amplitude, frequency)


@pytest.mark.parametrize("seed", [0, 3, 5])
def test_hypotheses_at_the_truth_follow_it_through_the_swinging_bats_impacts(seed):
    """The prediction moves the bat as its joint states say it moved: a hypothesis started on
    the true state (impact noise off in the world and the filter) stays on the world's object
    through bat impacts with the bat swinging fast, up to what the joint's sampling allows. A
    bat seen late, or mirrored, sends it elsewhere at the first impact."""
    rig = SimulatedRig(WORLD, seed=seed, impact_noise=False)
    config = EstimatorConfig(particle_count=len(SHAPES), process_noise_stddev=0.0)
    pf = ParticleFilter(config, WORLD, rig.simulator, np.random.default_rng(seed))
    command, track = fast_swing(), JointTrack()
    per_frame = round(1.0 / (WORLD.cameras[0].rate * rig.physics_period))
    impacts, worst, k = [], 0.0, 0
    while rig.time < 8.0 and (not impacts or rig.time < impacts[0] + 0.5):
        events = rig.step(*command(rig.time))
        impacts += [e.time for e in events if e.kind == IMPACT_BAT]
        track.add(rig.time, rig.joint.theta, rig.joint.rate)
        k += 1
        if k % per_frame or not rig.in_play:
            continue
        truth = rig.object.as_matrix()[0]
        if pf.particles is None:
            pf.initialize(rig.time, rig.joint.theta)
            pf.particles = BodyState.from_matrix(np.tile(truth, (len(SHAPES), 1)))
            pf.particles.shape[:] = np.arange(len(SHAPES))
            continue
        pf.update([None] * len(WORLD.cameras), rig.time, track)
        mine = pf.particles.as_matrix()[int(truth[6])]
        worst = max(worst, float(np.hypot(*(mine[:2] - truth[:2]))))
    assert impacts, "no bat impact to test"
    rates = [abs(track.state_at(t)[1]) for t in impacts]
    assert max(rates) > 0.3 * WORLD.bat.velocity_limit, "the bat hardly moved at its impacts"
    assert worst < 1e-3, (f"a hypothesis on the truth strayed {worst:.4f} m from it within "
                          f"0.5 s of a bat impact at {impacts[0]:.2f} s")


def test_each_shape_is_roughened_with_its_own_angular_spread():
    """A shape's angle and spin are jittered with that shape's spread, the angle modulo its
    symmetry: the disk's angles, which no camera sees, spread over a full turn, and the
    ellipse's sit at phi and phi + pi (one outline); neither may throw the others' angles
    (with the set's spread they were thrown by a fifth of a radian at every resampling, and
    the disk won over an ellipse in flight). Equally likely hypotheses below the walls' ends,
    as in the bandwidth test below."""
    g, s = 3000, len(SHAPES)
    deep_drain = dataclasses.replace(WORLD, drain_height=-100.0)
    config = EstimatorConfig(particle_count=g * s, initial_injection=1.0 / g)
    pf = ParticleFilter(config, deep_drain, Simulator(deep_drain, SHAPES),
                        np.random.default_rng(4))
    rng = np.random.default_rng(5)
    pf.initialize(0.0, 0.0)
    x, y = rng.normal(4.0, 0.5, g), rng.normal(-30.0, 0.5, g)
    angle = np.tile(0.3 + rng.normal(0.0, 0.01, (g, 1)), (1, s))
    angle[:, 0] = rng.uniform(-math.pi, math.pi, g)  # the disk: any angle
    angle[::2, 1] += math.pi  # the first ellipse: half of them turned by a half turn
    spin = rng.normal(0.0, 0.01, (g, s))
    pf.particles = BodyState.from_arrays(np.repeat(x, s), np.repeat(y, s), angle.ravel(), 0.0,
                                         0.0, spin.ravel(), np.tile(np.arange(s), g))
    pf.log_weights = np.full(g * s, -math.log(g * s))
    gone = [CameraReading(False, math.nan, math.nan)] * len(WORLD.cameras)
    assert pf.update(gone, 0.02, swinging_bat()).resampled
    kept = pf.particles.take(np.arange((g - 1) * s))  # the fresh hypothesis comes last
    for shape in range(1, s):
        members = kept.take(np.flatnonzero(kept.shape == shape))
        period = SHAPES.symmetry_period[shape]
        # Offsets from 0.3 modulo the period (the spin is 0.02 s of flight's worth of angle).
        offset = np.angle(np.exp(1j * (2 * math.pi / period) * (members.angle - 0.3)))
        spread = float(np.std(offset * period / (2 * math.pi)))
        assert spread < 0.02, (SHAPES.names[shape], spread)
        assert float(np.std(members.angular_velocity)) < 0.02, SHAPES.names[shape]


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), poses=st.integers(1, 60), centre=st.floats(-4.0, 4.0),
       spread=st.floats(1e-4, 3.0), sharpness=st.floats(1.0, 20.0))
def test_each_shapes_member_kernel_is_its_members_weighted_covariance(seed, poses, centre,
                                                                       spread, sharpness):
    """The roughening kernel of each shape's members is the weighted covariance of their
    (angle, spin), the angle taken about the shape's circular mean modulo its symmetry period
    (the disk's, which no camera sees, not at all): a set straddling +-pi, or an ellipse's
    members at phi and phi + pi, is a narrow one. Compared with the circular statistics written
    out per shape."""
    rng = np.random.default_rng(seed)
    count = len(SHAPES)
    shape = np.tile(np.arange(count), poses)
    angle = rng.normal(centre, spread, len(shape)) + np.pi * rng.integers(0, 2, len(shape))
    spin = rng.normal(0.0, spread, len(shape))
    weights = rng.exponential(size=len(shape)) ** sharpness
    weights[rng.random(len(shape)) < 0.3] = 0.0
    assume(weights.sum() > 0)
    weights /= weights.sum()
    period = SHAPES.symmetry_period
    folds = np.where(period > 0, 2 * np.pi / np.where(period > 0, period, 1.0), 0.0)
    kernels = _member_kernels(weights, angle, spin, shape.astype(np.intp), folds)
    for k in range(count):
        mine, w = shape == k, weights[shape == k]
        if w.sum() == 0:
            assert np.all(kernels[k] == 0)
            continue
        w = w / w.sum()
        if folds[k] == 0:
            offsets = np.zeros(int(mine.sum()))
        else:
            mean_turn = np.angle(np.sum(w * np.exp(1j * folds[k] * angle[mine])))
            offsets = np.angle(np.exp(1j * (folds[k] * angle[mine] - mean_turn))) / folds[k]
        expected = np.cov(np.stack([offsets, spin[mine]]), aweights=w, bias=True)
        assert np.allclose(kernels[k], expected, rtol=1e-9, atol=1e-15), (k, kernels[k],
                                                                         expected)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), contrast=st.floats(0.5, 4.0))
def test_resampling_draws_each_shapes_members_by_their_own_weights(seed, contrast):
    """Resampling draws the hypotheses' centres of mass by the hypotheses' total weights and
    each shape's angles and spins by that shape's members' own weights: under systematic
    resampling a member's angle and spin are copied floor or ceil of G times its share of its
    shape's weight, whatever the weight of the hypothesis it sat in, as many of the copies
    stay with their own pose as the two draws allow, and the shape posterior is unchanged.
    Drawn with their hypotheses, a shape's good members died whenever the other
    shapes' members beside them weighed little (a rounded triangle was named 3 s after its
    serve in 2 of 28 serves). Random member weights, far below the table (nothing to see or
    touch), no roughening and one resampling (no tempered steps): copies are exact."""
    g, s = 300, len(SHAPES)
    rng = np.random.default_rng(seed)
    deep_drain = dataclasses.replace(WORLD, drain_height=-100.0)
    config = EstimatorConfig(particle_count=g * s, initial_injection=0.0, roughening=0.0,
                             centre_roughening=0.0, process_noise_stddev=0.0,
                             tempering_stages=1)
    pf = ParticleFilter(config, deep_drain, Simulator(deep_drain, SHAPES),
                        np.random.default_rng(seed + 1))
    pf.initialize(0.0, 0.0)
    x, y = rng.uniform(2.0, 6.0, g), rng.uniform(-31.0, -29.0, g)
    pf.particles = BodyState.from_arrays(np.repeat(x, s), np.repeat(y, s),
                                         rng.uniform(-math.pi, math.pi, g * s), 0.0, 0.0,
                                         rng.uniform(-1.0, 1.0, g * s),
                                         np.tile(np.arange(s), g))
    log_weights = contrast * rng.standard_normal(g * s)
    pf.log_weights = log_weights - np.logaddexp.reduce(log_weights)
    moved = pf.particles.copy()
    Simulator(deep_drain, SHAPES).step_through(moved, still_bat(), 0.0, 0.02, 0.02, None, 0.0)
    members = np.exp(pf.log_weights).reshape(g, s)
    poses, shape_posterior = members.sum(axis=1), members.sum(axis=0)
    assume(1.0 / np.sum(poses ** 2) < config.resample_threshold * g)  # it resamples
    gone = [CameraReading(False, math.nan, math.nan)] * len(WORLD.cameras)
    assert pf.update(gone, 0.02, still_bat()).resampled
    after = pf.particles
    np.testing.assert_allclose(np.bincount(after.shape, np.exp(pf.log_weights), s),
                               shape_posterior, rtol=1e-9)
    source_pose = {float(v): i for i, v in enumerate(moved.position[::s, 0])}
    pose_copies = np.bincount([source_pose[float(v)] for v in after.position[::s, 0]],
                              minlength=g)
    assert np.all(np.abs(pose_copies - g * poses) < 1.0 + 1e-9)
    for k in range(s):
        source = {(float(a), float(w)): i for i, (a, w) in enumerate(
            zip(moved.angle[k::s], moved.angular_velocity[k::s]))}
        copies = np.bincount([source[(float(a), float(w))] for a, w in zip(
            after.angle[k::s], after.angular_velocity[k::s])], minlength=g)
        share = members[:, k] / shape_posterior[k]
        assert np.all(np.abs(copies - g * share) < 1.0 + 1e-9), SHAPES.names[k]
        # As many copies of a hypothesis as both draws allow keep their own member.
        own = [source_pose[float(v)] for v, a, w in zip(
            after.position[k::s, 0], after.angle[k::s], after.angular_velocity[k::s])
            if source[(float(a), float(w))] == source_pose[float(v)]]
        np.testing.assert_array_equal(np.bincount(own, minlength=g),
                                      np.minimum(pose_copies, copies), SHAPES.names[k])


@settings(max_examples=50, deadline=None)
@given(draws=st.integers(1, 12).flatmap(lambda g: st.tuples(
    st.just(g), st.integers(1, 40).flatmap(lambda n: st.tuples(
        st.lists(st.integers(0, g - 1), min_size=n, max_size=n),
        st.lists(st.integers(0, g - 1), min_size=n, max_size=n))))), seed=st.integers(0, 99))
def test_pairing_gives_every_drawn_member_a_pose_keeping_the_most_with_their_own(draws, seed):
    """Any two draws of hypothesis indices, in any order (multinomial resampling's are not
    sorted): every drawn member goes to one drawn pose, and min(copies of the pose, copies of
    the member) of each hypothesis stay together."""
    g, (poses, members) = draws
    poses, members = np.array(poses), np.array(members)
    donors = _pair_members(poses, members, g, np.random.default_rng(seed))
    assert sorted(donors) == sorted(members)
    np.testing.assert_array_equal(
        np.bincount(poses[donors == poses], minlength=g),
        np.minimum(np.bincount(poses, minlength=g), np.bincount(members, minlength=g)))


def _jitter_of_one_resampling(g: int, seed: int):
    """(Sigma, J): the 6-D covariance of G equally likely hypotheses with correlated poses,
    and what one resampling's jitter added to it (J, without the floors). The hypotheses lie
    far below the walls' lower ends, so that they only fly, in a world whose drain is deeper
    still (a drained hypothesis is not jittered). There the side camera cannot see them and
    the overhead one sees them all, so that "not visible" from both weighs them alike; the
    first frame's seeding resamples them (and adds one fresh hypothesis on the table, left
    out)."""
    s = len(SHAPES)
    deep_drain = dataclasses.replace(WORLD, drain_height=-100.0)
    config = EstimatorConfig(particle_count=g * s, initial_injection=1.0 / g)
    pf = ParticleFilter(config, deep_drain, Simulator(deep_drain, SHAPES),
                        np.random.default_rng(seed))
    rng = np.random.default_rng(seed + 1)
    spread = np.array([1.0, 1.0, 0.3, 1.5, 1.5, 3.0])
    mixing = rng.normal(size=(6, 6))
    covariance = mixing @ mixing.T + 3 * np.eye(6)
    correlation = covariance / np.sqrt(np.outer(np.diag(covariance), np.diag(covariance)))
    poses = rng.multivariate_normal([4.0, -30.0, 0.0, 0.0, 0.0, 0.0],
                                    correlation * np.outer(spread, spread), g)
    pf.initialize(0.0, 0.0)
    pf.particles = BodyState.from_arrays(*np.repeat(poses, s, axis=0).T, np.tile(np.arange(s), g))
    pf.log_weights = np.full(g * s, -math.log(g * s))
    track = swinging_bat()
    moved = pf.particles.copy()
    Simulator(deep_drain, SHAPES).step_through(moved, track, 0.0, 0.02, 0.02, None, 0.0)
    before = weighted_state_covariance(moved, np.full(g * s, 1.0 / (g * s)))
    belief = pf.update([CameraReading(False, math.nan, math.nan)] * len(WORLD.cameras), 0.02,
                       track)
    assert belief.resampled and belief.effective_sample_size > 0.999 * g * s
    assert belief.injected == s
    kept = pf.particles.take(np.arange((g - 1) * s))  # the fresh hypothesis comes last
    after = weighted_state_covariance(kept, np.full(len(kept), 1.0 / len(kept)))
    return before, after - before - np.diag(np.square(config.roughening_floor))


@pytest.mark.parametrize("g, repeats", [(5000, 1), (28, 150)])
def test_resampled_hypotheses_are_roughened_with_a_bandwidth_for_each_rule(g, repeats):
    """After resampling, each hypothesis is jittered by N(0, S Sigma S + diag(floor^2)), Sigma
    the set's weighted 6-D covariance: for G hypotheses, each member's angle and spin on its
    own with Silverman's rule in six dimensions, roughening * G^(-1/10), and the shared centre
    of mass and velocity with that or centre_roughening * G^(-1/3), whichever is wider. At
    G = 5,000 (N = 35,000) that is Silverman's; at G = 28 (N = 200) the other, 1.7 times wider.
    A small set's jitter is measured over many resamplings."""
    config = EstimatorConfig()
    silverman = config.roughening * g ** (-1 / 10)
    shared, own = [0, 1, 3, 4], [2, 5]
    bandwidths = {
        "centre of mass and velocity": (shared, max(silverman,
                                                    config.centre_roughening * g ** (-1 / 3))),
        "angle and spin": (own, silverman)}
    relative = {name: 0.0 for name in bandwidths}
    across = 0.0
    for seed in range(repeats):
        before, jitter = _jitter_of_one_resampling(g, 9 + 2 * seed)
        whiten = {}
        for name, (block, _) in bandwidths.items():
            # In the block's own coordinates the jitter's covariance is h^2 times the identity.
            whiten[name] = np.linalg.inv(np.linalg.cholesky(before[np.ix_(block, block)]))
            relative[name] += (whiten[name] @ jitter[np.ix_(block, block)]
                               @ whiten[name].T) / repeats
        # Members draw their angle and spin on their own: they do not co-vary with the
        # shared centre of mass's jitter.
        across += (whiten["centre of mass and velocity"] @ jitter[np.ix_(shared, own)]
                   @ whiten["angle and spin"].T) / repeats
    for name, (block, h) in bandwidths.items():
        measured = float(np.sqrt(np.mean(np.diag(relative[name]))))
        assert abs(measured / h - 1.0) < 0.15, (
            f"{name}: roughening bandwidth {measured:.4f} per unit of the set's spread, the "
            f"rule gives {h:.4f} for {g} hypotheses")
        assert np.abs(relative[name] - h * h * np.eye(len(block))).max() < 0.5 * h * h, (
            name, relative[name])
    scale = np.prod([h for _, h in bandwidths.values()])
    assert np.abs(across).max() < 0.5 * scale, across


@pytest.mark.parametrize("seed", range(3))
def test_with_nothing_in_view_no_hypothesis_ends_up_beyond_a_wall(seed):
    """After a drain neither camera sees anything and the set spreads over the table; every
    hypothesis still above the drain stays within the walls and under the ceiling (beyond
    them no camera sees it, so "not visible" would favour it, and the physics of a body on a
    wall's far side took a planner's look-ahead 40 s), and every drained one only falls (one
    rising below the drain passes under a wall's open end and back onto the table beyond it).
    A body crossing the drain line as it hits a wall's lower end bounces up from there, as the
    object would, its centre of mass below the line for a few frames: drained means out of
    reach of the walls at the update before, below the drain by more than the largest shape's
    radius (compared across updates that do not resample, which keep each hypothesis where it
    was in the set)."""
    pf, track = make_filter(seed), swinging_bat(seconds=4.0)
    x_low, x_high, drain, ceiling = WORLD.table_box()
    gone = [CameraReading(False, math.nan, math.nan)] * len(WORLD.cameras)
    resampled = 0
    drained = np.zeros(0, dtype=bool)
    for k in range(1, 150):
        belief = pf.update(gone, 0.02 * k, track)
        resampled += bool(belief.resampled)
        x, y = pf.particles.position.T
        beyond = (y >= drain) & ((x < x_low) | (x > x_high) | (y > ceiling))
        assert not beyond.any(), f"{beyond.sum()} hypotheses beyond the walls at {0.02 * k} s"
        if not belief.resampled and len(drained):
            rising = drained & (pf.particles.velocity[:, 1] > 0.0)
            assert not rising.any(), f"{rising.sum()} drained hypotheses rise at {0.02 * k} s"
        drained = y < drain - SHAPES.max_radius
    assert resampled >= 10


@pytest.mark.parametrize("roughening", [1.5, 4.0])
def test_an_object_out_of_sight_never_runs_the_set_away_at_a_wide_roughening(roughening):
    """Once the object is gone from view (taken off the table), recovery draws fresh
    hypotheses and resamples at every frame, from weights the readings leave flat, and each
    resampling's jitter widens the set by 1 + scale^2 in variance. At a roughening of 1.0 and
    more that compounded to spins of 1e16 rad/s and speeds of thousands of m/s within 12 s,
    and the filter failed (a math domain error in the entropy, a division by zero in the
    physics). The jitter now stops at the plausible speed and spin."""
    pf, track = make_filter(0, roughening=roughening), still_bat()
    simulator = Simulator(WORLD, SHAPES)
    body = BodyState.from_arrays([3.5], [6.0], 0.3, [0.2], [0.1], 0.5, [1])
    speed_limit, spin_limit = plausible_motion(WORLD, SHAPES)
    gone = [CameraReading(False, math.nan, math.nan)] * len(WORLD.cameras)
    resampled, fastest, fastest_spin = 0, 0.0, 0.0
    for k in range(1, 250):
        if k < 40:
            simulator.fly(body, 0.02)
            readings = [camera_model.observe(*(v[0] for v in camera_model.project(
                SHAPES, body, camera)), camera, np.random.default_rng(k))
                for camera in WORLD.cameras]
        belief = pf.update(readings if k < 40 else gone, 0.02 * k, track)
        resampled += bool(belief.resampled) and k >= 40
        assert np.all(np.isfinite(belief.mean)) and math.isfinite(belief.entropy)
        fastest = max(fastest, np.hypot(*pf.particles.velocity.T).max())
        fastest_spin = max(fastest_spin, np.abs(pf.particles.angular_velocity).max())
    assert resampled >= 100
    # After a jitter the physics may still add a strike and gravity's pull; a runaway set is
    # orders of magnitude past twice the limits.
    assert fastest < 2.0 * speed_limit and fastest_spin < 2.0 * spin_limit, (fastest,
                                                                               fastest_spin)
