"""Goal passes end to end: the rig's GOAL_PASS events and its referee's counts against an
independent count from the object's trajectory.

The independent count does not use the simulator's closest approach: it samples the centre of
mass densely along each physics step's exact flight, reconstructed from the states the rig
leaves at the steps' ends (backwards from the step's end after its last impact, forwards from
the previous step's end before its first), and counts entries into each delta-disk by the
referee's rule (an entry is a step in which the centre comes within delta while it was outside
at the step's start; a serve starts outside).
"""

from __future__ import annotations

import numpy as np

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.rig import (
    DRAIN,
    GOAL_PASS,
    IMPACT_BAT,
    IMPACT_WALL,
    SERVE,
    SimulatedRig,
)
from planar_batting_ros.core.state import BodyState

SAMPLES = 401  # per physics step
DURATION = 60.0  # [s]


def _flight(position, velocity, gravity, s):
    """(S, 2) centres at times s (S,) from (position, velocity) at s = 0 (s may be < 0)."""
    s = np.asarray(s)[:, None]
    return position + velocity * s + 0.5 * gravity * s ** 2


def _step_distance(start, end, impact_times, period, gravity, goal):
    """Smallest sampled distance to the goal over one step, or None when the step cannot be
    reconstructed (two impacts or more, or no start state before the first impact)."""
    s = np.linspace(0.0, period, SAMPLES)
    last = max(impact_times) if impact_times else 0.0
    pieces = [_flight(end[0], end[1], gravity, s[s >= last] - period)]
    if impact_times:
        first = min(impact_times)
        if start is None or len(impact_times) > 1:
            return None
        pieces.append(_flight(start[0], start[1], gravity, s[s <= first]))
    points = np.concatenate(pieces)
    return float(np.min(np.hypot(*(points - goal).T)))


def _independent_count(world, records, period):
    goal = np.asarray(world.goal.center)
    gravity = np.asarray(world.gravity)
    deltas = np.asarray(world.goal.deltas)
    counts = np.zeros(len(deltas), dtype=int)
    inside = np.zeros(len(deltas), dtype=bool)
    start, skipped = None, 0
    for time, events, end, restart in records:
        if any(e.kind == SERVE for e in events):
            start, inside[:] = None, False
        if end is not None:
            impacts = [e.time - (time - period) for e in events
                       if e.kind in (IMPACT_BAT, IMPACT_WALL)]
            closest = _step_distance(start, end, impacts, period, gravity, goal)
            if closest is None:
                skipped += 1
            else:
                counts += (closest < deltas) & ~inside
            inside = np.hypot(*(end[0] - goal)) < deltas
        start = restart
    return counts, skipped


def _aimed(rng):
    """A state that flies through (7, 3 + offset) 2 s later, offset in [-0.3, 0.3] m."""
    offset = rng.uniform(-0.3, 0.3)
    return BodyState.from_arrays(4.0, 6.0, rng.uniform(-3, 3), 1.5, 0.5 * (offset - 1.0),
                                 rng.uniform(-1, 1), rng.integers(0, 7))


def test_goal_passes_agree_with_an_independent_count_from_the_trajectory():
    world = WorldConfig()
    # A long physics period keeps the test short; the referee's rule does not depend on it.
    rig = SimulatedRig(world, seed=3, physics_period=0.02)
    rng = np.random.default_rng(5)
    period = rig.physics_period
    records, goal_events = [], []
    served_at = 0.0
    for _ in range(round(DURATION / period)):
        # The bat held low, out of the flights; each serve is replaced by a flight aimed at
        # the goal (the referee has just been reset by the serve), and taken off 4 s later.
        events = rig.step(world.bat.angle_min, 0.0)
        goal_events += [e for e in events if e.kind == GOAL_PASS]
        end = None
        if rig.object is not None:
            end = (rig.object.position[0].copy(), rig.object.velocity[0].copy())
        if any(e.kind == SERVE for e in events):
            rig.object = _aimed(rng)
            served_at = rig.time
        elif rig.object is not None and rig.time - served_at > 4.0:
            rig.remove_object()
        restart = None
        if rig.object is not None:
            restart = (rig.object.position[0].copy(), rig.object.velocity[0].copy())
        if any(e.kind == DRAIN for e in events):
            end = restart = None
        records.append((rig.time, events, end, restart))
    expected, skipped = _independent_count(world, records, period)
    print(f"passes {expected.tolist()}, serves {rig.serve_count}, steps skipped {skipped}")
    # The run must exercise the count: passes at some deltas, misses at others.
    assert expected[-1] >= 3 and expected[0] < expected[-1] and rig.serve_count >= 8
    assert skipped <= 2
    np.testing.assert_array_equal(rig.referee.passes, expected)
    by_delta = [sum(e.detail == f"delta={d:.2f}" for e in goal_events)
                for d in world.goal.deltas]
    np.testing.assert_array_equal(by_delta, rig.referee.passes)
