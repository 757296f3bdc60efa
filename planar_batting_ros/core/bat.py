"""The bat: its motion over a time step, and the joint that follows setpoints within its limits.

Over one step of length T the bat's angle is the cubic Hermite curve through (theta0, rate0) at
s = 0 and (theta1, rate1) at s = T. It reproduces exactly a constant-acceleration segment (what
:class:`JointFollower` produces, so the world's bat is represented without error) and
interpolates smoothly between two measured joint states (what the estimator sees). Its fields
are scalars or (N,) arrays: the filter moves every particle with one measured bat, the planner
moves each rollout with its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

from planar_batting_ros.core.config import BatConfig


def _take(value, index):
    return value[index] if np.ndim(value) else value


@dataclass(frozen=True)
class BatMotion:
    """Cubic Hermite bat angle over ``[0, duration]``: ``theta(s)``, ``theta'(s)``,
    ``theta''(s)`` [rad, rad/s, rad/s^2]; fields are scalars or (N,) ndarrays."""

    theta0: float | np.ndarray
    rate0: float | np.ndarray
    theta1: float | np.ndarray
    rate1: float | np.ndarray
    duration: float

    @classmethod
    def hold(cls, theta: float, duration: float) -> BatMotion:
        return cls(theta, 0.0, theta, 0.0, duration)

    @classmethod
    def constant_acceleration(cls, theta: float, rate: float, acceleration: float,
                              duration: float) -> BatMotion:
        return cls(theta, rate, theta + rate * duration + 0.5 * acceleration * duration ** 2,
                   rate + acceleration * duration, duration)

    def take(self, index: np.ndarray) -> BatMotion:
        """The motion of the bodies ``index`` (a no-op for a shared bat)."""
        return BatMotion(_take(self.theta0, index), _take(self.rate0, index),
                         _take(self.theta1, index), _take(self.rate1, index), self.duration)

    # The motion is immutable, and the physics step asks for its coefficients, table and
    # bounds once per step: computed once per motion, compiled (numpy's calls on arrays of a
    # few rollouts cost more than the arithmetic, some 0.1 ms a step).
    @cached_property
    def _bounds(self):
        values = (self.theta0, self.rate0, self.theta1, self.rate1)
        T = float(self.duration)
        if self.shared:  # the world's and the filter's bat, every step: in floats
            theta0, rate0, theta1, rate1 = map(float, values)
            c1, c2, c3, max_rate, max_acceleration = motion_terms.py_func(
                theta0, rate0, theta1, rate1, T, T ** 2, T ** 3)
            return (np.array([[theta0, c1, c2, c3]]), np.array([max_rate]),
                    np.array([max_acceleration]))
        fields = [np.ascontiguousarray(f) for f in np.broadcast_arrays(
            *(np.atleast_1d(np.asarray(v, dtype=float)) for v in values))]
        return motion_bounds(*fields, T, T ** 2, T ** 3)

    @cached_property
    def shared(self) -> bool:
        """One motion for every body (scalar fields), not one per body."""
        return not any(isinstance(v, np.ndarray) and v.ndim
                       for v in (self.theta0, self.rate0, self.theta1, self.rate1))

    def bounds(self):
        """``(table, max_rate, max_acceleration)``: the coefficients (M, 4) of
        :meth:`coefficient_table` and the bounds (M,) of :meth:`max_rate` and
        :meth:`max_acceleration`, M = 1 for a shared motion, else one per body."""
        return self._bounds

    @cached_property
    def _coefficients(self):
        # theta(s) = c0 + c1 s + c2 s^2 + c3 s^3
        table = self._bounds[0]
        if self.shared:
            return tuple(float(c) for c in table[0])
        return tuple(table[:, k] for k in range(4))

    def coefficient_table(self, count: int) -> np.ndarray:
        """(count, 4) rows (c0, c1, c2, c3) of ``theta(s) = c0 + c1 s + c2 s^2 + c3 s^3``, one
        per body (a shared bat repeated), as compiled kernels take the motion."""
        table = self._bounds[0]
        return np.tile(table, (count, 1)) if self.shared else table

    def angle(self, s):
        c0, c1, c2, c3 = self._coefficients
        return c0 + s * (c1 + s * (c2 + s * c3))

    def rate(self, s):
        _, c1, c2, c3 = self._coefficients
        return c1 + s * (2 * c2 + 3 * s * c3)

    def acceleration(self, s):
        _, _, c2, c3 = self._coefficients
        return 2 * c2 + 6 * c3 * s

    def max_rate(self):
        """Largest |theta'| over the step (the rate is quadratic: endpoints or its vertex)."""
        bound = self._bounds[1]
        return float(bound[0]) if self.shared else bound

    def max_acceleration(self):
        bound = self._bounds[2]
        return float(bound[0]) if self.shared else bound


@njit(cache=True)
def motion_bounds(theta0, rate0, theta1, rate1, duration, square, cube):
    """Coefficients (M, 4) of M cubic Hermite motions over ``duration`` [s] (``square`` and
    ``cube`` its powers, as Python computes them), the largest |theta'| (M,) of each over the
    step and the largest |theta''| (M,)."""
    count = len(theta0)
    table = np.empty((count, 4))
    max_rate = np.empty(count)
    max_acceleration = np.empty(count)
    for i in range(count):
        c1, c2, c3, max_rate[i], max_acceleration[i] = motion_terms(
            theta0[i], rate0[i], theta1[i], rate1[i], duration, square, cube)
        table[i, 0], table[i, 1], table[i, 2], table[i, 3] = theta0[i], c1, c2, c3
    return table, max_rate, max_acceleration


@njit(cache=True, inline="always")
def motion_terms(theta0, rate0, theta1, rate1, duration, square, cube):
    """One motion's c1, c2, c3, largest |theta'| and largest |theta''| (see
    :func:`motion_bounds`); a shared bat calls it as Python (``py_func``), in floats, the
    operations the same."""
    d = theta1 - theta0
    c1 = rate0
    c2 = (3 * d - (2 * rate0 + rate1) * duration) / square
    c3 = (-2 * d + (rate0 + rate1) * duration) / cube
    # The rate is quadratic in s: its extremes are the ends and the vertex.
    vertex = min(max(-c2 / (3 * c3), 0.0), duration) if c3 != 0 else 0.0
    max_rate = max(abs(rate0), abs(rate1), abs(c1 + vertex * (2 * c2 + 3 * vertex * c3)))
    max_acceleration = max(abs(2 * c2), abs(2 * c2 + 6 * c3 * duration))
    return c1, c2, c3, max_rate, max_acceleration


ROUNDING_RATE = 1e-12  # [rad/s] rates this small are rounding, not motion


def clip_float(value: float, low: float, high: float) -> float:
    """np.clip on one float (NaN stays NaN), without numpy's 6 us a call: the joint steps 200
    times a second in the world and 50 times a rollout second in the planner, and the bat
    controller samples its trajectory twice a period."""
    return min(max(value, low), high)


class JointFollower:
    """The arm's joint: tracks (position, velocity) setpoints, never exceeding its limits.

    Each control period the follower picks one constant acceleration, within the acceleration
    limit, towards a velocity that (a) heads for the setpoint and arrives with the setpoint's
    velocity, (b) stays within the velocity limit, and (c) keeps the joint able to stop before
    the angle limits. (c) is the invariant ``d >= v^2 / (2 a)`` (distance d to the limit ahead,
    speed v towards it, acceleration limit a), imposed on the state at the *end* of the step,
    and, when the joint reverses within the step, on the turning point. It holds at the start
    (the constructor clips the initial speed to it), so it can always be kept: braking at the
    limit maps a state that satisfies it to one that does. Whatever the setpoints, the joint's
    angle, velocity and acceleration then stay within ``BatConfig``'s limits.
    """

    def __init__(self, config: BatConfig, theta: float = 0.0, rate: float = 0.0):
        self.config = config
        a = config.acceleration_limit
        self.theta = float(np.clip(theta, config.angle_min, config.angle_max))
        up = math.sqrt(2 * a * (config.angle_max - self.theta))
        down = math.sqrt(2 * a * (self.theta - config.angle_min))
        self.rate = float(np.clip(rate, -min(down, config.velocity_limit),
                                  min(up, config.velocity_limit)))

    def _end_rate_bound(self, distance: float, rate: float, dt: float) -> float:
        """Largest end-of-step rate towards a limit ``distance`` ahead, starting at ``rate``.

        The end state must satisfy ``d1 >= max(v1, 0)^2 / (2 a)`` with
        ``d1 = d - (v + v1) dt / 2`` (constant acceleration): a quadratic in v1 for v1 >= 0;
        when even v1 = 0 overshoots, the bound is the v1 < 0 that ends exactly at the limit.
        """
        a = self.config.acceleration_limit
        slack = distance - 0.5 * rate * dt
        if slack >= -ROUNDING_RATE * dt:
            slack = max(slack, 0.0)
            return a * (math.sqrt(0.25 * dt * dt + 2.0 * slack / a) - 0.5 * dt)
        return 2.0 * distance / dt - rate

    def _turning_bound(self, distance: float, rate: float, dt: float) -> float:
        """Largest acceleration (towards the limit) whose turning point stays within it.

        Only a joint that reverses within the step (end rate below zero) has a turning point
        inside it, at ``v^2 / (2 |acc|)`` past its start.
        """
        # A rounding-level rate at the limit has no turning point worth braking for.
        if rate <= ROUNDING_RATE or distance >= 0.5 * rate * dt:
            return np.inf
        return -rate * rate / (2.0 * max(distance, 1e-300))

    def step(self, target_theta: float, target_rate: float, dt: float) -> BatMotion:
        """Advance the joint by dt towards the setpoint; return the motion over the step."""
        cfg = self.config
        a = cfg.acceleration_limit
        # A setpoint beyond a limit means "go to the limit": aiming past it would make the
        # approach and the braking bound fight, and the joint would chatter there.
        error = clip_float(float(target_theta), cfg.angle_min, cfg.angle_max) - self.theta
        # Closing the error within one period where braking allows it keeps the joint from
        # chattering about the setpoint.
        sign = math.copysign(1.0, error) if error else 0.0
        approach = sign * min(math.sqrt(2 * a * abs(error)), abs(error) / dt)
        desired = clip_float(target_rate + approach, -cfg.velocity_limit, cfg.velocity_limit)
        up, down = cfg.angle_max - self.theta, self.theta - cfg.angle_min
        desired = min(desired, self._end_rate_bound(up, self.rate, dt))
        desired = max(desired, -self._end_rate_bound(down, -self.rate, dt))
        acceleration = clip_float((desired - self.rate) / dt, -a, a)
        acceleration = min(acceleration, self._turning_bound(up, self.rate, dt))
        acceleration = max(acceleration, -self._turning_bound(down, -self.rate, dt))
        # At a limit with a rounding-level rate the turning bound is huge; the acceleration
        # limit still holds (the final clip of theta absorbs a rounding-level overshoot).
        acceleration = clip_float(acceleration, -a, a)
        motion = BatMotion.constant_acceleration(self.theta, self.rate, acceleration, dt)
        # The clip only absorbs rounding: the bounds above keep theta1 within the limits.
        self.theta = clip_float(float(motion.theta1), cfg.angle_min, cfg.angle_max)
        self.rate = float(motion.rate1)
        return BatMotion(motion.theta0, motion.rate0, self.theta, self.rate, dt)
