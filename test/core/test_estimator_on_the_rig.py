"""The particle filter on the rig, in lockstep: seeded serves under the swinging bat of the
open-loop strategies, a drain the filter is not told of and a re-serve, with the world's two
cameras. Accuracy is asserted against what a correct filter reaches there, with margins, in
units derived from the world (the cameras' resolution on the table), not copied from one
run's figures.

Four runs of 6.5 s at N = 700 (100 hypotheses): the first serve flies and meets the bat
(three of them within 3 s), is taken off the table at 3 s and a new object is served 2 s
later. Two more runs kidnap the object in flight (another served elsewhere at once), and four
short ones start with the whole set settled beside the object.
"""

import dataclasses
import math

import numpy as np
import pytest

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import EstimatorConfig
from planar_batting_ros.core.rig import IMPACT_BAT, SERVE
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.experiments.lockstep import run_lockstep

WORLD = WorldConfig()
SEEDS = (1, 2, 3, 4)
PARTICLES = 700
KIDNAP = 3.0  # [s] the first object leaves the table, unannounced
DURATION = KIDNAP + WORLD.serve.delay_after_drain + 1.5


def resolution(world: WorldConfig) -> float:
    """The coarsest of the cameras' single-reading resolutions across their lines of sight at
    the middle of the serve box [m]: endpoint noise times depth over focal length."""
    middle = np.array([np.mean(world.serve.x_range), np.mean(world.serve.y_range)])
    return max(camera.noise_stddev * float(np.dot(middle - camera.center, camera.axis))
               / camera.focal_length for camera in world.cameras)


RESOLUTION = resolution(WORLD)


def frame_table(run):
    """Per frame with an object in play: time, time since its serve, the error of the
    posterior mean's position [m], time since the last bat impact, the posterior on the true
    shape, and which serve it is (0: the first)."""
    serves = [e.time for e in run.events if e.kind == SERVE]
    bats = [e.time for e in run.events if e.kind == IMPACT_BAT]
    rows = []
    for frame in run.frames:
        if frame.truth is None or frame.belief is None:
            continue
        serve = max(k for k, t in enumerate(serves) if t <= frame.time + 1e-9)
        since_bat = min((frame.time - t for t in bats if t <= frame.time), default=math.inf)
        rows.append((frame.time, frame.time - serves[serve],
                     float(np.hypot(*(frame.belief.mean[:2] - frame.truth[:2]))), since_bat,
                     frame.belief.shape_probability[int(frame.truth[6])], serve))
    return np.array(rows)


@pytest.fixture(scope="module")
def runs():
    return {seed: run_lockstep(WORLD, EstimatorConfig(particle_count=PARTICLES), DURATION,
                               seed, kidnap_times=(KIDNAP,)) for seed in SEEDS}


@pytest.fixture(scope="module")
def tables(runs):
    return {seed: frame_table(run) for seed, run in runs.items()}


def test_every_run_serves_again_after_the_drain_and_meets_the_moving_bat(runs):
    serves = {seed: [e.time for e in run.events if e.kind == SERVE] for seed, run in runs.items()}
    assert all(len(times) == 2 for times in serves.values()), serves
    bats = [e for run in runs.values() for e in run.events if e.kind == IMPACT_BAT
            and e.time < KIDNAP]
    assert len(bats) >= 2


def test_a_served_object_in_flight_is_tracked_within_the_cameras_resolution(tables):
    """From 1 s after the serve to the drain, through flight, walls and the swinging bat: over
    all runs the median error is well within one reading's resolution, and in all runs but
    one (at N = 700 a set can settle a few resolutions off for a while) it is within one."""
    errors = {seed: table[(table[:, 5] == 0) & (table[:, 1] >= 1.0), 2]
              for seed, table in tables.items()}
    medians = {seed: round(float(np.median(e)), 4) for seed, e in errors.items()}
    pooled = float(np.median(np.concatenate(list(errors.values()))))
    assert pooled <= 0.5 * RESOLUTION, (
        f"median position error {pooled:.4f} m over all runs (per run {medians}); the cameras "
        f"resolve {RESOLUTION:.4f} m a reading")
    assert sum(m <= RESOLUTION for m in medians.values()) >= len(SEEDS) - 1, (
        f"median position errors per run {medians}; the cameras resolve {RESOLUTION:.4f} m")


def test_half_a_second_after_a_bat_impact_the_position_is_back_within_resolution(tables):
    error = np.concatenate([t[(t[:, 3] >= 0.4) & (t[:, 3] <= 0.6), 2] for t in tables.values()])
    assert len(error) >= 20
    assert np.median(error) <= RESOLUTION, (
        f"median error {np.median(error):.4f} m 0.4-0.6 s after bat impacts; the cameras "
        f"resolve {RESOLUTION:.4f} m a reading")


def test_the_shape_posterior_leans_to_the_true_shape_three_seconds_after_the_serve(runs, tables):
    """The posterior on the true shape, 3 s after the first serve, averaged over the serves,
    far above the prior's 1/7: the within-hypothesis weights carry the shapes' evidence from
    frame to frame."""
    at_three = [t[np.argmin(np.abs(t[:, 1] - 3.0) + 1e3 * t[:, 5]), 4] for t in tables.values()]
    prior = 1.0 / runs[SEEDS[0]].estimator.shape_count
    # (Two serves of four at 1.0 and two at 0.0 are a mean of 0.5 up to rounding.)
    assert np.mean(at_three) >= max(0.5, 3 * prior) - 1e-9, (
        f"posterior on the true shape 3 s after the serve: {np.round(at_three, 3)} (prior "
        f"{prior:.3f})")


def test_a_reserved_object_is_found_again_without_the_filter_being_told(tables):
    """The object is drained and a new one served 2 s later; 1-1.5 s after the re-serve every
    run has found it (its error within a few readings' resolution), and over all runs the
    median error is within one."""
    pooled = []
    for seed, table in tables.items():
        window = table[(table[:, 5] == 1) & (table[:, 1] >= 1.0) & (table[:, 1] <= 1.5), 2]
        assert len(window) >= 20
        assert np.median(window) <= 4 * RESOLUTION, (
            f"seed {seed}: 1-1.5 s after the re-serve the median error is "
            f"{np.median(window):.3f} m: the new object was not found")
        pooled.append(window)
    pooled = np.concatenate(pooled)
    assert np.median(pooled) <= RESOLUTION, (
        f"median error 1-1.5 s after a re-serve {np.median(pooled):.4f} m, over all runs")


def test_an_object_kidnapped_in_flight_is_found_again():
    """The object is taken off the table and, at once, another is served elsewhere (a serve
    delay of 0): the set no longer explains the readings, and 1-1.5 s later the filter holds
    the new object within a few readings' resolution."""
    world = dataclasses.replace(WORLD, serve=dataclasses.replace(WORLD.serve,
                                                                 delay_after_drain=0.0))
    kidnap = 2.0
    for seed in (5, 6):
        run = run_lockstep(world, EstimatorConfig(particle_count=PARTICLES), kidnap + 1.5, seed,
                           kidnap_times=(kidnap,))
        serves = [e for e in run.events if e.kind == SERVE]
        assert len(serves) == 2 and serves[1].time - kidnap < 0.01
        last = [f.truth for f in run.frames if f.time < kidnap and f.truth is not None][-1]
        jump = math.hypot(serves[1].x - last[0], serves[1].y - last[1])
        table = frame_table(run)
        window = table[(table[:, 5] == 1) & (table[:, 1] >= 1.0), 2]
        assert len(window) >= 20
        assert np.median(window) <= 4 * RESOLUTION, (
            f"seed {seed}: 1-1.5 s after the object jumped {jump:.2f} m the median error is "
            f"{np.median(window):.3f} m: it was not found again")


@pytest.mark.parametrize("seed", SEEDS)
def test_a_set_settled_off_the_object_finds_it_again(seed):
    """The whole set put a few readings' resolution beside the object in flight, with its
    velocity, right after the first frame (the first frames' seeding from the readings off, so
    nothing else is near): it flies beside the object and explains the readings equally poorly
    frame after frame, so the long-term likelihood average learns the poor fit and augmented
    MCL's ratio hardly falls. Its best particle's misfit still says the set is lost: 0.25-0.75 s
    later the filter holds the object within one reading's resolution."""
    offset = 3.0 * RESOLUTION * np.array([1.0, -1.0]) / math.sqrt(2.0)
    placed = []

    def settle_off(frame, pf):
        if placed or frame.truth is None:
            return
        row = frame.truth.copy()
        row[:2] += offset
        n, s = len(pf.particles), pf.shape_count
        pf.particles = BodyState.from_matrix(np.tile(row, (n, 1)))
        pf.particles.shape[:] = np.tile(np.arange(s), n // s)
        pf.log_weights = np.full(n, -math.log(n))
        placed.append(frame.time)

    config = EstimatorConfig(particle_count=PARTICLES, initial_injection=0.0)
    run = run_lockstep(WORLD, config, 1.0, seed, on_frame=settle_off)
    table = frame_table(run)
    since = table[:, 0] - placed[0]
    assert table[since > 0][0, 2] > 2.5 * RESOLUTION, "the set did not start off the object"
    window = table[(since >= 0.25) & (since <= 0.75), 2]
    assert len(window) >= 20
    assert np.median(window) <= RESOLUTION, (
        f"seed {seed}: 0.25-0.75 s after the set settled {np.hypot(*offset):.3f} m off the "
        f"object the median error is {np.median(window):.3f} m; the cameras resolve "
        f"{RESOLUTION:.4f} m a reading")
