"""What *any* estimator can know of the object from the cameras, in flight and through bounces.

Measures, all optimistic for any real estimator, for any list of cameras (their readings at one
instant are independent given the state, so their log-likelihoods, and their Fisher
informations, add):

- the Cramér–Rao bound on the position after a flight (:func:`flight_position_bound`), and the
  Bayesian (Van Trees) bound after a bat impact for an observer who knows the state the impact
  left but for the impact noise (``velocity_prior_stddev``);
- through bounces, the posterior over the position of an observer who knows everything else
  (:func:`position_posteriors_knowing_the_rest`): the shape, angle, velocity and spin at the
  start, the bat's motion, and a world without impact noise. Its prior is uniform over a box
  (the serve's own, or a box about the object small enough for a fine grid when the posterior
  is tight), so this is the exact Bayesian answer for that observer, and
  :func:`largest_disk_mass` of it bounds the chance that *any* estimate of the position is
  within a given distance: ``P(|estimate - truth| <= r | readings)`` is the posterior mass of the
  disk of radius r about the estimate, so no estimate does better than the heaviest such disk;
- the shape posterior of an observer who knows the object's pose exactly but not its shape
  (:func:`shape_posterior_knowing_the_pose`). In flight the track does not depend on the
  shape, so silhouettes are all the cameras say about it; an observer who must also infer the
  pose knows less (the pose is independent of the shape a priori), so on average it cannot
  tell the shapes apart sooner;
- through bounces, the shape posterior of an observer who knows the serve's state exactly and
  the bat's motion, but not the shape nor the impact noise
  (:func:`shape_posterior_knowing_the_start`): each shape is followed from the same start by a
  particle filter of its own over the impact noise (the world's physics and noise), whose
  running product of mean likelihoods is that shape's evidence. It sees both the silhouettes
  and how each shape would have bounced; a filter, which must infer the start too, knows less;
- the shape posterior of observers who infer the flight: one who knows the serve's angle and
  spin (:func:`shape_posterior_knowing_the_spin`), and one who knows no more than a filter can,
  the serve's distribution (:func:`shape_posterior_knowing_the_serves`): the Bayes posterior
  itself, exact in impact-free flight as its importance draws grow, and through bounces as
  good as its particle filter of each shape. Its mean top posterior bounds how often *any*
  estimator puts 0.9 on the true shape; how often it does so itself is what the exact
  posterior reaches (not a bound on calibrated forecasts: see
  :func:`shape_posterior_knowing_the_serves`).

The position bounds:

Between serve and first impact the object flies exactly: its track is fixed by six numbers
theta = (x0, y0, vx0, vy0, phi0, omega) (its shape known). Each camera c reads both image
endpoints of each of its frames with independent Gaussian noise sigma_c, so the Fisher
information of the frames is ``sum_c J_c^T J_c / sigma_c^2`` with J_c the Jacobian of camera
c's endpoint values with respect to theta, and no unbiased estimator of the position at time t
can have a smaller covariance than ``A(t) F^-1 A(t)^T``, A(t) the Jacobian of the position at
t. Endpoints off a camera's screen (clipped) carry no information here, which is optimistic
only at the edge. After an impact, an observer told the position, angle and spin it left, and
its velocity but for the impact noise (Eq. (6): each component of the velocity perturbed by
sigma_P / m), has theta = (vx0, vy0) with a Gaussian prior; its Bayesian information adds the
prior's ``I / (sigma_P / m)^2``, and the Van Trees inequality bounds the mean squared error of
*any* estimator of the position, biased or not, by ``A F^-1 A^T`` (F evaluated at the truth).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import numpy as np
from scipy.signal import fftconvolve
from scipy.special import logsumexp

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.camera import CameraReading
from planar_batting_ros.core.config import CameraConfig, WorldConfig
from planar_batting_ros.core.estimator import IMAGE_TOLERANCE
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.resampling import normalized_weights, systematic_resample
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState

# Central-difference step of the bounds' Jacobians (metres, m/s, rad, rad/s alike).
JACOBIAN_STEP = 1e-6
# The shape observer knowing the start resamples a shape's samples when their effective number
# falls below this fraction of them.
OBSERVER_RESAMPLE = 0.5
# The shape observers that infer the flight (knowing the angle and spin, or only the serve's
# distribution): Levenberg-Marquardt rounds of each shape's fit of the flight, and the spread
# of their importance draws per unit of the fit's standard errors.
FIT_ROUNDS = 10
DRAW_INFLATION = 1.5
# Their draws are redone about the weighted samples, at most DRAW_PASSES times in all, while
# their effective number is below ENOUGH_DRAWS of them.
DRAW_PASSES = 3
ENOUGH_DRAWS = 0.25
# A component is redrawn about its weighted draws only when they are at least MOMENT_DRAWS
# effective draws per unknown (fewer give no covariance); it keeps its fit otherwise.
MOMENT_DRAWS = 4
# A fit's endpoint that the fitted flight leaves off the screen costs this much chi-square
# (five noise widths), so that a step cannot lower the cost by losing readings.
LOST_ENDPOINT_COST = 25.0
# The observer knowing only the serve's distribution fits each shape from ANGLE_STARTS angles
# evenly round the turn (an outline of k-fold symmetry has k modes in the angle; an egg seen
# side-on two mirror ones) and draws about every fit whose chi-square is within MODE_MARGIN of
# the shape's best (the rest weigh less than exp(-MODE_MARGIN / 2) of it).
ANGLE_STARTS = 8
MODE_MARGIN = 40.0
# The flight's unknowns, in the order of the fits' parameter vectors: x0, y0, vx0, vy0 [m, m/s],
# phi0 [rad], omega [rad/s].
FLIGHT_UNKNOWNS = 6
ANGLE, SPIN = 4, 5


def _flight_endpoints(simulator: Simulator, cameras: Sequence[CameraConfig],
                      params: np.ndarray, shape: int, times: np.ndarray
                      ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per camera, ``(endpoints (2F,), on_screen (2F,) bool)`` at ``times`` of the flight that
    ``params`` (x0, y0, vx0, vy0, phi0, omega) starts."""
    x0, y0, vx, vy, phi0, omega = params
    track = BodyState.from_arrays(x0, y0, phi0, vx, vy, omega, np.full(len(times), shape))
    simulator.fly(track, times)  # the simulator's own flight, to each time at once
    images = []
    for camera in cameras:
        u_low, u_high, in_front = camera_model.project(simulator.shapes, track, camera)
        w = camera.screen_half_width
        seen = in_front & (u_low > -w) & (u_high < w)
        images.append((np.concatenate([u_low, u_high]), np.concatenate([seen, seen])))
    return images


def _endpoint_jacobians(simulator: Simulator, cameras: Sequence[CameraConfig],
                        params: np.ndarray, shape: int, times: np.ndarray,
                        parameters: Sequence[int]) -> list[np.ndarray]:
    """Per camera, (2F, len(parameters)) central differences of the endpoints of the flight
    ``params`` starts (:func:`_flight_endpoints`) in the flight parameters ``parameters``."""
    columns = []
    for k in parameters:
        delta = np.zeros(6)
        delta[k] = JACOBIAN_STEP
        ahead = _flight_endpoints(simulator, cameras, params + delta, shape, times)
        behind = _flight_endpoints(simulator, cameras, params - delta, shape, times)
        columns.append([(a[0] - b[0]) / (2 * JACOBIAN_STEP) for a, b in zip(ahead, behind)])
    return [np.column_stack(per_camera) for per_camera in zip(*columns)]


def flight_fisher_information(world: WorldConfig, shapes: ShapeCatalog, initial: np.ndarray,
                              duration: float, sigma: float | None = None,
                              cameras: Sequence[CameraConfig] | None = None) -> np.ndarray:
    """(6, 6) Fisher information of every camera's frames from 0 to ``duration`` [s] about the
    flight's parameters (x0, y0, vx0, vy0, phi0, omega) at the first frame.

    ``initial`` is the (7,) state at the first frame (x, y, phi, vx, vy, omega, shape);
    ``cameras`` default to the world's, each with its own noise and rate (``sigma``, if given,
    replaces every camera's noise).
    """
    cameras = world.cameras if cameras is None else cameras
    params = _flight_parameters(initial)
    shape = int(initial[6])
    simulator = Simulator(world, shapes)
    information = np.zeros((6, 6))
    for index, camera in enumerate(cameras):
        noise = camera.noise_stddev if sigma is None else sigma
        times = np.arange(0.0, duration + 1e-9, 1.0 / camera.rate)
        jacobian = _endpoint_jacobians(simulator, [camera], params, shape, times, range(6))[0]
        seen = _flight_endpoints(simulator, [camera], params, shape, times)[0][1]
        jacobian = jacobian[seen & np.isfinite(jacobian).all(axis=1)]
        information += jacobian.T @ jacobian / noise ** 2
    return information


def flight_position_bound(world: WorldConfig, shapes: ShapeCatalog, initial: np.ndarray,
                          duration: float, sigma: float | None = None,
                          cameras: Sequence[CameraConfig] | None = None,
                          velocity_prior_stddev: float | None = None) -> np.ndarray:
    """(2, 2) bound on the covariance of the position at ``duration`` [s] after frames of every
    camera from 0 to then (see the module docstring).

    ``velocity_prior_stddev`` None: the Cramér–Rao bound of an unbiased estimator without a
    prior, all six flight parameters unknown. A number [m/s]: the Van Trees bound on the mean
    squared error of any estimator that is told the first frame's position, angle and spin,
    and whose prior on the velocity is Gaussian about the truth with that deviation per
    component (the impact noise, after a bounce).
    """
    information = flight_fisher_information(world, shapes, initial, duration, sigma, cameras)
    if velocity_prior_stddev is None:
        a = np.zeros((2, 6))
        a[0, 0] = a[1, 1] = 1.0
        a[0, 2] = a[1, 3] = duration
        return a @ np.linalg.pinv(information) @ a.T
    velocity = information[2:4, 2:4] + np.eye(2) / velocity_prior_stddev ** 2
    return duration ** 2 * np.linalg.inv(velocity)


def _frame_log_likelihood(shapes: ShapeCatalog, bodies, cameras: Sequence[CameraConfig],
                          readings: Sequence[CameraReading | None], floor: float,
                          iterations: Sequence[int] | None = None) -> np.ndarray:
    """(N,) log-likelihood of one frame's readings (one per camera, None: not received) for
    each body: the cameras' own log-likelihoods, added."""
    total = 0.0
    for k, (camera, reading) in enumerate(zip(cameras, readings)):
        if reading is None:
            continue
        steps = camera_model.NEWTON_ITERATIONS if iterations is None else iterations[k]
        total = total + camera_model.image_log_likelihood(shapes, bodies, camera, reading,
                                                          floor, steps)
    return np.broadcast_to(total, (len(bodies),)) if np.ndim(total) == 0 else total


def shape_posterior_knowing_the_pose(world: WorldConfig, shapes: ShapeCatalog,
                                     truths: np.ndarray, readings: Sequence,
                                     floor: float = camera_model.DEFAULT_FLOOR) -> np.ndarray:
    """(F, S) posterior over the S shapes after each of F frames, for an observer who knows
    the pose of every frame (``truths`` (F, 7) rows x, y, phi, ...) and starts from a uniform
    prior: each shape's silhouette at that pose, weighed by every camera's likelihood of the
    frame's readings (``readings[f]``: one per camera of the world; the filter's own model,
    outlier floor included)."""
    count = len(shapes)
    candidates = np.arange(count)
    log_posterior = np.zeros(count)
    posteriors = np.empty((len(truths), count))
    for k, (truth, frame) in enumerate(zip(truths, readings)):
        poses = BodyState.from_arrays(truth[0], truth[1], truth[2], 0.0, 0.0, 0.0, candidates)
        log_posterior += _frame_log_likelihood(shapes, poses, world.cameras, frame, floor)
        posteriors[k] = normalized_weights(log_posterior)
    return posteriors


def shape_posterior_knowing_the_start(simulator: Simulator, world: WorldConfig,
                                      start: np.ndarray, start_time: float,
                                      frame_times: np.ndarray, readings: Sequence,
                                      bat: JointTrack, rng: np.random.Generator,
                                      samples: int = 256, step: float = 0.005,
                                      floor: float = camera_model.DEFAULT_FLOOR) -> np.ndarray:
    """(F, S) posterior over the S shapes after each frame, for an observer who knows the state
    ``start`` (7,) at ``start_time`` and the bat's motion ``bat``, and starts from a uniform
    prior.

    Each shape is followed by ``samples`` copies of ``start`` (:func:`_follow_shapes`).
    """
    count = len(simulator.shapes)
    rows = np.repeat(np.asarray(start, dtype=float)[None, :], count * samples, axis=0)
    rows[:, 6] = np.repeat(np.arange(count), samples)
    return _follow_shapes(simulator, world, BodyState.from_matrix(rows),
                          np.full((count, samples), -math.log(samples)), start_time,
                          frame_times, readings, bat, rng, step, floor)


def _follow_shapes(simulator: Simulator, world: WorldConfig, bodies: BodyState,
                   log_weights: np.ndarray, start_time: float, frame_times: np.ndarray,
                   readings: Sequence, bat: JointTrack, rng: np.random.Generator, step: float,
                   floor: float, resample_from: int = 0) -> np.ndarray:
    """(F, S) shape posterior after each frame from a uniform prior, each shape's evidence
    estimated by a particle filter of its own: ``bodies`` (S * M, shape-major, M samples a
    shape at ``start_time``) with ``log_weights`` (S, M), their prior over the unknowns as
    importance weights (their exponentials sum to the prior's mass each draw stands for).

    The samples are simulated in steps of ``step`` (the world's physics period) with the
    world's impact noise and weighed by every camera's likelihood of each frame's readings
    (``readings[f]``, one per camera). A shape's evidence is the product over frames of its
    samples' weighted mean likelihood (the standard unbiased estimate of a particle filter's
    marginal likelihood); its samples are resampled among themselves (systematic) when their
    effective number falls below OBSERVER_RESAMPLE of them, from frame ``resample_from`` on, so
    that after a bounce the samples the readings favour carry the evidence on (in flight from
    one known start they are all alike, and the evidence is exact). Draws spread over a
    flight's unknowns are not resampled in that flight: copies of a draw fly alike, and the
    frames after it would weigh fewer distinct draws (the evidence ratio of two shapes was
    0.6 nats off that way, on 2,048 draws, where the draws kept whole are within 0.07).
    """
    count, samples = log_weights.shape
    top = log_weights.max(axis=1, keepdims=True)
    log_evidence = top[:, 0] + np.log(np.exp(log_weights - top).sum(axis=1))
    log_weights = log_weights - log_evidence[:, None]  # normalised per shape
    posteriors = np.empty((len(frame_times), count))
    time = start_time
    for k, (frame_time, frame) in enumerate(zip(frame_times, readings)):
        simulator.step_through(bodies, bat, time, frame_time, step, rng)
        time = max(time, frame_time)
        joint = log_weights + _frame_log_likelihood(simulator.shapes, bodies, world.cameras,
                                                    frame, floor).reshape(count, samples)
        top = joint.max(axis=1, keepdims=True)
        increment = top[:, 0] + np.log(np.exp(joint - top).sum(axis=1))
        log_evidence += increment
        log_weights = joint - increment[:, None]
        posteriors[k] = normalized_weights(log_evidence)
        if k < resample_from:
            continue
        weights = np.exp(log_weights)
        effective = 1.0 / np.sum(weights ** 2, axis=1)
        for shape in np.flatnonzero(effective < OBSERVER_RESAMPLE * samples):
            chosen = systematic_resample(weights[shape], samples, rng) + shape * samples
            bodies.put(np.arange(shape * samples, (shape + 1) * samples), bodies.take(chosen))
            log_weights[shape] = -math.log(samples)
    return posteriors


def shape_posterior_knowing_the_spin(simulator: Simulator, world: WorldConfig,
                                     start: np.ndarray, start_time: float,
                                     frame_times: np.ndarray, readings: Sequence,
                                     bat: JointTrack, flight_frames: int,
                                     rng: np.random.Generator, samples: int = 256,
                                     step: float = 0.005,
                                     floor: float = camera_model.DEFAULT_FLOOR
                                     ) -> tuple[np.ndarray, np.ndarray]:
    """(F, S) posterior over the S shapes after each frame, for an observer who knows the
    object's angle and spin ``start[2], start[5]`` at ``start_time`` and the bat's motion,
    but neither where the centre of mass is nor how fast it moves, nor the shape nor the
    impact noise, and starts from a uniform prior on the shape; and (S,) the effective number
    of each shape's first draws over the first ``flight_frames`` frames (impact-free flight).

    It knows less than the observer knowing the serve's state: a near-round outline (the
    rounded triangle, the egg) seen at one angle by two cameras looks like a disk whose centre
    of mass is moved, since each camera sees only where the silhouette's middle is and how
    wide it is, and the two middles are matched by a shift in the plane; only the turning of
    the outline and the widths' percent tell them apart. An observer who knows the centre of
    mass sees the shift itself.

    Each shape's evidence integrates the frames' likelihood over the flight's four unknowns
    (x0, y0, vx0, vy0) under the serve's flat prior (flat over the posterior's millimetres),
    by :func:`_flight_draws`; the draws are then followed through the bounces by
    :func:`_follow_shapes`. Exact as the samples grow, where the draws cover the posterior;
    the effective numbers say how well they do.
    """
    return _infer_the_flight(simulator, world, start, start_time, frame_times, readings, bat,
                             flight_frames, rng, samples, step, floor, free=(0, 1, 2, 3),
                             angles=[float(start[2])])


def shape_posterior_knowing_the_serves(simulator: Simulator, world: WorldConfig,
                                       start: np.ndarray, start_time: float,
                                       frame_times: np.ndarray, readings: Sequence,
                                       bat: JointTrack, flight_frames: int,
                                       rng: np.random.Generator, samples: int = 256,
                                       step: float = 0.005,
                                       floor: float = camera_model.DEFAULT_FLOOR
                                       ) -> tuple[np.ndarray, np.ndarray]:
    """The shape posterior of an observer who knows no more than a filter can: the serve's
    distribution (the angle uniform over the turn, the spin uniform in the world's
    ``serve.spin_range``, the centre of mass and its velocity flat over the posterior's
    millimetres), the bat's motion and the physics; as
    :func:`shape_posterior_knowing_the_spin` returns.

    This is the Bayes posterior of the shape given the readings, the one a filter
    approximates; no estimator can know more. So the mean over serves of its largest posterior
    bounds the fraction of serves in which *any* estimator puts 0.9 on the true shape (it puts
    0.9 on at most one shape, which is the true one with at most that chance), and the
    fraction of serves in which it puts 0.9 on the true shape is what the exact posterior
    reaches. That fraction bounds no calibrated forecast: a threshold is no proper score, and
    a forecast coarser than the posterior can cross it more often while its claims stay right
    as often as they say on average (half the serves at 0.99 on a shape and half at 0.85,
    pooled, are all at 0.92), at a worse log score. It knows less than the observer knowing
    the angle and spin: a shape whose outline turns pays for the angles and spins the readings
    rule out (the Occam factor), which a disk, the same at every angle, does not.

    Each shape's evidence integrates over all six unknowns of the flight (:func:`_flight_draws`
    about fits from ANGLE_STARTS angles), the draws then followed through the bounces.
    """
    period = 2.0 * math.pi
    angles = [float(start[2]) + period * j / ANGLE_STARTS for j in range(ANGLE_STARTS)]
    return _infer_the_flight(simulator, world, start, start_time, frame_times, readings, bat,
                             flight_frames, rng, samples, step, floor,
                             free=tuple(range(FLIGHT_UNKNOWNS)), angles=angles)


def _infer_the_flight(simulator: Simulator, world: WorldConfig, start: np.ndarray,
                      start_time: float, frame_times: np.ndarray, readings: Sequence,
                      bat: JointTrack, flight_frames: int, rng: np.random.Generator,
                      samples: int, step: float, floor: float, free: tuple, angles: list
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The observers inferring the flight's unknowns ``free`` (indices into the parameters
    x0, y0, vx0, vy0, phi0, omega; the others are ``start``'s), fits started from each of
    ``angles``: per shape, importance draws over the first ``flight_frames`` frames, then
    followed by :func:`_follow_shapes`."""
    shapes = simulator.shapes
    count = len(shapes)
    times = np.asarray(frame_times, dtype=float) - float(start_time)
    flight = times[:flight_frames], readings[:flight_frames]
    serve = world.serve
    prior_scale = np.array([np.ptp(serve.x_range) / 2.0, np.ptp(serve.y_range) / 2.0,
                            serve.speed_range, serve.speed_range,
                            math.pi / math.sqrt(3.0),  # a uniform angle's spread
                            max(serve.spin_range, 1e-3) / math.sqrt(3.0)])[list(free)]
    measured = _endpoints_read(world.cameras, flight[1])
    effective = np.empty(count)
    rows, log_weights = [], []
    for shape in range(count):
        modes = [_fit_flight(simulator, world.cameras, measured, _with_angle(start, angle),
                             shape, flight[0], prior_scale, free) for angle in angles]
        best = min(cost for _, _, cost in modes)
        modes = [(centre, covariance) for centre, covariance, cost in modes
                 if cost <= best + MODE_MARGIN]
        drawn, log_prior, effective[shape] = _flight_draws(
            simulator, world, start, shape, flight, modes, free, samples, rng, floor)
        rows.append(drawn)
        log_weights.append(log_prior)
    bodies = _drawn_bodies(np.concatenate(rows), start, free,
                           np.repeat(np.arange(count), samples))
    posteriors = _follow_shapes(simulator, world, bodies, np.array(log_weights), start_time,
                                frame_times, readings, bat, rng, step, floor,
                                resample_from=flight_frames)
    return posteriors, effective


def _with_angle(start: np.ndarray, angle: float) -> np.ndarray:
    moved = np.array(start, dtype=float)
    moved[2] = angle
    return moved


def _flight_parameters(start: np.ndarray) -> np.ndarray:
    """(6,) x0, y0, vx0, vy0, phi0, omega of the state ``start`` (7,)."""
    return np.array([start[0], start[1], start[3], start[4], start[2], start[5]], dtype=float)


def _endpoints_read(cameras: Sequence[CameraConfig], readings: Sequence) -> list:
    """Per camera: the frames' endpoints as values (2F,) (u_min then u_max), which of them are
    on the screen, and the camera's noise."""
    measured = []
    for index, camera in enumerate(cameras):
        frames = [frame[index] for frame in readings]
        values = np.concatenate([
            [float(r.u_min) if r is not None and r.visible else math.nan for r in frames],
            [float(r.u_max) if r is not None and r.visible else math.nan for r in frames]])
        w = camera.screen_half_width
        on_screen = np.isfinite(values) & (np.abs(np.nan_to_num(values, nan=w)) < w)
        measured.append((values, on_screen, camera.noise_stddev))
    return measured


def _flight_draws(simulator: Simulator, world: WorldConfig, start: np.ndarray, shape: int,
                  flight: tuple, modes: list, free: tuple, samples: int,
                  rng: np.random.Generator, floor: float) -> tuple[np.ndarray, np.ndarray, float]:
    """``samples`` importance draws of the unknowns ``free`` from an even mixture of Gaussians
    about the fits ``modes`` ((centre, covariance) each, the covariance times DRAW_INFLATION
    squared), with their log weights under the serve's prior (``-log q - log samples``, up to
    a constant alike for every shape; minus infinity for a spin outside the serve's range),
    and their effective number over the ``flight`` (times, readings). While too few carry the
    flight's weight, each component is redrawn about the draws it is responsible for (a fit
    whose basin misses the posterior: a shape the readings rule out bends the likelihood),
    where they are enough for a covariance."""
    angle = free.index(ANGLE) if ANGLE in free else None
    spin = free.index(SPIN) if SPIN in free else None
    for _ in range(DRAW_PASSES):
        if spin is not None:
            # A shape the readings rule out may fit best at a spin no serve has: its draws
            # then start from the nearest the serve allows, so that some are inside.
            modes = [(_clipped(centre, spin, world.serve.spin_range), covariance)
                     for centre, covariance in modes]
        factors = [DRAW_INFLATION * np.linalg.cholesky(covariance) for _, covariance in modes]
        component = rng.integers(len(modes), size=samples)
        normal = rng.standard_normal((samples, len(free)))
        drawn = np.array([modes[c][0] for c in component]) + np.einsum(
            "nij,nj->ni", np.array(factors)[component], normal)
        if angle is not None:
            drawn[:, angle] = _wrapped(drawn[:, angle])
        log_q = _mixture_log_density(drawn, [centre for centre, _ in modes], factors, angle)
        log_mixture = logsumexp(log_q, axis=0) - math.log(len(modes))
        log_prior = -log_mixture - math.log(samples)
        if spin is not None:
            log_prior[np.abs(drawn[:, spin]) > world.serve.spin_range] = -math.inf
        weights = normalized_weights(log_prior + _flight_log_likelihood(
            simulator, world.cameras, start, shape, drawn, free, *flight, floor))
        effective = 1.0 / float(np.sum(weights ** 2))
        if effective >= ENOUGH_DRAWS * samples:
            break
        responsibility = np.exp(log_q - log_mixture) / len(modes) * weights  # (modes, M)
        modes = [_weighted_moments(drawn, r, angle, mode[0])
                 if _effective_count(r) >= MOMENT_DRAWS * len(free) else mode
                 for r, mode in zip(responsibility, modes)]
    return drawn, log_prior, effective


def _mixture_log_density(drawn: np.ndarray, centres: list, factors: list,
                         angle: int | None) -> np.ndarray:
    """(modes, M) log densities (less the constant (2 pi)^(d/2)) of each mixture component at
    the ``drawn`` points, the angle (column ``angle``) wrapped: a component wide in the angle
    (a disk's, which nothing sees) has mass in every turn."""
    turns = range(-3, 4) if angle is not None else (0,)
    densities = []
    for centre, factor in zip(centres, factors):
        inverse = np.linalg.inv(factor)
        log_norm = float(np.sum(np.log(np.diag(factor))))
        per_turn = []
        for turn in turns:
            offset = drawn - centre
            if angle is not None:
                offset[:, angle] += 2.0 * math.pi * turn
            z = offset @ inverse.T
            per_turn.append(-0.5 * np.sum(z * z, axis=1) - log_norm)
        densities.append(logsumexp(per_turn, axis=0))
    return np.array(densities)


def _clipped(centre: np.ndarray, index: int, bound: float) -> np.ndarray:
    clipped = centre.copy()
    clipped[index] = min(max(clipped[index], -bound), bound)
    return clipped


def _effective_count(weights: np.ndarray) -> float:
    """The effective number of draws of unnormalised ``weights`` (0 when all are zero)."""
    top = float(weights.max())
    if not top > 0:
        return 0.0
    scaled = weights / top  # weights of 1e-170 would square to zero
    return float(scaled.sum()) ** 2 / float(np.sum(scaled ** 2))


def _weighted_moments(drawn: np.ndarray, weights: np.ndarray, angle: int | None,
                      centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The weighted mean and covariance of ``drawn``, the angle as offsets about ``centre``'s."""
    offsets = drawn - centre
    if angle is not None:
        offsets[:, angle] = _wrapped(offsets[:, angle])
    weights = weights / weights.sum()
    mean = weights @ offsets
    covariance = np.cov(offsets.T, aweights=weights) + 1e-12 * np.eye(len(centre))
    return centre + mean, covariance


def _wrapped(angle):
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


def _drawn_bodies(drawn: np.ndarray, start: np.ndarray, free: tuple, shape) -> BodyState:
    """Bodies at the ``drawn`` values of the flight's unknowns ``free``, the others
    ``start``'s."""
    params = np.repeat(_flight_parameters(start)[None, :], len(drawn), axis=0)
    params[:, list(free)] = drawn
    return BodyState.from_arrays(params[:, 0], params[:, 1], params[:, 4], params[:, 2],
                                 params[:, 3], params[:, 5], shape)


def _flight_log_likelihood(simulator: Simulator, cameras: Sequence[CameraConfig], start,
                           shape: int, drawn: np.ndarray, free: tuple, times, readings,
                           floor: float) -> np.ndarray:
    """(M,) log-likelihood of the frames ``readings`` at ``times`` for the flights from the
    ``drawn`` values of the unknowns ``free``."""
    bodies = _drawn_bodies(drawn, start, free, shape)
    total = np.zeros(len(drawn))
    for elapsed, frame in zip(times, readings):
        moved = bodies.copy()
        simulator.fly(moved, elapsed)
        total += _frame_log_likelihood(simulator.shapes, moved, cameras, frame, floor)
    return total


def _fit_flight(simulator: Simulator, cameras: Sequence[CameraConfig], measured: list,
                start: np.ndarray, shape: int, times: np.ndarray, prior_scale: np.ndarray,
                free: tuple = (0, 1, 2, 3)) -> tuple[np.ndarray, np.ndarray, float]:
    """Least squares of one shape's flight from ``start`` to the on-screen endpoints
    ``measured`` (per camera: values (2F,), on-screen mask, noise) in the unknowns ``free``
    (the others ``start``'s), by FIT_ROUNDS rounds of Levenberg-Marquardt from ``start``:
    the fitted unknowns, their covariance (the inverse of the Gauss-Newton information plus
    ``prior_scale``'s, so that a flight of a frame or two, or an unknown the readings do not
    see, still gives a proposal) and the fit's chi-square."""
    params = _flight_parameters(start)
    free = list(free)
    prior_information = np.diag(np.asarray(prior_scale, dtype=float) ** -2.0)

    def cost_and_jacobian(values):
        params[free] = values
        predicted = _flight_endpoints(simulator, cameras, params, shape, times)
        jacobian = np.concatenate([
            j / noise for j, (_, _, noise) in zip(
                _endpoint_jacobians(simulator, cameras, params, shape, times, free),
                measured)])
        residual = np.concatenate([(values - p[0]) / noise
                                   for p, (values, _, noise) in zip(predicted, measured)])
        read = np.concatenate([on_screen for _, on_screen, _ in measured])
        used = np.concatenate([p[1] for p in predicted]) & read
        used &= np.isfinite(residual) & np.isfinite(jacobian).all(axis=1)
        cost = float(residual[used] @ residual[used]) + LOST_ENDPOINT_COST * int(
            np.count_nonzero(read & ~used))
        return cost, residual[used], jacobian[used]

    values = params[free].copy()
    cost, residual, jacobian = cost_and_jacobian(values)
    damping = 1e-3
    for _ in range(FIT_ROUNDS):
        information = jacobian.T @ jacobian + prior_information
        trial = values + np.linalg.solve(
            information + damping * np.diag(np.diag(information)), jacobian.T @ residual)
        trial_cost, trial_residual, trial_jacobian = cost_and_jacobian(trial)
        if trial_cost < cost:
            values, cost, residual, jacobian = trial, trial_cost, trial_residual, trial_jacobian
            damping *= 0.3
        else:
            damping *= 10.0
    if ANGLE in free:
        values[free.index(ANGLE)] = float(_wrapped(values[free.index(ANGLE)]))
    return values, np.linalg.inv(jacobian.T @ jacobian + prior_information), cost


def grid_about(center: Sequence[float], half_width: float, spacing: float,
               limits: tuple | None = None) -> tuple[float, float, float, float]:
    """(x_low, x_high, y_low, y_high): the box of ``half_width`` [m] about ``center``, within
    ``limits`` (the same form) if given."""
    box = (center[0] - half_width, center[0] + half_width,
           center[1] - half_width, center[1] + half_width)
    if limits is None:
        return box
    return (max(box[0], limits[0]), min(box[1], limits[1]),
            max(box[2], limits[2]), min(box[3], limits[3]))


def position_posteriors_knowing_the_rest(simulator: Simulator, world: WorldConfig,
                                         start: np.ndarray, start_time: float,
                                         frame_times: np.ndarray, readings: Sequence,
                                         bat: JointTrack, box: tuple, spacing: float = 0.02,
                                         step: float = 0.005, floor: float = 0.0
                                         ) -> Iterator[tuple[np.ndarray, np.ndarray, float]]:
    """The position posterior, after each of ``frame_times``, of an observer who knows all of
    the state ``start`` (7,) at ``start_time`` but its position, and the bat's motion ``bat``,
    in a world whose impacts are exact (simulated without impact noise).

    The prior is uniform over ``box`` (x_low, x_high, y_low, y_high [m]), on a grid of
    ``spacing`` [m] without the points where the body would overlap a wall or the bat; each
    point is simulated through the frames in steps of ``step`` (the world's physics period)
    and weighed by every camera's likelihood of the frame's readings (``readings[f]``, one per
    camera; ``floor``: 0 is the world's own cameras, which have no outliers).

    Yields, after each frame, ``(positions (M, 2) [m], weights (M,), edge)``: the grid points
    where they are then, their posterior weights (summing to one), and the weight of the
    points on the box's outermost ring of the grid (a box that cuts off a posterior's tail
    shows there; a box about the object is only an exact prior when that is negligible).
    ``positions`` is the simulation's own array, valid until the next frame is asked for.
    """
    x_low, x_high, y_low, y_high = box
    xs, ys = np.meshgrid(np.arange(x_low, x_high + 1e-9, spacing),
                         np.arange(y_low, y_high + 1e-9, spacing))
    ring = np.zeros(xs.shape, dtype=bool)
    ring[0, :] = ring[-1, :] = ring[:, 0] = ring[:, -1] = True
    rows = np.repeat(np.asarray(start, dtype=float)[None, :], xs.size, axis=0)
    rows[:, 0], rows[:, 1] = xs.ravel(), ys.ravel()
    bodies = BodyState.from_matrix(rows)
    kept = np.flatnonzero(~simulator.overlapping(bodies, bat.state_at(start_time)[0]))
    bodies, ring = bodies.take(kept), ring.ravel()[kept]
    iterations = [camera_model.newton_iterations(simulator.shapes, camera, world.table_box(),
                                                 IMAGE_TOLERANCE * camera.noise_stddev)
                  for camera in world.cameras]
    log_likelihood = np.zeros(len(bodies))
    time = start_time
    for frame_time, frame in zip(frame_times, readings):
        simulator.step_through(bodies, bat, time, frame_time, step, None, 0.0)
        time = max(time, frame_time)
        log_likelihood += _frame_log_likelihood(simulator.shapes, bodies, world.cameras, frame,
                                                floor, iterations)
        weights = normalized_weights(log_likelihood)
        yield bodies.position, weights, float(weights[ring].sum())


# Weights below this share of the largest are left out of largest_disk_mass's histogram (and
# their total added to the upper bound), so that a far-flung tail does not blow up its extent.
NEGLIGIBLE_WEIGHT = 1e-12


def largest_disk_mass(positions: np.ndarray, weights: np.ndarray, radius: float,
                      cell: float | None = None) -> tuple[float, float]:
    """``(lower, upper)``: brackets of the largest total weight a disk of ``radius`` can hold
    of the weighted points ``positions`` (M, 2).

    The weights are binned in square cells of side ``cell`` (default ``radius / 20``). Any disk
    of radius r about a point c lies within the cells whose centres are at most r + sqrt(2) cell
    from the centre of c's cell, and the disk about a cell's centre contains every cell whose
    centre is within r - cell / sqrt(2) of it; the heaviest such sums of cells, over all
    cells, are the bounds (a 2-D convolution).
    """
    cell = radius / 20.0 if cell is None else cell
    weights = np.asarray(weights, dtype=float)
    kept = weights > NEGLIGIBLE_WEIGHT * weights.max()
    points = positions[kept]
    low = points.min(axis=0)
    index = np.floor((points - low) / cell).astype(np.intp)
    grid = np.zeros(tuple(index.max(axis=0) + 1))
    np.add.at(grid, (index[:, 0], index[:, 1]), weights[kept])

    def heaviest(reach: float) -> float:
        span = int(math.floor(reach / cell))
        offsets = np.arange(-span, span + 1) * cell
        disk = (np.hypot(*np.meshgrid(offsets, offsets)) <= reach).astype(float)
        return float(fftconvolve(grid, disk, mode="full").max())

    lower = heaviest(radius - cell / math.sqrt(2.0)) if radius > cell / math.sqrt(2.0) else 0.0
    upper = heaviest(radius + math.sqrt(2.0) * cell) + float(weights[~kept].sum())
    return max(0.0, lower), min(1.0, upper)
