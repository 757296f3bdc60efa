"""The strike: a bat trajectory that reaches (theta*, theta_dot*) at the predicted contact t*.

Interface (what the planner and the bat controller build on)

- :func:`plan_strike` ``(config, now, theta, rate, strike_time, strike_angle, strike_rate)``
  -> :class:`StrikeTrajectory`: from the joint's current state, a trajectory within
  ``BatConfig``'s angle, rate and acceleration limits that is at ``(strike_angle, strike_rate)``
  at ``strike_time``, then brakes to rest and holds. When the target cannot be reached exactly it
  reaches the nearest state that can (``trajectory.feasible`` is False and ``trajectory.target``
  says what it reaches instead).
- :func:`is_feasible` (same arguments) -> bool: can the target be reached exactly?
  :func:`within_reach` is the same test for many targets at once.
- :func:`reachable_angles` ``(config, duration, theta, rate, strike_rates)`` -> ``(low, high)``:
  for each final rate, the interval of final angles the joint can reach in ``duration`` within
  its limits (empty where ``low > high``): a planner can keep its grid of actions feasible.
- :func:`planning_limits` ``(config)``: the limits to plan strikes with, the acceleration
  limit less :data:`ACCELERATION_MARGIN`, so that the arm keeps authority to correct its small
  tracking errors (the controller plans with them; a planner's feasibility test should too).
- :func:`brake` ``(config, now, theta, rate)``: the safe hold, braking at the acceleration limit
  to rest and holding there.
- :meth:`StrikeTrajectory.sample` ``(t)`` -> ``(theta(t), rate(t))`` at any time(s) [s]: the
  setpoints a controller sends to the arm.

The model is the joint as a double integrator, ``theta'' = u``, ``|u| <= a``, ``|theta'| <= v``,
``theta`` in ``[angle_min, angle_max]``. Over a duration ``T`` the trajectory is three segments
of constant acceleration (bang-coast-bang): from the rate ``v0`` to a cruise rate ``c`` at
``|u| = a``, a coast at ``c``, from ``c`` to the target rate ``v1`` at ``|u| = a``. The
displacement is

    D(c) = (v0 + c) t1 / 2 + c tc + (c + v1) t3 / 2,
    t1 = |c - v0| / a,   t3 = |v1 - c| / a,   tc = T - t1 - t3 >= 0,

whose derivative in ``c`` is ``tc >= 0``: D grows with c, so the displacements reachable in T
form the interval ``[D(c_low), D(c_high)]`` with c over the cruise rates that fit
(``|c| <= v``, ``tc >= 0``), and these extreme profiles are the extreme trajectories of any
bounded-acceleration motion (accelerate as early and as long as allowed). A displacement inside
is reached by bisection on c.

Angle limits. A joint that must not cross ``angle_max`` keeps ``angle_max - theta >=
max(theta', 0)^2 / (2 a)`` (it can still stop; ``core.bat.JointFollower`` enforces it, so the
arm refuses any other state). That quantity only falls while the joint moves towards the limit,
so the trajectory keeps it if the target state does and if every point where the rate turns from
towards the limit to away from it (a rest point) lies within the limits. A rest point before the
target, followed by a run to the rate ``v1`` away from the limit, lies at least ``v1^2 / (2 a)``
beyond ``theta*``, on any trajectory; the profile's rest points are exactly there (it
accelerates at the limit from them), or at the start's braking point, which the start state's
own margin keeps inside. So the test of :func:`is_feasible` is exact for the double integrator:
the final margins, and ``theta* + v1^2 / (2 a) <= angle_max`` (mirrored) whenever the
trajectory has such a rest point.

Which trajectory. Of the many that reach a target, the strike takes the batter's: move to the
wind-up point ``theta* - sign(v1) v1^2 / (2 a)`` as fast as the limits allow and rest there,
then swing from rest at the acceleration limit, for the last ``|v1| / a`` before t*. The bat is
then still, out of the object's way, except for its first move and its swing, which is what the
batting planner's rollouts assume (they hold the bat until just before the contact). When the
wind-up point is out of the joint's range or out of reach in time, the single bang-coast-bang
profile above runs over the whole duration instead.

The nearest feasible target, when the requested one is not, minimises ``(theta - theta*)^2 +
(RATE_WEIGHT (theta_dot - theta_dot*))^2`` over the reachable states at t* (the reachable
angles for each of RATE_CANDIDATES final rates, and the target's rate): the angle decides
whether the bat meets the object there at all, the rate only how it leaves. After t* the bat
brakes at the acceleration limit to rest (the target's own margin keeps it within the limits)
and holds.

How an arm follows the samples: ``core.bat.JointFollower`` (the world's arm) given, at the start
of each period of length dt, ``(theta(t), theta_dot(t + dt))`` follows a segment of constant
acceleration exactly (its velocity feed-forward is then the step's own). A period in which the
trajectory switches segments ends a little off (its mean acceleration is not the one the arm
applies throughout), and the arm turns a position error e into a rate error of up to e / dt as it
closes it. Planned at the full acceleration limit, the arm cannot close those errors while the
trajectory accelerates at the limit (the swing does, to the end) and misses the target by up to
1.4e-2 rad and 0.08 rad/s; planned with :func:`planning_limits`, by 2.0e-5 rad and 2.4e-3 rad/s
(2,000 random feasible targets, ``python -m planar_batting_ros.bench.strike_tolerance``;
``test/core/test_strike.py`` asserts 5e-5 rad and 5e-3 rad/s).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from planar_batting_ros.core.bat import clip_float
from planar_batting_ros.core.config import BatConfig

RATE_WEIGHT = 0.1  # [s] a rate error of 1 rad/s weighs as much as 0.1 rad of angle
RATE_CANDIDATES = 401  # final rates tried for the nearest feasible target
FEASIBILITY_TOLERANCE = 1e-9  # [rad, rad/s] rounding in the tests of feasibility
MIN_DURATION = 1e-9  # [s] a strike due sooner than this is due now
ACCELERATION_MARGIN = 0.05  # fraction of the acceleration limit kept for the arm's corrections


def planning_limits(config: BatConfig, margin: float = ACCELERATION_MARGIN) -> BatConfig:
    """``config`` with the acceleration limit reduced by ``margin`` (a fraction): the limits
    strikes are planned with (module docstring)."""
    return dataclasses.replace(config, acceleration_limit=(1.0 - margin)
                               * config.acceleration_limit)


@dataclass(frozen=True)
class StrikeTrajectory:
    """Piecewise-constant acceleration: segment k starts at ``times[k]`` in state
    ``(angles[k], rates[k])`` [s, rad, rad/s] and accelerates at ``accelerations[k]``
    [rad/s^2]; the last segment is the rest that holds for ever.

    ``target`` = (time [s], angle [rad], rate [rad/s]) the trajectory reaches; ``requested`` the
    target it was asked for; ``feasible`` whether they are the same (within rounding).
    """

    times: np.ndarray
    angles: np.ndarray
    rates: np.ndarray
    accelerations: np.ndarray
    target: tuple[float, float, float]
    requested: tuple[float, float, float]
    feasible: bool
    config: BatConfig

    def sample(self, t):
        """``(theta(t), theta_dot(t))`` [rad, rad/s] at time(s) ``t`` [s], scalars or arrays;
        before the first segment, the start state (the trajectory has not begun)."""
        if np.ndim(t) == 0:
            return self._sample_one(float(t))
        t = np.asarray(t, dtype=float)
        index = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, None)
        s = np.maximum(t - self.times[index], 0.0)
        acceleration = self.accelerations[index]
        theta = self.angles[index] + s * (self.rates[index] + 0.5 * acceleration * s)
        rate = self.rates[index] + acceleration * s
        cfg = self.config
        # The clips only absorb rounding: every segment stays within the limits.
        theta = np.clip(theta, cfg.angle_min, cfg.angle_max)
        rate = np.clip(rate, -cfg.velocity_limit, cfg.velocity_limit)
        return theta, rate

    def _sample_one(self, t: float) -> tuple[float, float]:
        """:meth:`sample` at one time, in floats: the controller samples twice a period, and
        numpy's calls on scalars cost more than the arithmetic (the same operations)."""
        times, angles, rates, accelerations = self._segments
        k = max(bisect.bisect_right(times, t) - 1, 0)
        s = max(t - times[k], 0.0)
        theta = angles[k] + s * (rates[k] + 0.5 * accelerations[k] * s)
        rate = rates[k] + accelerations[k] * s
        cfg = self.config
        return (clip_float(theta, cfg.angle_min, cfg.angle_max),
                clip_float(rate, -cfg.velocity_limit, cfg.velocity_limit))

    @cached_property
    def _segments(self):
        return tuple(np.asarray(a, dtype=float).tolist()
                     for a in (self.times, self.angles, self.rates, self.accelerations))

    @property
    def rest_time(self) -> float:
        """When the bat comes to rest after the target [s]."""
        return float(self.times[-1])


def _start_state(config: BatConfig, theta: float, rate: float) -> tuple[float, float]:
    """The measured state within the limits and the braking margins (as the arm keeps it)."""
    a = config.acceleration_limit
    theta = float(np.clip(theta, config.angle_min, config.angle_max))
    up = math.sqrt(2 * a * (config.angle_max - theta))
    down = math.sqrt(2 * a * (theta - config.angle_min))
    return theta, float(np.clip(rate, -min(down, config.velocity_limit),
                                min(up, config.velocity_limit)))


def _displacement(cruise, rate0, rate1, duration, a):
    """D(c) of the bang-coast-bang profile (module docstring) [rad]; arrays broadcast."""
    t1 = np.abs(cruise - rate0) / a
    t3 = np.abs(rate1 - cruise) / a
    coast = duration - t1 - t3
    return 0.5 * (rate0 + cruise) * t1 + cruise * coast + 0.5 * (cruise + rate1) * t3


def _cruise_range(config: BatConfig, duration, rate0, rate1):
    """Cruise rates whose profile fits in ``duration``: ``(low, high)``; empty if low > high."""
    aT = config.acceleration_limit * duration
    v = config.velocity_limit
    low = np.maximum(-v, 0.5 * (rate0 + rate1 - aT))
    high = np.minimum(v, 0.5 * (rate0 + rate1 + aT))
    # The rate change itself must fit: |v1 - v0| <= a T.
    fits = np.abs(rate1 - rate0) <= aT + FEASIBILITY_TOLERANCE
    return np.where(fits, low, np.inf), np.where(fits, high, -np.inf)


def _displacement_bounds(config: BatConfig, duration, rate0, rate1):
    """(low, high) displacements [rad] reachable in ``duration`` ending at ``rate1``, within the
    rate and acceleration limits and the angle limits' rest-point rule, relative to the start
    (the final margins are applied by :func:`reachable_angles`)."""
    a = config.acceleration_limit
    c_low, c_high = _cruise_range(config, duration, rate0, rate1)
    empty = c_low > c_high
    c_low, c_high = np.where(empty, 0.0, c_low), np.where(empty, 0.0, c_high)
    d_low = _displacement(c_low, rate0, rate1, duration, a)
    d_high = _displacement(c_high, rate0, rate1, duration, a)
    return (np.where(empty, np.inf, d_low), np.where(empty, -np.inf, d_high),
            c_low, c_high)


def reachable_angles(config: BatConfig, duration: float, theta: float, rate: float,
                     strike_rates):
    """Final angles reachable in ``duration`` [s] from ``(theta, rate)`` for each final rate.

    Parameters
    ----------
    config : BatConfig
        The joint's limits.
    duration : float
        Time to the strike [s], > 0.
    theta, rate : float
        The joint's state now [rad, rad/s].
    strike_rates : (M,) array_like
        Final rates [rad/s].

    Returns
    -------
    low, high : (M,) ndarray
        The reachable final angles [rad] are ``[low, high]``; none where ``low > high``.
    """
    theta0, rate0 = _start_state(config, theta, rate)
    rate1 = np.asarray(strike_rates, dtype=float)
    a = config.acceleration_limit
    d_low, d_high, c_low, c_high = _displacement_bounds(config, duration, rate0, rate1)
    braking = rate1 * rate1 / (2 * a)
    # Rest-point rule (module docstring). Ending away from angle_max (rate1 < 0): if the joint
    # ever rests or moves up, it rests at theta* + v1^2 / (2a) or above. Only a profile that
    # moves down throughout (rate0 < 0 and cruise <= 0) has no such rest point.
    top = config.angle_max - braking - theta0
    all_down = _displacement(np.minimum(c_high, 0.0), rate0, rate1, duration, a)
    capped_high = np.minimum(d_high, top)
    if rate0 < 0:
        capped_high = np.maximum(np.minimum(all_down, d_high), capped_high)
    d_high = np.where(rate1 < 0, capped_high, d_high)
    bottom = config.angle_min + braking - theta0
    all_up = _displacement(np.maximum(c_low, 0.0), rate0, rate1, duration, a)
    capped_low = np.maximum(d_low, bottom)
    if rate0 > 0:
        capped_low = np.minimum(np.maximum(all_up, d_low), capped_low)
    d_low = np.where(rate1 > 0, capped_low, d_low)
    # The target's own margins: it must be able to stop before the limit it moves towards.
    low = np.maximum(theta0 + d_low, config.angle_min + np.where(rate1 < 0, braking, 0.0))
    high = np.minimum(theta0 + d_high, config.angle_max - np.where(rate1 > 0, braking, 0.0))
    rate_ok = np.abs(rate1) <= config.velocity_limit + FEASIBILITY_TOLERANCE
    return np.where(rate_ok, low, np.inf), np.where(rate_ok, high, -np.inf)


def is_feasible(config: BatConfig, now: float, theta: float, rate: float, strike_time: float,
                strike_angle: float, strike_rate: float) -> bool:
    """Can the joint be at ``(strike_angle, strike_rate)`` [rad, rad/s] at ``strike_time`` [s],
    from ``(theta, rate)`` at ``now``, within its limits? Exact for the double integrator."""
    values = (now, theta, rate, strike_time, strike_angle, strike_rate)
    if not all(map(math.isfinite, values)):
        return False
    return bool(within_reach(config, strike_time - now, theta, rate, [strike_angle],
                             [strike_rate])[0])


def within_reach(config: BatConfig, duration, theta: float, rate: float, strike_angles,
                 strike_rates) -> np.ndarray:
    """(M,) bool: :func:`is_feasible` for M targets, each ``duration`` [s] (one, or (M,)) from
    ``(theta, rate)``; a duration below MIN_DURATION or not finite is not in time."""
    angle, rate1, duration = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in
                                                   (strike_angles, strike_rates, duration)))
    with np.errstate(invalid="ignore"):
        in_time = np.isfinite(duration) & (duration >= MIN_DURATION)
    low, high = reachable_angles(config, np.where(in_time, duration, 1.0), theta, rate, rate1)
    tol = FEASIBILITY_TOLERANCE
    return in_time & (low - tol <= angle) & (angle <= high + tol)


def _nearest_reachable(config: BatConfig, duration: float, theta0: float, rate0: float,
                       strike_angle: float, strike_rate: float) -> tuple[float, float]:
    """The reachable (angle, rate) at the end of ``duration`` nearest the requested one."""
    a, v = config.acceleration_limit, config.velocity_limit
    lowest, highest = max(-v, rate0 - a * duration), min(v, rate0 + a * duration)
    braked = rate0 - math.copysign(min(abs(rate0), a * duration), rate0)
    rates = np.concatenate([np.linspace(lowest, highest, RATE_CANDIDATES),
                            [np.clip(strike_rate, lowest, highest), braked]])
    low, high = reachable_angles(config, duration, theta0, rate0, rates)
    valid = low <= high
    angles = np.clip(strike_angle, low, high)
    cost = (angles - strike_angle) ** 2 + (RATE_WEIGHT * (rates - strike_rate)) ** 2
    cost = np.where(valid, cost, np.inf)
    best = int(np.argmin(cost))
    if not valid[best]:  # rounding only: braking is always reachable
        best = len(rates) - 1
        return float(theta0 + 0.5 * (rate0 + braked) * abs(rate0 - braked) / a), braked
    return float(angles[best]), float(rates[best])


def _solve_cruise(config: BatConfig, duration, rate0, rate1, displacement) -> float:
    """The cruise rate whose profile covers ``displacement`` [rad] (bisection; D grows with c)."""
    a = config.acceleration_limit
    c_low, c_high = (float(c) for c in _cruise_range(config, duration, rate0, rate1))
    for _ in range(100):
        middle = 0.5 * (c_low + c_high)
        if _displacement(middle, rate0, rate1, duration, a) < displacement:
            c_low = middle
        else:
            c_high = middle
        if c_high - c_low < 1e-15:
            break
    return 0.5 * (c_low + c_high)


def _trajectory(config, start, segments, target, requested, feasible) -> StrikeTrajectory:
    """Integrate ``segments`` [(duration, acceleration)] from ``start`` = (t, theta, rate); a
    rest segment is appended."""
    t, theta, rate = start
    times, angles, rates, accelerations = [], [], [], []
    for duration, acceleration in segments:
        times.append(t)
        angles.append(theta)
        rates.append(rate)
        accelerations.append(acceleration)
        theta += duration * (rate + 0.5 * acceleration * duration)
        rate += acceleration * duration
        t += duration
    times.append(t)
    angles.append(theta)
    rates.append(0.0 if abs(rate) < 1e-9 else rate)
    accelerations.append(0.0)
    return StrikeTrajectory(np.array(times), np.array(angles), np.array(rates),
                            np.array(accelerations), target, requested, feasible, config)


def _braking_segment(config: BatConfig, rate: float) -> tuple[float, float]:
    a = config.acceleration_limit
    return abs(rate) / a, -math.copysign(a, rate)


def brake(config: BatConfig, now: float, theta: float, rate: float) -> StrikeTrajectory:
    """The safe hold: from ``(theta, rate)`` at ``now``, brake at the acceleration limit to rest,
    then hold. Within the limits for any start the arm can be in."""
    theta0, rate0 = _start_state(config, theta, rate)
    rest = (now, theta0, rate0)
    return _trajectory(config, rest, [_braking_segment(config, rate0)], rest, rest, True)


def plan_strike(config: BatConfig, now: float, theta: float, rate: float, strike_time: float,
                strike_angle: float, strike_rate: float) -> StrikeTrajectory:
    """The strike trajectory (module docstring): at ``(strike_angle, strike_rate)`` [rad,
    rad/s] at ``strike_time`` [s], or at the nearest reachable state when that one is not;
    then braking to rest.

    Raises
    ------
    ValueError
        If an argument is not finite (the controller refuses such plans before this).
    """
    values = (now, theta, rate, strike_time, strike_angle, strike_rate)
    if not all(map(math.isfinite, values)):
        raise ValueError(f"strike arguments must be finite, got {values}")
    requested = (float(strike_time), float(strike_angle), float(strike_rate))
    duration = strike_time - now
    theta0, rate0 = _start_state(config, theta, rate)
    if duration < MIN_DURATION:
        stopped = brake(config, now, theta0, rate0)
        return StrikeTrajectory(stopped.times, stopped.angles, stopped.rates,
                                stopped.accelerations, (now, theta0, rate0), requested, False,
                                config)
    feasible = is_feasible(config, now, theta0, rate0, *requested)
    if feasible:
        angle1, rate1 = float(strike_angle), float(strike_rate)
        low, high = reachable_angles(config, duration, theta0, rate0, [rate1])
        angle1 = float(np.clip(angle1, low[0], high[0]))
    else:
        angle1, rate1 = _nearest_reachable(config, duration, theta0, rate0, strike_angle,
                                           strike_rate)
    segments = _wind_up_and_swing(config, duration, theta0, rate0, angle1, rate1)
    if segments is None:
        segments = _through(config, duration, theta0, rate0, angle1, rate1)
    segments.append(_braking_segment(config, rate1))
    return _trajectory(config, (now, theta0, rate0), segments,
                       (float(strike_time), angle1, rate1), requested, feasible)


def _through(config: BatConfig, duration, theta0, rate0, angle1, rate1) -> list:
    """The bang-coast-bang profile from the start to the target, over the whole duration."""
    a = config.acceleration_limit
    cruise = _solve_cruise(config, duration, rate0, rate1, angle1 - theta0)
    t1, t3 = abs(cruise - rate0) / a, abs(rate1 - cruise) / a
    coast = max(duration - t1 - t3, 0.0)
    return [(t1, math.copysign(a, cruise - rate0)), (coast, 0.0),
            (t3, math.copysign(a, rate1 - cruise))]


def _shortest_stop_at(config: BatConfig, theta0: float, rate0: float, angle: float) -> float:
    """The least time [s] to come to rest at ``angle`` from ``(theta0, rate0)`` (time-optimal:
    full acceleration towards it, a coast at the rate limit if it is reached, full braking)."""
    a, v = config.acceleration_limit, config.velocity_limit
    stopping = rate0 * abs(rate0) / (2 * a)  # where braking alone would stop, from theta0
    distance = angle - theta0
    if abs(distance - stopping) < 1e-15:
        return abs(rate0) / a
    # Mirror so that the move is upwards.
    direction = math.copysign(1.0, distance - stopping)
    distance, rate0 = direction * distance, direction * rate0
    peak = math.sqrt(max(a * distance + 0.5 * rate0 * rate0, 0.0))
    if peak <= v:
        return (peak - rate0) / a + peak / a
    ramps = (v * v - rate0 * rate0) / (2 * a) + v * v / (2 * a)
    return (v - rate0) / a + v / a + (distance - ramps) / v


def _wind_up_and_swing(config: BatConfig, duration, theta0, rate0, angle1, rate1):
    """Move to the wind-up point and rest there, then swing from rest at the acceleration limit
    to ``(angle1, rate1)`` at the end; None when the wind-up point cannot be reached in time.

    The batting planner's rollouts hold the bat until just before the contact and swing it
    through (``planning.batting``); this is the joint's closest feasible version: the bat is at
    rest, out of the object's way, except for its first move and the last ``|rate1| / a``.
    The first move is the fastest one to rest at the wind-up point.
    """
    a = config.acceleration_limit
    swing = abs(rate1) / a
    wind_up = angle1 - math.copysign(rate1 * rate1 / (2 * a), rate1)
    available = duration - swing
    if available < 0 or not config.angle_min <= wind_up <= config.angle_max:
        return None
    shortest = _shortest_stop_at(config, theta0, rate0, wind_up)
    if shortest > available:
        return None
    # A hair longer than the shortest, so that rounding cannot make the move infeasible.
    move_time = min(shortest * (1 + 1e-9) + 1e-12, available)
    move = _through(config, move_time, theta0, rate0, wind_up, 0.0)
    return move + [(available - move_time, 0.0), (swing, math.copysign(a, rate1))]
