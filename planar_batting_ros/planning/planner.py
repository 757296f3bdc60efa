"""The planner: Table I's strategies as one object the node and the headless runner both call.

Interface (agreed with the ``planner`` node and the bat controller)::

    planner = Planner(strategy, world, estimator_config, settings=PlannerConfig(), rng=rng,
                      simulator=None)
    plan = planner.decide(belief, particles, weights, joint_state, now)

- ``strategy``: a :class:`~planar_batting_ros.planning.strategies.Strategy` or its letter
  ("A" .. "J").
- ``world``: the :class:`WorldConfig`; ``estimator_config``: the filter's
  :class:`EstimatorConfig` (the look-ahead of §V-A runs copies of that filter); ``simulator``: the
  world's :class:`Simulator` to share (one is built from ``world`` when None); ``rng``: a seeded
  ``numpy.random.Generator`` for every draw the planner makes.
- ``decide(belief, particles, weights, joint_state, now) -> BatPlan``:
  ``belief`` the filter's latest :class:`Belief` (None before the first one, and for open-loop
  strategies, which need no filter); ``particles`` the filter's :class:`BodyState` (N bodies)
  after that update, ``weights`` (N,) their normalised weights (None for open loop);
  ``joint_state`` the measured ``(theta [rad], rate [rad/s])``; ``now`` the clock [s] (sim
  time in simulation) at which the belief holds. Call it on every belief (50 Hz): it returns
  the *same* plan object while the current plan stands, and a new one (new ``stamp``, its
  ``planning_time`` the wall time of the decision [s]) when it re-plans; publish only new ones.
  Decisions never take the particles' arrays by reference beyond the call.
- ``planner.needs_filter``: False for the open-loop strategies E-J.

The cycle of §VI-D for closed-loop strategies (A-D):

1. *Information gain* (§V-A, :mod:`planar_batting_ros.planning.information`): a SINUSOID plan,
   ``theta = A sin(omega (t - start_time))`` with the omega whose look-ahead reaches the lowest
   entropy, until ``end_time`` (the time of that lowest entropy).
2. *Bat to the goal* (§V-B, :mod:`planar_batting_ros.planning.batting`): at ``end_time`` a STRIKE
   plan for the next bat contact of the best particle (A-C) or of the set (D): reach
   ``(strike_angle, strike_rate)`` at ``strike_time``. It is planned again once, with the fresher
   belief, ``replan_lead`` seconds before the contact. When no particle is predicted to meet the
   bat within the horizon, the planner holds and tries again ``retry_after`` seconds later.
3. ``settle`` seconds after ``strike_time`` the cycle starts again at 1.

Open-loop strategies (E-J) return one SINUSOID plan without end, started at t = 0 (J: omega = 0,
so theta = 0 throughout).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from planar_batting_ros.core.config import WorldConfig, require
from planar_batting_ros.core.estimator import Belief, EstimatorConfig
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.resampling import systematic_resample
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.planning.batting import (
    MISS_COST,
    StrikeProblem,
    plan_strike,
    simulator_without_bat,
)
from planar_batting_ros.planning.information import InformationLookahead
from planar_batting_ros.planning.plan import HOLD, SINUSOID, STRIKE, BatPlan
from planar_batting_ros.planning.strategies import (
    PAPER_AMPLITUDE,
    WHOLE_SET,
    Strategy,
    strategy,
)

INFORMATION, STRIKING = "information", "striking"
MIN_REPLAN_LEAD = 0.15  # [s] closer to the contact than this, a strike is not planned again


@dataclass(frozen=True)
class PlannerConfig:
    """The planner's settings (defaults once, here)."""

    amplitude: float = PAPER_AMPLITUDE  # A of Eqs. (10), (13) [rad]
    information_omegas: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)  # §V-A candidates [rad/s]
    lookahead: float = 2.5  # n-step look-ahead of §V-A [s]
    lookahead_frame_period: float = 0.25  # simulated readings every ... in the look-ahead [s]
    lookahead_step: float = 0.05  # longest physics step of the look-ahead's filter [s]
    lookahead_hypotheses: int = 30  # pose hypotheses the look-ahead keeps at most (x 7 shapes)
    min_information_time: float = 0.2  # shortest information phase [s]
    angle_grid: int = 7  # bat angles at contact, over the joint's range
    rate_grid: int = 5  # bat rates at contact, over [-velocity_limit, velocity_limit]
    noise_samples: int = 5  # n fixed noise samples of Eq. (12) (strategy B)
    set_samples: int = 32  # particles drawn by weight for the whole-set objective (D)
    rollout_step: float = 0.2  # physics step of the rollouts (event-accurate) [s]
    strike_step: float = 0.04  # the two rollout steps about a contact [s]
    horizon: float = 10.0  # longest flight to the contact, and after it [s]
    polish_evaluations: int = 6  # Nelder-Mead function evaluations of the polish
    replan_lead: float = 0.6  # re-plan a strike once this long before its contact [s]
    settle: float = 0.3  # after the strike's time, until the next information phase [s]
    retry_after: float = 0.5  # no contact predicted: hold, and plan again after [s]

    def validate(self) -> PlannerConfig:
        require(0 <= self.amplitude <= math.pi / 2, "planner.amplitude", "in [0, pi/2] [rad]",
                self.amplitude)
        require(len(self.information_omegas) > 0 and all(w >= 0 for w in
                                                           self.information_omegas),
                "planner.information_omegas", "a non-empty list of rates >= 0 [rad/s]",
                self.information_omegas)
        for key in ("lookahead", "lookahead_frame_period", "rollout_step", "strike_step",
                    "horizon"):
            require(getattr(self, key) > 0, f"planner.{key}", "> 0 [s]", getattr(self, key))
        require(1e-3 <= self.lookahead_step <= 0.1, "planner.lookahead_step", "in [0.001, 0.1] [s]",
                self.lookahead_step)
        for key in ("angle_grid", "rate_grid", "noise_samples", "set_samples",
                    "polish_evaluations", "lookahead_hypotheses"):
            value = getattr(self, key)
            require(isinstance(value, int) and value >= 1, f"planner.{key}", "an integer >= 1",
                    value)
        for key in ("min_information_time", "replan_lead", "settle", "retry_after"):
            require(getattr(self, key) >= 0, f"planner.{key}", ">= 0 [s]", getattr(self, key))
        return self


class Planner:
    """One strategy of Table I, deciding plans from beliefs (see the module docstring)."""

    def __init__(self, strategy_or_name: Strategy | str, world: WorldConfig,
                 estimator_config: EstimatorConfig | None = None,
                 settings: PlannerConfig | None = None, rng: np.random.Generator | None = None,
                 simulator: Simulator | None = None):
        self.strategy = (strategy_or_name if isinstance(strategy_or_name, Strategy)
                         else strategy(strategy_or_name))
        self.world = world
        self.settings = (settings or PlannerConfig()).validate()
        self.estimator_config = estimator_config or EstimatorConfig()
        if rng is None:
            raise ValueError("the planner needs a seeded numpy.random.Generator")
        self.rng = rng
        self.simulator = simulator or Simulator(world, ShapeCatalog(density=world.density))
        self.plan: BatPlan | None = None
        self.phase = INFORMATION
        self.decision_times: list[float] = []  # wall time of every decision that re-planned [s]
        self.free_simulator = simulator_without_bat(self.simulator)
        self.lookahead = InformationLookahead(
            world, replace(self.estimator_config,
                           max_prediction_step=self.settings.lookahead_step),
            self.simulator, rng)
        self.last_information = None  # the last InformationDecision, for figures
        self.last_strike = None  # the last StrikeDecision
        self._replanned = False

    def reset(self) -> None:
        """Forget the plan and the cycle (sim time went back): the next decision starts the
        cycle again, as at start-up."""
        self.plan = None
        self.phase = INFORMATION
        self._replanned = False

    @property
    def needs_filter(self) -> bool:
        return self.strategy.closed_loop

    @property
    def planning_noise_stddev(self) -> float:
        """Eq. (6) sigma the planner simulates with [N s] (0: none)."""
        s = self.strategy
        return self.world.impulse_noise_stddev if s.planning_noise and s.world_noise else 0.0

    def decide(self, belief: Belief | None, particles: BodyState | None,
               weights: np.ndarray | None, joint_state: tuple[float, float],
               now: float) -> BatPlan:
        """The plan to follow from ``now`` on (see the module docstring)."""
        if not self.strategy.closed_loop:
            if self.plan is None:
                self.plan = self._open_loop(now)
            return self.plan
        started = time.perf_counter()
        plan = self._closed_loop(belief, particles, weights, joint_state, now)
        if plan is not self.plan:
            elapsed = time.perf_counter() - started
            plan = replace(plan, planning_time=elapsed, stamp=now)
            self.decision_times.append(elapsed)
            self.plan = plan
        return self.plan

    # -- open loop (E-J) --------------------------------------------------------------------

    def _open_loop(self, now: float) -> BatPlan:
        s = self.strategy  # J (omega = 0) is theta = A sin(0) = 0: the bat held at 0
        return BatPlan(mode=SINUSOID, strategy=s.name, amplitude=self.settings.amplitude,
                       frequency=s.omega, start_time=0.0, end_time=math.inf, stamp=now)

    # -- closed loop (A-D) ------------------------------------------------------------------

    def _closed_loop(self, belief, particles, weights, joint_state, now) -> BatPlan:
        plan = self.plan
        if belief is None or particles is None or weights is None:
            return plan if plan is not None else BatPlan(mode=HOLD, strategy=self.strategy.name)
        if plan is None or plan.mode == HOLD:
            return self._inform(belief, particles, weights, joint_state, now)
        if self.phase == INFORMATION:
            if now < plan.end_time - 1e-9:
                return plan
            return self._strike(belief, particles, weights, joint_state, now)
        # STRIKING
        if now >= plan.strike_time + self.settings.settle:
            return self._inform(belief, particles, weights, joint_state, now)
        lead = plan.strike_time - now
        if not self._replanned and self.settings.replan_lead > 0 and (
                MIN_REPLAN_LEAD < lead <= self.settings.replan_lead):
            self._replanned = True
            replanned = self._strike(belief, particles, weights, joint_state, now,
                                     fall_back=False)
            return replanned if replanned is not None else plan
        return plan

    def _inform(self, belief, particles, weights, joint_state, now) -> BatPlan:
        self.phase = INFORMATION
        return self.plan_information(belief, particles, weights, joint_state, now)

    def plan_information(self, belief, particles, weights, joint_state, now) -> BatPlan:
        """The SINUSOID plan of §V-A's look-ahead from this belief (module docstring)."""
        cfg = self.settings
        decision = self.lookahead.decide(
            particles, weights, belief.best, joint_state, now, cfg.information_omegas,
            cfg.amplitude, cfg.lookahead, cfg.lookahead_frame_period,
            self.planning_noise_stddev, cfg.min_information_time, cfg.lookahead_hypotheses)
        self.last_information = decision
        return BatPlan(mode=SINUSOID, strategy=self.strategy.name, amplitude=cfg.amplitude,
                       frequency=decision.omega, start_time=now, end_time=decision.end_time,
                       expected_cost=math.nan)

    def strike_bodies(self, belief, particles, weights) -> BodyState:
        """The bodies the strike is planned for: the best particle (A-C), or ``set_samples``
        systematic draws of the set by weight, the heaviest first (D)."""
        if self.strategy.objective == WHOLE_SET:
            w = np.asarray(weights, dtype=float)
            draws = systematic_resample(w / w.sum(), self.settings.set_samples, self.rng)
            draws = draws[np.argsort(-w[draws], kind="stable")]
            return particles.take(draws)
        return belief.best.copy()

    def plan_strike(self, bodies: BodyState, joint_state, now: float) -> BatPlan | None:
        """The STRIKE plan for the next bat contact of ``bodies`` (now), or None when the joint
        can make no contact within the horizon. Noise samples (B) are drawn here."""
        cfg = self.settings
        sigma = self.planning_noise_stddev
        if sigma > 0:
            epsilon = sigma * self.rng.standard_normal((cfg.noise_samples, 2))
        else:
            epsilon = np.zeros((1, 2))
        problem = StrikeProblem(self.simulator, self.free_simulator, bodies, epsilon,
                                np.asarray(self.world.goal.center, dtype=float),
                                tuple(map(float, joint_state)), cfg.rollout_step,
                                cfg.strike_step, cfg.horizon)
        decision = plan_strike(problem, cfg.angle_grid, cfg.rate_grid, cfg.polish_evaluations)
        self.last_strike = decision
        if not np.isfinite(decision.contact_time) or decision.expected_cost >= MISS_COST:
            return None
        return BatPlan(mode=STRIKE, strategy=self.strategy.name,
                       strike_time=now + decision.contact_time, strike_angle=decision.angle,
                       strike_rate=decision.rate, expected_cost=decision.expected_cost)

    def _strike(self, belief, particles, weights, joint_state, now, fall_back=True):
        plan = self.plan_strike(self.strike_bodies(belief, particles, weights), joint_state,
                                now)
        if plan is None:
            # No contact the joint can make: gain information again (it moves the bat).
            if not fall_back:
                return None
            return self._inform(belief, particles, weights, joint_state, now)
        self.phase = STRIKING
        self._replanned = fall_back is False
        return plan


__all__ = ["Planner", "PlannerConfig", "INFORMATION", "STRIKING", "SINUSOID", "STRIKE", "HOLD"]
