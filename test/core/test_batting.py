"""Batting to the goal: the planner's strikes executed by the bat controller in the rig, and the
lockstep polish that finds them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.rig import DRAIN, IMPACT_BAT, SimulatedRig
from planar_batting_ros.planning import strike
from planar_batting_ros.planning.batting import (
    POLISH_TOLERANCES,
    REACH_MARGIN,
    minimize_in_lockstep,
    reachable,
)
from planar_batting_ros.planning.controller import BatController
from planar_batting_ros.planning.planner import Planner

SERVES = 8
DELTA = 0.1


def bat_known_serves(serves: int, seed: int = 0):
    """For each serve of a noise-free rig: plan the strike from the true state (strategy C's
    best-particle objective, the filter replaced by the truth), let the controller execute it,
    and return the closest approach of the centre of mass to the goal after the contact (until
    the next bat contact, a drain or 12 s), with the planner's expected cost."""
    world = WorldConfig()
    rig = SimulatedRig(world, seed=seed, impact_noise=False)
    planner = Planner("C", world, rng=np.random.default_rng(seed), simulator=rig.simulator)
    controller = BatController(world.bat)
    goal = np.asarray(world.goal.center)
    closest, expected = [], []
    while len(closest) < serves:
        rig.step(rig.joint.theta, 0.0)  # serves
        if rig.object is None:
            continue
        plan = planner.plan_strike(rig.object.copy(), (rig.joint.theta, rig.joint.rate),
                                   rig.time)
        if plan is None:
            rig.remove_object()
            continue
        controller.set_plan(plan, rig.time, rig.joint.theta, rig.joint.rate)
        best, contacts, end = np.inf, 0, rig.time + 12.0
        while rig.time < end and rig.object is not None:
            events = rig.step(*controller.command(rig.time, rig.joint.theta, rig.joint.rate))
            contacts += sum(e.kind == IMPACT_BAT for e in events)
            if contacts >= 2 or any(e.kind == DRAIN for e in events):
                break
            if contacts and rig.object is not None:
                best = min(best, float(np.hypot(*(rig.object.position[0] - goal))))
        closest.append(best)
        expected.append(plan.expected_cost)
        rig.remove_object()
    return np.array(closest), np.array(expected)


# Some 25 s on an idle machine, minutes on a loaded one: the limit is for hangs, not for load.
@pytest.mark.timeout(900)
def test_best_particle_batting_of_known_serves():
    """Measured (seed 0, the default world, 8 serves): the plans' rollouts put the centre of
    mass within 0.1 m of the goal in 6 of 8 serves (planned closest 0.15, 0.019, 0.048, 0.518,
    0.042, 0.053, 0.045, 0.078 m); executed by the controller in the rig, 3 of 8 (0.15, 0.009,
    0.028, 0.518, 0.042, 0.594, 0.12, 0.394 m). Where both agree the strike met the object at
    the planned time, angle and rate; the misses are shots that a rate error of about 1 % (the
    controller's tracking) sends elsewhere: "most serves" is met by the plans, not yet by their
    execution. The assertions keep both figures from getting worse."""
    closest, expected = bat_known_serves(SERVES)
    print("closest approach after the strike [m]:", np.round(closest, 3).tolist())
    print("planned closest [m]:", np.round(np.sqrt(expected), 3).tolist())
    assert np.sum(np.sqrt(expected) < DELTA) >= 6
    assert np.sum(closest < DELTA) >= 3


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), rows=st.integers(1, 6), evaluations=st.integers(1, 12))
def test_the_lockstep_polish_finds_what_each_nelder_mead_finds_alone(seed, rows, evaluations):
    """Eq. (12)'s n polishes run in lockstep, each round's points in one batch of rollouts, the
    initial simplexes all in the first: each must end exactly where scipy's Nelder-Mead alone
    ends on its own objective, within its budget of evaluations, and the rounds are fewer than
    one optimization's evaluations (a batch of every row's point)."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1.0, 1.0, (rows, 2))
    bounds = [(-0.6, 0.6), (-1.0, 1.0)]
    low, high = np.array(bounds).T

    def cost(row, x):  # a bumpy bowl per row, its minimum possibly beyond the bounds
        return float(np.sum((x - centres[row]) ** 2 * [1.0, 3.0]) + 0.1 * np.sin(9.0 * x[0]))

    batches, evaluated = [], np.zeros(rows, dtype=int)

    def batch(batch_rows, points):
        batches.append(len(batch_rows))
        np.add.at(evaluated, batch_rows, 1)
        return np.array([cost(r, x) for r, x in zip(batch_rows, points)])

    starts, scale = rng.uniform(low, high, (rows, 2)), np.array([0.3, 0.4])
    found = minimize_in_lockstep(batch, starts, scale, bounds, evaluations)
    for row in range(rows):
        simplex = np.clip([starts[row], starts[row] + [scale[0], 0.0],
                           starts[row] + [0.0, scale[1]]], low, high)
        alone = minimize(lambda x, r=row: cost(r, x), starts[row], method="Nelder-Mead",
                         bounds=bounds, options={"maxfev": evaluations,
                                                 "initial_simplex": simplex,
                                                 **POLISH_TOLERANCES})
        np.testing.assert_array_equal(found[row], alone.x)
    assert np.all(evaluated <= max(evaluations, 3) + 1)
    assert len(batches) <= max(evaluations - 2, 1)



LIMITS = strike.planning_limits(WorldConfig().bat)


@settings(max_examples=300, deadline=None)
@given(theta=st.floats(LIMITS.angle_min, LIMITS.angle_max),
       rate=st.floats(-LIMITS.velocity_limit, LIMITS.velocity_limit),
       angle=st.floats(LIMITS.angle_min, LIMITS.angle_max),
       target_rate=st.floats(-1.1 * LIMITS.velocity_limit, 1.1 * LIMITS.velocity_limit),
       duration=st.floats(0.0, 2.5))
def test_the_planner_only_counts_strikes_the_controller_can_make(theta, rate, angle,
                                                                 target_rate, duration):
    """A strike the planner's search counts as reachable is one the controller finds feasible
    at its time (it would otherwise strike the nearest reachable state instead), and it is
    reachable REACH_MARGIN early. Among the counterexamples of a bang-bang minimum time: from
    rest at 0.4654 rad, -0.2877 rad at 0.98 rad/s 1.24 s later needs more than the velocity
    limit."""
    ok = bool(reachable(theta, rate, angle, target_rate, duration, LIMITS))
    assert ok == strike.is_feasible(LIMITS, 0.0, theta, rate, duration - REACH_MARGIN, angle,
                                    target_rate)
    if ok:
        assert strike.is_feasible(LIMITS, 0.0, theta, rate, duration, angle, target_rate)
    assert not reachable(0.4654, 0.0, -0.2877, 0.9802, 1.241, LIMITS)
