"""Roughening: the compiled spread is numpy's standard deviation (the angle's circular), and
the jitter has the standard deviation asked for, floors included."""

import numpy as np
import pytest

from planar_batting_ros.core.roughening import roughen, spreads
from planar_batting_ros.core.state import BodyState


def random_set(rng, n, angle_centre):
    return BodyState.from_arrays(
        rng.normal(3.0, rng.uniform(1e-6, 2.0), n), rng.normal(4.0, rng.uniform(1e-6, 2.0), n),
        angle_centre + rng.normal(0.0, rng.uniform(1e-6, 1.0), n), rng.normal(0.0, 0.5, n),
        rng.normal(0.0, 0.3, n), rng.normal(0.0, 1.0, n), rng.integers(0, 7, n))


def test_spreads_are_the_standard_deviations_with_the_angle_unwrapped():
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(2, 500))
        # Centred anywhere, +-pi included: a set straddling the cut is not a wide one.
        bodies = random_set(rng, n, rng.uniform(-4.0, 4.0))
        expected = bodies.as_matrix()[:, :6].std(axis=0)
        offsets = np.angle(np.exp(1j * (bodies.angle - bodies.angle[0])))
        expected[2] = offsets.std()
        got = spreads(bodies.position, bodies.angle, bodies.velocity, bodies.angular_velocity)
        assert np.allclose(got, expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("collapsed", [False, True])
def test_the_jitter_has_the_spread_times_the_scale_or_the_floor(collapsed):
    rng = np.random.default_rng(1)
    n, scale = 20000, 0.3
    bodies = random_set(rng, n, 3.0)
    if collapsed:  # all copies of one particle: only the floors jitter them
        bodies = bodies.take(np.zeros(n, dtype=np.intp))
    floor = np.array([1e-3, 2e-3, 5e-3, 1e-3, 1e-3, 1e-2])
    before = bodies.copy()
    sigma = np.maximum(scale * spreads(bodies.position, bodies.angle, bodies.velocity,
                                       bodies.angular_velocity), floor)
    roughen(bodies, scale, floor, rng)
    jitter = bodies.as_matrix()[:, :6] - before.as_matrix()[:, :6]
    assert np.allclose(jitter.std(axis=0), sigma, rtol=0.03)
    assert np.allclose(jitter.mean(axis=0), 0.0, atol=4 * sigma / np.sqrt(n))
    assert np.array_equal(bodies.shape, before.shape)
