"""BatMotion's cubic segments and JointFollower's limits, over seeded random inputs."""

import math

import numpy as np
import pytest

from planar_batting_ros.core.bat import BatMotion, JointFollower
from planar_batting_ros.core.config import BatConfig

CONFIG = BatConfig()


def _random_motions(seed, count=5000):
    rng = np.random.default_rng(seed)
    return BatMotion(rng.uniform(-0.5, 0.5, count), rng.uniform(-1, 1, count),
                     rng.uniform(-0.5, 0.5, count), rng.uniform(-1, 1, count),
                     float(rng.uniform(0.001, 0.05)))


@pytest.mark.parametrize("seed", range(3))
def test_motion_meets_its_endpoints_and_its_derivatives_are_consistent(seed):
    bat = _random_motions(seed)
    T = bat.duration
    np.testing.assert_allclose(bat.angle(0.0), bat.theta0, atol=1e-15)
    np.testing.assert_allclose(bat.angle(T), bat.theta1, atol=1e-13)
    np.testing.assert_allclose(bat.rate(0.0), bat.rate0, atol=1e-15)
    np.testing.assert_allclose(bat.rate(T), bat.rate1, atol=1e-12)
    s, ds = 0.37 * T, 1e-6 * T
    np.testing.assert_allclose((bat.angle(s + ds) - bat.angle(s - ds)) / (2 * ds), bat.rate(s),
                               rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose((bat.rate(s + ds) - bat.rate(s - ds)) / (2 * ds),
                               bat.acceleration(s), rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("seed", range(3))
def test_max_rate_and_acceleration_bound_dense_samples(seed):
    bat = _random_motions(seed)
    s = np.linspace(0.0, bat.duration, 201)[:, None]
    assert np.all(np.abs(bat.rate(s)).max(axis=0) <= bat.max_rate() + 1e-12)
    assert np.all(np.abs(bat.acceleration(s)).max(axis=0) <= bat.max_acceleration() + 1e-9)
    # And they are attained (not loose bounds): within the sampling error.
    assert np.all(np.abs(bat.rate(s)).max(axis=0) >= bat.max_rate() * (1 - 1e-3))


def test_constant_acceleration_is_reproduced_exactly():
    rng = np.random.default_rng(4)
    theta, rate, accel = rng.uniform(-0.5, 0.5, 3000), rng.uniform(-1, 1, 3000), rng.uniform(
        -4, 4, 3000)
    T = 0.02
    bat = BatMotion.constant_acceleration(theta, rate, accel, T)
    for s in np.linspace(0.0, T, 7):
        np.testing.assert_allclose(bat.angle(s), theta + rate * s + 0.5 * accel * s * s,
                                   atol=1e-15)
        np.testing.assert_allclose(bat.rate(s), rate + accel * s, atol=1e-13)
        np.testing.assert_allclose(bat.acceleration(s), accel, atol=1e-9)


def test_hold_and_take():
    bat = BatMotion.hold(0.3, 0.01)
    assert bat.angle(0.005) == pytest.approx(0.3) and bat.rate(0.005) == 0.0
    many = BatMotion(np.arange(4.0), np.zeros(4), np.arange(4.0), np.zeros(4), 0.01)
    taken = many.take(np.array([3, 1]))
    np.testing.assert_array_equal(taken.theta0, [3.0, 1.0])
    assert bat.take(np.array([0, 1])) == bat  # a shared bat stays shared


def _run_follower(seed, steps=4000):
    rng = np.random.default_rng(seed)
    dt = float(rng.choice([0.005, 0.01, 0.02]))
    follower = JointFollower(CONFIG, rng.uniform(-1, 1), rng.uniform(-2, 2))
    targets = np.repeat(rng.uniform(-3, 3, steps // 40), 40)
    rates = np.repeat(rng.uniform(-5, 5, steps // 40), 40)
    motions = [follower.step(a, r, dt) for a, r in zip(targets, rates)]
    return follower, dt, motions


@pytest.mark.parametrize("seed", range(6))
def test_follower_never_exceeds_its_limits(seed):
    _, dt, motions = _run_follower(seed)
    s = np.linspace(0.0, dt, 9)[:, None]
    theta = np.array([m.angle(s) for m in motions])
    rate = np.array([m.rate(s) for m in motions])
    accel = np.array([m.acceleration(s) for m in motions])
    for values in (theta, rate, accel):
        assert np.all(np.isfinite(values))
    tol = 1e-9
    assert theta.min() >= CONFIG.angle_min - tol and theta.max() <= CONFIG.angle_max + tol
    # The first step may start from a clipped initial rate; every later one stays in limits.
    assert np.abs(rate).max() <= CONFIG.velocity_limit + tol
    assert np.abs(accel).max() <= CONFIG.acceleration_limit + 1e-6


@pytest.mark.parametrize("seed", range(4))
def test_follower_converges_to_a_reachable_setpoint(seed):
    rng = np.random.default_rng(100 + seed)
    dt = 0.01
    follower = JointFollower(CONFIG, rng.uniform(-0.5, 0.5), rng.uniform(-1, 1))
    target = rng.uniform(CONFIG.angle_min, CONFIG.angle_max)
    for _ in range(500):  # 5 s, more than the worst travel at the limits
        follower.step(target, 0.0, dt)
    assert follower.theta == pytest.approx(target, abs=1e-6)
    assert follower.rate == pytest.approx(0.0, abs=1e-6)


def test_follower_clips_its_initial_state():
    follower = JointFollower(CONFIG, theta=2.0, rate=-9.0)
    assert follower.theta == pytest.approx(math.pi / 6)
    assert follower.rate == -CONFIG.velocity_limit
