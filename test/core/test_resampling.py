"""Resampling schemes and weight arithmetic."""

import numpy as np
import pytest

from planar_batting_ros.core.resampling import (
    SCHEMES,
    log_mean_exp,
    normalized_weights,
    systematic_resample,
)


def random_log_weights(rng, n):
    return rng.normal(0.0, 30.0, n) - 1000.0  # far below exp's range: must not underflow


def test_normalized_weights_survive_tiny_log_weights():
    rng = np.random.default_rng(0)
    for _ in range(100):
        w = normalized_weights(random_log_weights(rng, 50))
        assert np.all(np.isfinite(w)) and w.sum() == pytest.approx(1.0) and w.max() > 0


def test_systematic_copies_each_particle_floor_or_ceil_of_its_share():
    rng = np.random.default_rng(1)
    for _ in range(500):
        n = int(rng.integers(1, 200))
        weights = normalized_weights(random_log_weights(rng, n) / 10)
        count = int(rng.integers(1, 400))
        idx = systematic_resample(weights, count, rng)
        copies = np.bincount(idx, minlength=n)
        assert len(idx) == count and np.all(np.diff(idx) >= 0)
        assert np.all(copies >= np.floor(count * weights) - 1e-9)
        assert np.all(copies <= np.ceil(count * weights) + 1e-9)


@pytest.mark.parametrize("scheme", sorted(SCHEMES))
def test_schemes_are_unbiased(scheme):
    rng = np.random.default_rng(2)
    weights = normalized_weights(rng.normal(0, 1, 20))
    counts = np.zeros(20)
    for _ in range(2000):
        counts += np.bincount(SCHEMES[scheme](weights, 50, rng), minlength=20)
    assert np.allclose(counts / counts.sum(), weights, atol=0.01)


def test_log_mean_exp_matches_direct_computation():
    values = np.array([-1.0, 0.5, 2.0])
    assert log_mean_exp(values) == pytest.approx(np.log(np.mean(np.exp(values))))
    assert np.isfinite(log_mean_exp(values - 5000.0))
