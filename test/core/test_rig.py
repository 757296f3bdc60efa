"""The plant: serves, drains, the referee's goal passes, common random numbers, the joint."""

import math

import numpy as np
import pytest

from planar_batting_ros.core.config import GoalConfig, WorldConfig
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.referee import Referee
from planar_batting_ros.core.rig import DRAIN, SERVE, SimulatedRig
from planar_batting_ros.core.sampling import sample_free_space, sample_serve
from planar_batting_ros.core.shapes import ShapeCatalog

WORLD = WorldConfig()
SIMULATOR = Simulator(WORLD, ShapeCatalog())


def test_serves_are_clear_and_inside_the_serve_box():
    rng = np.random.default_rng(0)
    for angle in (-math.pi / 6, 0.0, math.pi / 6):
        state = sample_serve(SIMULATOR, WORLD.serve, 3000, angle, rng)
        assert SIMULATOR.gaps(state, angle).min() >= 0.0
        x, y = state.position.T
        assert x.min() >= 1.0 and x.max() <= 7.0 and y.min() >= 3.0 and y.max() <= 7.0
        assert np.abs(state.velocity).max() <= 0.5 and np.abs(state.angular_velocity).max() <= 1
        assert set(np.unique(state.shape)) == set(range(7))


def test_free_space_prior_covers_the_table_clear_of_everything():
    state = sample_free_space(SIMULATOR, 5000, 0.2, np.random.default_rng(1))
    assert SIMULATOR.gaps(state, 0.2).min() >= 0.0
    assert state.position[:, 1].min() < -3.0 and state.position[:, 1].max() > 6.0


def test_referee_counts_each_entry_once_per_delta():
    referee = Referee(GoalConfig(center=(0.0, 0.0), deltas=(0.1, 0.2)))
    live = np.array([True])

    def step(closest, end):
        return referee.update(np.array([closest]), np.array([[end, 0.0]]), live)[0].tolist()

    assert step(0.15, 0.15) == [False, True]  # into the 0.2 disk only
    assert step(0.05, 0.05) == [True, False]  # into the 0.1 disk; still inside the 0.2 one
    assert step(0.05, 1.00) == [False, False]  # leaving counts nothing
    # Passing through within one step counts although both ends are outside.
    assert step(0.05, 1.00) == [True, True]
    assert referee.passes.tolist() == [2, 2]


def test_drain_then_serve_after_the_delay():
    rig = SimulatedRig(WORLD, seed=1)
    events = rig.step(0.0)
    assert [e.kind for e in events] == [SERVE] and rig.in_play
    rig.object.position[0] = (8.0, WORLD.drain_height + 1e-3)  # about to leave the table
    rig.object.velocity[0] = (0.0, -1.0)
    drained = [e for e in rig.step(0.0) if e.kind == DRAIN]
    assert len(drained) == 1 and not rig.in_play
    served_at = None
    while served_at is None:
        served_at = next((e.time for e in rig.step(0.0) if e.kind == SERVE), None)
    assert served_at == pytest.approx(drained[0].time + WORLD.serve.delay_after_drain, abs=0.006)


def test_noise_free_world_gets_the_same_serves():
    """Strategy A's world (no impact noise) is served exactly as the noisy one."""
    def serves(noise):
        rig = SimulatedRig(WORLD, seed=7, impact_noise=noise)
        rig.step(0.0)
        first = rig.object.as_matrix().copy()
        rig.remove_object()
        while not rig.in_play:
            rig.step(0.0)
        return first, rig.object.as_matrix()

    noisy, quiet = serves(True), serves(False)
    assert np.array_equal(noisy[0], quiet[0]) and np.array_equal(noisy[1], quiet[1])


def test_joint_held_beyond_a_limit_rests_exactly_on_it():
    rig = SimulatedRig(WORLD, seed=0)
    thetas = []
    for _ in range(400):
        rig.step(5.0, 0.0)
        thetas.append(rig.joint.theta)
    assert np.all(np.array(thetas[250:]) == WORLD.bat.angle_max)
    assert rig.joint.rate == 0.0
