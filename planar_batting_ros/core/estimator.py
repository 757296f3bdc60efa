r"""A particle filter over the object's shape and pose (paper §IV, DESIGN §5).

Particles are 7-D states (x, y, phi, xdot, ydot, phidot, shape) in a
:class:`~planar_batting_ros.core.state.BodyState`, arranged in *pose hypotheses*: each
hypothesis is one pose (x, y, phi and their rates) weighed with every shape of the catalog, so
the set holds ``G = particle_count // S`` hypotheses of ``S`` particles, particle ``g S + k``
having shape ``k`` (a Rao-Blackwellised shape); the members share the centre of mass's position
and velocity, and each has an angle and spin of its own. In flight a hypothesis's members'
centres of mass fly alike (the flight does not depend on the shape), so their weights differ
only by how well each outline explains the silhouettes: the shape posterior is a paired
comparison on the same tracks, not the Monte Carlo luck of poses drawn independently for each
shape (which made the posterior carried by particle counts overconfident and wrong). At impacts
the members part, as their outlines touch differently. One update,
:meth:`ParticleFilter.update`, folds in the readings of every camera taken at one stamp:

1. *Physical update* (Eq. (8)): the world's own :class:`Simulator` moves every particle with the
   bat's measured motion between the last stamp and this one (flight, wall and bat impacts), in
   steps of at most ``max_prediction_step``. The impact noise of Eq. (6) is the process noise:
   between impacts flight is deterministic.
2. *Weighting* (Eq. (9)): for each camera's reading, the log-likelihood of its two noisy
   endpoints under that camera's model (its pose, focal length and noise; "not visible" and
   clipped endpoints modelled exactly, with a small outlier floor,
   :func:`planar_batting_ros.core.camera.image_log_likelihood`). Readings of several cameras
   at one instant are independent given the state: their log-likelihoods add.
3. *Summaries*: the best particle (highest weight *before* resampling), the weighted mean and the
   2x2 position covariance, the entropy of Eq. (11) corrected (DESIGN §3),

       H = 1 + log(2 pi) + 0.5 log det(Sigma + epsilon I),

   the shape posterior (each shape's total weight) and the effective sample size.
4. *Resampling* of hypotheses (systematic by default) when their effective number, from the
   hypotheses' total weights ``W_g``, falls below ``resample_threshold * G``. The drawn
   hypotheses keep their shared centre of mass and velocity; each shape's members are drawn
   afresh, by their own weights among that shape's members, and every member then weighs its
   shape's posterior ``P_k``, which resampling leaves exactly as it was. A drawn member's
   angle and spin stay with its own pose as often as both draws allow and go to another drawn
   pose otherwise (:func:`_pair_members`). Drawn with their hypotheses, as they were before,
   a shape's members lived or died by the weight of the other shapes' members beside them: a
   shape whose silhouette needs the angle and the spin both right (an elongated or a
   three-fold one) lost its good ones to the disk's and egg's, which fit at any angle. On
   seeds 0-79 (160 serves, N = 2,000) the rounded triangle was named (0.9) 3 s after the serve
   in 2 of its 28 serves (13 now), all shapes in 66 % (78 % now). Pairing every member with a
   pose at random did as well there, but on the paper's world, whose set is a metre wide, it
   parted the angles from the poses they fit: claims of 0.9 on the true shape fell from 100 %
   to 67 %. A moved member's angle and spin meet a centre of mass and velocity they were not
   weighed with (after a bat impact, the velocity another angle's bounce gave). Moving whole
   members instead (each keeping its own centre of mass) made claims of 0.9 right 93 % of the
   time against 87 % (seeds 0-159) but named 3 points fewer, and a set put 0.23 m off the
   object found it again more slowly (0.11 m off half a second later on one seed of
   ``test_estimator_on_the_rig``): a shape's members then no longer follow the centres of
   mass that the other shapes found. Then:

   - *roughening* (:mod:`~planar_batting_ros.core.roughening`): Gaussian jitter shaped like the
     set's weighted 6-D covariance, with bandwidths falling with the G hypotheses
     (:meth:`ParticleFilter._roughen`) and a floor per coordinate, one draw per hypothesis (its
     members stay together): flight is deterministic, so without it the set collapses onto
     copies of a few hypotheses and the entropy "converges" for the wrong reason. Each member's
     angle and spin are jittered with its own shape's spread
     (:meth:`ParticleFilter._own_kernels`), the angle taken modulo the shape's symmetry: as part
     of the set's covariance, the angle of the disk (which no camera sees, so it spreads over a
     full turn) and of the ellipses (equal at phi and phi + pi) threw every shape's angle by
     radians at each resampling, and shapes whose angle matters lost to the disk (the filter
     named the disk for an ellipse in flight, with any number of particles, while the ellipse at
     the true pose was 25 nats ahead);
   - *moving* (:mod:`~planar_batting_ros.core.resample_move`): each roughened member keeps its
     jittered angle and spin with the Metropolis-Hastings probability of the last frames'
     readings, weighed on the member flown back to each frame, and otherwise goes back to the
     angle and spin it was drawn with. The jitter is process noise the flight does not have,
     and without the move a wrong outline followed the silhouettes along an angle track no
     flight has. ``move_steps`` above 1 adds steps of the same target where the window has a
     reading to weigh. A last step walks each member's spin (``spin_walk``), weighed by the
     window and by older frames 2 s back (off by default): a shape collapsed onto one member
     had no spread of spin left to find the true one with;
   - *searching* (``search_members``, in small sets,
     :func:`~planar_batting_ros.core.resample_move.search_turns`): at a frame's first
     resampling, a few members of each shape drawn at random are proposed an angle from the
     newest frame and a spin from the window, kept with the Metropolis-Hastings probability
     of the window and the older frames. Its cost is fixed, and it runs where the move's
     budget has room for it after a move of the whole set: below 1,000 particles at the
     default budget. A small set loses the true shape's angle and spin,
     and no jitter finds them again: of the 11 first serves of seeds 0-19 on which N = 200
     had less than 0.9 on the true shape 3 s after the serve, in 6 its members were then all
     0.5-1.5 rad off its angle (the disk's 2.1 rad/s off its spin), and in 3 more the set had
     lost the object;
   - *recovery* (augmented MCL), per camera: short- and long-term averages of the set's mean
     likelihood of that camera's readings, ``w_fast`` and ``w_slow``; when ``w_fast`` falls well
     below ``w_slow`` for any camera (the set no longer explains its readings: after a drain and
     re-serve, or a kidnap), a fraction ``1 - w_fast / (recovery_ratio w_slow)`` (at most
     ``max_injection``) of the hypotheses is replaced by fresh ones drawn *consistent with the
     current readings* (:meth:`ParticleFilter.draw_from_readings`: where two cameras see the
     object, at the crossing of their silhouettes' central rays; with one, anywhere on its ray
     over the table). Tracking each camera alone keeps a camera that stops or comes back from
     looking like a lost object. The same draw seeds the first frames, where a uniform prior
     has no hypothesis near the truth.

Bad data: a reading that is NaN, infinite, out of the screen's range or inverted is rejected and
counted (it adds nothing); a stamp not after the last one is dropped and counted; a gap of any
length is bridged by prediction; a missing frame or camera is just information not received.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.camera import CameraReading
from planar_batting_ros.core.config import CameraConfig, WorldConfig, require
from planar_batting_ros.core.joint_track import JointTrack, TracksPerBody
from planar_batting_ros.core.moments import weighted_moments
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.rays import CrossingTrack, cross_rays, on_ray
from planar_batting_ros.core.resample_move import (
    MOVED_SHAPE_SHARE,
    OLDER_FRAME_GAP,
    SEARCH_SPIN_FRAMES,
    FrameWindow,
    moved_frames,
    moved_steps,
    search_turns,
    searched_per_shape,
    walk_fits,
    window_log_likelihood,
)
from planar_batting_ros.core.resampling import SCHEMES
from planar_batting_ros.core.roughening import (
    DIMENSIONS,
    past_limit,
    roughen,
    weighted_state_covariance,
)
from planar_batting_ros.core.sampling import MAX_REDRAWS
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.errors import PlanarBattingError

# Largest error of the particles' images the likelihood accepts, per unit of endpoint noise.
# A bias d on both endpoints costs the true hypothesis d^2 / sigma^2 nats a frame on average,
# 4e-4 at this tolerance (where the error is largest, nearest the camera), and the bias is
# smooth in the pose, so it shifts neighbouring hypotheses alike. Each Newton step of the
# projection it saves is about 0.7 ms an update at N = 20,000.
IMAGE_TOLERANCE = 0.02
# Regularises Sigma in Eq. (11) so a collapsed set gives a finite entropy [m^2].
ENTROPY_EPSILON = 1e-6
# How far the centre of a silhouette can be from the image of the centre of mass, as a distance
# across the line of sight [m]: the egg's centre of mass is 0.06 m off its outline's middle.
# Fresh hypotheses spread their rays by it, besides the readings' noise.
SILHOUETTE_OFFSET = 0.06
# A set is lost, whatever augmented MCL's averages say, when even its best particle's image is
# far from a camera's on-screen readings: the short-term average (rate MISFIT_RATE a frame) of
# that particle's chi-square, the squared endpoint errors in units of the noise, above
# LOST_MISFIT. The truth's is chi-square with two degrees of freedom (mean 2); a set that
# collapsed 0.2 m off the truth (which augmented MCL, whose long-term average then learns the
# poor fit, never notices) has some 20.
LOST_MISFIT = 6.0
MISFIT_RATE = 0.2
# What a pose hypothesis's members share: the centre of mass's position and velocity (x, y,
# vx, vy); each shape keeps an angle and a spin of its own (roughened with its own spread).
SHARED_COORDINATES = (0, 1, 3, 4)
# Progressive correction: a frame's likelihood too sharp for the set (the pose hypotheses'
# effective number would fall below resample_threshold * G) is applied in up to
# tempering_stages steps, resampling and roughening between them, each step's exponent found
# by TEMPERING_BISECTIONS bisections and at least MIN_TEMPERING_STEP of what is left.
TEMPERING_BISECTIONS = 10
MIN_TEMPERING_STEP = 0.05


# Each numeric parameter: (description with units, lowest, highest allowed value). The node
# declares its ROS parameters from this table, so the descriptors and validate() agree.
PARAMETERS = {
    "particle_count": ("particles in the set: particle_count // 7 poses, each with every shape",
                       7, 1_000_000),
    "process_noise_stddev": ("Eq. (6) impulse noise as process noise [N s]", 0.0, 1.0),
    "likelihood_floor": ("weight of the outlier reading model", 0.0, 0.5),
    "resample_threshold": ("resample when ESS < threshold * poses", 0.01, 1.0),
    "roughening": ("roughening bandwidth per unit of the set's spread * poses^(-1/10)",
                   0.0, 10.0),
    "centre_roughening": ("least roughening bandwidth of the centres of mass and velocities "
                          "per unit of their spread * poses^(-1/3)", 0.0, 10.0),
    "recovery_slow_rate": ("alpha_slow of the long-term likelihood average", 1e-6, 1.0),
    "recovery_fast_rate": ("alpha_fast of the short-term likelihood average", 1e-6, 1.0),
    "recovery_ratio": ("inject fresh particles when w_fast < ratio * w_slow", 0.01, 1.0),
    "max_injection": ("largest fraction of the set drawn fresh in one update", 0.0, 1.0),
    "initial_injection": ("fraction drawn from the readings in the first frames", 0.0, 1.0),
    "initial_frames": ("frames that seed the set from the readings", 0, 10_000),
    "prior_speed": ("velocity components of fresh particles in [-s, s] [m/s]", 0.0, 20.0),
    "prior_spin": ("spins of fresh particles in [-w, w] [rad/s]", 0.0, 50.0),
    "max_prediction_step": ("longest physics step of the prediction [s]", 1e-3, 0.1),
    "tempering_stages": ("most steps a sharp frame's likelihood is applied in (1: at once)",
                         1, 20),
    "move_budget": ("member-frames the move step after a resampling may weigh, its search "
                    "included (0: no move)",
                    0, 10_000_000),
    "move_steps": ("most Metropolis-Hastings steps of the move step, as its budget allows",
                   1, 100),
    "spin_walk": ("stddev of the move's random walk on each member's spin (0: none) [rad/s]",
                  0.0, 10.0),
    "search_members": ("most members of each shape whose angle and spin the move searches "
                       "for, once a frame, as its budget allows (0: no search)", 0, 1_000_000),
    "search_spin": ("largest spin the move's search proposes [rad/s]", 0.1, 100.0),
    "random_seed": ("seed of the filter's draws; -1: from entropy", -1, 2**31 - 1),
}


@dataclass(frozen=True)
class EstimatorConfig:
    """The filter's parameters; defaults here, mirrored by ``config/estimator.yaml``. The
    cameras' models (pose, noise) are the world's."""

    particle_count: int = 2000
    # Eq. (6) sigma used as process noise at impacts [N s]; the world's by default.
    process_noise_stddev: float = 1e-4
    likelihood_floor: float = 1e-3
    resample_threshold: float = 0.5  # resample when ESS < threshold * poses
    resampling: str = "systematic"
    roughening: float = 0.6
    # Equal to roughening's bandwidth at 2,000 particles, wider below (ParticleFilter._roughen).
    centre_roughening: float = 2.25
    # Per-coordinate floors of the roughening jitter: x, y [m], phi [rad], vx, vy [m/s], omega.
    roughening_floor: tuple[float, ...] = (1e-3, 1e-3, 5e-3, 2e-3, 2e-3, 1e-2)
    recovery_slow_rate: float = 0.01  # alpha_slow of augmented MCL, per update
    recovery_fast_rate: float = 0.1  # alpha_fast
    # Inject only once w_fast < recovery_ratio * w_slow: single readings are noisy, and plain
    # augmented MCL (ratio 1) would inject after every unlucky frame.
    recovery_ratio: float = 0.5
    max_injection: float = 0.3  # largest fraction of the set replaced in one update
    initial_injection: float = 0.5  # fraction drawn from the readings in the first frames
    initial_frames: int = 10
    prior_speed: float = 1.0  # velocity components of fresh particles in [-s, s] [m/s]
    prior_spin: float = 2.0  # spins of fresh particles in [-w, w] [rad/s]
    max_prediction_step: float = 0.02  # [s]
    # Steps of progressive correction (Oudjane and Musso): with two cameras of noise 0.01 one
    # frame's likelihood is narrower than the spacing of a few hundred hypotheses, and applied
    # at once it collapsed small sets onto one pose, off the truth and sure of it.
    tempering_stages: int = 4
    # The move step after each resampling (:mod:`~planar_batting_ros.core.resample_move`):
    # with some 3 shapes in play, all 10 frames of its window at N = 2,000 and one at 20,000;
    # its search, what a move of the whole set leaves (search_members below).
    move_budget: int = 10_000
    # Steps of the move within that budget. Three pass the N = 200 log score and ellipse rows
    # (one step at N = 2,000 while two shapes or more are in play), but Table I's closed-loop
    # passes fell with them (doc/estimation.md, "More steps of the move"): the filter serves
    # batting.
    move_steps: int = 1
    # A last step of the move: each member's spin by a random walk of this scale, weighed by
    # the window and by older frames 2 s back (resample_move). A collapsed shape's own kernel
    # has no spread left, and its spin stayed where its first survivor had it. 0.3 passes the
    # N = 200 log score and ellipse rows on seeds 0-19 and keeps Table I on the default world,
    # but the paper's world batted worse with it (doc/estimation.md, "The spin's walk").
    spin_walk: float = 0.0
    # The move's search (resample_move.search_turns): up to so many members of each shape,
    # once a frame, get an angle and a spin proposed from the readings, as the move's budget
    # has room (resample_move.searched_per_shape: at the default budget, 4 at N = 200, none
    # from N = 1,000). 4 passes the N = 200 log score, claims and ellipse rows on seeds 0-19
    # with Table I held; at N = 2,000 it would nearly double the updates' p95 and cost a few
    # points of the shape rows (doc/estimation.md, "The move's search in small sets").
    search_members: int = 4
    # Spins past it are left to the jitter: struck objects turned at up to 5 rad/s in the
    # seeded runs.
    search_spin: float = 6.0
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


def plausible_motion(world: WorldConfig, shapes) -> tuple[float, float]:
    """(speed [m/s], spin [rad/s]) the roughening's jitter carries no state past: a body that
    fell the table's whole height and was then struck by the bat's tip at its full speed
    (``fall + (1 + restitution) tip``), and that speed at the narrowest outline's half-width.
    Not a bound the physics obeys (strikes in a row can pump a body faster), but far above any
    flight a serve or a strike gives and far below what the jitter of a set that has lost the
    object compounds to (:mod:`~planar_batting_ros.core.roughening`)."""
    _, _, y_low, y_high = world.table_box()
    fall = math.sqrt(2.0 * math.hypot(*world.gravity) * (y_high - y_low))
    speed = fall + (1.0 + world.restitution) * world.bat.velocity_limit * world.bat.length
    return speed, speed / (0.5 * float(np.min(shapes.min_width)))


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
    effective_sample_size: float  # of the particles' weights, before resampling [particles]
    particle_count: int
    rejected_count: int  # readings rejected so far
    dropped_count: int  # out-of-order stamps dropped so far
    injected: int = 0  # particles drawn fresh in this update
    resampled: bool = False  # the update resampled the set (in a tempered step or after)
    measured: bool = True  # False when this update weighed no reading


@dataclass
class _Recovery:
    """Augmented MCL's likelihood averages for one camera, and the short-term average of how
    far its best particle's image is from the readings (:data:`LOST_MISFIT`)."""

    slow: float = 0.0
    fast: float = 0.0
    misfit: float = 0.0
    initialised: bool = field(default=False)

    def deficit(self, mean_likelihood: float, misfit: float | None,
                config: EstimatorConfig) -> float:
        """Fold in one mean likelihood and the best particle's misfit (None: not measured);
        the fraction of the set to draw fresh."""
        if not self.initialised:
            self.slow = self.fast = mean_likelihood
            self.initialised = True
        self.slow += config.recovery_slow_rate * (mean_likelihood - self.slow)
        self.fast += config.recovery_fast_rate * (mean_likelihood - self.fast)
        if misfit is not None:
            self.misfit += MISFIT_RATE * (misfit - self.misfit)
        if self.misfit > LOST_MISFIT:
            return config.max_injection
        if self.slow <= 0:
            return 0.0
        return min(config.max_injection,
                   max(0.0, 1.0 - self.fast / (config.recovery_ratio * self.slow)))


@dataclass
class _PendingCorrection:
    """A frame :meth:`ParticleFilter.weigh` weighed and :meth:`ParticleFilter.refine` has
    still to fold in."""

    prior: np.ndarray  # (N,) the log weights before the frame
    fused: np.ndarray  # (N,) the frame's log-likelihood, every camera's
    valid: list[int]  # the cameras whose reading was weighed
    readings: Sequence[CameraReading | None]
    bat_angle: float  # [rad] at the frame's stamp
    injection: float  # the share of the pose hypotheses to draw fresh
    belief: Belief  # weigh's, whose resampled and injected refine fills in


class ParticleFilter:
    """Shape and pose tracking of the batted object, one stamp of camera readings at a time."""

    def __init__(self, config: EstimatorConfig, world: WorldConfig, simulator: Simulator,
                 rng: np.random.Generator):
        self.config = config.validate()
        self.world = world
        self.simulator = simulator
        self.shapes = simulator.shapes
        self.rng = rng
        self.cameras: tuple[CameraConfig, ...] = world.cameras
        for camera in self.cameras:
            if not camera.noise_stddev > 0:
                raise PlanarBattingError(f"camera {camera.name!r}: the filter needs its "
                                         f"noise_stddev > 0, got {camera.noise_stddev!r}")
        self.shape_count = len(self.shapes)
        self.pose_count = max(1, config.particle_count // self.shape_count)
        self.projection_iterations = [camera_model.newton_iterations(
            self.shapes, camera, world.table_box(), IMAGE_TOLERANCE * camera.noise_stddev)
            for camera in self.cameras]
        self._resample = SCHEMES[config.resampling]
        # Roughening keeps centres of mass on the table: within the walls, under the ceiling
        # and above the drain. A drained hypothesis is never jittered, so once past the walls'
        # reach it only falls: a jitter of its velocity let it fly up under a wall's open end
        # and back onto the table beyond the wall.
        self._walls_box = world.table_box()
        self._speed_limit, self._spin_limit = plausible_motion(world, self.shapes)
        self._particles: BodyState | None = None
        self.log_weights = np.zeros(0)  # normalised: their exponentials sum to one
        self.time: float | None = None
        self.rejected_count = 0
        self.dropped_count = 0
        self.frames = 0
        self._recovery = [_Recovery() for _ in self.cameras]
        self._track = CrossingTrack(np.asarray(world.gravity, dtype=float))
        # Members of each shape the search takes, as the move's budget leaves room at this
        # set's size.
        self._searched_per_shape = searched_per_shape(
            config.move_budget, self.pose_count * self.shape_count, self.shape_count,
            config.search_members)
        # The older frames are weighed by the spin's walk and the search.
        self._window = FrameWindow(
            self.cameras, older_gap=OLDER_FRAME_GAP
            if config.spin_walk > 0 or self._searched_per_shape > 0 else None)
        self._searched_at = -math.inf  # the stamp of the search's last frame [s]
        self._flying_since = np.zeros(0)  # (N,) each particle's last impact [s]
        self._pending: _PendingCorrection | None = None  # what refine() has still to do

    # -- lifecycle --------------------------------------------------------------------------

    def initialize(self, stamp: float, bat_angle: float) -> None:
        """Pose hypotheses uniform over the table's free space (every shape fitting there),
        each with every shape, bounded velocities."""
        self._particles = self._draw_hypotheses(self.pose_count, bat_angle,
                                                self._uniform_poses)
        n = len(self.particles)
        self.log_weights = np.full(n, -math.log(n))
        self.time = stamp
        self.frames = 0
        self._recovery = [_Recovery() for _ in self.cameras]
        self._window.clear()
        self._flying_since = np.full(n, stamp)
        self._searched_at = -math.inf
        self._pending = None

    @property
    def weights(self) -> np.ndarray:
        return np.exp(self.log_weights)

    @property
    def particles(self) -> BodyState | None:
        return self._particles

    @particles.setter
    def particles(self, particles: BodyState) -> None:
        """A set put in from outside (a look-ahead's copy, a test's) has no past here: the
        move step weighs none of the frames before it, and the search has not run on it (a
        look-ahead's copy forked again at an earlier time searches as the live set does)."""
        self._particles = particles
        self._window.clear()
        self._flying_since = np.full(len(particles), -np.inf)
        self._searched_at = -math.inf
        self._pending = None

    # -- one update -------------------------------------------------------------------------

    def update(self, readings: Sequence[CameraReading | None], stamp: float, track: JointTrack,
               predicted: bool = False) -> Belief | None:
        """Fold in the readings taken at ``stamp`` [s]: :meth:`weigh`, then :meth:`refine`.
        Returns :meth:`weigh`'s belief."""
        belief = self.weigh(readings, stamp, track, predicted)
        self.refine()
        return belief

    def weigh(self, readings: Sequence[CameraReading | None], stamp: float, track: JointTrack,
              predicted: bool = False) -> Belief | None:
        """Predict the set to ``stamp`` [s] and weigh it by the readings taken then, one per
        camera of the world in its order (``None``: that camera's reading did not come; all
        ``None``: predict only). ``predicted``: the set was already moved to ``stamp`` (by
        :func:`predict_together`).

        Returns the belief: the summary of the predicted set under its weights times the
        frame's likelihood, before anything of the frame is resampled (the importance
        sampling estimate); or ``None`` when the stamp was dropped (not after the previous
        one). The set then holds those weights. What serves the frames after this one, the
        progressive correction and the resampling with its roughening, move and search, is
        left to :meth:`refine`, so that a node can publish the belief first; a pending
        refinement runs before anything else here.

        Why the belief comes before the correction: a sharp frame's correction resamples,
        roughens and moves the set up to ``tempering_stages - 1`` times, and each adds its own
        noise to the summary of the set it leaves; and the node's belief waited for it.
        Summarised before it, on seeds 0-19 N = 200's flight error was 0.020 m against 0.022
        and its ellipse held the truth in 82.6 % of frames against 85.9 % (a sharp frame's
        few effective hypotheses have a narrow covariance); N = 2,000's rows were as before
        (doc/estimation.md, "The belief before the frame's resampling").
        """
        self.refine()
        if len(readings) != len(self.cameras):
            raise PlanarBattingError(f"update needs {len(self.cameras)} readings (one per "
                                     f"camera), got {len(readings)}")
        if self.particles is None:
            self.initialize(stamp, track.state_at(stamp)[0])
        elif not np.isfinite(stamp) or stamp <= self.time:
            self.dropped_count += 1
            return None
        if predicted:
            self.time = stamp
        else:
            self._predict(stamp, track)
        valid = [k for k, reading in enumerate(readings)
                 if reading is not None and self._valid(k, reading)]
        self.rejected_count += sum(r is not None for r in readings) - len(valid)
        if not valid:
            return self._summarise(stamp, measured=False)
        self.frames += 1
        self._track.add(stamp, self._central_crossing(readings))
        self._window.add(stamp, [readings[k] if k in valid else None
                                 for k in range(len(self.cameras))])
        # Log weights are kept normalised, so exp(log w + log p_k) sums to camera k's mean
        # likelihood of its reading under the set, which recovery follows.
        fused = np.zeros(len(self.particles))
        fraction = self.config.initial_injection if self.frames <= self.config.initial_frames \
            else 0.0
        for k in valid:
            log_likelihood = self._log_likelihood(k, readings[k])
            camera_evidence = _log_sum_exp(self.log_weights + log_likelihood)
            fraction = max(fraction, self._recovery[k].deficit(
                math.exp(camera_evidence), self._misfit(k, readings[k], log_likelihood),
                self.config))
            fused += log_likelihood
        if not np.isfinite(_log_sum_exp(self.log_weights + fused)):
            # Impossible under every particle (only without a likelihood floor): readings
            # that would wipe the set out are treated as bad data.
            self.rejected_count += len(valid)
            return self._summarise(stamp, measured=False)
        prior = self.log_weights
        posterior = prior + fused
        self.log_weights = posterior - _log_sum_exp(posterior)
        belief = self._summarise(stamp)
        self._pending = _PendingCorrection(prior, fused, valid, readings,
                                           track.state_at(stamp)[0], fraction, belief)
        return belief

    def refine(self) -> None:
        """Prepare the set weighed by :meth:`weigh` for the frames after it: fold the frame's
        likelihood in by progressive correction (:meth:`_correct`), then resample where the
        pose hypotheses' effective number fell below ``resample_threshold`` of them or fresh
        ones are injected (the belief's ``resampled`` says whether either resampled, its
        ``injected`` how many fresh particles came in). Nothing when no weighed frame is
        pending."""
        pending, self._pending = self._pending, None
        if pending is None:
            return
        self.log_weights = pending.prior
        resampled = self._correct(pending.fused, pending.valid, pending.readings,
                                  pending.bat_angle)
        injected = int(round(pending.injection * self.pose_count))
        pose_weights = self._pose_weights(np.exp(self.log_weights))
        if injected or 1.0 / np.sum(pose_weights ** 2) < (
                self.config.resample_threshold * self.pose_count):
            self._resample_set(pose_weights, injected, pending.readings, pending.bat_angle, 1.0)
            resampled = True
            pending.belief.injected = injected * self.shape_count
        pending.belief.resampled = resampled

    def _correct(self, fused: np.ndarray, valid: list[int], readings, bat_angle: float) -> bool:
        """Fold the fused log-likelihood into the weights: at once, or in up to
        ``tempering_stages`` tempered steps with resampling between them (progressive
        correction), each step's likelihood evaluated on the set it meets. Returns whether it
        resampled."""
        remaining = 1.0
        for _ in range(self.config.tempering_stages - 1):
            step = self._tempering_step(fused, remaining)
            if step >= remaining:
                break
            self.log_weights += step * fused
            self.log_weights -= _log_sum_exp(self.log_weights)
            remaining -= step
            self._resample_set(self._pose_weights(np.exp(self.log_weights)), 0, readings,
                               bat_angle, 1.0 - remaining)
            fused = sum(self._log_likelihood(k, readings[k]) for k in valid)
        posterior = self.log_weights + remaining * fused
        self.log_weights = posterior - _log_sum_exp(posterior)
        return remaining < 1.0

    def _pose_weights(self, weights: np.ndarray) -> np.ndarray:
        """(G,) each pose hypothesis's total weight."""
        return weights.reshape(self.pose_count, self.shape_count).sum(axis=1)

    def _tempering_step(self, log_likelihood: np.ndarray, remaining: float) -> float:
        """The largest exponent ``b <= remaining`` of the likelihood after which the pose
        hypotheses' effective number is still ``resample_threshold * G`` (by bisection)."""
        return _tempering_search(self.log_weights, log_likelihood, self.shape_count,
                                 self.config.resample_threshold * self.pose_count, remaining,
                                 TEMPERING_BISECTIONS, MIN_TEMPERING_STEP)

    def _predict(self, stamp: float, track: JointTrack) -> None:
        struck = self.simulator.step_through(self.particles, track, self.time, stamp,
                                             self.config.max_prediction_step, self.rng,
                                             self.config.process_noise_stddev)
        self.note_impacts(stamp, struck)
        self.time = max(self.time, stamp)

    def note_impacts(self, stamp: float, struck: np.ndarray) -> None:
        """``struck`` (N,) bool: the particles that had an impact on the way to ``stamp``
        (the move step's flight back starts there)."""
        self._flying_since[struck] = stamp

    def _valid(self, camera: int, reading: CameraReading) -> bool:
        w = self.cameras[camera].screen_half_width
        if not bool(reading.visible):
            return True
        a, b = float(reading.u_min), float(reading.u_max)
        return bool(np.isfinite(a) and np.isfinite(b) and -w <= a <= b <= w)

    def _misfit(self, camera: int, reading: CameraReading, log_likelihood: np.ndarray
                ) -> float | None:
        """The best particle's chi-square for an on-screen reading: ``-2 log(p / p_peak)``,
        ``p_peak = 1 / (2 pi sigma^2)`` the density's peak (twice it where the endpoints may
        swap, so this is at most 2 log 2 below the truth); None for other readings."""
        w = self.cameras[camera].screen_half_width
        if not (bool(reading.visible) and -w < reading.u_min and reading.u_max < w):
            return None
        sigma = self.cameras[camera].noise_stddev
        return float(-2.0 * (log_likelihood.max() + math.log(2.0 * math.pi * sigma * sigma)))

    def _log_likelihood(self, camera: int, reading: CameraReading) -> np.ndarray:
        return camera_model.image_log_likelihood(
            self.shapes, self.particles, self.cameras[camera], reading,
            self.config.likelihood_floor, self.projection_iterations[camera])

    # -- summaries --------------------------------------------------------------------------

    def _summarise(self, stamp: float, measured: bool = True, weights=None) -> Belief:
        weights = self.weights if weights is None else weights
        p = self.particles
        best = int(np.argmax(weights))
        moments, covariance, shape_probability, ess = weighted_moments(
            weights, p.position, p.angle, p.velocity, p.angular_velocity, p.shape,
            self.shape_count)
        mean = np.append(moments, np.argmax(shape_probability))
        return Belief(stamp, p.take([best]), mean, covariance, gaussian_entropy(covariance),
                      shape_probability, ess, len(weights),
                      self.rejected_count, self.dropped_count, measured=measured)

    # -- resampling, roughening, recovery ---------------------------------------------------

    def _resample_set(self, pose_weights, injected: int, readings, bat_angle: float,
                      applied: float) -> None:
        """Draw the hypotheses' shared centres of mass by the hypotheses' total weights and
        each shape's angles and spins by that shape's members' own weights, every member then
        weighing its shape's posterior; roughen them and move them (``applied``: the exponent
        of this frame's likelihood in the weights); replace ``injected`` hypotheses by fresh
        ones from the readings."""
        g, s = self.pose_count, self.shape_count
        chosen = self._resample(pose_weights / pose_weights.sum(), g - injected, self.rng)
        rows = (chosen[:, None] * s + np.arange(s)).ravel()
        weights = np.exp(self.log_weights)
        covariance = weighted_state_covariance(self.particles, weights)
        own = self._own_kernels(weights)[self.particles.shape[:s]]
        kept = self.particles.take(rows)
        flying_since = self._flying_since[rows]
        members = self.log_weights.reshape(g, s)
        shape_log = np.array([_log_sum_exp(members[:, k]) for k in range(s)])
        for k in range(s):
            drawn = self._resample(np.exp(members[:, k] - shape_log[k]), g - injected, self.rng)
            donors = _pair_members(chosen, drawn, g, self.rng) * s + k
            kept.angle[k::s] = self.particles.angle[donors]
            kept.angular_velocity[k::s] = self.particles.angular_velocity[donors]
            # The member's state has both pasts: its centre's and its angle's.
            flying_since[k::s] = np.maximum(flying_since[k::s], self._flying_since[donors])
        within = np.tile(shape_log, g - injected)
        drawn_turn = kept.angle.copy(), kept.angular_velocity.copy()
        self._roughen(kept, covariance, own)
        self._move(kept, drawn_turn, flying_since, np.exp(shape_log) >= MOVED_SHAPE_SHARE,
                   applied)
        self._search(kept, flying_since, applied)
        if injected:
            fresh = self.draw_from_readings(readings, injected, bat_angle)
            kept = BodyState.concatenate([kept, fresh])
            within = np.concatenate([within, np.full(injected * s, -math.log(s))])
            flying_since = np.concatenate([flying_since, np.full(len(fresh), self.time)])
        self._particles = kept
        self.log_weights = within - math.log(g)
        self._flying_since = flying_since

    def _move(self, kept: BodyState, drawn_turn, flying_since: np.ndarray, moved_shapes,
              applied: float) -> None:
        """The move step (:mod:`~planar_batting_ros.core.resample_move`): each roughened
        member of the ``moved_shapes`` (S,) bool keeps its jittered angle and spin with the
        Metropolis-Hastings probability of the window's frames, else goes back to
        ``drawn_turn`` (angle, spin) as drawn; then further steps propose, for each member,
        the jitter of a member of its shape drawn at random, with a random sign; then its spin
        walks (``spin_walk``), weighed by the older frames as well."""
        config = self.config
        rows = np.flatnonzero(moved_shapes[kept.shape])
        frames = moved_frames(config.move_budget, len(rows))
        if not frames or not len(self._window) or config.roughening == 0:
            return

        def log_likelihood(turn, window=self._window):
            return self._weigh_window(window, frames, applied, rows, kept.position,
                                      kept.velocity, turn, kept.shape, flying_since)

        def step(angle, spin, current, target=log_likelihood):
            """One Metropolis-Hastings step to the members' proposed (angle, spin) (arrays over
            the set); returns their target's log-likelihood after it."""
            proposed = target((angle, spin))
            # As roughening's: no spin past the limit and past the member's own.
            keep = (np.log(self.rng.random(len(rows))) < proposed - current) & ~past_limit(
                kept.angular_velocity[rows], spin[rows], self._spin_limit)
            kept.angle[rows[keep]] = angle[rows[keep]]
            kept.angular_velocity[rows[keep]] = spin[rows[keep]]
            return np.where(keep, proposed, current)

        jitter = [(kept.angle - drawn_turn[0])[rows],
                  (kept.angular_velocity - drawn_turn[1])[rows]]
        current = log_likelihood(drawn_turn)
        proposed = log_likelihood((kept.angle, kept.angular_velocity))
        back = np.log(self.rng.random(len(rows))) >= proposed - current
        kept.angle[rows[back]] = drawn_turn[0][rows[back]]
        kept.angular_velocity[rows[back]] = drawn_turn[1][rows[back]]
        current = np.where(back, current, proposed)
        # Without a reading on the screen the target is flat, and further steps would only
        # spread the angles and spins (as the object out of sight is resampled at each frame).
        if not self._window.used[-frames:].any():
            return
        shape = kept.shape[rows]
        steps = moved_steps(config.move_budget, len(rows), frames, config.move_steps)
        for _ in range(steps - 1):
            donors = np.arange(len(rows))
            for k in np.flatnonzero(moved_shapes):
                own = np.flatnonzero(shape == k)
                donors[own] = own[self.rng.permutation(len(own))]
            sign = np.where(self.rng.random(len(rows)) < 0.5, -1.0, 1.0)
            angle, spin = kept.angle.copy(), kept.angular_velocity.copy()
            angle[rows] += sign * jitter[0][donors]
            spin[rows] += sign * jitter[1][donors]
            current = step(angle, spin, current)
        # Its cost as though the older frames were all there: whether a set walks depends on
        # its size and the budget, not on how long the run has gone.
        if config.spin_walk > 0 and walk_fits(config.move_budget, len(rows), frames,
                                              min(frames, self._window.older.capacity), steps):
            self._walk_spins(kept, rows, frames, current, log_likelihood, step)

    def _weigh_window(self, window: FrameWindow, frames: int, applied: float, rows, position,
                      velocity, turn, shape, flying_since) -> np.ndarray:
        """:func:`~planar_batting_ros.core.resample_move.window_log_likelihood` of ``rows`` of
        the arrays given, with this filter's shapes, cameras, floor, time and gravity."""
        return window_log_likelihood(
            window, self.shapes, self.projection_iterations, self.config.likelihood_floor,
            self.time, applied, self.simulator.gravity, frames, rows, position, velocity, turn,
            shape, flying_since)

    def _search(self, kept: BodyState, flying_since: np.ndarray, applied: float) -> None:
        """The move's search (:func:`~planar_batting_ros.core.resample_move.search_turns`) for
        up to ``search_members`` members of each shape, as the move's budget has room
        (:func:`~planar_batting_ros.core.resample_move.searched_per_shape`), drawn at random
        at the frame's first resampling: among the members whose last impact is before the
        window, since the target ends at a member's last impact and a few frames after a
        bounce would let it replace the angle and spin the impact gave, from all the frames
        before, by any that fit those few."""
        config, window, per_shape = self.config, self._window, self._searched_per_shape
        if (not per_shape or self._searched_at >= self.time or not len(window)
                or not window.used[-1].any()):
            return
        self._searched_at = self.time
        settled = np.flatnonzero(flying_since <= window.stamps[0] + 1e-9)
        # Up to per_shape of each shape: the settled members in random order, by shape.
        order = settled[np.lexsort((self.rng.random(len(settled)), kept.shape[settled]))]
        shape = kept.shape[order]
        first = np.searchsorted(shape, shape)
        members = order[np.arange(len(order)) - first < per_shape]
        if not len(members):
            return

        spread = window.spread(SEARCH_SPIN_FRAMES)

        def log_likelihood(rows, angle, spin, frames):
            def weighed(frames_window, count):
                return self._weigh_window(frames_window, count, applied, np.arange(len(rows)),
                                          kept.position[rows], kept.velocity[rows],
                                          (angle, spin), kept.shape[rows], flying_since[rows])

            if frames == "newest":
                return weighed(window, 1)
            if frames == "spread":
                return weighed(spread, len(spread))
            older = window.older
            return weighed(window, len(window)) + (weighed(older, len(older)) if len(older)
                                                   else 0.0)

        period = self.shapes.symmetry_period[kept.shape[members]]
        kept.angle[members], kept.angular_velocity[members] = search_turns(
            log_likelihood, members, kept.angle[members], kept.angular_velocity[members],
            period, config.search_spin, self.rng)

    def _walk_spins(self, kept: BodyState, rows: np.ndarray, frames: int, current,
                    log_likelihood, step) -> None:
        """The move's last step: each member's spin by a Gaussian random walk of
        ``spin_walk``, its angle held at the middle of the window (where the window's frames
        pin it), weighed by the window and by the window's older frames: ten frames 0.18 s
        apart pin a spin to a few tenths of a rad/s only, and a walk they alone weighed
        spread the spins that far (Table I fell by a third); the older frames, 0.2 s apart and
        2 s back, hold them about as the flight does."""
        older = self._window.older

        def flight_log_likelihood(turn):
            return log_likelihood(turn) + log_likelihood(turn, older)

        current = current + log_likelihood((kept.angle, kept.angular_velocity), older)
        lever = 0.5 * (self.time - self._window.stamps[-min(frames, len(self._window))])
        delta = self.config.spin_walk * self.rng.standard_normal(len(rows))
        angle, spin = kept.angle.copy(), kept.angular_velocity.copy()
        angle[rows] += delta * lever
        spin[rows] += delta
        step(angle, spin, current, flight_log_likelihood)

    def _roughen(self, particles: BodyState, covariance: np.ndarray, own: np.ndarray) -> None:
        """Jitter with Silverman's bandwidth for G hypotheses in six dimensions,
        ``roughening * G^(-1/10)``, the shared centres of mass and velocities of small sets
        more widely, with ``centre_roughening * G^(-1/3)`` where that is wider; ``own``
        (S, 2, 2) the members' kernels of their angle and spin.

        The two rules agree within 0.3 % at G = 285 (N = 2,000), below which the centres' is
        the wider: 1.7 times Silverman's at N = 200. A small set is narrower than its
        posterior. At N = 200 with Silverman's bandwidth throughout, the 90 % region of the
        set's position covariance held the true position in a third of the frames, and 3 of 20
        re-served objects were not found; the wider rule for the centres brought that to four
        fifths, and every re-serve found, with Table I's passes as before. The angles and spins
        keep Silverman's. Jittered as widely, they stayed overdispersed, since the cameras
        barely see the spin (the disk's not at all) and the move step keeps any spin the window
        cannot tell apart. The strikes aim by the spin, and Table I's closed-loop passes halved
        (doc/estimation.md)."""
        config = self.config
        if config.roughening == config.centre_roughening == 0:
            return
        g = self.pose_count
        silverman = config.roughening * g ** (-1.0 / (DIMENSIONS + 4))
        scale = np.full(DIMENSIONS, silverman)
        scale[list(SHARED_COORDINATES)] = max(silverman, config.centre_roughening * g ** (-1 / 3))
        roughen(particles, covariance, scale, np.asarray(self.config.roughening_floor),
                self.rng, group=self.shape_count, shared=SHARED_COORDINATES,
                box=self._walls_box, own_kernels=own, speed_limit=self._speed_limit,
                spin_limit=self._spin_limit)

    def _own_kernels(self, weights: np.ndarray) -> np.ndarray:
        """(S, 2, 2) each shape's weighted covariance of its members' (angle, spin), the angle
        as offsets about the shape's circular mean modulo its symmetry period (none for the
        disk, whose angle nothing sees); zeros for a shape without weight."""
        period = self.shapes.symmetry_period
        folds = np.where(period > 0, 2 * math.pi / np.where(period > 0, period, 1.0), 0.0)
        p = self.particles
        return _member_kernels(np.ascontiguousarray(weights, dtype=float), p.angle,
                               p.angular_velocity, p.shape.astype(np.intp), folds)

    # -- drawing hypotheses -----------------------------------------------------------------

    def _draw_hypotheses(self, count: int, bat_angle: float, draw_poses) -> BodyState:
        """``count`` hypotheses from ``draw_poses(n) -> BodyState`` (n poses, shapes ignored),
        each weighed with every shape; a pose at which any shape would overlap a wall or the
        bat is drawn again (so near the walls the prior is a little thinner than uniform)."""
        s = self.shape_count
        hypotheses = self._with_every_shape(draw_poses(count))
        redo = np.arange(count)
        for _ in range(MAX_REDRAWS):
            rows = (redo[:, None] * s + np.arange(s)).ravel()
            overlap = self.simulator.overlapping(hypotheses.take(rows), bat_angle)
            redo = redo[overlap.reshape(-1, s).any(axis=1)]
            if not len(redo):
                return hypotheses
            rows = (redo[:, None] * s + np.arange(s)).ravel()
            hypotheses.put(rows, self._with_every_shape(draw_poses(len(redo))))
        if draw_poses != self._uniform_poses:
            # Readings that put the object inside the bat or a wall (a bat measured off, the
            # segments of another run): the rest from the uniform prior, not a dead node.
            rows = (redo[:, None] * s + np.arange(s)).ravel()
            hypotheses.put(rows, self._draw_hypotheses(len(redo), bat_angle, self._uniform_poses))
            return hypotheses
        raise PlanarBattingError("could not place pose hypotheses clear of the walls and bat")

    def _with_every_shape(self, poses: BodyState) -> BodyState:
        """Each pose's centre of mass and its velocity with every shape, each shape at an angle
        and spin of its own from the prior: an angle means something else for each outline
        (none for the disk), and a hypothesis chosen by one shape's silhouette would otherwise
        hand the others an angle that fits none of theirs."""
        s, n = self.shape_count, len(poses) * self.shape_count
        spin = self.config.prior_spin
        return BodyState(np.repeat(poses.position, s, axis=0),
                         self.rng.uniform(-math.pi, math.pi, n),
                         np.repeat(poses.velocity, s, axis=0),
                         self.rng.uniform(-spin, spin, n), np.tile(np.arange(s), len(poses)))

    def _uniform_poses(self, n: int) -> BodyState:
        x_lo, x_hi, y_lo, y_hi = self.world.table_box()
        return self._poses(self.rng.uniform(x_lo, x_hi, n), self.rng.uniform(y_lo, y_hi, n))

    def _poses(self, x, y, velocity=None) -> BodyState:
        """Poses at (x, y) with angle and spin from the prior; the velocity ``(mean (2,),
        stddev)`` of a fitted flight, or from the prior."""
        cfg, n = self.config, len(x)
        if velocity is None:
            vx, vy = (self.rng.uniform(-cfg.prior_speed, cfg.prior_speed, n) for _ in "xy")
        else:
            mean, stddev = velocity
            vx, vy = (mean[i] + stddev * self.rng.standard_normal(n) for i in range(2))
        return BodyState.from_arrays(x, y, self.rng.uniform(-math.pi, math.pi, n), vx, vy,
                                     self.rng.uniform(-cfg.prior_spin, cfg.prior_spin, n), 0)

    def _central_crossing(self, readings) -> np.ndarray | None:
        """(2,) where the central rays of the first two cameras that see the object on their
        screens cross well, or None."""
        seen = [k for k, r in enumerate(readings) if r is not None and bool(r.visible)
                and self._valid(k, r)]
        if len(seen) < 2:
            return None
        first, second = seen[:2]
        point, ok = cross_rays(
            self.cameras[first], np.array([_centre(readings[first])]),
            self.cameras[second], np.array([_centre(readings[second])]))
        return point[0] if ok[0] else None

    def draw_from_readings(self, readings: Sequence[CameraReading | None], count: int,
                           bat_angle: float) -> BodyState:
        """``count`` fresh hypotheses (each with every shape) consistent with the readings.

        Each visible reading's silhouette centre gives a ray; its bearing is drawn about the
        centre with the reading's noise and :data:`SILHOUETTE_OFFSET`. Where two cameras see
        the object and their rays cross at :data:`~planar_batting_ros.core.rays.MIN_CROSSING`
        or more on the table, a hypothesis is at the crossing of two drawn rays
        (:mod:`~planar_batting_ros.core.rays`): the position is fixed to about the cameras'
        precision.
        With one such camera it is uniform along the stretch of its ray on the table. With
        none, anywhere on the table. Angle, velocity and spin come from the prior.
        """
        seen = [k for k, r in enumerate(readings) if r is not None and bool(r.visible)
                and self._valid(k, r)]
        box = self.world.table_box()
        if not seen:
            return self._draw_hypotheses(count, bat_angle, self._uniform_poses)

        velocity = self._track.velocity(self.time)
        if velocity is not None and velocity[1] > self.config.prior_speed:
            velocity = None

        def draw(n: int) -> BodyState:
            rays = [self._draw_rays(k, readings[k], n) for k in seen[:2]]
            x, y = on_ray(self.cameras[seen[0]], *rays[0], box, self.rng)
            if len(rays) == 2:
                crossing, ok = cross_rays(self.cameras[seen[0]], rays[0][0],
                                          self.cameras[seen[1]], rays[1][0])
                # Rays of two readings that disagree (one clipped at its screen's edge) can
                # cross off the table: those keep their point on the first ray's stretch.
                ok &= ((box[0] <= crossing[:, 0]) & (crossing[:, 0] <= box[1])
                       & (box[2] <= crossing[:, 1]) & (crossing[:, 1] <= box[3]))
                x, y = np.where(ok, crossing[:, 0], x), np.where(ok, crossing[:, 1], y)
            return self._poses(x, y, velocity)

        return self._draw_hypotheses(count, bat_angle, draw)

    def _draw_rays(self, k: int, reading: CameraReading, n: int):
        """Screen coordinates of ``n`` rays about the silhouette's centre in camera ``k``, and
        the spread they were drawn with (noise of the centre, and the silhouette's offset at
        the nearest depth on the table)."""
        camera = self.cameras[k]
        centre = _centre(reading)
        width = max(float(reading.u_max) - float(reading.u_min), 1e-3)
        # The silhouette's width says the depth within the factor the shapes' widths allow;
        # the narrowest width gives the nearest depth, where the offset looks largest.
        depth = camera.focal_length * float(np.min(self.shapes.min_width)) / width
        spread = math.hypot(camera.noise_stddev / math.sqrt(2.0),
                            camera.focal_length * SILHOUETTE_OFFSET / depth)
        return centre + spread * self.rng.standard_normal(n), spread


def _pair_members(poses: np.ndarray, members: np.ndarray, count: int,
                  rng: np.random.Generator) -> np.ndarray:
    """For each drawn pose ``poses[j]`` (hypothesis indices in ``[0, count)``), the hypothesis
    whose member it takes, from the drawn ``members`` (as many, the same range): as many
    copies of a hypothesis as both draws allow keep their own member, and the members left
    over go to the poses left over at random. This coupling of the two draws keeps the most
    of each member with the pose it was weighed on (a wide set, one camera of noise 0.1,
    needs them together), and moves the rest."""
    pose_copies = np.bincount(poses, minlength=count)
    member_copies = np.bincount(members, minlength=count)
    own = np.minimum(pose_copies, member_copies)
    order = np.argsort(poses, kind="stable")
    starts = np.cumsum(pose_copies) - pose_copies
    rank = np.empty(len(poses), dtype=np.int64)
    rank[order] = np.arange(len(poses)) - starts[poses[order]]
    keeps = rank < own[poses]
    donors = poses.copy()
    left = np.repeat(np.arange(count), member_copies - own)
    donors[~keeps] = rng.permutation(left)
    return donors


def _centre(reading: CameraReading) -> float:
    return 0.5 * (float(reading.u_min) + float(reading.u_max))


@njit(cache=True)
def _member_kernels(weights, angle, angular_velocity, shape, folds):
    """:meth:`ParticleFilter._own_kernels`, compiled: as numpy passes (complex exponentials,
    a bincount per moment) it took 2 ms of a resampling at N = 20,000. Angles are offsets
    ``wrap(folds * angle - centre) / folds`` about each shape's circular mean (``folds`` = 2 pi
    / period, 0 for the disk, whose offsets are 0); two passes about the mean, so a
    collapsed shape keeps its digits."""
    count = len(folds)
    total, cosine, sine = np.zeros(count), np.zeros(count), np.zeros(count)
    for i in range(len(weights)):
        k = shape[i]
        total[k] += weights[i]
        cosine[k] += weights[i] * math.cos(folds[k] * angle[i])
        sine[k] += weights[i] * math.sin(folds[k] * angle[i])
    centre = np.arctan2(sine, cosine)
    offsets = np.empty(len(weights))
    mean = np.zeros((count, 2))
    for i in range(len(weights)):
        k = shape[i]
        offsets[i] = _angle_offset(angle[i], folds[k], centre[k])
        if total[k] > 0:
            share = weights[i] / total[k]
            mean[k, 0] += share * offsets[i]
            mean[k, 1] += share * angular_velocity[i]
    kernels = np.zeros((count, 2, 2))
    for i in range(len(weights)):
        k = shape[i]
        if total[k] > 0:
            share = weights[i] / total[k]
            a = offsets[i] - mean[k, 0]
            b = angular_velocity[i] - mean[k, 1]
            kernels[k, 0, 0] += share * a * a
            kernels[k, 0, 1] += share * a * b
            kernels[k, 1, 1] += share * b * b
    for k in range(count):
        kernels[k, 1, 0] = kernels[k, 0, 1]
    return kernels


@njit(cache=True, inline="always")
def _angle_offset(angle, folds, centre):
    if folds == 0.0:
        return 0.0
    turned = folds * angle - centre
    return (turned - 2.0 * math.pi * math.floor((turned + math.pi) / (2.0 * math.pi))) / folds


@njit(cache=True)
def _tempering_search(log_weights, log_likelihood, group, target, remaining, bisections,
                      least):
    """:meth:`ParticleFilter._tempering_step`'s bisection, compiled: as numpy passes over the
    set, its four or so trial exponents an update were a tenth of the filter's time at
    N = 200. The step is a dyadic fraction of ``remaining`` fixed by comparisons alone, so
    the order of the sums does not change it (short of an exact tie)."""
    scratch = np.empty(len(log_weights))
    if _effective_poses(log_weights, log_likelihood, remaining, group, scratch) >= target:
        return remaining
    low, high = 0.0, remaining
    for _ in range(bisections):
        middle = 0.5 * (low + high)
        if _effective_poses(log_weights, log_likelihood, middle, group, scratch) >= target:
            low = middle
        else:
            high = middle
    return max(low, least * remaining)


@njit(cache=True, inline="always")
def _effective_poses(log_weights, log_likelihood, step, group, scratch):
    """The effective number of pose hypotheses (``group`` consecutive members each) of the
    weights ``log_weights + step * log_likelihood``."""
    top = -np.inf
    for i in range(len(log_weights)):
        scratch[i] = log_weights[i] + step * log_likelihood[i]
        top = max(top, scratch[i])
    total = square = 0.0
    for start in range(0, len(log_weights), group):
        pose = 0.0
        for i in range(start, start + group):
            pose += math.exp(scratch[i] - top)
        total += pose
        square += pose * pose
    return total * total / square


def _log_sum_exp(values: np.ndarray) -> float:
    top = float(values.max())
    if not np.isfinite(top):
        return top
    return top + math.log(float(np.exp(values - top).sum()))


def predict_together(filters: Sequence[ParticleFilter], stamp: float,
                     tracks: Sequence[JointTrack]) -> None:
    """The prediction step of :meth:`ParticleFilter.update`, to ``stamp``, of several filters
    at one time, each set moved by its own bat track, in one simulator call per step: a step
    costs about as much for 5 bodies as for 500, and the information look-ahead moves a copy of
    the set for each of its candidates. The filters share their time, configuration, simulator
    and generator (the first's draws the impact noise); follow with ``update(...,
    predicted=True)`` on each."""
    for pf in filters:
        pf.refine()
    first = filters[0]
    if any(pf.time != first.time for pf in filters):
        raise ValueError("filters predicted together must be at one time")
    sets = [pf.particles for pf in filters]
    counts = [len(p) for p in sets]
    together = BodyState.concatenate(sets)
    struck = first.simulator.step_through(together, TracksPerBody(tracks, counts), first.time,
                                          stamp, first.config.max_prediction_step, first.rng,
                                          first.config.process_noise_stddev)
    for pf, moved, hit in zip(filters, together.split(counts),
                              np.split(struck, np.cumsum(counts)[:-1])):
        pf._particles = moved  # the same set, moved: its past goes on
        pf.note_impacts(stamp, hit)
