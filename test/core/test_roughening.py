"""Roughening: the weighted covariance is the set's (the angle's circular), and the jitter has
the covariance asked for, floors included, with one draw per group."""

import numpy as np
import pytest

from planar_batting_ros.core.roughening import roughen, weighted_state_covariance
from planar_batting_ros.core.state import BodyState


def random_set(rng, n, angle_centre):
    """Correlated states: velocity depends on position, as a tracked flight makes it."""
    x = rng.normal(3.0, rng.uniform(1e-3, 2.0), n)
    return BodyState.from_arrays(
        x, rng.normal(4.0, rng.uniform(1e-3, 2.0), n),
        angle_centre + rng.normal(0.0, rng.uniform(1e-3, 1.0), n),
        0.5 * (x - 3.0) + rng.normal(0.0, 0.1, n), rng.normal(0.0, 0.3, n),
        rng.normal(0.0, 1.0, n), rng.integers(0, 7, n))


def test_covariance_is_the_weighted_one_with_the_angle_unwrapped():
    rng = np.random.default_rng(0)
    for _ in range(100):
        n = int(rng.integers(2, 500))
        # Centred anywhere, +-pi included: a set straddling the cut is not a wide one.
        bodies = random_set(rng, n, rng.uniform(-4.0, 4.0))
        weights = rng.random(n)
        weights /= weights.sum()
        states = bodies.as_matrix()[:, :6]
        centre = np.angle(np.sum(weights * np.exp(1j * bodies.angle)))
        states[:, 2] = np.angle(np.exp(1j * (bodies.angle - centre)))
        expected = np.cov(states, rowvar=False, aweights=weights, bias=True)
        got = weighted_state_covariance(bodies, weights)
        assert np.allclose(got, expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("scale", [0.3, np.array([0.5, 0.5, 0.2, 0.5, 0.5, 0.2])])
@pytest.mark.parametrize("collapsed", [False, True])
def test_the_jitter_has_the_scaled_covariance_plus_the_floors(collapsed, scale):
    """One bandwidth for every coordinate, or one per coordinate (the filter's centres and
    angles fall at different rates)."""
    rng = np.random.default_rng(1)
    n = 40000
    bodies = random_set(rng, n, 3.0)
    covariance = weighted_state_covariance(bodies, np.full(n, 1.0 / n))
    if collapsed:  # all copies of one particle: only the floors jitter them
        bodies = bodies.take(np.zeros(n, dtype=np.intp))
        covariance = np.zeros((6, 6))
    floor = np.array([1e-3, 2e-3, 5e-3, 1e-3, 1e-3, 1e-2])
    before = bodies.copy()
    roughen(bodies, covariance, scale, floor, rng)
    jitter = bodies.as_matrix()[:, :6] - before.as_matrix()[:, :6]
    expected = np.outer(scale, scale) * covariance + np.diag(floor ** 2)
    sd = np.sqrt(np.diag(expected))
    assert np.allclose(np.cov(jitter, rowvar=False), expected, rtol=0,
                       atol=0.03 * np.outer(sd, sd).max())
    assert np.allclose(jitter.mean(axis=0), 0.0, atol=5 * sd / np.sqrt(n))
    assert np.array_equal(bodies.shape, before.shape)


def test_a_group_shares_one_draw():
    rng = np.random.default_rng(2)
    bodies = random_set(rng, 70, 0.0)
    before = bodies.copy()
    roughen(bodies, np.eye(6), 0.1, np.zeros(6), rng, group=7)
    jitter = (bodies.as_matrix() - before.as_matrix()).reshape(10, 7, 7)
    assert np.allclose(jitter, jitter[:, :1], atol=1e-15)
    assert not np.allclose(jitter[0], jitter[1])


@pytest.mark.parametrize("seed", range(5))
def test_the_jitter_never_carries_a_centre_off_the_table(seed):
    """A set spread over the whole table (as after a drain) has a covariance of metres; its
    jitter keeps every centre of mass on the table, and moves the groups it can."""
    rng = np.random.default_rng(seed)
    box = (-0.3, 8.5, -5.0, 8.0)
    groups, members = 40, 7
    x = np.repeat(rng.uniform(box[0], box[1], groups), members)
    y = np.repeat(rng.uniform(box[2], box[3], groups), members)
    n = groups * members
    bodies = BodyState.from_arrays(x, y, rng.uniform(-3, 3, n), rng.normal(0, 2, n),
                                   rng.normal(0, 2, n), rng.normal(0, 1, n),
                                   np.tile(np.arange(members), groups))
    before = bodies.copy()
    covariance = weighted_state_covariance(bodies, np.full(n, 1.0 / n))
    roughen(bodies, covariance, 0.6, np.zeros(6), rng, group=members, shared=(0, 1, 3, 4),
            box=box)
    x, y = bodies.position.T
    assert np.all((box[0] <= x) & (x <= box[1]) & (box[2] <= y) & (y <= box[3]))
    moved = np.any(bodies.as_matrix() != before.as_matrix(), axis=1).reshape(groups, members)
    assert np.all(moved == moved[:, :1])  # a group moves or stays as a whole
    assert 0.2 < moved[:, 0].mean() < 1.0  # the box bit, and it did not freeze the set


@pytest.mark.parametrize("seed", range(5))
def test_repeated_jitter_stays_within_the_speed_and_spin_limits(seed):
    """Resampled from flat weights again and again (the object out of sight), a set widens by
    1 + scale^2 in variance each time: 200 roughenings at a bandwidth of 1.5 multiply its spread
    by about 1e40. With limits its speeds and spins stay below them (or below their own, where
    they started above), its groups still share their centres, and it still moves."""
    rng = np.random.default_rng(seed)
    groups, members, speed_limit, spin_limit = 30, 7, 15.0, 50.0
    n = groups * members
    bodies = BodyState.from_arrays(
        np.repeat(rng.uniform(0, 8, groups), members), np.repeat(rng.uniform(-4, 7, groups),
                                                                 members),
        rng.uniform(-3, 3, n), np.repeat(rng.normal(0, 1, groups), members),
        np.repeat(rng.normal(0, 1, groups), members), rng.normal(0, 2, n),
        np.tile(np.arange(members), groups))
    bodies.velocity[:members] = 20.0  # one group already faster than the limit
    start_speed = np.hypot(*bodies.velocity.T)
    start_spin = np.abs(bodies.angular_velocity)
    own = np.tile(np.eye(2), (members, 1, 1))
    for _ in range(200):
        covariance = weighted_state_covariance(bodies, np.full(n, 1.0 / n))
        own = np.array([np.cov(bodies.angle[k::members], bodies.angular_velocity[k::members])
                        for k in range(members)])
        before = bodies.copy()
        roughen(bodies, covariance, 1.5, np.zeros(6), rng, group=members,
                shared=(0, 1, 3, 4), box=(-0.3, 8.5, -5.0, 8.0), own_kernels=own,
                speed_limit=speed_limit, spin_limit=spin_limit)
    speed = np.hypot(*bodies.velocity.T)
    assert np.all(speed <= np.maximum(start_speed, speed_limit))
    assert np.all(np.abs(bodies.angular_velocity) <= np.maximum(start_spin, spin_limit))
    centres = np.c_[bodies.position, bodies.velocity].reshape(groups, members, 4)
    assert np.all(centres == centres[:, :1])
    assert np.any(bodies.as_matrix() != before.as_matrix())
