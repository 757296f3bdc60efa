"""The bat controller: turns the planner's BatPlan into joint setpoints, never outside the limits.

Interface

- ``BatController(bat_config, stale_after=0.0, period=0.005)``; ``strike_config`` is the
  limits its strikes are planned with (:func:`~planar_batting_ros.planning.strike.
  planning_limits`: a planner that tests a strike's feasibility should use them).
- ``set_plan(plan, now, theta, rate) -> str | None``: take a new :class:`~planar_batting_ros.
  planning.plan.BatPlan` at ``now`` [s] with the joint at ``(theta, rate)`` [rad, rad/s]. Returns
  a one-line warning when the plan was refused or changed (also kept in ``warning``); the
  caller logs it once.
- ``preview(now, horizon, step) -> (times, angles, rates)``: the setpoints the plan in force
  will give from ``now`` to ``now + horizon`` [s], every ``step`` [s] (within the limits, as
  ``command``'s): what a trajectory controller (ros2_control's joint_trajectory_controller) is
  sent ahead, instead of one setpoint per period.
- ``command(now, theta, rate) -> (theta_setpoint, rate_setpoint)`` [rad, rad/s], the setpoint
  for the control period that starts at ``now``; ``(theta, rate)`` is the joint's measured
  state (it starts the first hold). Always finite, within ``[angle_min, angle_max]`` and
  ``|rate| <= velocity_limit``.

What each mode commands

- ``HOLD``: brake to rest at the acceleration limit from the state the plan found, then hold
  (:func:`~planar_batting_ros.planning.strike.brake`): a safe stop, never a jump in velocity.
- ``SINUSOID``: Eq. (10), ``theta(t) = A sin(omega (t - start_time))``, until ``end_time``, then
  braking to rest from the sinusoid's state there. Accepted only if the sinusoid itself is
  within the limits: ``|A| <= min(-angle_min, angle_max)``, ``|A omega| <= velocity_limit``,
  ``|A| omega^2 <= acceleration_limit``.
- ``STRIKE``: the trajectory of :func:`~planar_batting_ros.planning.strike.plan_strike` from
  the state the plan found to ``(strike_angle, strike_rate)`` at ``strike_time`` (the nearest
  reachable state, with a warning, when that one cannot be reached), then braking to rest.

Refused plans, each with a warning and the safe hold instead: an unknown mode; a non-finite
field the mode uses; a strike angle outside the joint's range or a strike rate above its limit;
a sinusoid outside the limits or starting more than ``MAX_PHASE_SPAN`` from now; a strike
whose time has passed by more than ``stale_after`` [s] when it arrives (the contact it was
planned for is over). A strike due between then and now
is followed as a strike due now: the nearest reachable state is the current one, so the bat
brakes.

Setpoints and the arm. Sampling a trajectory at the start ``t`` of each period of length
``period`` as ``(theta(t), theta_dot(t + period))`` is what :class:`~planar_batting_ros.core.
bat.JointFollower` (the world's arm) follows exactly on a constant-acceleration segment: the
velocity it is asked for is the one it reaches at the period's end, and its position error stays
zero. Sampling both at ``t`` would
leave the arm one period behind in rate: it then misses a strike's target by up to 0.037 rad
and 0.27 rad/s (500 random feasible targets), against 2e-5 rad and 2.4e-3 rad/s
(``planning.strike``'s docstring).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planar_batting_ros.core.bat import clip_float
from planar_batting_ros.core.config import BatConfig
from planar_batting_ros.planning import strike
from planar_batting_ros.planning.plan import HOLD, SINUSOID, STRIKE, BatPlan

DEFAULT_PERIOD = 0.005  # [s] the arm's control period (world_sim's physics at 200 Hz)
# Longest time between a sinusoid's start and now [s]: t - start_time of a start 1.4e14 s off
# is a multiple of 0.03 s, so the phase stood still or jumped from one period to the next (a
# jump in rate the fuzzer found); within 1e6 s it resolves to 1e-10 s.
MAX_PHASE_SPAN = 1e6


@dataclass(frozen=True)
class _Sinusoid:
    """Eq. (10) until ``end_time``, then ``after`` (braking to rest)."""

    amplitude: float
    frequency: float
    start_time: float
    end_time: float
    after: strike.StrikeTrajectory | None

    def sample(self, t: float) -> tuple[float, float]:
        if t >= self.end_time and self.after is not None:
            return self.after.sample(t)
        phase = self.frequency * (t - self.start_time)
        return (self.amplitude * math.sin(phase),
                self.amplitude * self.frequency * math.cos(phase))


class BatController:
    """Executes BatPlans as joint setpoints within ``bat_config``'s limits (module docstring).

    Parameters
    ----------
    bat_config : BatConfig
        The joint's limits.
    stale_after : float
        How long after its strike time a STRIKE plan is still taken (as a strike due now) [s].
    period : float
        The arm's control period [s]: the rate setpoint is the trajectory's one period ahead.
    """

    def __init__(self, bat_config: BatConfig, stale_after: float = 0.0,
                 period: float = DEFAULT_PERIOD):
        self.config = bat_config
        self.strike_config = strike.planning_limits(bat_config)
        self.stale_after = float(stale_after)
        self.period = float(period)
        self.plan: BatPlan | None = None
        self.warning: str | None = None
        self._trajectory = None  # StrikeTrajectory or _Sinusoid; None: hold what is measured

    # ----------------------------------------------------------------------------- plans
    def set_plan(self, plan: BatPlan, now: float, theta: float, rate: float) -> str | None:
        """Take ``plan`` at ``now`` [s] with the joint at ``(theta, rate)``; a warning or None."""
        theta, rate = self._measured(theta, rate)
        self.plan = plan
        try:
            self._trajectory, self.warning = self._follow(plan, now, theta, rate)
        except (TypeError, ValueError, OverflowError) as error:  # a malformed field
            self._trajectory = self._hold(now, theta, rate)
            self.warning = f"refused a malformed plan ({error}); holding"
        return self.warning

    def _follow(self, plan: BatPlan, now: float, theta: float, rate: float):
        if not math.isfinite(now):
            raise ValueError(f"the time now is {now}")
        if plan.mode == HOLD:
            return self._hold(now, theta, rate), None
        if plan.mode == SINUSOID:
            return self._sinusoid(plan, now, theta, rate)
        if plan.mode == STRIKE:
            return self._strike(plan, now, theta, rate)
        return self._hold(now, theta, rate), f"refused a plan of unknown mode {plan.mode!r}; " \
                                             f"holding"

    def _hold(self, now: float, theta: float, rate: float) -> strike.StrikeTrajectory:
        return strike.brake(self.config, now, theta, rate)

    def _refuse(self, now, theta, rate, why: str):
        return self._hold(now, theta, rate), f"refused a {why}; holding"

    def _sinusoid(self, plan: BatPlan, now: float, theta: float, rate: float):
        cfg = self.config
        amplitude, frequency = float(plan.amplitude), float(plan.frequency)
        start, end = float(plan.start_time), float(plan.end_time)
        values = (amplitude, frequency, start)
        if not all(map(math.isfinite, values)) or math.isnan(end):
            return self._refuse(now, theta, rate, f"sinusoid with a non-finite field "
                                                  f"(amplitude {amplitude}, frequency "
                                                  f"{frequency}, start {start}, end {end})")
        reach = min(-cfg.angle_min, cfg.angle_max)
        speed, push = abs(amplitude * frequency), abs(amplitude) * frequency ** 2
        if (abs(amplitude) > reach or speed > cfg.velocity_limit
                or push > cfg.acceleration_limit):
            return self._refuse(now, theta, rate, (
                f"sinusoid outside the joint's limits (amplitude {amplitude:.3g} rad of "
                f"{reach:.3g}, peak rate {speed:.3g} of {cfg.velocity_limit:g} rad/s, peak "
                f"acceleration {push:.3g} of {cfg.acceleration_limit:g} rad/s^2)"))
        if abs(now - start) > MAX_PHASE_SPAN:
            return self._refuse(now, theta, rate, (
                f"sinusoid starting {start:.6g} s, more than {MAX_PHASE_SPAN:g} s from now "
                f"({now:.6g} s)"))
        if end <= now:
            return self._hold(now, theta, rate), None  # already over: hold
        wave = _Sinusoid(amplitude, frequency, start, end, None)
        after = None
        if math.isfinite(end):
            after = strike.brake(cfg, end, *wave.sample(end))
        return _Sinusoid(amplitude, frequency, start, end, after), None

    def _strike(self, plan: BatPlan, now: float, theta: float, rate: float):
        cfg = self.config
        when, angle, speed = (float(plan.strike_time), float(plan.strike_angle),
                              float(plan.strike_rate))
        if not all(map(math.isfinite, (when, angle, speed))):
            return self._refuse(now, theta, rate, f"strike with a non-finite field (time "
                                                  f"{when}, angle {angle}, rate {speed})")
        if not cfg.angle_min <= angle <= cfg.angle_max or abs(speed) > cfg.velocity_limit:
            return self._refuse(now, theta, rate, (
                f"strike outside the joint's range (angle {angle:.4g} rad, allowed "
                f"[{cfg.angle_min:.4g}, {cfg.angle_max:.4g}]; rate {speed:.4g} rad/s, allowed "
                f"|rate| <= {cfg.velocity_limit:g})"))
        if when < now - self.stale_after:
            return self._refuse(now, theta, rate, f"stale strike (due at {when:.3f} s, "
                                                  f"received at {now:.3f} s)")
        trajectory = strike.plan_strike(self.strike_config, now, theta, rate, max(when, now),
                                        angle, speed)
        if trajectory.feasible:
            return trajectory, None
        _, reached_angle, reached_rate = trajectory.target
        return trajectory, (f"strike to {angle:.4f} rad, {speed:.4f} rad/s at {when:.3f} s "
                            f"cannot be reached from {theta:.4f} rad, {rate:.4f} rad/s at "
                            f"{now:.3f} s; striking the nearest reachable {reached_angle:.4f} "
                            f"rad, {reached_rate:.4f} rad/s instead")

    def reset(self) -> None:
        """Forget the plan (sim time went back: its times are of another run); the next
        command holds the measured state, braking."""
        self.plan, self.warning, self._trajectory = None, None, None

    # ------------------------------------------------------------------------- commands
    def command(self, now: float, theta: float, rate: float) -> tuple[float, float]:
        """The setpoint ``(theta, rate)`` [rad, rad/s] for the period starting at ``now`` [s]."""
        theta, rate = self._measured(theta, rate)
        if self._trajectory is None or not math.isfinite(now):
            # No plan yet (or no usable clock): hold the measured state, braking.
            if math.isfinite(now):
                self._trajectory = self._hold(now, theta, rate)
            return self._within_limits(theta, 0.0)
        try:
            angle, _ = self._trajectory.sample(now)
            _, ahead = self._trajectory.sample(now + self.period)
        except (ValueError, OverflowError):  # a time so far off the plan overflows
            angle, ahead = math.nan, math.nan
        if not (math.isfinite(angle) and math.isfinite(ahead)):
            self._trajectory = self._hold(now, theta, rate)
            self.warning = f"the plan gave no setpoint at {now:.6g} s; holding"
            angle, _ = self._trajectory.sample(now)
            _, ahead = self._trajectory.sample(now + self.period)
        return self._within_limits(angle, ahead)

    def preview(self, now: float, horizon: float, step: float):
        """``(times, angles, rates)``, (K,) arrays [s, rad, rad/s]: the plan's setpoints from
        ``now`` to ``now + horizon`` every ``step`` (the last at the horizon); empty before
        the first plan or hold."""
        if self._trajectory is None or not math.isfinite(now):
            return np.empty(0), np.empty(0), np.empty(0)
        count = max(1, int(math.ceil(horizon / step - 1e-9)))
        times = now + np.minimum(step * np.arange(count + 1), horizon)
        samples = [self._trajectory.sample(float(t)) for t in times]
        angles = np.clip([a for a, _ in samples], self.config.angle_min, self.config.angle_max)
        rates = np.clip([r for _, r in samples], -self.config.velocity_limit,
                        self.config.velocity_limit)
        return times, angles, rates

    def _measured(self, theta: float, rate: float) -> tuple[float, float]:
        """The measured state, with non-finite readings replaced by the middle of the range
        at rest (a broken sensor must not make the commands NaN)."""
        cfg = self.config
        theta = float(theta) if math.isfinite(theta) else 0.5 * (cfg.angle_min + cfg.angle_max)
        rate = float(rate) if math.isfinite(rate) else 0.0
        return theta, rate

    def _within_limits(self, theta: float, rate: float) -> tuple[float, float]:
        cfg = self.config
        # The trajectories stay within the limits; the clip is the last line of defence.
        if not (math.isfinite(theta) and math.isfinite(rate)):
            theta, rate = 0.5 * (cfg.angle_min + cfg.angle_max), 0.0
        return (clip_float(float(theta), cfg.angle_min, cfg.angle_max),
                clip_float(float(rate), -cfg.velocity_limit, cfg.velocity_limit))
