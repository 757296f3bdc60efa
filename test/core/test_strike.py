"""The strike: within every limit, at its target at the contact time, through the world's arm.

The tolerance the arm reaches a feasible target with (``core.bat.JointFollower`` at 200 Hz,
fed ``(theta(t), theta_dot(t + dt))`` at the start of each period, the strike planned with
``planning_limits``): measured over 2,000 random feasible targets (seed 0,
``python -m planar_batting_ros.bench.strike_tolerance``), angle error at most
2.0e-5 rad, rate error at most 2.4e-3 rad/s; planned at the full acceleration limit, 1.4e-2 rad
and 0.08 rad/s.
Asserted here with margins: ANGLE_TOLERANCE, RATE_TOLERANCE.
"""

import math

import numpy as np
import pytest

from planar_batting_ros.core.bat import JointFollower
from planar_batting_ros.core.config import BatConfig
from planar_batting_ros.planning import strike

CONFIG = BatConfig()
PLANNING = strike.planning_limits(CONFIG)
PERIOD = 0.005  # [s] the world's arm at 200 Hz
ANGLE_TOLERANCE = 5e-5  # [rad]
RATE_TOLERANCE = 5e-3  # [rad/s]


def _random_case(rng):
    """A start state the arm can be in, a contact time on the arm's period, a target."""
    joint = JointFollower(CONFIG, rng.uniform(CONFIG.angle_min, CONFIG.angle_max),
                          rng.uniform(-1, 1))
    duration = PERIOD * rng.integers(4, 400)
    target = (rng.uniform(CONFIG.angle_min, CONFIG.angle_max), rng.uniform(-1, 1))
    return joint, duration, target


def _feasible_cases(seed, count):
    rng = np.random.default_rng(seed)
    cases = []
    while len(cases) < count:
        joint, duration, target = _random_case(rng)
        if strike.is_feasible(PLANNING, 0.0, joint.theta, joint.rate, duration, *target):
            cases.append((joint, duration, target))
    return cases


def _assert_within_limits(trajectory, config, end):
    t = np.linspace(trajectory.times[0], end, 4001)
    theta, rate = trajectory.sample(t)
    assert np.all((config.angle_min <= theta) & (theta <= config.angle_max))
    assert np.all(np.abs(rate) <= config.velocity_limit + 1e-12)
    assert np.all(np.abs(trajectory.accelerations) <= config.acceleration_limit + 1e-12)
    # The samples agree with the segments' accelerations (no jump in rate anywhere).
    assert np.all(np.abs(np.diff(rate)) <= config.acceleration_limit * np.diff(t) + 1e-9)
    # And the joint can always still stop before the limits (the arm's own invariant).
    a = config.acceleration_limit
    assert np.all(config.angle_max - theta >= np.maximum(rate, 0) ** 2 / (2 * a) - 1e-9)
    assert np.all(theta - config.angle_min >= np.maximum(-rate, 0) ** 2 / (2 * a) - 1e-9)


def _follow(joint, trajectory, end):
    """Run the world's arm on the trajectory's setpoints until ``end`` [s]; its states."""
    t = PERIOD * np.arange(int(round(end / PERIOD)) + 1)
    theta, _ = trajectory.sample(t)
    _, rate_ahead = trajectory.sample(t + PERIOD)
    states = []
    for setpoint in zip(theta, rate_ahead):
        states.append((joint.theta, joint.rate))
        joint.step(*setpoint, PERIOD)
    return states


@pytest.mark.parametrize("seed", range(2))
def test_feasible_strikes_stay_within_limits_and_the_arm_meets_the_target(seed):
    errors = []
    for joint, duration, target in _feasible_cases(seed, 60):
        trajectory = strike.plan_strike(PLANNING, 0.0, joint.theta, joint.rate, duration,
                                        *target)
        assert trajectory.feasible
        assert trajectory.sample(duration) == pytest.approx(target, abs=1e-9)
        _assert_within_limits(trajectory, PLANNING, duration + 1.0)
        states = _follow(joint, trajectory, duration + 0.5)
        theta, rate = states[int(round(duration / PERIOD))]
        errors.append((abs(theta - target[0]), abs(rate - target[1])))
        # After the strike it brakes to rest and holds.
        assert abs(trajectory.sample(duration + 1.0)[1]) == 0.0
    errors = np.array(errors)
    assert errors[:, 0].max() <= ANGLE_TOLERANCE
    assert errors[:, 1].max() <= RATE_TOLERANCE


@pytest.mark.parametrize("seed", range(2))
def test_any_target_gives_a_reachable_trajectory_within_limits(seed):
    rng = np.random.default_rng(100 + seed)
    for _ in range(150):
        joint, duration, _ = _random_case(rng)
        # Targets anywhere, also beyond the joint's range and limits.
        target = (rng.uniform(-1.5, 1.5), rng.uniform(-3, 3))
        trajectory = strike.plan_strike(PLANNING, 0.0, joint.theta, joint.rate, duration,
                                        *target)
        _assert_within_limits(trajectory, PLANNING, duration + 1.0)
        when, angle, rate = trajectory.target
        assert when == duration
        assert strike.is_feasible(PLANNING, 0.0, joint.theta, joint.rate, when, angle, rate)
        assert trajectory.sample(when) == pytest.approx((angle, rate), abs=1e-9)
        if trajectory.feasible:
            assert (angle, rate) == pytest.approx(target, abs=1e-9)


def test_the_nearest_target_is_at_least_as_near_as_the_reachable_ones():
    rng = np.random.default_rng(7)
    for _ in range(100):
        joint, duration, _ = _random_case(rng)
        target = (rng.uniform(-1.0, 1.0), rng.uniform(-2, 2))
        trajectory = strike.plan_strike(PLANNING, 0.0, joint.theta, joint.rate, duration,
                                        *target)

        def cost(angle, rate):
            return (angle - target[0]) ** 2 + (strike.RATE_WEIGHT * (rate - target[1])) ** 2

        best = cost(*trajectory.target[1:])
        rates = np.linspace(-1, 1, 97)
        low, high = strike.reachable_angles(PLANNING, duration, joint.theta, joint.rate, rates)
        for rate, lo, hi in zip(rates, low, high):
            if lo <= hi:
                # The grid of candidates is finer than this one: within its resolution.
                assert best <= cost(np.clip(target[0], lo, hi), rate) + 1e-4


def test_what_cannot_be_reached():
    a = PLANNING.acceleration_limit
    top = CONFIG.angle_max
    # Too little time to reach the rate: from rest, 1 rad/s takes 1 / a.
    assert not strike.is_feasible(PLANNING, 0.0, 0.0, 0.0, 0.9 / a, 0.1, 1.0)
    assert strike.is_feasible(PLANNING, 0.0, 0.0, 0.0, 2.0, 0.1, 1.0)
    # At the top limit moving up: it could not stop.
    assert not strike.is_feasible(PLANNING, 0.0, 0.0, 0.0, 2.0, top - 0.01, 0.5)
    # Near the top moving down fast: its wind-up would be above the limit (the rest-point
    # rule), unless it comes down from above without ever resting... which it cannot.
    assert not strike.is_feasible(PLANNING, 0.0, 0.0, 0.0, 2.0, top - 0.05, -1.0)
    assert strike.is_feasible(PLANNING, 0.0, 0.0, 0.0, 2.0, top - 1 / (2 * a), -1.0)
    # Already moving down through that angle, it can keep going.
    assert strike.is_feasible(PLANNING, 0.0, top - 0.02, -0.5, 0.1, top - 0.07, -0.6)
    # Outside the range, late, or not finite.
    assert not strike.is_feasible(PLANNING, 0.0, 0.0, 0.0, 2.0, top + 0.01, 0.0)
    assert not strike.is_feasible(PLANNING, 0.0, 0.0, 0.0, 2.0, 0.0, 1.5)
    assert not strike.is_feasible(PLANNING, 1.0, 0.0, 0.0, 0.5, 0.0, 0.0)
    assert not strike.is_feasible(PLANNING, 0.0, 0.0, 0.0, math.nan, 0.0, 0.0)


def test_the_swing_starts_from_rest_at_the_wind_up_point():
    trajectory = strike.plan_strike(PLANNING, 0.0, -0.3, 0.0, 2.0, 0.2, 0.8)
    a = PLANNING.acceleration_limit
    swing = 0.8 / a
    wind_up = 0.2 - 0.8 ** 2 / (2 * a)
    t = np.linspace(1.0, 2.0 - swing, 50)
    theta, rate = trajectory.sample(t)
    np.testing.assert_allclose(theta, wind_up, atol=1e-9)
    np.testing.assert_allclose(rate, 0.0, atol=1e-9)


def test_a_strike_due_now_brakes_and_samples_before_the_start_are_the_start():
    trajectory = strike.plan_strike(PLANNING, 3.0, 0.1, 0.6, 3.0, 0.2, 0.0)
    assert not trajectory.feasible
    assert trajectory.sample(2.0) == pytest.approx((0.1, 0.6))
    assert trajectory.sample(5.0) == pytest.approx((0.1 + 0.36 / (2 * CONFIG.acceleration_limit
                                                                  * 0.95), 0.0))
    with pytest.raises(ValueError):
        strike.plan_strike(PLANNING, 0.0, 0.0, 0.0, math.inf, 0.0, 0.0)


def test_braking_from_any_state_the_arm_can_be_in_stays_within_limits():
    rng = np.random.default_rng(3)
    for _ in range(500):
        joint = JointFollower(CONFIG, rng.uniform(-0.6, 0.6), rng.uniform(-1.2, 1.2))
        trajectory = strike.brake(CONFIG, 1.0, joint.theta, joint.rate)
        _assert_within_limits(trajectory, CONFIG, 2.0)
        assert trajectory.sample(2.0)[1] == 0.0
