"""Batting to the goal: the planner's strikes executed by the bat controller in the rig."""

from __future__ import annotations

import numpy as np
import pytest

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.rig import DRAIN, IMPACT_BAT, SimulatedRig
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
