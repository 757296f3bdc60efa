"""The particle filter: summaries, bad data, and its behaviour on the rig's serves."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import kstest, multivariate_normal, norm

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.bat import BatMotion
from planar_batting_ros.core.camera import CameraReading
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import (
    ENTROPY_EPSILON,
    EstimatorConfig,
    ParticleFilter,
    draw_on_rays,
    gaussian_entropy,
)
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.experiments.estimation import evaluate, summary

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


def reading_of(row, rng=None):
    u_low, u_high, in_front = camera_model.project(SHAPES, BodyState.from_matrix(row),
                                                   WORLD.camera)
    if rng is None:
        return CameraReading(True, float(u_low[0]), float(u_high[0]))
    return camera_model.observe(u_low[0], u_high[0], in_front[0], WORLD.camera, rng)


FLYING = np.array([4.0, 5.0, 0.3, 0.2, 0.1, 0.5, 1])


def test_entropy_is_that_of_the_gaussian():
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = rng.normal(size=(2, 2))
        covariance = a @ a.T + 0.01 * np.eye(2)
        expected = multivariate_normal(cov=covariance + ENTROPY_EPSILON * np.eye(2)).entropy()
        assert gaussian_entropy(covariance) == pytest.approx(expected, rel=1e-12)
    assert math.isfinite(gaussian_entropy(np.zeros((2, 2))))


def test_summaries_of_one_update():
    pf = make_filter(process_noise_stddev=0.0)
    track = still_bat()
    pf.update(reading_of(FLYING), 0.02, track)
    before = pf.particles.copy()
    prior = pf.log_weights.copy()
    belief = pf.update(reading_of(FLYING), 0.04, track)
    # Recompute the posterior weights the long way: predict a copy, weigh it.
    moved = before.copy()
    Simulator(WORLD, SHAPES).step(moved, track.motion(0.02, 0.04), None, noise_stddev=0.0)
    u_low, u_high, in_front = camera_model.project(SHAPES, moved, pf.camera,
                                                   iterations=pf.projection_iterations)
    log_w = prior + camera_model.log_likelihood(reading_of(FLYING), u_low, u_high, in_front,
                                                pf.camera, pf.config.likelihood_floor)
    w = np.exp(log_w - log_w.max())
    w /= w.sum()
    assert np.allclose(belief.best.position[0], moved.position[np.argmax(w)], atol=1e-6)
    assert belief.shape_probability.sum() == pytest.approx(1.0)
    assert np.allclose(belief.shape_probability,
                       np.bincount(moved.shape, weights=w, minlength=len(SHAPES)), atol=1e-6)
    assert belief.effective_sample_size == pytest.approx(1.0 / np.sum(w * w), rel=1e-6)
    mean = w @ moved.position
    covariance = ((moved.position - mean) * w[:, None]).T @ (moved.position - mean)
    assert np.allclose(belief.position_covariance, covariance, atol=1e-9)
    assert belief.entropy == pytest.approx(gaussian_entropy(covariance))


@pytest.mark.parametrize("reading", [
    CameraReading(True, math.nan, 0.1),
    CameraReading(True, -0.1, math.inf),
    CameraReading(True, -0.1, 1.5),
    CameraReading(True, 0.3, 0.1),
], ids=["nan", "inf", "off-screen", "inverted"])
def test_bad_readings_are_rejected_counted_and_only_predicted(reading):
    pf = make_filter(process_noise_stddev=0.0)
    track = still_bat()
    pf.update(reading_of(FLYING), 0.02, track)
    weights = pf.log_weights.copy()
    expected = pf.particles.copy()
    Simulator(WORLD, SHAPES).step(expected, track.motion(0.02, 0.04), None, noise_stddev=0.0)
    belief = pf.update(reading, 0.04, track)
    assert not belief.measured and belief.rejected_count == 1
    assert np.array_equal(pf.log_weights, weights)
    assert np.allclose(pf.particles.position, expected.position, atol=1e-12)
    assert np.all(np.isfinite(pf.particles.as_matrix()))


def test_stale_and_non_finite_stamps_are_dropped():
    pf = make_filter()
    track = still_bat()
    pf.update(reading_of(FLYING), 0.10, track)
    state = pf.particles.copy()
    for stamp in (0.10, 0.08, math.nan):
        assert pf.update(reading_of(FLYING), stamp, track) is None
    assert pf.dropped_count == 3
    assert np.array_equal(pf.particles.position, state.position)


def test_a_long_gap_is_bridged_by_prediction_in_short_steps():
    pf = make_filter(process_noise_stddev=0.0)
    track = still_bat()
    pf.update(reading_of(FLYING), 0.02, track)
    expected = pf.particles.copy()
    simulator = Simulator(WORLD, SHAPES)
    for k in range(50):  # one second in the filter's 20 ms steps
        simulator.step(expected, track.motion(0.02 + 0.02 * k, 0.04 + 0.02 * k), None,
                       noise_stddev=0.0)
    pf.update(None, 1.02, track)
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
        pf.update(None, 0.02 * k, track)
    after = gaussian_entropy(np.cov(pf.particles.position.T))
    assert after > before + 1.0


@pytest.mark.parametrize("centre", [0.53, -0.2, 0.0])
def test_draws_from_a_reading_lie_on_its_ray_inside_the_table(centre):
    """Recovery's fresh particles: clear of everything, on the table, their centres seen at the
    reading's centre with its noise, spread along the whole stretch of the ray on the table
    (at 0.53 the ray leaves through the ceiling, at -0.2 through the drain's height)."""
    pf = make_filter(seed=4)
    half = 0.06
    bodies = pf.draw_from_reading(CameraReading(True, centre - half, centre + half), 5000, 0.2)
    x, y = bodies.position.T
    x_lo, x_hi, y_lo, y_hi = WORLD.table_box()
    cam = pf.camera
    assert np.all((x_lo <= x) & (x <= x_hi) & (y_lo <= y) & (y <= y_hi))
    assert not pf.simulator.overlapping(bodies, 0.2).any()
    u = cam.focal_length * (y - cam.center[1]) / (x - cam.center[0])
    spread = cam.noise_stddev / math.sqrt(2.0)
    # (Draws that would overlap the bat or a wall are re-drawn, which shifts the mean a little.)
    assert abs(u.mean() - centre) < 0.25 * spread and abs(u.std() - spread) < 0.1 * spread
    # The stretch of the centre's ray on the table, against the draws' extent along x.
    ends = cam.center[0] + (np.array([y_lo, y_hi]) - cam.center[1]) * cam.focal_length / centre \
        if centre else np.array([-np.inf, np.inf])
    reach = min(x_hi, ends.max()) - max(x_lo, ends.min())
    assert np.ptp(x) > 0.8 * reach


def _stretch_on_table(u, camera, box):
    """Ends of each bearing's ray on the table: x where it crosses y_low and y_high."""
    x_lo, x_hi, y_lo, y_hi = box
    with np.errstate(divide="ignore"):
        ends = camera.center[0] + (np.array([[y_lo], [y_hi]]) - camera.center[1]) \
            * camera.focal_length / u
    return np.maximum(x_lo, ends.min(axis=0)), np.minimum(x_hi, ends.max(axis=0))


@pytest.mark.parametrize("centre", [0.53, -0.75])
def test_fresh_bearings_are_weighted_by_their_rays_stretch_on_the_table(centre):
    """Bearing and range drawn together and kept on the table: the bearing's density is the
    Gaussian times its ray's length on the table, the range uniform along it (a bearing drawn
    from the Gaussian alone, then a range on its stretch, fails the first). At 0.53 the rays
    leave the table through the ceiling, at -0.75 below the drain height."""
    camera, box = WORLD.camera, WORLD.table_box()
    spread = camera.noise_stddev / math.sqrt(2.0)
    u, x = draw_on_rays(centre, spread, 40000, camera, box, np.random.default_rng(6))
    grid = np.linspace(centre - 6 * spread, centre + 6 * spread, 20001)
    lo, hi = _stretch_on_table(grid, camera, box)
    density = norm.pdf(grid, centre, spread) * np.maximum(hi - lo, 0.0)
    cdf = np.cumsum(density) / density.sum()
    assert kstest(u, lambda v: np.interp(v, grid, cdf)).pvalue > 1e-3
    lo, hi = _stretch_on_table(u, camera, box)
    assert kstest((x - lo) / (hi - lo), "uniform").pvalue > 1e-3


def test_filter_behaviour_over_serves():
    """On the rig's serves: entropy falls in flight and rises after impacts (paper, Fig. 4).
    Eight serves with a flight long enough to fit a slope: a fraction of three, as before, hung
    on one flight (one of three rose slightly once the shapes switched at 0.2)."""
    records, _ = evaluate(WORLD, EstimatorConfig(particle_count=300), trials=8, duration=6.0,
                          kidnap=3.5, seed=11)
    figures = summary(records)
    assert figures["serves"] >= 5
    assert figures["entropy falls in flight (fraction of serves)"] >= 0.8
    assert figures["entropy rises after an impact (fraction of impacts)"] >= 0.5


def test_every_draw_comes_from_the_seeded_generator():
    def run(seed):
        pf = make_filter(seed=seed)
        track = still_bat()
        rng = np.random.default_rng(1)
        for k in range(1, 20):
            belief = pf.update(reading_of(FLYING, rng), 0.02 * k, track)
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


@pytest.mark.parametrize("noise, steps", [(0.1, 0), (0.01, 1), (1e-6, 2)])
def test_the_filter_projects_as_exactly_as_its_noise_needs(noise, steps):
    """The likelihood's images are within IMAGE_TOLERANCE of the noise anywhere on the table,
    with no more Newton steps than that takes (each costs ~0.7 ms an update at N = 20,000)."""
    from planar_batting_ros.core.estimator import IMAGE_TOLERANCE
    pf = make_filter(measurement_noise_stddev=noise, particle_count=20_000)
    assert pf.projection_iterations == steps
    pf.initialize(0.0, 0.0)  # uniform over the table: every distance and shape
    fast = camera_model.project(SHAPES, pf.particles, WORLD.camera, iterations=steps)
    exact = camera_model.project(SHAPES, pf.particles, WORLD.camera, iterations=10)
    for a, b in zip(fast[:2], exact[:2]):
        assert np.nanmax(np.abs(a - b)) < IMAGE_TOLERANCE * noise


def test_a_reading_impossible_for_every_particle_is_rejected_without_a_floor():
    pf = make_filter(likelihood_floor=0.0)
    track = still_bat()
    pf.update(None, 0.02, track)
    # All drained (so they only fly) and behind the camera: none can show a visible segment.
    pf.particles.position[:] = (WORLD.camera.center[0] - 1.0, WORLD.drain_height - 50.0)
    belief = pf.update(reading_of(FLYING), 0.04, track)
    assert not belief.measured and belief.rejected_count == 1
    assert np.all(np.isfinite(pf.log_weights))


def test_the_filter_step_benchmark_runs_at_tiny_size():
    from planar_batting_ros.bench import filter_step

    figures = filter_step.measure(count=20, warmup=0.2, repeats=1, loop_subset=4)
    assert figures["count"] == 20 and figures["rate"] > 0 and figures["loop_rate"] > 0
    assert 0 < figures["run_p50_s"] <= figures["run_p95_s"] <= figures["run_max_s"]


def test_a_switched_shape_never_starts_inside_a_wall_or_the_bat():
    """Shape switching keeps the pose; a shape that would overlap a feature there is not taken."""
    rng = np.random.default_rng(8)
    pf = make_filter(shape_switch_probability=1.0)
    sim = pf.simulator
    n = 700
    shape = np.arange(n) % len(SHAPES)
    # Every shape resting 1 mm above the level bat or 1 mm off the left wall: most others
    # would not fit there.
    on_bat = BodyState.from_arrays(rng.uniform(1, 7, n), 2.0, rng.uniform(-np.pi, np.pi, n),
                                   0.0, 0.0, 0.0, shape)
    on_bat.position[:, 1] += 1e-3 - sim.gaps(on_bat, 0.0)[:, sim.bat_feature]
    at_wall = BodyState.from_arrays(2.0, rng.uniform(1, 7, n), rng.uniform(-np.pi, np.pi, n),
                                    0.0, 0.0, 0.0, shape)
    at_wall.position[:, 0] -= sim.gaps(at_wall, 0.0)[:, 0] - 1e-3
    for particles in (on_bat, at_wall):
        assert not sim.overlapping(particles, 0.0).any()
        before = particles.shape.copy()
        pf._switch_shapes(particles, 0.0)
        assert not sim.overlapping(particles, 0.0).any()
        changed = particles.shape != before
        assert 0.3 < changed.mean() < 6 / 7  # switched where they fit, kept where not
