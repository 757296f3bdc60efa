"""The filter's move step: the window's likelihood the long way, the Metropolis-Hastings
choice it drives, and the impacts that cut a member's window short."""

import contextlib
import math

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core import estimator as estimator_module
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import EstimatorConfig, ParticleFilter
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.resample_move import (
    OLDER_FRAME_GAP,
    WINDOW_FRAMES,
    FrameWindow,
    moved_frames,
    moved_steps,
    search_turns,
    searched_per_shape,
    walk_fits,
    window_log_likelihood,
)
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState

WORLD = WorldConfig()
SHAPES = ShapeCatalog(density=WORLD.density)
SIMULATOR = Simulator(WORLD, SHAPES)
FRAME = 1.0 / WORLD.cameras[0].rate
FLOOR = EstimatorConfig().likelihood_floor
ITERATIONS = [camera_model.NEWTON_ITERATIONS] * len(WORLD.cameras)


def flight_frames(truth: BodyState, frames: int, rng, start=1.0):
    """A window of ``frames`` noisy readings of ``truth`` in free flight from ``start``, and
    the truth at the last frame's stamp."""
    window, body = FrameWindow(WORLD.cameras), truth.copy()
    for f in range(frames):
        if f:
            SIMULATOR.fly(body, FRAME)
        window.add(start + f * FRAME, [camera_model.observe(
            *(v[0] for v in camera_model.project(SHAPES, body, camera)), camera, rng)
            for camera in WORLD.cameras])
    return window, body


def window_likelihood_the_long_way(window, members, now, exponent_now, flying_since, frames):
    """Each member flown back to each frame's stamp with the simulator, each on-screen reading
    weighed with the camera model, frame by frame."""
    total = np.zeros(len(members))
    for f in range(max(0, len(window) - frames), len(window)):
        stamp = window.stamps[f]
        weight = exponent_now if stamp == now else 1.0
        bodies = members.copy()
        SIMULATOR.fly(bodies, stamp - now)
        for c, camera in enumerate(WORLD.cameras):
            if not window.used[f, c]:
                continue
            a, b = window.readings[f, c, :2]
            log_l = camera_model.image_log_likelihood(
                SHAPES, bodies, camera, camera_model.CameraReading(True, a, b), FLOOR,
                ITERATIONS[c])
            total += np.where(stamp >= flying_since, weight * log_l, 0.0)
    return total


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**16), frames=st.integers(1, WINDOW_FRAMES),
       exponent_now=st.floats(0.05, 1.0))
def test_the_window_likelihood_is_each_frames_likelihood_of_the_member_flown_back(
        seed, frames, exponent_now):
    rng = np.random.default_rng(seed)
    truth = BodyState.from_arrays([rng.uniform(2.0, 5.0)], [rng.uniform(3.0, 6.0)],
                                  rng.uniform(-math.pi, math.pi), [rng.uniform(-0.5, 0.5)],
                                  [rng.uniform(-0.5, 0.5)], rng.uniform(-2, 2),
                                  [rng.integers(len(SHAPES))])
    window, now_truth = flight_frames(truth, WINDOW_FRAMES, rng)
    now = float(window.stamps[-1])
    n = 40
    members = BodyState.from_matrix(np.tile(now_truth.as_matrix(), (n, 1)))
    members.position += rng.normal(0, 0.01, (n, 2))
    members.velocity += rng.normal(0, 0.02, (n, 2))
    members.angle += rng.normal(0, 0.2, n)
    members.angular_velocity += rng.normal(0, 0.5, n)
    members.shape[:] = rng.integers(len(SHAPES), size=n)
    # Some members had an impact inside the window: their earlier frames do not count.
    flying_since = np.where(rng.random(n) < 0.3, window.stamps[rng.integers(len(window), size=n)],
                            -np.inf)
    rows = np.sort(rng.choice(n, size=n // 2, replace=False))
    fast = window_log_likelihood(window, SHAPES, ITERATIONS, FLOOR, now, exponent_now,
                                 SIMULATOR.gravity, frames, rows, members.position,
                                 members.velocity, (members.angle, members.angular_velocity),
                                 members.shape, flying_since)
    slow = window_likelihood_the_long_way(window, members, now, exponent_now, flying_since,
                                          frames)[rows]
    assert np.allclose(fast, slow, rtol=1e-9, atol=1e-7), np.abs(fast - slow).max()


def test_clipped_and_missing_readings_are_left_out_of_the_window():
    window = FrameWindow(WORLD.cameras)
    w = WORLD.cameras[0].screen_half_width
    window.add(0.0, [camera_model.CameraReading(True, -w, 0.1), None])
    window.add(0.02, [camera_model.CameraReading(True, -0.1, 0.1),
                      camera_model.CameraReading(False, np.nan, np.nan)])
    assert window.used.tolist() == [[False, False], [True, False]]
    for k in range(WINDOW_FRAMES + 3):
        window.add(0.04 + 0.02 * k, [None, None])
    assert len(window) == WINDOW_FRAMES
    assert moved_frames(10_000, 1_000) == 10 and moved_frames(10_000, 5_000) == 2
    assert moved_frames(10_000, 20_000) == 0
    # Steps as the budget allows, at least one whenever the move weighs a frame.
    assert moved_steps(10_000, 86, 10, 3) == 3 and moved_steps(10_000, 860, 10, 3) == 1
    assert moved_steps(10_000, 400, 10, 3) == 2 and moved_steps(10_000, 8_000, 1, 3) == 1
    # The spin's walk after them: N = 200's 196 members fit, N = 2,000's 286 of a shape not.
    assert walk_fits(10_000, 196, 10, 10, 1) and not walk_fits(10_000, 286, 10, 10, 1)
    assert walk_fits(10_000, 286, 10, 0, 1) and not walk_fits(10_000, 196, 10, 10, 3)


def test_the_older_frames_are_those_that_left_the_window_one_per_gap():
    window = FrameWindow(WORLD.cameras, older_gap=OLDER_FRAME_GAP)
    readings = [camera_model.CameraReading(True, -0.1, 0.1)] * len(WORLD.cameras)
    stamps = 0.5 + FRAME * np.arange(200)
    for stamp in stamps:
        window.add(stamp, readings)
    older = window.older
    assert np.array_equal(window.stamps, stamps[-WINDOW_FRAMES:])
    assert len(older) == WINDOW_FRAMES and older.stamps[-1] < window.stamps[0]
    assert np.all(np.diff(older.stamps) >= OLDER_FRAME_GAP - 1e-9)
    # Each is the first frame to leave the window once the gap had passed since the last.
    assert np.all(np.diff(older.stamps) < OLDER_FRAME_GAP + FRAME - 1e-9)
    assert older.used.all() and np.allclose(older.readings[:, :, :2], [-0.1, 0.1])
    window.clear()
    assert len(window) == 0 and len(older) == 0


# An ellipse in free flight: its angle matters and repeats every half turn.
ELLIPSE = SHAPES.names.index("ellipse_0.75x0.33")
ELLIPSE_IN_FLIGHT = BodyState.from_arrays([4.0], [5.0], 0.4, [0.2], [1.0], 0.6, [ELLIPSE])


def filter_watching(truth: BodyState, frames: int, config: EstimatorConfig, rng,
                    pf: ParticleFilter | None = None, start: float = 1.0):
    """A filter (``pf``, else a new one) whose window (and its older frames) has taken
    ``frames`` noisy frames of ``truth``'s free flight from ``start`` [s]; (filter, the truth
    at the last frame)."""
    if pf is None:
        pf = ParticleFilter(config, WORLD, SIMULATOR, rng)
        pf.initialize(start - 0.1, 0.0)
    body = truth.copy()
    for f in range(frames):
        stamp = start + f * FRAME
        if f:
            SIMULATOR.fly(body, FRAME)
        pf.time = stamp
        pf._window.add(stamp, [camera_model.observe(*(v[0] for v in camera_model.project(
            SHAPES, body, camera)), camera, rng) for camera in WORLD.cameras])
    return pf, body


def members_spun_wrong_on_a_long_flight(spin_off: float, walk: float, moves: int = 10,
                                        older: bool = True):
    """200 members of an ellipse on its flight of 2.2 s but for their spin, each off the
    truth's by ``spin_off`` [rad/s] (a shape collapsed onto one member: no jitter, no spread),
    moved ``moves`` times (as after that many resamplings) with the spin's walk ``walk``
    [rad/s], the window's older frames weighed or (``older`` False) dropped. Returns each
    member's spin less the truth's."""
    rng = np.random.default_rng(5)
    truth = ELLIPSE_IN_FLIGHT
    pf, body = filter_watching(truth, 110, EstimatorConfig(particle_count=200, spin_walk=walk),
                               rng)
    if not older:
        pf._window.older.clear()
    kept = BodyState.from_matrix(np.tile(body.as_matrix(), (200, 1)))
    kept.angular_velocity += spin_off
    for _ in range(moves):
        drawn = (kept.angle.copy(), kept.angular_velocity.copy())
        pf._move(kept, drawn, np.full(len(kept), -np.inf), np.ones(len(SHAPES), bool), 1.0)
    assert np.array_equal(kept.position, np.tile(body.position, (200, 1)))
    return kept.angular_velocity - body.angular_velocity[0]


def test_the_spins_walk_finds_a_collapsed_shapes_true_spin_and_stays_there():
    """A shape collapsed onto one member keeps its spin: no jitter, and every donor's is zero.
    The walk brings it from 0.8 rad/s off to the flight's; members at the true spin stay
    nearer it with the older frames weighed than with the window alone."""
    assert np.allclose(members_spun_wrong_on_a_long_flight(0.8, walk=0.0), 0.8, atol=1e-12)
    found = np.abs(members_spun_wrong_on_a_long_flight(0.8, walk=0.3))
    assert np.median(found) < 0.25, np.median(found)
    held, alone = (np.sqrt(np.mean(members_spun_wrong_on_a_long_flight(
        0.0, walk=0.3, older=older) ** 2)) for older in (True, False))
    assert held < 0.6 * alone, (held, alone)


def members_jittered_about_a_flight(steps: int, count: int = 700, drawn_off: float = 0.0):
    """A filter whose window holds 10 frames of an ellipse's flight, and ``count`` members on
    that flight but for their angle and spin, drawn ``drawn_off`` times the jitter's spread
    off the truth's and jittered: (filter, members, (angle, spin) as drawn, the members as
    jittered, the truth's (angle, spin))."""
    rng = np.random.default_rng(3)
    truth = BodyState.from_arrays([3.5], [5.0], 0.4, [0.3], [-0.2], 1.5, [ELLIPSE])
    # Without the spin's walk: these are the first step's and the donors' tests.
    pf, body = filter_watching(truth, WINDOW_FRAMES, EstimatorConfig(
        particle_count=count, move_steps=steps, spin_walk=0.0), rng)
    kept = BodyState.from_matrix(np.tile(body.as_matrix(), (count, 1)))
    true_turn = (kept.angle.copy(), kept.angular_velocity.copy())
    kept.angle += drawn_off * rng.normal(0, 0.15, count)
    kept.angular_velocity += drawn_off * rng.normal(0, 1.0, count)
    drawn = (kept.angle.copy(), kept.angular_velocity.copy())
    kept.angle += rng.normal(0, 0.15, count)
    kept.angular_velocity += rng.normal(0, 1.0, count)
    return pf, kept, drawn, kept.copy(), true_turn


def off_the_truth(turn, drawn):
    """rms angle of the members ``turn`` off the truth's ``drawn`` over the window [rad]."""
    tau = -np.arange(WINDOW_FRAMES) * FRAME
    return np.sqrt(np.mean((turn.angle[:, None] + turn.angular_velocity[:, None] * tau
                            - (drawn[0][:, None] + drawn[1][:, None] * tau)) ** 2))


def test_a_move_keeps_the_jitter_the_recent_frames_agree_with():
    """The move's first step sends the far jitters back and keeps most of the near ones
    (over 10 frames of two cameras a jitter of a quarter of the spread costs a few nats)."""
    pf, kept, drawn, before, _ = members_jittered_about_a_flight(steps=1)
    jitter = np.hypot(kept.angle - drawn[0], 0.1 * (kept.angular_velocity - drawn[1]))
    pf._move(kept, drawn, np.full(len(kept), -np.inf), np.ones(len(SHAPES), bool), 1.0)
    stayed = kept.angle == before.angle
    back = kept.angle == drawn[0]
    assert np.all(stayed | back)
    near, far = jitter < np.quantile(jitter, 0.25), jitter > np.quantile(jitter, 0.75)
    assert stayed[near].mean() > 0.45 and stayed[far].mean() < 0.2, (
        stayed[near].mean(), stayed[far].mean())
    assert off_the_truth(kept, drawn) < 0.7 * off_the_truth(before, drawn)
    assert np.array_equal(kept.position, before.position)  # the centres stay where they were


def test_further_steps_of_the_move_bring_the_members_nearer_the_flight_they_see():
    """Steps after the first propose each member another member's jitter with a random sign.
    Members drawn off the true angle track (as a small set's are) and jittered: from the same
    first step, two more bring them nearer it, the centres where they were."""
    moved = {}
    for steps in (1, 3):  # 200 members: the budget allows the three steps
        pf, kept, drawn, before, truth = members_jittered_about_a_flight(steps, count=200,
                                                                         drawn_off=1.0)
        pf._move(kept, drawn, np.full(len(kept), -np.inf), np.ones(len(SHAPES), bool), 1.0)
        assert np.array_equal(kept.position, before.position)
        moved[steps] = off_the_truth(kept, truth)
    assert moved[3] < 0.85 * moved[1], moved


# A target over (angle, spin) known exactly, periodic in the angle, and the search's two
# proposal likelihoods, deliberately not the target's own parts (as the window's frames are
# not): TOY = (mode angle, mode spin, angle concentration, spin spread, spin's lean on angle).
TOY = (2.0, 1.0, 4.0, 0.4, 0.8)
TOY_PERIOD = 2 * math.pi


def toy_log_likelihood(rows, angle, spin, frames):
    mode, spin_mode, kappa, spread, lean = TOY
    if frames == "newest":
        return 1.5 * np.cos(angle - mode)
    if frames == "spread":
        return -0.5 * ((spin - spin_mode) / 0.7) ** 2
    return kappa * np.cos(angle - mode) - 0.5 * (
        (spin - spin_mode - lean * np.sin(angle - mode)) / spread) ** 2


def toy_draws(count, rng):
    """``count`` exact draws of the toy target, each angle given a random number of whole
    turns."""
    mode, spin_mode, kappa, spread, lean = TOY
    angle = rng.vonmises(mode, kappa, count)
    spin = spin_mode + lean * np.sin(angle - mode) + spread * rng.standard_normal(count)
    return angle + TOY_PERIOD * rng.integers(-2, 3, count), spin


def toy_summary(angle, spin):
    offset = angle - TOY[0]
    return np.array([np.mean(np.cos(offset)), np.mean(np.sin(offset)), np.mean(spin),
                     np.std(spin), np.mean(np.sin(offset) * spin)])


def test_the_search_keeps_the_target_it_samples_and_the_turns_it_made():
    """An independence Metropolis-Hastings step leaves its target as it was: members drawn
    from the target are still distributed as the target after the search, though most of
    them moved. Drop the proposal's densities from the acceptance and the spins narrow to
    the proposal's liking (their spread by 18 of these standard errors, about the standard
    error of a difference of two such summaries, 1.2-1.7 times it)."""
    rng = np.random.default_rng(11)
    count = 40_000
    angle, spin = toy_draws(count, rng)
    new_angle, new_spin = search_turns(toy_log_likelihood, np.arange(count), angle, spin,
                                       np.full(count, TOY_PERIOD), 6.0, rng)
    moved = new_spin != spin
    assert 0.3 < moved.mean() < 0.95, moved.mean()
    standard_errors = np.array([0.003, 0.004, 0.004, 0.003, 0.004])
    difference = toy_summary(new_angle, new_spin) - toy_summary(*toy_draws(count, rng))
    assert np.all(np.abs(difference) < 5 * standard_errors), difference / standard_errors
    # Whole turns are the member's own: only the angle within the period is proposed.
    assert np.array_equal(np.floor(new_angle / TOY_PERIOD), np.floor(angle / TOY_PERIOD))


def test_the_search_takes_members_far_from_the_target_into_it_in_one_step():
    """Every member 2 rad and 3 rad/s off the mode, 45 nats below it: one step takes nearly
    all of them into the target's bulk (the move's jitter only walks there); spins past the
    grid, which the proposal never gives, are never left."""
    rng = np.random.default_rng(12)
    count = 2000
    angle, spin = np.full(count, TOY[0] + 2.0), np.full(count, TOY[1] - 3.0)
    spin[:100] = 7.0  # past the grid of [-6, 6]
    new_angle, new_spin = search_turns(toy_log_likelihood, np.arange(count), angle, spin,
                                       np.full(count, TOY_PERIOD), 6.0, rng)
    gained = (toy_log_likelihood(None, new_angle, new_spin, "target")
              - toy_log_likelihood(None, angle, spin, "target"))
    assert np.mean(gained[100:] > 30) > 0.95, np.mean(gained[100:] > 30)
    assert np.all(new_spin[:100] == 7.0) and np.all(new_angle[:100] == angle[:100])


def members_turned_wrong_on_a_flight(search_members: int, since_impact: float = np.inf):
    """200 members of an ellipse on a window's flight, all 1.2 rad and 1.5 rad/s off the
    truth (a small set that lost the true shape's angle and spin), their last impact
    ``since_impact`` [s] before the newest frame; the filter's search run once on them.
    Returns each member's angle off the truth's (modulo the ellipse's period) and spin off."""
    rng = np.random.default_rng(6)
    truth = ELLIPSE_IN_FLIGHT
    # A budget with room for every member the test asks for.
    pf, body = filter_watching(truth, WINDOW_FRAMES, EstimatorConfig(
        particle_count=200, search_members=search_members, move_budget=10_000_000), rng)
    kept = BodyState.from_matrix(np.tile(body.as_matrix(), (200, 1)))
    kept.angle += 1.2
    kept.angular_velocity -= 1.5
    pf._search(kept, np.full(len(kept), pf.time - since_impact), 1.0)
    assert np.array_equal(kept.position, np.tile(body.position, (200, 1)))
    period = SHAPES.symmetry_period[ELLIPSE]
    off = np.mod(kept.angle - body.angle[0] + period / 2, period) - period / 2
    return off, kept.angular_velocity - body.angular_velocity[0]


def test_the_search_finds_a_lost_shapes_angle_from_the_frames():
    """The members the search is given, 1.2 rad off, all leave for an angle drawn from the
    newest frame of two cameras, most of them within a few of its cells of the truth. Their
    spins are drawn near uniformly: over the window's 0.18 s the spin's peak is narrower
    than the grid's cells of 0.5 rad/s and stands 2 nats above a plateau (every frame but the
    newest at the likelihood's floor), so the frames after the search pick the spin.
    Members whose last impact is in the window are left to the jitter."""
    angle_off, spin_off = members_turned_wrong_on_a_flight(search_members=200)
    assert np.all(np.abs(angle_off - 1.2) > 1e-9)
    assert np.median(np.abs(angle_off)) < 0.25 and np.mean(np.abs(angle_off) < 0.1) > 0.25, (
        np.quantile(np.abs(angle_off), [0.25, 0.5, 0.75]))
    angle_off, spin_off = members_turned_wrong_on_a_flight(200, since_impact=0.1)
    assert np.allclose(angle_off, 1.2) and np.allclose(spin_off, -1.5)


@contextlib.contextmanager
def searches_noted(note):
    """Within it, each search of any filter calls ``note(members)`` before it runs."""
    def search(log_likelihood, members, *args):
        note(members)
        return search_turns(log_likelihood, members, *args)

    estimator_module.search_turns, saved = search, estimator_module.search_turns
    try:
        yield
    finally:
        estimator_module.search_turns = saved


def searched_member_frames(config: EstimatorConfig) -> tuple[int, int]:
    """(members searched, member-frames weighed) by one search of ``config``'s filter on 2.2 s
    of an ellipse's flight (the window and its older frames full), every member settled and
    every shape with as many members as the set has poses."""
    rng = np.random.default_rng(8)
    truth = ELLIPSE_IN_FLIGHT
    pf, body = filter_watching(truth, 110, config, rng)
    kept = BodyState.from_matrix(np.tile(body.as_matrix(), (pf.pose_count * len(SHAPES), 1)))
    kept.shape[:] = np.tile(np.arange(len(SHAPES)), pf.pose_count)
    weighed, searched = [], []
    weigh = pf._weigh_window

    def counted(window, frames, applied, rows, *state):
        weighed.append(len(rows) * frames)
        return weigh(window, frames, applied, rows, *state)

    pf._weigh_window = counted
    with searches_noted(lambda members: searched.append(len(members))):
        pf._search(kept, np.full(len(kept), -np.inf), 1.0)
    return sum(searched), sum(weighed)


@settings(max_examples=6, deadline=None)
@given(particles=st.sampled_from([70, 200, 350, 700, 1400]),
       budget=st.sampled_from([2_000, 10_000, 40_000]), most=st.integers(1, 12))
@example(particles=70, budget=40_000, most=11)  # more room than the shapes have members
@example(particles=200, budget=10_000, most=4)  # the default
def test_the_search_weighs_within_what_the_moves_budget_leaves(particles, budget, most):
    """A search takes up to ``search_members`` of each shape (of those the shape has), as many
    as fit in the member-frames the move's budget leaves after a move of the whole set over
    the window, and weighs no more than those: a set below 1,000 searches at the default
    budget, a set of 2,000 does not, however long the run has gone."""
    config = EstimatorConfig(particle_count=particles, move_budget=budget,
                             search_members=most)
    set_size = particles // len(SHAPES) * len(SHAPES)
    per_shape = searched_per_shape(budget, set_size, len(SHAPES), most)
    members, member_frames = searched_member_frames(config)
    # A shape has as many members as the set has poses.
    assert members == min(per_shape, particles // len(SHAPES)) * len(SHAPES)
    assert member_frames <= max(budget - set_size * WINDOW_FRAMES, 0)
    assert searched_per_shape(10_000, 196, len(SHAPES), 4) == 4
    assert searched_per_shape(10_000, 1995, len(SHAPES), 4) == 0


def test_a_set_put_in_from_outside_is_searched_afresh():
    """A look-ahead forks its filter copy from the live set at each decision, at the live
    set's time, which can be before the frames the copy searched at the last decision: a set
    put in has no past, and the copy searches it at its next resampling as a live set is."""
    rng = np.random.default_rng(9)
    truth = ELLIPSE_IN_FLIGHT
    config = EstimatorConfig(particle_count=200)
    pf, body = filter_watching(truth, WINDOW_FRAMES, config, rng, start=2.0)
    searched = []
    with searches_noted(lambda members: searched.append(pf.time)):
        for start in (2.0, 1.0):  # the second fork at an earlier time
            kept = BodyState.from_matrix(np.tile(body.as_matrix(), (pf.pose_count, 1)))
            kept.shape[:] = np.tile(np.arange(len(SHAPES)), pf.pose_count // len(SHAPES))
            if start < 2.0:
                pf.particles = kept.copy()
                filter_watching(truth, WINDOW_FRAMES, config, rng, pf=pf, start=start)
            pf._search(kept, np.full(len(kept), -np.inf), 1.0)
    assert searched == [2.0 + (WINDOW_FRAMES - 1) * FRAME, 1.0 + (WINDOW_FRAMES - 1) * FRAME]


def test_predicting_through_an_impact_marks_only_the_particles_struck():
    pf = ParticleFilter(EstimatorConfig(particle_count=len(SHAPES) * 2), WORLD, SIMULATOR,
                        np.random.default_rng(0))
    track = JointTrack()
    for k in range(400):
        track.add(0.005 * k, 0.0, 0.0)
    pf.initialize(0.0, 0.0)
    left = WORLD.walls[0].start[0]
    s = len(SHAPES)
    # One pose flies into the left wall within the frame, the other in the open.
    pf.particles = BodyState.from_arrays(np.r_[np.full(s, left + 0.45), np.full(s, 4.0)],
                                         5.0, 0.0, np.r_[np.full(s, -3.0), np.full(s, 0.2)],
                                         0.0, 0.0, np.tile(np.arange(s), 2))
    pf.update([None] * len(WORLD.cameras), 0.1, track)
    struck = pf._flying_since == 0.1
    assert struck[:s].all() and not struck[s:].any()
