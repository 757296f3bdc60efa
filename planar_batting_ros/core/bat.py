"""The bat: its motion over a time step, and the joint that follows setpoints within its limits.

Over one step of length T the bat's angle is the cubic Hermite curve through (theta0, rate0) at
s = 0 and (theta1, rate1) at s = T. It reproduces exactly a constant-acceleration segment (what
:class:`JointFollower` produces, so the world's bat is represented without error) and
interpolates smoothly between two measured joint states (what the estimator sees). Its fields
are scalars or (N,) arrays: the filter moves every particle with one measured bat, the planner
moves each rollout with its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planar_batting_ros.core.config import BatConfig


def _take(value, index):
    return value[index] if np.ndim(value) else value


@dataclass(frozen=True)
class BatMotion:
    """Cubic Hermite bat angle over ``[0, duration]``: ``theta(s)``, ``theta'(s)``, ``theta''(s)``."""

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

    def _coefficients(self):
        # theta(s) = c0 + c1 s + c2 s^2 + c3 s^3
        T = self.duration
        d = self.theta1 - self.theta0
        c2 = (3 * d - (2 * self.rate0 + self.rate1) * T) / T ** 2
        c3 = (-2 * d + (self.rate0 + self.rate1) * T) / T ** 3
        return self.theta0, self.rate0, c2, c3

    def angle(self, s):
        c0, c1, c2, c3 = self._coefficients()
        return c0 + s * (c1 + s * (c2 + s * c3))

    def rate(self, s):
        _, c1, c2, c3 = self._coefficients()
        return c1 + s * (2 * c2 + 3 * s * c3)

    def acceleration(self, s):
        _, _, c2, c3 = self._coefficients()
        return 2 * c2 + 6 * c3 * s

    def max_rate(self) -> np.ndarray:
        """Largest |theta'| over the step (the rate is quadratic: endpoints or its vertex)."""
        _, c1, c2, c3 = self._coefficients()
        T = self.duration
        with np.errstate(divide="ignore", invalid="ignore"):
            vertex = np.where(c3 != 0, -c2 / (3 * np.where(c3 != 0, c3, 1.0)), 0.0)
        vertex = np.clip(vertex, 0.0, T)
        return np.maximum.reduce([np.abs(self.rate0), np.abs(self.rate1),
                                  np.abs(self.rate(vertex))])

    def max_acceleration(self) -> np.ndarray:
        return np.maximum(np.abs(self.acceleration(0.0)),
                          np.abs(self.acceleration(self.duration)))


class JointFollower:
    """The arm's joint: tracks (position, velocity) setpoints, never exceeding its limits.

    Each control period the follower picks one constant acceleration, within the acceleration
    limit, towards a velocity that (a) heads for the setpoint and arrives with the setpoint's
    velocity, (b) stays within the velocity limit, and (c) can always be braked to rest before
    the angle limits. Whatever the setpoints, the joint's angle, velocity and acceleration stay
    within ``BatConfig``'s limits.
    """

    def __init__(self, config: BatConfig, theta: float = 0.0, rate: float = 0.0):
        self.config = config
        self.theta = float(np.clip(theta, config.angle_min, config.angle_max))
        self.rate = float(np.clip(rate, -config.velocity_limit, config.velocity_limit))

    def _braking_speed(self, distance: float, dt: float) -> float:
        """Largest speed from which braking at the limit, in steps of dt, stops within distance.

        Braking from v = k a dt takes k steps and covers a dt^2 k (k + 1) / 2 (the position
        integrates each step's mean velocity), so v <= a dt (sqrt(1/4 + 2 d / (a dt^2)) - 1/2).
        """
        a = self.config.acceleration_limit
        distance = max(distance, 0.0)
        return a * dt * (np.sqrt(0.25 + 2 * distance / (a * dt * dt)) - 0.5)

    def step(self, target_theta: float, target_rate: float, dt: float) -> BatMotion:
        """Advance the joint by dt towards the setpoint; return the motion over the step."""
        cfg = self.config
        error = target_theta - self.theta
        # Closing the error within one period where braking allows it keeps the joint from chattering
        # about the setpoint.
        approach = np.sign(error) * min(self._braking_speed(abs(error), dt), abs(error) / dt)
        desired = np.clip(target_rate + approach, -cfg.velocity_limit, cfg.velocity_limit)
        desired = min(desired, self._braking_speed(cfg.angle_max - self.theta, dt))
        desired = max(desired, -self._braking_speed(self.theta - cfg.angle_min, dt))
        acceleration = float(np.clip((desired - self.rate) / dt, -cfg.acceleration_limit,
                                     cfg.acceleration_limit))
        motion = BatMotion.constant_acceleration(self.theta, self.rate, acceleration, dt)
        self.theta = float(np.clip(motion.theta1, cfg.angle_min, cfg.angle_max))
        self.rate = float(motion.rate1)
        return BatMotion(motion.theta0, motion.rate0, self.theta, self.rate, dt)
