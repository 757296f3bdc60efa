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
    # largest rate several times per step: computed once per motion.
    @cached_property
    def _coefficients(self):
        # theta(s) = c0 + c1 s + c2 s^2 + c3 s^3
        T = self.duration
        d = self.theta1 - self.theta0
        c2 = (3 * d - (2 * self.rate0 + self.rate1) * T) / T ** 2
        c3 = (-2 * d + (self.rate0 + self.rate1) * T) / T ** 3
        return self.theta0, self.rate0, c2, c3

    def coefficient_table(self, count: int) -> np.ndarray:
        """(count, 4) rows (c0, c1, c2, c3) of ``theta(s) = c0 + c1 s + c2 s^2 + c3 s^3``, one
        per body (a shared bat repeated), as compiled kernels take the motion."""
        tables = self.__dict__.setdefault("_tables", {})
        if count not in tables:
            coefficients = self._coefficients
            if not any(np.ndim(c) for c in coefficients):
                tables[count] = np.tile(np.array(coefficients, dtype=float), (count, 1))
            else:
                tables[count] = np.column_stack(np.broadcast_arrays(*coefficients)).astype(float)
        return tables[count]

    def angle(self, s):
        c0, c1, c2, c3 = self._coefficients
        return c0 + s * (c1 + s * (c2 + s * c3))

    def rate(self, s):
        _, c1, c2, c3 = self._coefficients
        return c1 + s * (2 * c2 + 3 * s * c3)

    def acceleration(self, s):
        _, _, c2, c3 = self._coefficients
        return 2 * c2 + 6 * c3 * s

    def max_rate(self) -> np.ndarray:
        """Largest |theta'| over the step (the rate is quadratic: endpoints or its vertex)."""
        return self._max_rate

    @cached_property
    def _max_rate(self) -> np.ndarray:
        _, c1, c2, c3 = self._coefficients
        T = self.duration
        if not any(isinstance(c, np.ndarray) and c.ndim for c in (c1, c2, c3)):
            # One shared bat (the world's, the filter's): the same arithmetic on floats, as
            # numpy's calls on scalars cost 0.1 ms a step, half a world step in flight.
            vertex = min(max(-c2 / (3 * c3), 0.0), T) if c3 != 0 else 0.0
            return max(abs(self.rate0), abs(self.rate1), abs(self.rate(vertex)))
        with np.errstate(divide="ignore", invalid="ignore"):
            vertex = np.where(c3 != 0, -c2 / (3 * np.where(c3 != 0, c3, 1.0)), 0.0)
        vertex = np.clip(vertex, 0.0, T)
        return np.maximum.reduce([np.abs(self.rate0), np.abs(self.rate1),
                                  np.abs(self.rate(vertex))])

    def max_acceleration(self) -> np.ndarray:
        return np.maximum(np.abs(self.acceleration(0.0)),
                          np.abs(self.acceleration(self.duration)))


ROUNDING_RATE = 1e-12  # [rad/s] rates this small are rounding, not motion


def _clip(value: float, low: float, high: float) -> float:
    """np.clip on one float (NaN stays NaN), without numpy's 6 us a call: the joint steps 200
    times a second in the world and 50 times a rollout second in the planner."""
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
        error = _clip(float(target_theta), cfg.angle_min, cfg.angle_max) - self.theta
        # Closing the error within one period where braking allows it keeps the joint from
        # chattering about the setpoint.
        sign = math.copysign(1.0, error) if error else 0.0
        approach = sign * min(math.sqrt(2 * a * abs(error)), abs(error) / dt)
        desired = _clip(target_rate + approach, -cfg.velocity_limit, cfg.velocity_limit)
        up, down = cfg.angle_max - self.theta, self.theta - cfg.angle_min
        desired = min(desired, self._end_rate_bound(up, self.rate, dt))
        desired = max(desired, -self._end_rate_bound(down, -self.rate, dt))
        acceleration = _clip((desired - self.rate) / dt, -a, a)
        acceleration = min(acceleration, self._turning_bound(up, self.rate, dt))
        acceleration = max(acceleration, -self._turning_bound(down, -self.rate, dt))
        # At a limit with a rounding-level rate the turning bound is huge; the acceleration
        # limit still holds (the final clip of theta absorbs a rounding-level overshoot).
        acceleration = _clip(acceleration, -a, a)
        motion = BatMotion.constant_acceleration(self.theta, self.rate, acceleration, dt)
        # The clip only absorbs rounding: the bounds above keep theta1 within the limits.
        self.theta = _clip(float(motion.theta1), cfg.angle_min, cfg.angle_max)
        self.rate = float(motion.rate1)
        return BatMotion(motion.theta0, motion.rate0, self.theta, self.rate, dt)
