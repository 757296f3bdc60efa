r"""Information gain (paper §V-A): the cyclic controller whose look-ahead converges the set most.

The candidates are the cyclic controllers of Eq. (10), ``theta(t) = A sin(omega (t - t0))``
from now (``t0``), omega in ``information_omegas`` (0.2, ..., 1.0 by default, DESIGN §6). For each
candidate the look-ahead

1. predicts the joint's motion: a :class:`JointFollower` (the world's joint model) from the
   measured joint state tracks the controller's (theta, theta_dot) setpoints;
2. takes the *best particle* as the hypothesised truth (one truth, not several: the paper plans
   on the most likely particle, and the filter's best is already the sharpest guess it has) and
   flies it with that bat in the world's simulator, with the world's impact noise (none for
   strategy A), from the planner's own seeded stream;
3. simulates the camera's readings of that truth every ``lookahead_frame_period`` (fewer frames
   than the camera's 50 Hz, to bound the cost: the entropies are then higher than the live
   filter's, alike for every candidate) and runs a copy of the filter on them (the same
   :class:`ParticleFilter`, its set and weights copied from the live one; no fresh particles
   are injected in the look-ahead, since the hypothesised truth is in the set);
4. records the entropy of Eq. (11), corrected (DESIGN §3): ``H = 1 + log 2 pi + log det S / 2``.

A set of more than ``max_hypotheses`` pose hypotheses (the filter's groups of one pose with
every shape) is first thinned to that many, drawn by their total weights (systematic, from the
planner's stream), each kept whole with its members' weights within it: the look-ahead costs
what the filter costs per particle, and at N = 2,000 five candidates took 11 s of a core in the
graph. A set of at most ``max_hypotheses`` (the paper's 200 particles: 28) is used as it is.

The chosen control is the candidate whose entropy reaches the lowest value over the look-ahead,
run until the time of that lowest value (at least ``min_information_time``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from planar_batting_ros.core.bat import JointFollower
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import EstimatorConfig, ParticleFilter, predict_together
from planar_batting_ros.core.joint_track import JointTrack, TracksPerBody
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.resampling import systematic_resample
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.planning.readings import camera_readings, fold_in

JOINT_PERIOD = 0.02  # [s] period of the predicted joint's setpoints


@dataclass
class InformationDecision:
    omega: float  # chosen angular frequency [rad/s]
    end_time: float  # run it until [s] (on the planner's clock)
    lowest_entropy: float  # [nat]
    times: np.ndarray  # (F,) look-ahead frame times [s]
    entropies: np.ndarray  # (C, F) entropy of each candidate at each frame [nat]


def cyclic_setpoint(amplitude: float, omega: float, start: float, t):
    """Eq. (10) from ``start``: (theta, theta_dot) = (A sin(omega s), A omega cos(omega s)),
    ``s = t - start`` [rad, rad/s]."""
    s = np.asarray(t, dtype=float) - start
    return amplitude * np.sin(omega * s), amplitude * omega * np.cos(omega * s)


def predicted_track(world: WorldConfig, joint_state, now: float, amplitude: float, omega: float,
                    duration: float) -> JointTrack:
    """The joint's predicted motion while it follows Eq. (10) from ``now`` for ``duration``."""
    joint = JointFollower(world.bat, *joint_state)
    track = JointTrack(horizon=math.inf)
    track.add(now, joint.theta, joint.rate)
    steps = math.ceil(duration / JOINT_PERIOD)
    for i in range(1, steps + 1):
        t = now + i * JOINT_PERIOD
        joint.step(*cyclic_setpoint(amplitude, omega, now, t), JOINT_PERIOD)
        track.add(t, joint.theta, joint.rate)
    return track


class InformationLookahead:
    """The look-ahead of §V-A with one filter copy, reused for every candidate."""

    def __init__(self, world: WorldConfig, estimator_config: EstimatorConfig,
                 simulator: Simulator, rng: np.random.Generator):
        self.world = world
        self.simulator = simulator
        self.rng = rng
        self.config = replace(estimator_config, initial_frames=0, max_injection=0.0)
        self._filters: dict[tuple[int, int], ParticleFilter] = {}

    def thinned(self, particles: BodyState, weights: np.ndarray, max_hypotheses: int):
        """(particles, weights) with at most ``max_hypotheses`` whole pose hypotheses (module
        docstring); the set itself when it has no more."""
        members = len(self.simulator.shapes)
        groups = len(particles) // members
        if groups <= max_hypotheses:
            return particles, weights
        w = np.asarray(weights, dtype=float)[:groups * members].reshape(groups, members)
        totals = w.sum(axis=1)
        kept = np.sort(systematic_resample(totals / totals.sum(), max_hypotheses, self.rng))
        rows = (kept[:, None] * members + np.arange(members)).ravel()
        within = w[kept] / np.maximum(w[kept].sum(axis=1, keepdims=True), 1e-300)
        return particles.take(rows), (within / max_hypotheses).ravel()

    def _fork(self, particles: BodyState, weights: np.ndarray, now: float,
              candidate: int) -> ParticleFilter:
        """Candidate ``candidate``'s filter copy (kept between decisions), set to the live
        set."""
        key = (len(particles), candidate)
        if key not in self._filters:
            self._filters[key] = ParticleFilter(
                replace(self.config, particle_count=len(particles)), self.world,
                self.simulator, self.rng)
        pf = self._filters[key]
        pf.particles = particles.copy()
        w = np.asarray(weights, dtype=float)
        pf.log_weights = np.log(np.maximum(w / w.sum(), 1e-300))
        pf.time = now
        pf.rejected_count = pf.dropped_count = 0
        pf.frames = 0
        # The look-ahead starts its recovery averages afresh (it injects nothing anyway).
        pf._recovery = [type(r)() for r in pf._recovery]
        return pf

    def decide(self, particles: BodyState, weights: np.ndarray, truth: BodyState,
               joint_state, now: float, omegas, amplitude: float, lookahead: float,
               frame_period: float, noise_stddev: float,
               min_time: float = 0.0, max_hypotheses: int | None = None
               ) -> InformationDecision:
        """Simulate each candidate (module docstring) and choose; arrays are not changed.

        The candidates run side by side: each frame, one simulator call moves every
        candidate's hypothesised truth with its own bat, and one moves every candidate's set
        (:func:`~planar_batting_ros.core.estimator.predict_together`); then each filter copy
        weighs its own readings."""
        if max_hypotheses is not None:
            particles, weights = self.thinned(particles, weights, max_hypotheses)
        frames = max(1, round(lookahead / frame_period))
        times = now + frame_period * np.arange(1, frames + 1)
        entropies = np.full((len(omegas), frames), np.inf)
        shapes = self.simulator.shapes
        tracks = [predicted_track(self.world, joint_state, now, amplitude, omega, lookahead)
                  for omega in omegas]
        filters = [self._fork(particles, weights, now, c) for c in range(len(omegas))]
        truths = BodyState.concatenate([truth] * len(omegas))
        truth_tracks = TracksPerBody(tracks, [len(truth)] * len(omegas))
        previous = now
        for f, t in enumerate(times):
            self.simulator.step_through(truths, truth_tracks, previous, t,
                                        self.config.max_prediction_step, self.rng, noise_stddev)
            predict_together(filters, float(t), tracks)
            previous = t
            in_play = self.simulator.in_play(truths)
            for c, (pf, track) in enumerate(zip(filters, tracks)):
                body = truths.take([c]) if in_play[c] else None
                readings = camera_readings(shapes, body, self.world,
                                           [self.rng] * len(self.world.cameras))
                belief = fold_in(pf, readings, float(t), track, predicted=True)
                if belief is not None:
                    entropies[c, f] = belief.entropy
        allowed = times - now >= min_time - 1e-9
        masked = np.where(allowed[None, :], entropies, np.inf)
        c, f = np.unravel_index(int(np.argmin(masked)), masked.shape)
        return InformationDecision(float(omegas[c]), float(times[f]), float(masked[c, f]),
                                   times, entropies)
