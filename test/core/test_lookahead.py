"""The information look-ahead's thinning of a large set: whole pose hypotheses, drawn by weight;
a set of the paper's size is used as it is. Its candidates' sets, predicted in one simulator
call, move as each would alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import (
    SHARED_COORDINATES,
    EstimatorConfig,
    ParticleFilter,
    predict_together,
)
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.experiments.lockstep import sinusoid
from planar_batting_ros.planning.information import InformationLookahead
from planar_batting_ros.planning.planner import PlannerConfig

WORLD = WorldConfig()
SIMULATOR = Simulator(WORLD, ShapeCatalog(density=WORLD.density))
MEMBERS = len(SIMULATOR.shapes)


def grouped_set(groups: int, rng: np.random.Generator):
    """A set laid out as the filter's: hypothesis g's member k (shape k) at row g * 7 + k, the
    members sharing position and velocity, each with its own angle and spin; random weights,
    one hypothesis holding 60 % of them."""
    x, y = rng.uniform(1.0, 6.0, groups), rng.uniform(2.0, 8.0, groups)
    vx, vy = rng.normal(0.0, 1.0, (2, groups))
    rows = groups * MEMBERS
    state = BodyState.from_arrays(np.repeat(x, MEMBERS), np.repeat(y, MEMBERS),
                                  rng.uniform(-np.pi, np.pi, rows), np.repeat(vx, MEMBERS),
                                  np.repeat(vy, MEMBERS), rng.normal(0.0, 1.0, rows),
                                  np.tile(np.arange(MEMBERS), groups))
    w = rng.uniform(0.1, 1.0, (groups, MEMBERS))
    w[1:] *= 0.4 / w[1:].sum()
    w[0] *= 0.6 / w[0].sum()
    return state, w.ravel()


def lookahead(seed=0):
    return InformationLookahead(WORLD, EstimatorConfig(), SIMULATOR, np.random.default_rng(seed))


def test_a_large_set_is_thinned_to_whole_hypotheses_by_weight():
    particles, weights = grouped_set(286, np.random.default_rng(1))
    cap = PlannerConfig().lookahead_hypotheses
    thin, thin_w = lookahead().thinned(particles, weights, cap)
    assert len(thin) == cap * MEMBERS and thin_w.sum() == pytest.approx(1.0)
    blocks = thin.as_matrix().reshape(cap, MEMBERS, -1)
    # Whole hypotheses: every shape once, the shared coordinates shared.
    assert np.all(thin.shape.reshape(cap, MEMBERS) == np.arange(MEMBERS))
    for c in SHARED_COORDINATES:
        assert np.all(blocks[:, :, c] == blocks[:, :1, c])
    # Each kept block is one of the set's, with its members' weights in their proportions.
    full = particles.as_matrix().reshape(286, MEMBERS, -1)
    w = weights.reshape(286, MEMBERS)
    for block, block_w in zip(blocks, thin_w.reshape(cap, MEMBERS)):
        g = int(np.flatnonzero(np.all(full[:, 0, :2] == block[0, :2], axis=1))[0])
        np.testing.assert_array_equal(full[g], block)
        np.testing.assert_allclose(block_w / block_w.sum(), w[g] / w[g].sum())
    # Drawn by weight: the hypothesis of 60 % keeps 60 % (one draw is 1 / cap).
    heavy = np.all(blocks[:, 0, :2] == full[0, 0, :2], axis=1)
    assert abs(thin_w.reshape(cap, MEMBERS)[heavy].sum() - 0.6) <= 1.0 / cap


def test_a_set_of_the_papers_size_is_used_as_it_is():
    particles, weights = grouped_set(200 // MEMBERS, np.random.default_rng(2))
    ahead = lookahead()
    before = ahead.rng.bit_generator.state
    thin, thin_w = ahead.thinned(particles, weights, PlannerConfig().lookahead_hypotheses)
    assert thin is particles and thin_w is weights
    assert ahead.rng.bit_generator.state == before  # no draw: the decisions are unchanged


def swinging_bat(omega: float, seconds: float) -> JointTrack:
    """The measured track of the joint swinging A sin(omega t) over its whole range."""
    command = sinusoid(WORLD.bat.angle_max, omega)
    track = JointTrack(horizon=math.inf)
    for k in range(round(seconds / 0.005) + 1):
        track.add(0.005 * k, *command(0.005 * k))
    return track


def test_sets_predicted_together_move_exactly_as_each_would_alone():
    """The look-ahead moves one filter copy per candidate bat in one simulator call
    (predict_together): without impact noise every set must end where its own prediction takes
    it, bit for bit, through bat and wall impacts with each set's bat swinging differently.
    A bat handed to the wrong set's bodies, or the sets stacked in one order and split in
    another, moves them elsewhere."""
    rng = np.random.default_rng(5)
    bat = WORLD.bat
    tracks = [swinging_bat(omega, 2.0) for omega in (0.0, 1.5, 4.0)]
    config = EstimatorConfig(particle_count=70, process_noise_stddev=0.0)
    alone, together = [], []
    for c in range(len(tracks)):
        # Bodies falling onto the bat's reach and towards the side walls.
        n = config.particle_count
        start = BodyState.from_arrays(
            rng.uniform(1.0, 0.9 * bat.length, n), rng.uniform(0.3, 2.0, n),
            rng.uniform(-np.pi, np.pi, n), rng.normal(0.0, 2.0, n), rng.normal(-1.0, 1.0, n),
            rng.normal(0.0, 2.0, n), np.arange(n) % MEMBERS)
        for runs in (alone, together):
            pf = ParticleFilter(config, WORLD, SIMULATOR, np.random.default_rng(c))
            pf.initialize(0.0, 0.0)
            pf.particles = start.copy()
            runs.append(pf)
    impacts = 0
    for t in np.arange(1, 41) * 0.04:
        for pf, track in zip(alone, tracks):
            pf.update([None] * len(WORLD.cameras), float(t), track)
        before = BodyState.concatenate([pf.particles for pf in together]).velocity.copy()
        predict_together(together, float(t), tracks)
        for pf, track in zip(together, tracks):
            pf.update([None] * len(WORLD.cameras), float(t), track, predicted=True)
        after = BodyState.concatenate([pf.particles for pf in together]).velocity
        impacts += int(np.sum(np.abs(after - before - np.asarray(WORLD.gravity) * 0.04) > 1e-9))
    assert impacts > 20, "too few impacts to test"
    for mine, theirs in zip(together, alone):
        np.testing.assert_array_equal(mine.particles.as_matrix(), theirs.particles.as_matrix())
        assert mine.time == theirs.time
