r"""A particle filter over the object's shape and pose (paper §IV, DESIGN §5).

Particles are 7-D states (x, y, phi, xdot, ydot, phidot, shape) in a
:class:`~planar_batting_ros.core.state.BodyState`. One camera reading at a time,
:meth:`ParticleFilter.update`:

1. *Physical update* (Eq. (8)): the world's own :class:`Simulator` moves every particle with the
   bat's measured motion between the last stamp and this one (flight, wall and bat impacts), in
   steps of at most ``max_prediction_step``. The impact noise of Eq. (6) is the process noise:
   between impacts flight is deterministic.
2. *Weighting* (Eq. (9)): the log-likelihood of the two noisy endpoints of the reading, with
   "not visible" and clipped endpoints modelled exactly and a small outlier floor
   (:func:`planar_batting_ros.core.camera.image_log_likelihood`, the likelihood of the
   particles' projected images), added to log weights.
3. *Summaries*: the best particle (highest weight *before* resampling), the weighted mean and the
   2x2 position covariance, the entropy of Eq. (11) corrected (DESIGN §3),

       H = 1 + log(2 pi) + 0.5 log det(Sigma + epsilon I),

   the shape posterior and the effective sample size.
4. *Resampling* (systematic by default) when the effective sample size falls below
   ``resample_threshold * N``, then:

   - *roughening*: Gaussian jitter scaled to the set's spread, ``roughening * spread * N^(-1/6)``
     per coordinate, with a floor per coordinate: flight is deterministic, so without it the set
     collapses onto copies of a few particles and the entropy "converges" for the wrong reason;
   - *shape switching*: each particle takes a random shape with ``shape_switch_probability``,
     keeping its pose. A shape's share is otherwise the Monte Carlo luck of its own particles'
     poses (after a bounce, whichever particle flew nearest the truth carries its shape up);
     a switched copy tries another shape with a pose the readings support, a cheap stand-in
     for shapes that share their pose hypotheses. The default 0.2 was chosen on the shape
     posterior's log score (``experiments/estimation.py``, seeds 100-119): at N = 2,000 0.002
     scored -3.3 bits against the uniform prior, 0.05 +0.09, 0.1 +0.29, 0.2 +0.13, 0.5 +0.06;
     at N = 200 0.1 -0.99, 0.2 -0.33, 0.5 -0.04;
   - *recovery* (augmented MCL): short- and long-term averages of the mean likelihood,
     ``w_fast`` and ``w_slow``; when ``w_fast`` falls well below ``w_slow`` (the set no longer
     explains the readings: after a drain and re-serve, or a kidnap), a fraction
     ``1 - w_fast / (recovery_ratio w_slow)`` (at most ``max_injection``) of the set is
     replaced by fresh particles drawn *consistent with the current reading*: on the ray of the
     silhouette's centre, at any range on the table, any shape, angle and a bounded velocity.
     The same draw seeds the first frames, where a uniform prior has no particle near the
     truth.

Bad data: a reading that is NaN, infinite, out of the screen's range or inverted is rejected and
counted (the particles are only predicted); a stamp not after the last one is dropped and
counted; a gap of any length is bridged by prediction; a missing frame is just a longer gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.camera import CameraReading
from planar_batting_ros.core.config import WorldConfig, require
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.moments import weighted_moments
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.resampling import (
    SCHEMES,
    normalized_weights,
)
from planar_batting_ros.core.roughening import roughen
from planar_batting_ros.core.sampling import draw_clear, sample_free_space
from planar_batting_ros.core.state import BodyState

# Largest error of the particles' images the likelihood accepts, per unit of endpoint noise.
# A bias d on both endpoints costs the true hypothesis d^2 / sigma^2 nats a frame on average,
# 4e-4 at this tolerance (where the error is largest, nearest the camera), and the bias is
# smooth in the pose, so it shifts neighbouring hypotheses alike. Each Newton step of the
# projection it saves is about 0.7 ms an update at N = 20,000.
IMAGE_TOLERANCE = 0.02
# Rounds of re-drawing a fresh particle's bearing and range until it is on the table; a
# reading whose rays barely cross the table leaves the rest to draw_clear's rejection.
ON_TABLE_ROUNDS = 20
# Regularises Sigma in Eq. (11) so a collapsed set gives a finite entropy [m^2].
ENTROPY_EPSILON = 1e-6


# Each numeric parameter: (description with units, lowest, highest allowed value). The node
# declares its ROS parameters from this table, so the descriptors and validate() agree.
PARAMETERS = {
    "particle_count": ("particles in the set", 10, 1_000_000),
    "process_noise_stddev": ("Eq. (6) impulse noise as process noise [N s]", 0.0, 1.0),
    "measurement_noise_stddev": ("endpoint noise in the likelihood [screen units]", 1e-6, 10.0),
    "likelihood_floor": ("weight of the outlier reading model", 0.0, 0.5),
    "resample_threshold": ("resample when ESS < threshold * N", 0.01, 1.0),
    "roughening": ("roughening jitter per unit of the set's spread * N^(-1/6)", 0.0, 10.0),
    "shape_switch_probability": ("chance per resampled particle of a random shape",
                                 0.0, 1.0),
    "recovery_slow_rate": ("alpha_slow of the long-term likelihood average", 1e-6, 1.0),
    "recovery_fast_rate": ("alpha_fast of the short-term likelihood average", 1e-6, 1.0),
    "recovery_ratio": ("inject fresh particles when w_fast < ratio * w_slow", 0.01, 1.0),
    "max_injection": ("largest fraction of the set drawn fresh in one update", 0.0, 1.0),
    "initial_injection": ("fraction drawn from the reading in the first frames", 0.0, 1.0),
    "initial_frames": ("frames that seed the set from the readings", 0, 10_000),
    "prior_speed": ("velocity components of fresh particles in [-s, s] [m/s]", 0.0, 20.0),
    "prior_spin": ("spins of fresh particles in [-w, w] [rad/s]", 0.0, 50.0),
    "max_prediction_step": ("longest physics step of the prediction [s]", 1e-3, 0.1),
    "random_seed": ("seed of the filter's draws; -1: from entropy", -1, 2**31 - 1),
}


@dataclass(frozen=True)
class EstimatorConfig:
    """The filter's parameters; defaults here, mirrored by ``config/estimator.yaml``."""

    particle_count: int = 2000
    # Eq. (6) sigma used as process noise at impacts [N s]; the world's by default.
    process_noise_stddev: float = 1e-4
    # Endpoint noise assumed by the likelihood [screen units]; the camera's by default.
    measurement_noise_stddev: float = 0.1
    likelihood_floor: float = 1e-3
    resample_threshold: float = 0.5  # resample when ESS < threshold * N
    resampling: str = "systematic"
    roughening: float = 0.2
    # Per-coordinate floors of the roughening jitter: x, y [m], phi [rad], vx, vy [m/s], omega.
    roughening_floor: tuple[float, ...] = (1e-3, 1e-3, 5e-3, 2e-3, 2e-3, 1e-2)
    shape_switch_probability: float = 0.2  # chosen on the log score: see the docstring
    recovery_slow_rate: float = 0.01  # alpha_slow of augmented MCL, per update
    recovery_fast_rate: float = 0.1  # alpha_fast
    # Inject only once w_fast < recovery_ratio * w_slow: single readings are noisy, and plain
    # augmented MCL (ratio 1) would inject after every unlucky frame.
    recovery_ratio: float = 0.5
    max_injection: float = 0.3  # largest fraction of the set replaced in one update
    initial_injection: float = 0.5  # fraction drawn from the reading in the first frames
    initial_frames: int = 10
    prior_speed: float = 1.0  # velocity components of fresh particles in [-s, s] [m/s]
    prior_spin: float = 2.0  # spins of fresh particles in [-w, w] [rad/s]
    max_prediction_step: float = 0.02  # [s]
    random_seed: int = -1  # -1: from entropy

    def validate(self) -> EstimatorConfig:
        for key, (_, low, high) in PARAMETERS.items():
            value = getattr(self, key)
            kind = int if isinstance(low, int) else float
            require(isinstance(value, (int, float)) and not isinstance(value, bool)
                     and (kind is float or isinstance(value, int)) and low <= value <= high,
                     key, f"{'an integer' if kind is int else 'a number'} in [{low}, {high}]",
                     value)
        require(self.resampling in SCHEMES, "resampling", f"one of {sorted(SCHEMES)}",
                 self.resampling)
        require(len(self.roughening_floor) == 6 and min(self.roughening_floor) >= 0,
                 "roughening_floor", "six values >= 0 (x, y, phi, vx, vy, omega)",
                 self.roughening_floor)
        require(self.recovery_slow_rate < self.recovery_fast_rate, "recovery_slow_rate",
                 "below recovery_fast_rate", self.recovery_slow_rate)
        return self


def gaussian_entropy(covariance: np.ndarray) -> float:
    """Eq. (11) corrected: entropy of a 2-D Gaussian, ``1 + log 2 pi + log det(S) / 2`` [nat]."""
    regularised = covariance + ENTROPY_EPSILON * np.eye(2)
    return float(1.0 + math.log(2.0 * math.pi) + 0.5 * math.log(np.linalg.det(regularised)))


@dataclass
class Belief:
    """What one update yields (the Belief message's content, ROS-free)."""

    stamp: float
    best: BodyState  # one body: the highest weight before resampling
    mean: np.ndarray  # (7,) weighted mean (x, y, phi, vx, vy, omega, most probable shape)
    position_covariance: np.ndarray  # (2, 2) [m^2]
    entropy: float  # Eq. (11) corrected [nat]
    shape_probability: np.ndarray  # (S,)
    effective_sample_size: float  # before resampling [particles]
    particle_count: int
    rejected_count: int  # readings rejected so far
    dropped_count: int  # out-of-order stamps dropped so far
    injected: int = 0  # particles drawn fresh in this update
    resampled: bool = False
    measured: bool = True  # False when this update only predicted


@dataclass
class _Recovery:
    slow: float = 0.0
    fast: float = 0.0
    frames: int = 0
    initialised: bool = field(default=False)


class ParticleFilter:
    """Shape and pose tracking of the batted object, one camera reading at a time."""

    def __init__(self, config: EstimatorConfig, world: WorldConfig, simulator: Simulator,
                 rng: np.random.Generator):
        self.config = config.validate()
        self.world = world
        self.simulator = simulator
        self.shapes = simulator.shapes
        self.rng = rng
        self.camera = _camera_with_noise(world, config.measurement_noise_stddev)
        self.projection_iterations = camera_model.newton_iterations(
            self.shapes, self.camera, world.table_box(),
            IMAGE_TOLERANCE * config.measurement_noise_stddev)
        self._resample = SCHEMES[config.resampling]
        self.particles: BodyState | None = None
        self.log_weights = np.zeros(0)  # normalised: their exponentials sum to one
        self.time: float | None = None
        self.rejected_count = 0
        self.dropped_count = 0
        self._recovery = _Recovery()

    # -- lifecycle --------------------------------------------------------------------------

    def initialize(self, stamp: float, bat_angle: float) -> None:
        """Particles uniform over the table's free space, all shapes, bounded velocities."""
        n = self.config.particle_count
        self.particles = sample_free_space(self.simulator, n, bat_angle, self.rng,
                                           self.config.prior_speed, self.config.prior_spin)
        self.log_weights = np.full(n, -math.log(n))
        self.time = stamp
        self._recovery = _Recovery()

    @property
    def weights(self) -> np.ndarray:
        return normalized_weights(self.log_weights)

    # -- one update -------------------------------------------------------------------------

    def update(self, reading: CameraReading | None, stamp: float, track: JointTrack
               ) -> Belief | None:
        """Fold in one camera reading taken at ``stamp`` [s]; ``None`` reading: predict only.

        Returns the belief after the update, or ``None`` when the stamp was dropped (not after
        the previous one).
        """
        if self.particles is None:
            self.initialize(stamp, track.state_at(stamp)[0])
        elif not np.isfinite(stamp) or stamp <= self.time:
            self.dropped_count += 1
            return None
        self._predict(stamp, track)
        valid = reading is not None and self._valid(reading)
        if reading is not None and not valid:
            self.rejected_count += 1
        if not valid:
            return self._summarise(stamp, measured=False)
        log_likelihood = self._log_likelihood(reading)
        if not np.isfinite(log_likelihood.max()):
            # Impossible under every particle (only without a likelihood floor): a reading
            # that would wipe the set out is treated as bad data.
            self.rejected_count += 1
            return self._summarise(stamp, measured=False)
        # Log weights are kept normalised, so one exponentiation gives the posterior weights
        # and the set's mean likelihood of the reading, sum_i w_i p(reading | i), with them.
        posterior = self.log_weights + log_likelihood
        top = posterior.max()
        weights = np.exp(posterior - top)
        total = weights.sum()
        log_evidence = top + math.log(total)
        injected = self._track_recovery(log_evidence)
        self.log_weights = posterior - log_evidence
        weights /= total
        belief = self._summarise(stamp, weights=weights)
        if injected or belief.effective_sample_size < self.config.resample_threshold * len(
                weights):
            self._resample_set(weights, injected, reading, track.state_at(stamp)[0])
            belief.resampled, belief.injected = True, injected
        return belief

    def _predict(self, stamp: float, track: JointTrack) -> None:
        self.simulator.step_through(self.particles, track, self.time, stamp,
                                    self.config.max_prediction_step, self.rng,
                                    self.config.process_noise_stddev)
        self.time = max(self.time, stamp)

    def _valid(self, reading: CameraReading) -> bool:
        w = self.camera.screen_half_width
        if not bool(reading.visible):
            return True
        a, b = float(reading.u_min), float(reading.u_max)
        return bool(np.isfinite(a) and np.isfinite(b) and -w <= a <= b <= w)

    def _log_likelihood(self, reading: CameraReading) -> np.ndarray:
        return camera_model.image_log_likelihood(self.shapes, self.particles, self.camera,
                                                 reading, self.config.likelihood_floor,
                                                 self.projection_iterations)

    # -- summaries --------------------------------------------------------------------------

    def _summarise(self, stamp: float, measured: bool = True, weights=None) -> Belief:
        weights = self.weights if weights is None else weights
        p = self.particles
        best = int(np.argmax(weights))
        moments, covariance, shape_probability, ess = weighted_moments(
            weights, p.position, p.angle, p.velocity, p.angular_velocity, p.shape,
            len(self.shapes))
        mean = np.append(moments, np.argmax(shape_probability))
        return Belief(stamp, p.take([best]), mean, covariance, gaussian_entropy(covariance),
                      shape_probability, ess, len(weights),
                      self.rejected_count, self.dropped_count, measured=measured)

    # -- resampling, roughening, recovery ---------------------------------------------------

    def _track_recovery(self, log_mean_likelihood: float) -> int:
        """Update the likelihood averages with the set's weighted mean likelihood of the reading
        (its log); return how many particles to draw fresh."""
        cfg, rec = self.config, self._recovery
        mean_likelihood = math.exp(log_mean_likelihood)
        rec.frames += 1
        if not rec.initialised:
            rec.slow = rec.fast = mean_likelihood
            rec.initialised = True
        rec.slow += cfg.recovery_slow_rate * (mean_likelihood - rec.slow)
        rec.fast += cfg.recovery_fast_rate * (mean_likelihood - rec.fast)
        fraction = 0.0
        if rec.slow > 0:
            fraction = min(cfg.max_injection,
                           max(0.0, 1.0 - rec.fast / (cfg.recovery_ratio * rec.slow)))
        if rec.frames <= cfg.initial_frames:
            fraction = max(fraction, cfg.initial_injection)
        return int(round(fraction * cfg.particle_count))

    def _resample_set(self, weights, injected: int, reading: CameraReading,
                      bat_angle: float) -> None:
        n = len(weights)
        kept = self.particles.take(self._resample(weights, n - injected, self.rng))
        self._roughen(kept)
        self._switch_shapes(kept, bat_angle)
        if injected:
            fresh = self.draw_from_reading(reading, injected, bat_angle)
            kept = BodyState(*(np.concatenate([getattr(kept, f), getattr(fresh, f)])
                               for f in ("position", "angle", "velocity", "angular_velocity",
                                         "shape")))
        self.particles = kept
        self.log_weights = np.full(n, -math.log(n))

    def _roughen(self, particles: BodyState) -> None:
        n = len(particles)
        if n < 2 or self.config.roughening == 0:
            return
        roughen(particles, self.config.roughening * n ** (-1.0 / 6.0),
                np.asarray(self.config.roughening_floor, dtype=float), self.rng)

    def _switch_shapes(self, particles: BodyState, bat_angle: float) -> None:
        switch = np.flatnonzero(self.rng.random(len(particles))
                                < self.config.shape_switch_probability)
        if not len(switch):
            return
        old = particles.shape[switch]
        particles.shape[switch] = self.rng.integers(0, len(self.shapes), len(switch))
        # A shape that does not fit where the old one was (against a wall or the bat) would
        # start inside it: such a particle keeps its shape.
        overlap = self.simulator.overlapping(particles.take(switch), bat_angle)
        particles.shape[switch[overlap]] = old[overlap]

    def draw_from_reading(self, reading: CameraReading, count: int, bat_angle: float
                          ) -> BodyState:
        """Fresh particles consistent with a reading: on the ray of its silhouette's centre.

        The bearing is the reading's centre plus its noise; the range is uniform over the
        stretch of that ray inside the table (the width fixes the range only poorly, with
        sigma on each endpoint); shape, angle and velocity come from the prior. A reading that
        shows nothing (not visible) gives draws from the whole free space.
        """
        cfg, cam = self.config, self.camera
        if not bool(reading.visible):
            return sample_free_space(self.simulator, count, bat_angle, self.rng,
                                     cfg.prior_speed, cfg.prior_spin)
        centre = 0.5 * (float(reading.u_min) + float(reading.u_max))
        spread = cam.noise_stddev / math.sqrt(2.0)
        box = self.world.table_box()
        shapes = len(self.shapes)

        def draw(n: int) -> BodyState:
            u, x = draw_on_rays(centre, spread, n, cam, box, self.rng)
            return BodyState.from_arrays(
                x, _ray_height(cam, u, x),
                self.rng.uniform(-math.pi, math.pi, n),
                self.rng.uniform(-cfg.prior_speed, cfg.prior_speed, n),
                self.rng.uniform(-cfg.prior_speed, cfg.prior_speed, n),
                self.rng.uniform(-cfg.prior_spin, cfg.prior_spin, n),
                self.rng.integers(0, shapes, n))

        return draw_clear(self.simulator, count, bat_angle, draw)


def draw_on_rays(centre: float, spread: float, count: int, camera, box,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Bearings and ranges of ``count`` points on the table seen near screen coordinate
    ``centre``: the bearing ``u ~ N(centre, spread)``, the range ``x`` uniform over the table's
    width, both re-drawn while the point ``(x, c_y + (x - c_x) u / f)`` is above or below the
    table (``box``: x_low, x_high, y_low, y_high), for at most ON_TABLE_ROUNDS rounds. So a
    bearing is weighted by the length of its ray's stretch on the table and the range is
    uniform along that stretch. (The uniform prior over the table's area would also weight
    each point by its distance from the camera; these draws only propose, and the readings
    that follow weigh them.) Only these two arrays go round the rejection: re-drawing whole
    states took a dozen rounds of seven.

    Returns ``(u, x)``, (count,) each [screen units, m].
    """
    x_lo, x_hi, y_lo, y_hi = box
    u, x = np.empty(count), np.empty(count)
    redo = np.arange(count)
    for _ in range(ON_TABLE_ROUNDS):
        u[redo] = centre + spread * rng.standard_normal(len(redo))
        x[redo] = rng.uniform(x_lo, x_hi, len(redo))
        y = _ray_height(camera, u[redo], x[redo])
        redo = redo[(y < y_lo) | (y > y_hi)]
        if not len(redo):
            break
    return u, x


def _ray_height(camera, u, x):
    """y at range x of the camera ray of screen coordinate u."""
    return camera.center[1] + (x - camera.center[0]) * u / camera.focal_length


def _camera_with_noise(world: WorldConfig, stddev: float):
    return replace(world.camera, noise_stddev=stddev)
