"""The plant: serves, drains, the referee's goal passes, common random numbers, the joint."""


import numpy as np
import pytest

from planar_batting_ros.core.config import GoalConfig, WorldConfig
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.referee import Referee
from planar_batting_ros.core.rig import DRAIN, SERVE, SimulatedRig
from planar_batting_ros.core.sampling import sample_serve
from planar_batting_ros.core.shapes import ShapeCatalog

WORLD = WorldConfig()
SIMULATOR = Simulator(WORLD, ShapeCatalog())


@pytest.mark.parametrize("seed", range(4))
def test_serves_are_clear_and_fill_the_serve_box(seed):
    """Every serve lies in the configured box (position, velocity, spin), clear of the walls and
    the bat at any of its angles, and the draws reach every side of the box: it is the serve
    distribution of DESIGN §3, not one of its boxes drawn in place of another."""
    rng = np.random.default_rng(seed)
    serve = WORLD.serve
    angle = rng.uniform(WORLD.bat.angle_min, WORLD.bat.angle_max)
    state = sample_serve(SIMULATOR, serve, 3000, angle, rng)
    assert SIMULATOR.gaps(state, angle).min() >= 0.0
    for name, values, (low, high) in zip("xy", state.position.T, (serve.x_range, serve.y_range)):
        drawn = f"serve {name} drawn in [{values.min():.3f}, {values.max():.3f}]"
        assert low <= values.min() and values.max() <= high, f"{drawn}, outside [{low}, {high}]"
        margin = 0.05 * (high - low)
        assert values.min() < low + margin and values.max() > high - margin, (
            f"{drawn}, not filling [{low}, {high}]")
    for values, bound in ((state.velocity, serve.speed_range),
                          (state.angular_velocity, serve.spin_range)):
        assert np.abs(values).max() <= bound and np.abs(values).max() > 0.95 * bound
    assert set(np.unique(state.shape)) == set(range(7))


def test_the_rigs_serves_lie_in_the_serve_box_for_every_seed():
    serve = WORLD.serve
    first = []
    for seed in range(40):
        rig = SimulatedRig(WORLD, seed=seed)
        rig.step(0.0)
        first.append(rig.object.as_matrix()[0])
    x, y, _, vx, vy, omega, _ = np.array(first).T
    for name, values, (low, high) in (("x", x, serve.x_range), ("y", y, serve.y_range)):
        assert np.all((low <= values) & (values <= high)), (
            f"first serves' {name} in [{values.min():.3f}, {values.max():.3f}], outside "
            f"[{low}, {high}]")
    assert np.abs(np.concatenate([vx, vy])).max() <= serve.speed_range
    assert np.abs(omega).max() <= serve.spin_range
    # Forty serves spread over the box, not bunched in a part of it.
    for values, (low, high) in ((x, serve.x_range), (y, serve.y_range)):
        assert values.min() < low + 0.25 * (high - low) and values.max() > high - 0.25 * (
            high - low)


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
