r"""Batting to the goal (paper §V-B): the next bat contact's (angle, rate), searched and polished.

An action is the bat's state at the next contact, ``u = (theta, theta_dot)``. Its cost is
quadratic in the closest approach of the centre of mass to the goal ``g`` after the contact,
until the next bat contact, a drain, or the horizon (any number of wall bounces between):

    f(u) = min_t |c(t) - g|^2,     f = MISS_COST when the object never meets the bat.

*How a contact at a chosen (theta*, rate*) is rolled out* (the model the strike must honour):

1. *Approach*: the object flies with the bat held at theta* (the world's own simulator, noise
   off) until it first touches the bat, at ``t_hit`` from now. The flight before the contact does
   not depend on the rate, so this pass runs once per angle (per particle for D).
2. *Strike*: the rollout starts again from now with the bat held at
   ``theta_h = theta* - rate* (tau + T / 2)`` (``t_hit = k T + tau``, T the rollout step); in the
   step before the contact step it accelerates uniformly from rest to rate*, and through the
   contact step it turns at rate* past theta* at ``t_hit``; after that step it holds where it is.
   The contact the simulator then finds is the *realized* one: its time, bat angle and rate are
   what the plan asks of the controller (nearly (theta*, rate*) at ``t_hit``; a bat turning
   against the object meets it a little earlier and lower).
3. *Impact noise*: rollouts run with the simulator's noise off; a fixed noise sample
   ``epsilon`` (2,) [N s] is added to the bat impact's impulse (Eq. (6)) after the simulator
   resolved it, through the body's velocities and the flight of the rest of that step. The wall
   bounces of a rollout are noise-free.

Every rollout is one body of one vectorized :meth:`Simulator.step` call per rollout step:
actions x noise samples (x particles for D), in the world's simulator.

Search: a grid over the joint's range of angles and rates (actions the joint cannot reach in
time from its current state are MISS_COST, :func:`reachable`), then a Nelder-Mead polish
(``scipy.optimize.minimize``; the paper used MATLAB's fminsearch) from the grid's best.

- Best particle (strategies A, C): one rollout set for the most likely particle, no noise.
- Eq. (12) as the paper approximates it (B): n noise samples ``epsilon_i`` drawn and fixed; for
  each, the grid's best and its polish ``u_i*``; the representative control is the mean of the
  cluster of the ``u_i*`` (those within one grid cell, in each coordinate, of their median).
  The n polishes run in lockstep (:func:`minimize_in_lockstep`), so each round of their function
  calls is one vectorized rollout.
- Whole set (D): ``f(u) = sum_p w_p f_p(u)``; the particles enter as ``set_samples`` draws by
  weight (systematic), each of weight ``1 / set_samples``, an unbiased estimate of the weighted
  sum at a bounded cost. Each particle meets the bat at its own time; the plan's strike time is
  the heaviest particle's.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize

from planar_batting_ros.core.bat import BatMotion
from planar_batting_ros.core.config import BatConfig
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.planning.strike import planning_limits, within_reach

MISS_COST = 100.0  # [m^2] cost of an action whose object never meets the bat (10 m from goal)
REACH_MARGIN = 0.02  # [s] the strike must be reachable this much before the contact
# Nelder-Mead's tolerances in (angle [rad], rate [rad/s]) and in the cost [m^2]: the polish
# mostly stops at its evaluation budget first.
POLISH_TOLERANCES = {"xatol": 1e-3, "fatol": 1e-6}


@dataclass
class Rollouts:
    """What M strike rollouts gave (arrays of shape (M,))."""

    cost: np.ndarray  # f [m^2]
    closest: np.ndarray  # closest approach to the goal after the contact [m]; inf: no contact
    contact_time: np.ndarray  # realized contact, from now [s]; NaN: none
    contact_angle: np.ndarray  # bat angle at the realized contact [rad]
    contact_rate: np.ndarray  # bat rate at the realized contact [rad/s]


@dataclass
class StrikeDecision:
    angle: float  # bat angle at the contact [rad]
    rate: float  # bat rate at the contact [rad/s]
    contact_time: float  # from now [s]
    expected_cost: float  # mean f over the noise samples (D: over the set) [m^2]
    evaluations: int  # rollouts run


def _bat_first_hits(simulator: Simulator, result, count: int):
    """(count,) time of each body's first bat impact in a step (inf: none), and its point."""
    impacts = result.impacts
    time = np.full(count, np.inf)
    point = np.full((count, 2), np.nan)
    on_bat = np.flatnonzero(impacts.feature == simulator.bat_feature)
    # Impacts are listed in the order resolved, so each body's first listed is its earliest.
    bodies, first = np.unique(impacts.body[on_bat], return_index=True)
    time[bodies] = impacts.time[on_bat][first]
    point[bodies] = impacts.point[on_bat][first]
    return time, point


@dataclass
class FreeFlight:
    """The bodies' flight with the bat out of the way, recorded at the rollout steps: until a
    body touches a bat in the joint's range, its motion does not depend on the bat."""

    states: BodyState  # (J + 1) * P bodies: step j of body p at row j * P + p
    impacts: np.ndarray  # (J, P) bool: a wall impact in step j
    step: float
    count: int  # P

    def state_at(self, time: np.ndarray, body: np.ndarray, simulator: Simulator) -> BodyState:
        """The bodies ``body`` (M,) at ``time`` (M,) from now [s]: the recorded state before
        and exact flight from it (a wall bounce between is lost; rare so close to the bat)."""
        last = len(self.states) // self.count - 1
        j = np.clip(np.floor(time / self.step + 1e-9).astype(int), 0, last)
        state = self.states.take(j * self.count + body)
        simulator.fly(state, np.maximum(time - j * self.step, 0.0))
        return state


def simulator_without_bat(simulator: Simulator) -> Simulator:
    """The world's physics with a bat too short to touch anything (free flight and walls)."""
    config = replace(simulator.config, bat=replace(simulator.config.bat, length=1e-6))
    return Simulator(config, simulator.shapes, simulator.max_events)


def free_flight(free: Simulator, start: BodyState, step: float, horizon: float) -> FreeFlight:
    """Fly ``start`` (P bodies, not changed) in ``free`` (:func:`simulator_without_bat`),
    recording every ``step`` until every body is below the bat's reach or the horizon."""
    bat = free.config.bat
    reach = max(abs(bat.angle_min), abs(bat.angle_max))
    floor = -8.0 * math.sin(reach) - float(free.shapes.radius.max())
    state = start.copy()
    p = len(state)
    down = np.full(p, -math.pi / 2)
    rest = np.zeros(p)
    states, impacts = [state.copy()], []
    t = 0.0
    while t < horizon - 1e-9:
        result = free.step(state, BatMotion(down, rest, down, rest, step), None, 0.0)
        hit = np.zeros(p, dtype=bool)
        hit[result.impacts.body] = True
        states.append(state.copy())
        impacts.append(hit)
        t += step
        if np.all(state.position[:, 1] < floor):
            break
    return FreeFlight(BodyState.concatenate(states), np.array(impacts).reshape(-1, p), step, p)


def hit_times(simulator: Simulator, flight: FreeFlight, angles: np.ndarray) -> np.ndarray:
    """(A, P) time from now [s] at which each body's free flight first touches the bat held at
    each angle (A,); NaN where it never does. The gap to the bat is evaluated at the recorded
    steps and its first sign change interpolated linearly."""
    p = flight.count
    steps = len(flight.states) // p
    out = np.full((len(angles), p), np.nan)
    for a, theta in enumerate(np.asarray(angles, dtype=float)):
        gap = simulator.gaps(flight.states, float(theta))[:, simulator.bat_feature]
        gap = gap.reshape(steps, p)
        below = gap < 0.0
        first = np.argmax(below, axis=0)  # first recorded step in contact
        ok = below[first, np.arange(p)] & (first > 0)
        j = np.where(ok, first, 1)
        g0, g1 = gap[j - 1, np.arange(p)], gap[j, np.arange(p)]
        fraction = np.clip(g0 / np.where(g0 - g1 > 0, g0 - g1, 1.0), 0.0, 1.0)
        out[a] = np.where(ok, (j - 1 + fraction) * flight.step, np.nan)
    return out


def _strike_motion(m, angle, rate, short, ramp, step, acceleration):
    """The bats of strike step m (module docstring, item 2), (M,) arrays; None: held at rest
    (at :func:`_rest_angle`)."""
    contact_start = angle - 0.5 * rate * short
    after = angle + 0.5 * rate * short
    zero = np.zeros_like(angle)
    if m == 0:  # from rest, uniformly accelerated to the strike's rate
        return BatMotion(contact_start - 0.5 * rate * ramp, zero, contact_start, rate, ramp)
    if m == 1:
        return BatMotion(contact_start, rate, after, rate, short)
    if m == 2:  # braking to rest, as the controller does after a strike
        return BatMotion(after, rate, _rest_angle(angle, rate, short, acceleration), zero, step)
    return None


def _rest_angle(angle, rate, short, acceleration):
    return angle + 0.5 * rate * short + rate * np.abs(rate) / (2 * acceleration)


def _add_noise(simulator, state, rows, s, point, epsilon, step):
    """Add the fixed impulse ``epsilon`` (R, 2) at the bat impacts of bodies ``rows`` at ``s``
    since the step's start and contact ``point`` (R, 2), as if the simulator had (item 3)."""
    gravity = simulator.gravity
    remaining = (step - s)[:, None]
    mass = simulator.shapes.mass[state.shape[rows]]
    inertia = simulator.shapes.inertia[state.shape[rows]]
    velocity_after = state.velocity[rows] - gravity * remaining
    centre = state.position[rows] - velocity_after * remaining - 0.5 * gravity * remaining ** 2
    offset = point - centre
    dv = epsilon / mass[:, None]
    dw = (offset[:, 0] * epsilon[:, 1] - offset[:, 1] * epsilon[:, 0]) / inertia
    state.velocity[rows] += dv
    state.position[rows] += dv * remaining
    state.angular_velocity[rows] += dw
    state.angle[rows] += dw * remaining[:, 0]


def strike_rollouts(simulator: Simulator, start: BodyState, start_time: np.ndarray,
                    angle: np.ndarray, rate: np.ndarray, epsilon: np.ndarray, goal,
                    short: float, ramp: float, step: float, horizon: float,
                    acceleration: float) -> Rollouts:
    """Roll M strikes out (module docstring): one body each, all in one simulator call a step.

    Parameters
    ----------
    start : BodyState of M bodies at ``start_time`` (M,) from now [s], ``ramp + short / 2``
        before their planned contact (not changed)
    angle, rate : (M,) the action (theta*, rate*) [rad, rad/s]
    epsilon : (M, 2) fixed noise on the bat impact's impulse [N s] (zeros: none)
    goal : (2,) the goal's centre [m]
    short : the contact's step [s]; ramp : the run-up before it [s]
    step : the rollout step after them [s]
    horizon : longest rollout after the contact [s]
    acceleration : the bat's braking after the contact [rad/s^2]
    """
    m_count = len(start)
    goal = np.asarray(goal, dtype=float)
    out = Rollouts(np.full(m_count, MISS_COST), np.full(m_count, np.inf),
                   np.full(m_count, np.nan), np.full(m_count, np.nan), np.full(m_count, np.nan))
    angle, rate = np.asarray(angle, dtype=float), np.asarray(rate, dtype=float)
    held = _rest_angle(angle, rate, short, acceleration)
    live = np.arange(m_count)
    state = start.copy()
    contacted = np.zeros(m_count, dtype=bool)
    elapsed, m = 0.0, 0
    while len(live) and elapsed < horizon - 1e-9:
        sub = state.take(live)
        motion = _strike_motion(m, angle[live], rate[live], short, ramp, step, acceleration)
        duration = (ramp, short)[m] if m < 2 else step
        if motion is None:
            rest = np.zeros(len(live))
            motion = BatMotion(held[live], rest, held[live], rest, duration)
        result = simulator.step(sub, motion, None, 0.0, target=goal)
        first, point = _bat_first_hits(simulator, result, len(live))
        touched = np.isfinite(first)
        new = touched & ~contacted[live]
        if new.any():
            rows = np.flatnonzero(new)
            ids = live[rows]
            out.contact_time[ids] = start_time[ids] + elapsed + first[rows]
            out.contact_angle[ids] = motion.take(rows).angle(first[rows])
            out.contact_rate[ids] = motion.take(rows).rate(first[rows])
            _add_noise(simulator, sub, rows, first[rows], point[rows], epsilon[ids], duration)
        # Closest approach counts from the contact's step on.
        counting = contacted[live] | new
        ids = live[counting]
        out.closest[ids] = np.minimum(out.closest[ids], result.closest_distance[counting])
        again = touched & contacted[live]  # the next bat contact ends a rollout
        contacted[live[new]] = True
        state.put(live, sub)
        done = again | ~simulator.in_play(sub) | _cannot_improve(sub, out.closest[live],
                                                                  contacted[live], goal)
        # A body that has not met the bat by the step after the strike's never will.
        done |= ~contacted[live] & (m >= 2)
        live = live[~done]
        elapsed += duration
        m += 1
    hit = np.isfinite(out.closest)
    out.cost[hit] = out.closest[hit] ** 2
    return out


def _cannot_improve(state: BodyState, closest: np.ndarray, contacted: np.ndarray, goal):
    """Falling below the goal by more than its closest approach so far, a body cannot come
    nearer (the walls are vertical or above, so they do not turn a fall upwards)."""
    y, vy = state.position[:, 1], state.velocity[:, 1]
    return contacted & (vy < 0) & (y < goal[1] - closest)


# -- feasibility ------------------------------------------------------------------------------

def reachable(theta0: float, rate0: float, angle, rate, duration, bat: BatConfig) -> np.ndarray:
    """(M,) bool: from (``theta0``, ``rate0``) the joint can be at (``angle``, ``rate``)
    ``REACH_MARGIN`` before ``duration`` [s] has passed, within all its limits: the test the
    controller makes (:func:`planar_batting_ros.planning.strike.is_feasible`), for every
    rollout at once.

    It was a bang-bang minimum time, which leaves the velocity limit out: the planner chose
    strikes the arm could not make (from rest at 0.4654 rad, -0.2877 rad at 0.98 rad/s 1.24 s
    later, down past the target and back up), and the controller struck the nearest reachable
    state instead."""
    return within_reach(bat, np.asarray(duration, dtype=float) - REACH_MARGIN, theta0, rate0,
                        angle, rate)


# -- the search -------------------------------------------------------------------------------

@dataclass
class StrikeProblem:
    """The bodies to bat and how: M = particles P x noise samples S rollouts per action."""

    simulator: Simulator
    free_simulator: Simulator  # simulator_without_bat(simulator)
    bodies: BodyState  # P bodies now (the best particle, or the set's draws)
    epsilon: np.ndarray  # (S, 2) fixed noise samples [N s] (one row of zeros: no noise)
    goal: np.ndarray  # (2,)
    joint: tuple[float, float]  # (theta, rate) now
    step: float  # rollout step [s]
    short: float  # the contact's rollout step [s]
    horizon: float  # longest flight to the contact, and after it [s]
    ramp: float = 0.3  # the bat's run-up from rest to the strike's rate [s]
    limits: BatConfig | None = None  # the strike's planning limits (the world's bat by default)
    evaluations: int = 0
    flight: FreeFlight | None = None

    def __post_init__(self):
        if self.limits is None:
            self.limits = planning_limits(self.simulator.config.bat)
        self.flight = free_flight(self.free_simulator, self.bodies, self.step, self.horizon)

    def evaluate(self, actions: np.ndarray, sample: np.ndarray | None = None) -> Rollouts:
        """Rollouts of actions (A, 2) for every particle; each under its noise sample
        ``sample`` (A,) or under all S (``None``). Arrays are (A, S', P), flattened."""
        actions = np.atleast_2d(actions)
        p = len(self.bodies)
        if sample is None:
            sample_ids = np.tile(np.arange(len(self.epsilon)), (len(actions), 1))
        else:
            sample_ids = np.asarray(sample)[:, None]
        a, s = sample_ids.shape
        action_of = np.repeat(np.arange(a), s * p)
        body_of = np.tile(np.arange(p), a * s)
        noise_of = np.repeat(sample_ids.ravel(), p)
        angles, which = np.unique(actions[:, 0], return_inverse=True)
        hit = hit_times(self.simulator, self.flight, angles)[which.ravel()]  # (A, P)
        hit = hit[action_of, body_of]
        rows = np.flatnonzero(np.isfinite(hit))
        total = len(action_of)
        out = Rollouts(np.full(total, MISS_COST), np.full(total, np.inf),
                       *(np.full(total, np.nan) for _ in range(3)))
        self.evaluations += total
        if len(rows):
            start_time = np.maximum(hit[rows] - self.ramp - 0.5 * self.short, 0.0)
            start = self.flight.state_at(start_time, body_of[rows], self.simulator)
            rolled = strike_rollouts(self.simulator, start, start_time,
                                     actions[action_of[rows], 0], actions[action_of[rows], 1],
                                     self.epsilon[noise_of[rows]], self.goal, self.short,
                                     self.ramp, self.step, self.horizon,
                                     self.limits.acceleration_limit)
            feasible = reachable(*self.joint, rolled.contact_angle, rolled.contact_rate,
                                 rolled.contact_time, self.limits)
            rolled.cost = np.where(feasible, rolled.cost, MISS_COST)
            for name in ("cost", "closest", "contact_time", "contact_angle", "contact_rate"):
                getattr(out, name)[rows] = getattr(rolled, name)
        return out


def action_grid(bat: BatConfig, angles: int, rates: int) -> np.ndarray:
    """(angles * rates, 2) grid of (theta, rate) over the joint's range [rad, rad/s]."""
    theta = np.linspace(bat.angle_min, bat.angle_max, angles)
    rate = np.linspace(-bat.velocity_limit, bat.velocity_limit, rates) if rates > 1 else [0.0]
    return np.array([(t, r) for t in theta for r in rate], dtype=float)


class _Lockstep:
    """The rendezvous of :func:`minimize_in_lockstep`: points are collected until every live
    optimization has asked for one, then evaluated in one batch."""

    def __init__(self, batch, count: int, known: dict[tuple[int, bytes], float] | None = None):
        self.batch = batch
        self.condition = threading.Condition()
        self.pending: dict[int, np.ndarray] = {}
        self.values: dict[int, float] = {}
        self.active = count
        self.error: BaseException | None = None
        # Values evaluated beforehand, by (row, the point's bytes): answered without a round.
        self.known = known or {}

    def _flush(self) -> None:  # with the condition held
        if not self.pending or len(self.pending) < self.active:
            return
        rows = np.array(sorted(self.pending))
        try:
            result = self.batch(rows, np.array([self.pending[r] for r in rows]))
            self.values.update(zip(rows.tolist(), map(float, result)))
        except Exception as error:  # handed to every waiting optimization
            self.error = error
        self.pending.clear()
        self.condition.notify_all()

    def objective(self, row: int):
        def f(x):
            point = np.array(x, dtype=float)
            value = self.known.get((row, point.tobytes()))
            if value is not None:
                return value
            with self.condition:
                self.pending[row] = point
                self._flush()
                while row not in self.values and self.error is None:
                    self.condition.wait()
                if self.error is not None:
                    raise self.error
                return self.values.pop(row)
        return f

    def finished(self, error: BaseException | None = None) -> None:
        with self.condition:
            self.error = self.error or error
            self.active -= 1
            self._flush()
            self.condition.notify_all()


def minimize_in_lockstep(batch, starts: np.ndarray, scale: np.ndarray, bounds,
                         evaluations: int) -> np.ndarray:
    """One ``scipy.optimize.minimize(method='Nelder-Mead')`` per row of ``starts`` (R, 2), run
    in threads in lockstep: each round, the points all live optimizations ask for are
    evaluated together by ``batch(rows (B,), points (B, 2)) -> (B,) values``. Each optimization
    sees exactly the values it would alone, so the result does not depend on the threads'
    timing. ``scale`` (2,) sizes the initial simplex. Returns (R, 2) minimizers.

    Every optimization first evaluates its initial simplex, one vertex a call: all the
    simplexes' vertices are evaluated beforehand in one batch, which saves two rounds of the
    polish's six."""
    low, high = np.array(bounds, dtype=float).T
    starts = np.asarray(starts, dtype=float)
    simplexes = np.clip(np.stack([starts, starts + [scale[0], 0.0], starts + [0.0, scale[1]]],
                                 axis=1), low, high)  # (R, 3, 2)
    rows = np.repeat(np.arange(len(starts)), 3)
    points = simplexes.reshape(-1, 2)
    known = {(int(r), point.tobytes()): float(v)
             for r, point, v in zip(rows, points, batch(rows, points))}
    lockstep = _Lockstep(batch, len(starts), known)
    out = np.array(starts, dtype=float)

    def run(row):
        error = None
        try:
            simplex = simplexes[row]
            result = minimize(lockstep.objective(row), starts[row], method="Nelder-Mead",
                              bounds=bounds, options={"maxfev": evaluations,
                                                      "initial_simplex": simplex,
                                                      **POLISH_TOLERANCES})
            out[row] = result.x
        except Exception as caught:
            error = caught
        finally:
            lockstep.finished(error)

    threads = [threading.Thread(target=run, args=(r,), daemon=True) for r in range(len(starts))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if lockstep.error is not None:
        raise lockstep.error
    return out


def cluster_mean(solutions: np.ndarray, cell: np.ndarray) -> np.ndarray:
    """The mean of the solutions (S, 2) within one grid ``cell`` (2,) of their median in each
    coordinate (all of them when none is): Eq. (12)'s representative control."""
    median = np.median(solutions, axis=0)
    near = np.all(np.abs(solutions - median) <= cell, axis=1)
    return solutions[near].mean(axis=0) if near.any() else solutions.mean(axis=0)


def plan_strike(problem: StrikeProblem, angles: int, rates: int, polish: int) -> StrikeDecision:
    """Grid, polish and (with several noise samples) Eq. (12)'s cluster mean.

    With S noise samples, each sample gets its own grid argmin and polish (``u_i*``) and the
    decision is their cluster mean; with one (no noise, or the whole set) it is the polished
    argmin of the summed cost over the particles.
    """
    bat = problem.simulator.config.bat
    grid = action_grid(bat, angles, rates)
    p, s = len(problem.bodies), len(problem.epsilon)
    rolled = problem.evaluate(grid)
    cost = rolled.cost.reshape(len(grid), s, p).mean(axis=2)  # (A, S)
    cell = np.array([(bat.angle_max - bat.angle_min) / max(angles - 1, 1),
                     2 * bat.velocity_limit / max(rates - 1, 1)])
    bounds = [(bat.angle_min, bat.angle_max), (-bat.velocity_limit, bat.velocity_limit)]
    starts = grid[np.argmin(cost, axis=0)]  # (S, 2): the grid's best per noise sample
    if not np.isfinite(cost).any() or cost.min() >= MISS_COST:
        return StrikeDecision(math.nan, math.nan, math.nan, MISS_COST, problem.evaluations)

    def batch(rows, points):
        values = problem.evaluate(points, sample=rows).cost
        return values.reshape(len(rows), p).mean(axis=1)

    solutions = starts
    if polish > 0:
        solutions = minimize_in_lockstep(batch, starts, 0.5 * cell, bounds, polish)
    choice = cluster_mean(solutions, cell) if s > 1 else solutions[0]
    final = problem.evaluate(choice[None, :])
    costs = final.cost.reshape(s, p)
    # The contact is the same under every noise sample (the noise acts at it); for the set,
    # the first particle's that meets the bat (the heaviest draw comes first).
    met = np.flatnonzero(np.isfinite(final.contact_time))
    if not len(met):
        return StrikeDecision(math.nan, math.nan, math.nan, MISS_COST, problem.evaluations)
    i = met[0]
    angle = float(np.clip(final.contact_angle[i], bat.angle_min, bat.angle_max))
    rate = float(np.clip(final.contact_rate[i], -bat.velocity_limit, bat.velocity_limit))
    return StrikeDecision(angle, rate,
                          float(final.contact_time[i]), float(costs.mean()),
                          problem.evaluations)
