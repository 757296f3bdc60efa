"""Weighted moments of a particle set against numpy's definitions, over random sets."""

import math

import numpy as np
import pytest

from planar_batting_ros.core.moments import weighted_moments
from planar_batting_ros.core.resampling import normalized_weights


@pytest.mark.parametrize("seed", range(5))
def test_moments_match_their_definitions(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 3000))
    w = normalized_weights(rng.normal(0.0, 3.0, n))
    position, velocity = rng.normal(4.0, 2.0, (n, 2)), rng.normal(0.0, 1.0, (n, 2))
    # Angles straddling +-pi, with whole turns added: the circular mean must see through both.
    centre = rng.uniform(-math.pi, math.pi)
    angle = centre + rng.normal(0.0, 0.3, n) + 2 * math.pi * rng.integers(-3, 4, n)
    spin, shape = rng.normal(0.0, 1.0, n), rng.integers(0, 7, n)
    mean, covariance, shape_probability, ess = weighted_moments(
        w, position, angle, velocity, spin, shape, 7)
    assert np.allclose(mean[[0, 1]], w @ position) and np.allclose(mean[[3, 4]], w @ velocity)
    assert mean[5] == pytest.approx(w @ spin)
    assert mean[2] == pytest.approx(np.angle(w @ np.exp(1j * angle)))
    assert np.allclose(covariance, np.cov(position.T, aweights=w, bias=True), atol=1e-12)
    assert np.allclose(shape_probability, np.bincount(shape, weights=w, minlength=7))
    assert ess == pytest.approx(1.0 / np.sum(w * w)) and 1.0 - 1e-9 <= ess <= n + 1e-9


def test_equal_weights_count_every_particle_and_a_collapsed_set_has_no_spread():
    n = 10
    position = np.tile([3.0, 2.0], (n, 1))
    _, covariance, _, ess = weighted_moments(np.full(n, 0.1), position, np.zeros(n),
                                             np.zeros((n, 2)), np.zeros(n), np.zeros(n, np.intp),
                                             7)
    assert ess == pytest.approx(10) and np.abs(covariance).max() < 1e-25


def test_the_moments_sine_and_cosine_are_libms_to_an_ulp_or_two():
    """The circular mean's compiled sine and cosine against numpy's, on angles a run reaches
    (unwrapped by flight: spins up to 50 rad/s for 200 s) and on the quadrants' edges."""
    from numba import njit

    from planar_batting_ros.core.moments import _sin_cos

    @njit
    def both(x):
        out = np.empty((len(x), 2))
        for i in range(len(x)):
            out[i, 0], out[i, 1] = _sin_cos(x[i])
        return out

    rng = np.random.default_rng(11)
    x = np.concatenate([rng.uniform(-1e4, 1e4, 200_000), rng.uniform(-7.0, 7.0, 200_000),
                        np.arange(-64, 65) * math.pi / 4, [0.0, -0.0, 1e-300]])
    got = both(x)
    assert np.abs(got[:, 0] - np.sin(x)).max() <= 4.5e-16
    assert np.abs(got[:, 1] - np.cos(x)).max() <= 4.5e-16
