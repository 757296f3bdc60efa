"""The simulator against analytic bounces and over long seeded random runs (DESIGN §3).

Analytic cases use a disk (radius 0.5, no offset between its polar origin and centre of mass),
for which every contact quantity has a closed form; the random runs use all seven shapes served
from the world's serve distribution and from faster throws, under sinusoidal bats.
"""

import dataclasses
import math

import numpy as np
import pytest

from planar_batting_ros.core import contact_geometry
from planar_batting_ros.core.bat import BatMotion
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.contact_geometry import CLEAR_GAP, PARALLEL_PAIRS
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.projection import two_contact_impulses
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState

WORLD = WorldConfig()
SHAPES = ShapeCatalog(density=WORLD.density)
RADIUS = 0.5
GAP_TOLERANCE = 1e-6  # deepest overlap allowed after any step [m]
LEFT, CEILING, RIGHT = -0.3, 8.0, 8.5


def simulator(**changes) -> Simulator:
    return Simulator(dataclasses.replace(WORLD, **changes), SHAPES)


def disk(x, y, vx=0.0, vy=0.0, w=0.0, phi=0.0) -> BodyState:
    return BodyState.from_arrays(x, y, phi, vx, vy, w, 0)


def run_to_first_impact(sim, state, bat, steps=400):
    """Step until the first impact; returns (impacts, velocity before the step, step index)."""
    for k in range(steps):
        before = state.copy()
        result = sim.step(state, bat, noise_stddev=0.0)
        if len(result.impacts):
            return result.impacts, before, k
    raise AssertionError("no impact")


def test_disk_dropped_on_the_resting_bat_bounces_with_minus_e_and_no_spin():
    sim = simulator()
    height = 1.3  # gap between the disk and the bat's face at the start [m]
    state = disk(4.0, RADIUS + height)
    T = 0.005
    impacts, before, k = run_to_first_impact(sim, state, BatMotion.hold(0.0, T))
    g = -WORLD.gravity[1]
    t_hit = math.sqrt(2 * height / g)
    # Time of flight to 1e-9 s: the root search refines the contact time, never samples it.
    assert k * T + impacts.time[0] == pytest.approx(t_hit, abs=1e-9)
    assert impacts.approach_speed[0] == pytest.approx(g * t_hit, rel=1e-9)
    # The state at the step's end has flown on from the bounce: undo that flight exactly.
    rest = T - impacts.time[0]
    vy_after = state.velocity[0, 1] + g * rest
    assert vy_after == pytest.approx(WORLD.restitution * g * t_hit, rel=1e-9)
    assert state.velocity[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert state.angular_velocity[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(impacts.point[0], [4.0, 0.0], atol=1e-9)


def test_disk_thrown_at_the_left_wall_bounces_with_minus_e_and_no_spin():
    # Gravity along -x turns the left wall into a floor for an exact drop.
    sim = simulator(gravity=(-1.0, 0.0))
    height = 0.8
    state = disk(LEFT + RADIUS + height, 4.0)
    T = 0.02
    impacts, _, k = run_to_first_impact(sim, state, BatMotion.hold(-0.5, T))
    t_hit = math.sqrt(2 * height)
    assert k * T + impacts.time[0] == pytest.approx(t_hit, abs=1e-9)
    assert impacts.feature[0] == sim.feature_names.index("left")
    vx_after = state.velocity[0, 0] + (T - impacts.time[0])
    assert vx_after == pytest.approx(WORLD.restitution * t_hit, rel=1e-9)
    assert state.velocity[0, 1] == 0.0 and state.angular_velocity[0] == pytest.approx(0, abs=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_frictionless_wall_keeps_tangential_velocity_and_spin(seed):
    rng = np.random.default_rng(seed)
    sim = simulator(friction=0.0, gravity=(0.0, 0.0))
    n = 200
    vx = -rng.uniform(0.5, 3.0, n)
    vy, w = rng.uniform(-2, 2, n), rng.uniform(-3, 3, n)
    state = BodyState.from_arrays(LEFT + RADIUS + rng.uniform(0.01, 0.2, n), 4.0, 0.0, vx, vy,
                                  w, 0)
    result = sim.step(state, BatMotion.hold(-0.5, 1.0), noise_stddev=0.0)
    assert len(result.impacts) == n
    np.testing.assert_allclose(state.velocity[:, 0], -WORLD.restitution * vx, rtol=1e-9)
    # The tabulated disk's support point lies within ~1e-12 m of the centre's normal line.
    np.testing.assert_allclose(state.velocity[:, 1], vy, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(state.angular_velocity, w, rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("seed", range(3))
def test_sticking_disk_reverses_its_contact_slip_by_tangential_restitution(seed):
    # Slow slip relative to the approach keeps the candidate impulse inside the friction cone.
    rng = np.random.default_rng(seed)
    sim = simulator(gravity=(0.0, 0.0))
    n = 200
    vx = -rng.uniform(1.0, 3.0, n)
    vy, w = rng.uniform(-0.1, 0.1, n), rng.uniform(-0.2, 0.2, n)
    state = BodyState.from_arrays(LEFT + RADIUS + 0.05, 4.0, 0.0, vx, vy, w, 0)
    slip_before = vy - RADIUS * w  # contact point at (-r, 0): its y-velocity is vy - r w
    sim.step(state, BatMotion.hold(-0.5, 0.1), noise_stddev=0.0)
    slip_after = state.velocity[:, 1] - RADIUS * state.angular_velocity
    np.testing.assert_allclose(slip_after, -WORLD.tangential_restitution * slip_before,
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(state.velocity[:, 0], -WORLD.restitution * vx, rtol=1e-9)


@pytest.mark.parametrize("rate", (0.2, 0.5, 1.0))
def test_bat_swung_upwards_launches_a_resting_disk(rate):
    sim = simulator(gravity=(0.0, 0.0))
    reach = 5.0
    state = disk(reach, RADIUS + 1e-12)
    T = 0.01
    result = sim.step(state, BatMotion(0.0, rate, rate * T, rate, T), noise_stddev=0.0)
    assert len(result.impacts) == 1 and result.impacts.time[0] == pytest.approx(0.0, abs=1e-9)
    # The bat's contact point moves normal to its face at rate * reach; the disk leaves with
    # (1 + e) times that and no spin (there is no slip to resist).
    assert state.velocity[0, 1] == pytest.approx((1 + WORLD.restitution) * rate * reach,
                                                 rel=1e-9)
    assert abs(state.velocity[0, 0]) < 1e-9
    assert abs(state.angular_velocity[0]) < 1e-9


def _serve(rng, n, fast=False):
    serve = WORLD.serve
    speed = 16.0 if fast else serve.speed_range
    return BodyState.from_arrays(rng.uniform(*serve.x_range, n), rng.uniform(*serve.y_range, n),
                                 rng.uniform(0, 2 * np.pi, n), rng.uniform(-speed, speed, n),
                                 rng.uniform(-speed, speed, n),
                                 rng.uniform(-serve.spin_range, serve.spin_range, n),
                                 rng.integers(0, len(SHAPES), n))


def sinusoid(omega, step, t, amplitude=np.pi / 6):
    """theta = A sin(omega t) over [t, t + step] as a BatMotion (exact endpoints and rates)."""
    a, w = amplitude, omega
    return BatMotion(a * np.sin(w * t), a * w * np.cos(w * t), a * np.sin(w * (t + step)),
                     a * w * np.cos(w * (t + step)), step)


def _check_no_penetration(sim, state, theta):
    live = sim.in_play(state)
    gaps = sim.gaps(state.take(live), theta)
    assert gaps.min(initial=np.inf) >= -GAP_TOLERANCE
    x = state.position[live, 0]
    y = state.position[live, 1]
    assert np.all((x > LEFT) & (x < RIGHT) & (y < CEILING))


@pytest.mark.parametrize("step, omega, fast, seed", [
    (0.005, 1.0, False, 0), (0.02, 0.6, False, 1), (0.02, 0.2, True, 2), (0.005, 0.8, True, 3)])
def test_no_tunnelling_or_penetration_over_long_random_runs(step, omega, fast, seed):
    T = step
    rng = np.random.default_rng(seed)
    sim = simulator()
    n = 250
    state = _serve(rng, n, fast)
    t = 0.0
    # Long enough for the served bodies to reach the bat, be batted, jam and drain.
    duration = 7.0 if T > 0.01 else 3.0
    impacts = 0
    while t < duration - 1e-9:
        bat = sinusoid(omega, T, t)
        result = sim.step(state, bat, rng)
        impacts += len(result.impacts)
        t += T
        _check_no_penetration(sim, state, bat.theta1)
    assert impacts > 50  # the run did exercise contacts
    assert np.all(np.isfinite(state.velocity))


def _drop_on_level_bat(sim, shape, rng):
    n = len(shape)
    # Along the bat, a body's width clear of its tip (off it they would roll off and drain).
    state = BodyState.from_arrays(rng.uniform(2, WORLD.bat.length - 1.0, n), 2.0,
                                  rng.uniform(0, 2 * np.pi, n), 0.0, 0.0, 0.0, shape)
    # 1 cm above the bat: a level one, since on a slope round bodies roll into the corner by the
    # joint.
    state.position[:, 1] += 0.01 - sim.gaps(state, 0.0)[:, sim.bat_feature]
    return state


def _mechanical_energy(state):
    mass, inertia = SHAPES.mass[state.shape], SHAPES.inertia[state.shape]
    return (0.5 * mass * (state.velocity ** 2).sum(1) + 0.5 * inertia * state.angular_velocity ** 2
            - mass * (state.position @ np.asarray(WORLD.gravity)))


def test_bodies_on_the_held_bat_settle_without_sinking():
    rng = np.random.default_rng(7)
    sim = simulator()
    shape = np.repeat(np.arange(len(SHAPES)), 10)
    state = _drop_on_level_bat(sim, shape, rng)
    start = _mechanical_energy(state)
    # Without impact noise: with it (5 cm/s per impact on 2 g) bodies never stop bouncing.
    for _ in range(800):
        sim.step(state, BatMotion.hold(0.0, 0.02), noise_stddev=0.0)
        gaps = sim.gaps(state, 0.0)[:, sim.bat_feature]
        assert gaps.min() >= -GAP_TOLERANCE  # never sinks
    # 16 s later nearly all bodies touch the bat (a rocking flat-sided body may hop a little,
    # and one that rocks its way along to the tip rolls off it and drains).
    live = sim.in_play(state)
    assert live.mean() >= 0.9
    assert np.mean(gaps[live] <= 1e-6) >= 0.9 and gaps[live].max() < 0.05
    # Disks come to rest. The other shapes rock on their curved sides like rigid pendulums
    # (that motion is almost lossless); they must not have gained energy.
    disks = shape == 0
    assert np.hypot(*state.velocity[disks].T).max() < 1e-6
    assert np.all(_mechanical_energy(state) <= start + 1e-12)


@pytest.mark.parametrize("seed", range(2))
def test_bouncing_among_fixed_walls_never_gains_energy(seed):
    rng = np.random.default_rng(seed)
    sim = simulator()
    n = 200
    state = _serve(rng, n)
    mass = SHAPES.mass[state.shape]
    inertia = SHAPES.inertia[state.shape]
    g = np.asarray(WORLD.gravity)

    def energy(s):
        return (0.5 * mass * (s.velocity ** 2).sum(1) + 0.5 * inertia * s.angular_velocity ** 2
                - mass * (s.position @ g))

    T = 0.02
    previous = energy(state)
    for _ in range(500):
        sim.step(state, BatMotion.hold(0.2, T), noise_stddev=0.0)
        now = energy(state)
        # The projection may lift a resting body by its overlap (at most g T^2 / 2).
        assert np.all(now <= previous + mass * 1e-9)
        previous = now


@pytest.mark.parametrize("seed", range(3))
def test_closest_approach_matches_dense_sampling(seed):
    rng = np.random.default_rng(seed)
    sim = simulator()
    n = 3000
    position = rng.uniform(-2, 2, (n, 2))
    velocity = rng.uniform(-5, 5, (n, 2))
    duration = rng.uniform(0.01, 2.0, n)
    target = np.array([0.3, -0.2])
    g = np.asarray(WORLD.gravity)

    def sample(s):
        path = (position[:, None, :] + velocity[:, None, :] * s[..., None]
                + 0.5 * g * s[..., None] ** 2)
        distance = np.linalg.norm(path - target, axis=2)
        return distance.min(axis=1), s[np.arange(n), distance.argmin(axis=1)]

    coarse, best = sample(np.linspace(0, 1, 2001)[None, :] * duration[:, None])
    # Then finely around the best coarse sample (two coarse spacings either side).
    width = duration / 1000
    fine = np.clip(best[:, None] + np.linspace(-1, 1, 2001)[None, :] * width[:, None], 0,
                   duration[:, None])
    sampled = np.minimum(coarse, sample(fine)[0])
    exact = sim.closest_approach(position, velocity, duration, target)
    assert np.all(exact <= sampled + 1e-12)
    np.testing.assert_allclose(exact, sampled, atol=1e-5)


def test_a_body_jammed_between_the_tip_and_the_right_wall_is_squeezed_out_cleanly():
    # The default bat (6.5) stops 2 m short of the right wall; a world file may make it reach.
    sim = simulator(bat=dataclasses.replace(WORLD.bat, length=8.0))
    T = 0.02
    rng = np.random.default_rng(11)
    results = []
    for shape in range(len(SHAPES)):
        # The tip at theta = -0.3 is at x = 7.64; the right wall at 8.5. A body resting on the
        # wall just above the tip, then the bat swings up at full speed and squeezes it.
        theta = -0.3
        width = SHAPES.min_width[shape]
        state = BodyState.from_arrays(RIGHT - width / 2, 8.0 * np.sin(theta) + 0.6,
                                      rng.uniform(0, 2 * np.pi), 0.0, -0.5, 0.0, shape)
        gaps = sim.gaps(state, theta)[0]
        state.position[0] += [gaps[2] - 0.01, max(0.02 - gaps[3], 0.0)]  # 1 cm off the wall
        t = 0.0
        while theta < 0.25:
            bat = BatMotion(theta, 1.0, theta + T, 1.0, T)
            before = state.position.copy()
            result = sim.step(state, bat, rng)
            results.append(result)
            theta += T
            t += T
            _check_no_penetration(sim, state, theta)
            # No jumps: the body moves no farther than its speed allows plus a small correction.
            assert np.hypot(*(state.position - before).T)[0] < 20.0 * T + 1e-3
    # Known limit: jammed pairs settle for the rest of the step, so at full bat speed the tip
    # (8 m/s, 16 cm per 20 ms step) sweeps centimetres into the body before the end-of-step
    # projection squeezes it out; bounded well below the sweep.
    assert max(r.max_correction for r in results) < 0.1
    assert sum(len(r.impacts) for r in results) > 0


def test_the_world_step_benchmark_runs_at_tiny_size():
    from planar_batting_ros.bench import world_step

    rows = world_step.run(sizes=(1, 4), step_lengths=(0.02,), settle=0.1, measure=0.04,
                          loop_bodies=2)
    assert [(r.bodies, r.step, r.loop_bodies) for r in rows] == [(1, 0.02, 1), (4, 0.02, 2)]
    assert all(r.vector_rate > 0 and r.loop_rate > 0 and np.isfinite(r.ratio) for r in rows)
    table = world_step.format_table(rows)
    assert len(table.splitlines()) == 4 and "ratio" in table


def test_distance_from_a_bat_end_matches_the_dense_outline():
    """The tip distance (a 1-D maximisation) is the signed distance to the true outline, for
    points outside and for shallow overlaps (the resting contacts at the bat's ends)."""
    sim = Simulator(WorldConfig(), ShapeCatalog())
    rng = np.random.default_rng(12)
    n = 600
    shape = rng.integers(0, len(sim.shapes), n)
    phi = rng.uniform(-np.pi, np.pi, n)
    p = rng.uniform(-2.0, 2.0, (n, 2))
    c, s = np.cos(phi), np.sin(phi)
    # A point at a chosen signed distance along the outward normal of a random boundary point.
    normal = rng.uniform(-np.pi, np.pi, n)
    local_normal = normal - phi
    wanted = rng.uniform(-0.04, 1.0, n)
    local = (sim.shapes.support_point(shape, local_normal)
             + wanted[:, None] * np.stack([np.cos(local_normal), np.sin(local_normal)], 1))
    q = p + np.stack([c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1]], 1)
    got, _ = sim.shapes.point_distance(q, p, phi, shape)
    # Along the normal, the nearest point of a convex outline is where we started.
    assert np.allclose(got, wanted, atol=2e-6)
    # And against brute force over the outline's 8192 vertices (whose spacing makes the
    # vertex distance too coarse within a few cm of the outline).
    nearest = np.sqrt(((sim.shapes.outlines[shape] - local[:, None, :]) ** 2).sum(-1)).min(1)
    far = wanted > 0.05
    assert np.allclose(got[far], nearest[far], atol=2e-6)


@pytest.mark.parametrize("per_body_bat", [False, True])
def test_the_broad_phase_keeps_every_pair_that_touches_within_the_step(per_body_bat):
    """Any (body, feature) pair whose exact gap reaches zero during a step is a candidate."""
    sim = simulator()
    rng = np.random.default_rng(21 + per_body_bat)
    n, T = 3000, 0.05
    state = BodyState.from_arrays(
        rng.uniform(-0.5, 9.0, n), rng.uniform(-4.0, 8.5, n), rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-8, 8, n), rng.uniform(-8, 8, n), rng.uniform(-10, 10, n),
        rng.integers(0, len(SHAPES), n))
    if per_body_bat:
        bat = BatMotion(rng.uniform(-0.5, 0.5, n), rng.uniform(-1, 1, n),
                        rng.uniform(-0.5, 0.5, n), rng.uniform(-1, 1, n), T)
    else:
        bat = BatMotion(-0.3, 1.0, -0.25, 1.0, T)
    body, feature = sim._candidates(state, bat)
    kept = set(zip(body.tolist(), feature.tolist()))
    touching = set()
    for s in np.linspace(0.0, T, 101):
        moved = state.copy()
        sim.fly(moved, s)
        theta = bat.angle(s)
        for one_angle in (np.unique(theta) if not per_body_bat else [None]):
            if one_angle is None:
                gaps = np.stack([sim.gaps(moved.take([i]), float(theta[i]))[0]
                                 for i in range(0, n, 7)])
                index = np.arange(0, n, 7)
            else:
                gaps, index = sim.gaps(moved, float(one_angle)), np.arange(n)
            live = moved.position[index, 1] >= WORLD.drain_height
            for i, f in zip(*np.nonzero((gaps <= 0.0) & live[:, None])):
                touching.add((int(index[i]), int(f)))
    assert touching, "the inputs should produce contacts"
    assert touching <= kept, sorted(touching - kept)[:5]


def test_gap_only_evaluations_are_lower_bounds_with_the_exact_sign():
    """The root search's cheap gaps (full=False) never exceed the exact ones, agree in sign,
    and are exact up to CLEAR_GAP, for bodies all round the bat's two ends."""
    sim = simulator()
    rng = np.random.default_rng(5)
    n = 4000
    theta = rng.uniform(-math.pi / 6, math.pi / 6)
    end = np.where(rng.random(n) < 0.5, 0.0, WORLD.bat.length)
    along, across = end + rng.uniform(-1.2, 1.2, n), rng.uniform(-1.0, 1.0, n)
    state = BodyState.from_arrays(
        along * math.cos(theta) - across * math.sin(theta),
        along * math.sin(theta) + across * math.cos(theta), rng.uniform(-np.pi, np.pi, n),
        0.0, 0.0, 0.0, rng.integers(0, len(SHAPES), n))
    body, feature = np.arange(n), np.full(n, sim.bat_feature)
    args = (state, np.zeros(n), body, feature, np.zeros(n), BatMotion.hold(theta, 1.0),
            sim._bat_side(state, theta))
    exact = sim._contact(*args).gap
    cheap = sim._contact(*args, full=False).gap
    assert np.all(cheap <= exact + 1e-12)
    assert np.array_equal(cheap > 0.0, exact > 0.0)
    near = exact <= CLEAR_GAP
    assert near.sum() > 100 and (cheap < exact - 1e-3).sum() > 100  # both cases are exercised
    assert np.allclose(cheap[near], exact[near], rtol=0.0, atol=1e-12)
    assert np.array_equal(sim.overlapping(state, theta), sim.gaps(state, theta).min(axis=1) < 0)


@pytest.mark.parametrize("seed", range(2))
def test_gaps_never_change_faster_than_the_closing_speed_bound(seed):
    """The contact search skips ahead by gap / closing speed, so the bound must hold: over a
    step, densely sampled, no pair's exact gap changes faster (spinning, thrown bodies of
    every shape near the walls and a swinging bat)."""
    sim = simulator()
    rng = np.random.default_rng(40 + seed)
    n, T = 400, 0.05
    theta = rng.uniform(-0.5, 0.5)
    along = np.where(rng.random(n) < 0.3, rng.uniform(7.0, 9.0, n), rng.uniform(-0.5, 8.0, n))
    across = rng.uniform(-1.0, 1.5, n)
    state = BodyState.from_arrays(
        along * math.cos(theta) - across * math.sin(theta),
        along * math.sin(theta) + across * math.cos(theta), rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-5, 5, n), rng.uniform(-5, 5, n), rng.uniform(-12, 12, n),
        rng.integers(0, len(SHAPES), n))
    bat = BatMotion(theta, 1.0, theta + 0.04, 0.6, T)
    features = sim.bat_feature + 1
    body, feature = np.repeat(np.arange(n), features), np.tile(np.arange(features), n)
    bound = sim._closing_speed(state, body, feature, bat).reshape(n, features)
    times = np.linspace(0.0, T, 201)
    gaps = []
    for s in times:
        moved = state.copy()
        sim.fly(moved, s)
        gaps.append(sim.gaps(moved, float(bat.angle(s))))
    gaps = np.stack(gaps)
    rates = np.abs(np.diff(gaps, axis=0)) / np.diff(times)[:, None, None]
    # Where the search relies on it: from a positive gap until the contact.
    clear = (gaps[:-1] >= 0.0) & (gaps[1:] >= 0.0) & (gaps.min(axis=0) < 0.5)
    assert clear.sum() > 20000 and (clear & (gaps[1:] < 0.01)).sum() > 100
    assert np.all(rates[clear] <= np.broadcast_to(bound, rates.shape)[clear] * (1 + 1e-9)
                  + 1e-9)


def _crowd_on_the_bat(sim, rng, n):
    """n bodies dropped over the whole length of the bat and stepped until most of them reach
    it, as the filter's set after a bounce; returns (state, step, time)."""
    x = rng.uniform(0.5, 7.5, n)
    state = BodyState.from_arrays(x, x * math.tan(0.35) + rng.uniform(0.6, 1.0, n),
                                  rng.uniform(0, 2 * np.pi, n), rng.uniform(-0.5, 0.5, n),
                                  rng.uniform(-0.5, 0.5, n), rng.uniform(-1, 1, n),
                                  rng.integers(0, len(SHAPES), n))
    step, t = 0.02, 0.0
    while t < 0.9:
        sim.step(state, sinusoid(0.6, step, t), noise_stddev=0.0)
        t += step
    return state, step, t


def _searched_pairs(sim, state, bat) -> int:
    """Pairs the step's first contact search takes at once: the broad phase's candidates whose
    gap can close within the step (the mid phase)."""
    body, feature = sim._candidates(state, bat)
    side = sim._bat_side(state, bat.theta0)
    gap = sim._contact(state, np.zeros(len(state)), body, feature, np.zeros(len(body)), bat,
                       side, full=False).gap
    return int(np.count_nonzero(
        gap <= sim._closing_speed(state, body, feature, bat) * bat.duration + 1e-6))


def test_a_large_set_steps_bit_for_bit_as_its_parts():
    """The narrow phase runs its pairs on all cores from PARALLEL_PAIRS on
    (core/parallel_rows.py); a body's step must not depend on that, nor on its company."""
    sim = simulator()
    n = 10000
    state, step, t = _crowd_on_the_bat(sim, np.random.default_rng(11), n)
    for _ in range(5):
        bat = sinusoid(0.6, step, t)
        parts = [state.take(rows) for rows in np.array_split(np.arange(n), 40)]
        # The whole set's search runs in parallel, each part's serially.
        assert _searched_pairs(sim, state, bat) >= PARALLEL_PAIRS
        assert max(len(sim._candidates(part, bat)[0]) for part in parts) < PARALLEL_PAIRS
        sim.step(state, bat, noise_stddev=0.0)
        for part in parts:
            sim.step(part, bat, noise_stddev=0.0)
        for field in ("position", "angle", "velocity", "angular_velocity"):
            np.testing.assert_array_equal(
                getattr(state, field), np.concatenate([getattr(p, field) for p in parts]))
        t += step


def test_a_pair_without_contact_reports_its_gap_at_the_steps_end():
    """The step's final projection skips the bodies whose pairs all ended clear, trusting the
    contact search's last sample of a pair without contact to be its gap at the step's end (a
    lower bound above CLEAR_GAP, exact below)."""
    sim = simulator()
    n = 3000
    state, step, t = _crowd_on_the_bat(sim, np.random.default_rng(12), n)
    ends, gaps, touching = [], [], 0
    for _ in range(15):
        bat = sinusoid(0.6, step, t)
        body, feature = sim._candidates(state, bat)
        side = sim._bat_side(state, bat.theta0)
        hit, _, end = contact_geometry.first_contacts(
            sim._geometry, sim._bodies(state, np.zeros(n), bat, side), body, feature,
            sim._sample_count(state, bat, body, feature),
            sim._closing_speed(state, body, feature, bat), bat.duration)
        assert np.all(end[np.isfinite(hit)] == -np.inf)
        touching += np.count_nonzero(np.isfinite(hit))
        free = np.isinf(hit)
        moved = state.copy()
        sim.fly(moved, bat.duration)
        ends.append(end[free])
        gaps.append(sim.gaps(moved, float(bat.angle(bat.duration)))[body[free], feature[free]])
        sim.step(state, bat, noise_stddev=0.0)
        t += step
    end, gap = np.concatenate(ends), np.concatenate(gaps)
    assert len(end) > 5000 and touching > 500
    assert np.all(end <= gap + 1e-12)
    close = gap < CLEAR_GAP
    assert close.sum() > 20
    np.testing.assert_allclose(end[close], gap[close], rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_the_jammed_two_contact_impulse_leaves_no_approach_and_never_pulls(seed):
    """The plastic two-contact impulse solves its LCP: afterwards neither contact approaches,
    neither impulse pulls (each along its normal, >= 0), and a contact that still separates
    took no impulse. The velocities after are computed here from the impulses, independently
    of the Delassus matrix the solver builds."""
    rng = np.random.default_rng(seed)
    n = 20000
    shape = rng.integers(0, len(SHAPES), n)
    mass, inertia = SHAPES.mass[shape], SHAPES.inertia[shape]
    velocity = rng.normal(0.0, 1.0, (n, 2))
    spin = rng.normal(0.0, 2.0, n)
    normals, offsets = [], []
    for _ in range(2):
        angle = rng.uniform(-np.pi, np.pi, n)
        normals.append(np.stack([np.cos(angle), np.sin(angle)], axis=1))
        offsets.append(rng.uniform(0.2, 0.75, n)[:, None] * -normals[-1]
                       + rng.normal(0.0, 0.2, (n, 2)))

    def normal_velocities(v, w):
        return [np.einsum("ij,ij->i", nk, v + w[:, None] * np.stack([-rk[:, 1], rk[:, 0]], 1))
                for nk, rk in zip(normals, offsets)]

    before = normal_velocities(velocity, spin)
    impulses = two_contact_impulses(*before, *normals, *offsets, mass, inertia)
    after_v, after_w = velocity.copy(), spin.copy()
    for impulse, offset in zip(impulses, offsets):
        after_v += impulse / mass[:, None]
        after_w += (offset[:, 0] * impulse[:, 1] - offset[:, 1] * impulse[:, 0]) / inertia
    after = normal_velocities(after_v, after_w)
    scale = 1e-9 * (1.0 + np.abs(before[0]) + np.abs(before[1]))
    assert min(np.mean(b < 0) for b in before) > 0.3  # most cases approach at a contact
    for impulse, normal, w in zip(impulses, normals, after):
        size = np.einsum("ij,ij->i", impulse, normal)
        assert np.allclose(impulse, size[:, None] * normal, rtol=0, atol=1e-15)
        assert size.min() >= 0.0, "an impulse pulls"
        assert np.all(w >= -scale), f"a contact still approaches at {w.min():.3g} m/s"
        assert np.all(size * w <= scale * np.abs(size) + 1e-18), (
            "an impulse at a contact that separates afterwards")


def _single_impact_distances(before, after, impact_time, duration, times, target):
    """Distances (B, M) to ``target`` of B bodies' centres of mass at ``times`` (B, M) [s] in a
    step that held one impact each at ``impact_time`` (B,): flight from the state before up to
    the impact, and flight back from the state after it since."""
    g = np.asarray(WORLD.gravity)

    def flight(state, s):
        return (state.position[:, None, :] + state.velocity[:, None, :] * s[..., None]
                + 0.5 * g * s[..., None] ** 2)

    path = np.where((times <= impact_time[:, None])[..., None], flight(before, times),
                    flight(after, times - duration))
    return np.linalg.norm(path - target, axis=2)


@pytest.mark.parametrize("seed", range(3))
def test_the_closest_approach_of_a_body_in_contact_is_that_of_its_bounced_path(seed):
    """Bodies of every shape thrown at the walls and at the swinging bat: for each body with
    one impact in the step, the closest approach to the target the step reports equals a dense
    sampling of its path (flight to the impact, then the flight that leaves it), not of the
    flight it would have flown through the feature."""
    rng = np.random.default_rng(seed)
    sim = simulator(impulse_noise_stddev=0.0)
    T, n = 0.1, 300
    shape = rng.integers(0, len(SHAPES), n)
    radius = SHAPES.radius[shape]
    # Left wall, right wall, ceiling and the bat, each approached at 1-3 m/s from 0-10 cm off.
    kind = rng.integers(0, 4, n)
    gap = rng.uniform(0.0, 0.1, n) + radius
    speed = rng.uniform(1.0, 3.0, n)
    along = rng.uniform(1.0, 6.0, n)
    theta = 0.3
    bat_normal = np.array([-math.sin(theta), math.cos(theta)])
    x = np.select([kind == 0, kind == 1, kind == 2], [LEFT + gap, RIGHT - gap, along + 1.0],
                  along * math.cos(theta) + gap * bat_normal[0])
    y = np.select([kind == 0, kind == 1, kind == 2], [along + 1.0, along + 1.0, CEILING - gap],
                  along * math.sin(theta) + gap * bat_normal[1])
    vx = np.select([kind == 0, kind == 1, kind == 2], [-speed, speed, 0.0],
                   -speed * bat_normal[0]) + rng.normal(0, 0.3, n)
    vy = np.select([kind == 0, kind == 1, kind == 2], [0.0, 0.0, speed],
                   -speed * bat_normal[1]) + rng.normal(0, 0.3, n)
    state = BodyState.from_arrays(x, y, rng.uniform(-np.pi, np.pi, n), vx, vy,
                                  rng.normal(0, 1, n), shape)
    keep = ~sim.overlapping(state, theta)
    state = state.take(keep)
    before = state.copy()
    # The target: the point each impact throws its body towards, a different one per run.
    target = np.array([[0.6, 4.0], [7.8, 4.0], [4.0, 7.2], [3.0, 2.5]])[seed % 4]
    bat = BatMotion(theta, 1.0, theta + T, 1.0, T)  # swinging up into its bodies
    result = sim.step(state, bat, None, noise_stddev=0.0, target=target)
    counts = np.bincount(result.impacts.body, minlength=len(state))
    single = np.flatnonzero(counts == 1)
    assert len(single) > 0.5 * len(state)
    order = np.argsort(result.impacts.body)
    hit = result.impacts.time[order][np.searchsorted(result.impacts.body[order], single)]
    ends = before.take(single), state.take(single)
    coarse_times = np.linspace(0.0, T, 2001)[None, :] * np.ones((len(single), 1))
    coarse_times = np.concatenate([coarse_times, hit[:, None]], axis=1)
    coarse = _single_impact_distances(*ends, hit, T, coarse_times, target)
    best = coarse_times[np.arange(len(single)), coarse.argmin(axis=1)]
    # Then finely around the best coarse sample (two coarse spacings either side).
    fine_times = np.clip(best[:, None] + np.linspace(-1, 1, 2001)[None, :] * T / 1000, 0, T)
    sampled = np.minimum(coarse.min(axis=1),
                         _single_impact_distances(*ends, hit, T, fine_times, target).min(axis=1))
    error = result.closest_distance[single] - sampled
    assert error.max() <= 1e-9 and error.min() > -1e-6, (
        f"{np.sum(np.abs(error) > 1e-6)} of {len(single)} bodies that hit something report a "
        f"closest approach off their bounced path's, by {error.min():.3g} to {error.max():.3g} m")


def test_a_bat_per_body_must_have_one_motion_per_body():
    """The compiled step reads each body's bat by its index without checking it: a motion
    count that is neither one nor the bodies' is refused before it reads past the end."""
    sim = simulator()
    state = BodyState.from_arrays([2.0, 3.0, 4.0], 0.3, 0.0, 0.0, -1.0, 0.0, 0)
    bat = BatMotion(np.zeros(2), np.ones(2), np.full(2, 0.02), np.ones(2), 0.02)
    with pytest.raises(ValueError, match="3 motions, got 2"):
        sim.step(state, bat, noise_stddev=0.0)


@pytest.mark.parametrize("seed", range(4))
def test_a_body_with_a_non_finite_state_is_named_before_any_step(seed):
    """A NaN or infinity in any of the six coordinates of any body, near the bat or in open
    flight, is refused with the first such body's index, and no body moves: the compiled step
    would carry it on silently."""
    rng = np.random.default_rng(seed)
    sim, n = simulator(), 12
    near_the_bat = rng.random(n) < 0.5
    x = np.where(near_the_bat, rng.uniform(1.0, 5.0, n), rng.uniform(2.0, 6.0, n))
    y = np.where(near_the_bat, rng.uniform(0.3, 0.5, n), rng.uniform(4.0, 6.0, n))
    state = BodyState.from_arrays(x, y, rng.uniform(-3, 3, n), rng.normal(0, 1, n),
                                  rng.normal(0, 1, n), rng.normal(0, 1, n),
                                  rng.integers(len(SHAPES), size=n))
    bad = np.sort(rng.choice(n, size=rng.integers(1, 4), replace=False))
    matrix = state.as_matrix()
    matrix[bad, rng.integers(6, size=len(bad))] = rng.choice([np.nan, np.inf, -np.inf],
                                                             size=len(bad))
    state, before = BodyState.from_matrix(matrix), BodyState.from_matrix(matrix)
    with pytest.raises(ValueError, match=rf"body {bad[0]} of {n} has a non-finite state"):
        sim.step(state, BatMotion.hold(0.0, 0.005), noise_stddev=0.0)
    np.testing.assert_array_equal(state.as_matrix(), before.as_matrix())
