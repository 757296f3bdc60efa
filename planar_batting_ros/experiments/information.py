"""What *any* estimator can know of the object from the camera, in flight and through bounces.

Measures, all optimistic for any real estimator:

- the Cramér–Rao bound on the position (:func:`flight_position_bound`);
- through bounces, the posterior over the position of an observer who knows everything else
  (:func:`position_posteriors_knowing_the_rest`): the shape, angle, velocity and spin at the
  start, the bat's motion, and a world without impact noise. Its prior is the serve's own
  distribution, so this is the exact Bayesian answer for that observer, and
  :func:`largest_disk_mass` of it bounds the chance that *any* estimate of the position is
  within a given distance: ``P(|estimate - truth| <= r | readings)`` is the posterior mass of the
  disk of radius r about the estimate, so no estimate does better than the heaviest such disk;
- the shape posterior of an observer who knows the object's pose exactly but not its shape
  (:func:`shape_posterior_knowing_the_pose`). In flight the track does not depend on the
  shape, so silhouettes are all the camera says about it; an observer who must also infer the
  pose knows less (the pose is independent of the shape a priori), so on average it cannot
  tell the shapes apart sooner;
- through bounces, the shape posterior of an observer who knows the serve's state exactly and
  the bat's motion, but not the shape nor the impact noise
  (:func:`shape_posterior_knowing_the_start`): each shape is simulated from the same start
  with the world's own physics and noise, and its likelihood of the readings averaged over
  the noise (Monte Carlo). It sees both the silhouettes and how each shape would have
  bounced; a filter, which must infer the start too, knows less.

The position bound:

Between serve and first impact the object flies exactly: its track is fixed by six numbers
theta = (x0, y0, vx0, vy0, phi0, omega) (its shape known). Each camera frame reads both image
endpoints with independent Gaussian noise sigma, so the Fisher information of n frames is
``J^T J / sigma^2`` with J the Jacobian of the 2n endpoint values with respect to theta, and no
unbiased estimator of the position at time t can have a smaller covariance than
``A(t) F^-1 A(t)^T``, A(t) the Jacobian of the position at t. (Clipping at the screen edge only
removes information, so this bound is optimistic there.) Used to judge the filter: its error
cannot beat this, whatever it does.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
from scipy.signal import fftconvolve

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import IMAGE_TOLERANCE
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.resampling import log_mean_exp, normalized_weights
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState


def _endpoints(simulator: Simulator, world: WorldConfig, params: np.ndarray, shape: int,
               times: np.ndarray) -> np.ndarray:
    """Both image endpoints at ``times`` of the flight that ``params`` starts."""
    x0, y0, vx, vy, phi0, omega = params
    track = BodyState.from_arrays(x0, y0, phi0, vx, vy, omega, np.full(len(times), shape))
    simulator.fly(track, times)  # the simulator's own flight, to each time at once
    u_low, u_high, _ = camera_model.project(simulator.shapes, track, world.camera)
    return np.concatenate([u_low, u_high])


def flight_position_bound(world: WorldConfig, shapes: ShapeCatalog, initial: np.ndarray,
                          duration: float, sigma: float | None = None) -> np.ndarray:
    """(2, 2) Cramér–Rao bound on the position at ``duration`` after frames from 0 to then.

    ``initial`` is the (7,) state at the first frame (x, y, phi, vx, vy, omega, shape).
    """
    sigma = world.camera.noise_stddev if sigma is None else sigma
    times = np.arange(0.0, duration + 1e-9, 1.0 / world.camera.rate)
    params = np.array([initial[0], initial[1], initial[3], initial[4], initial[2], initial[5]])
    shape = int(initial[6])
    simulator = Simulator(world, shapes)
    step = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6])
    jacobian = np.empty((2 * len(times), 6))
    for k in range(6):
        delta = np.zeros(6)
        delta[k] = step[k]
        jacobian[:, k] = (_endpoints(simulator, world, params + delta, shape, times)
                          - _endpoints(simulator, world, params - delta, shape, times)) / (
                              2 * step[k])
    information = jacobian.T @ jacobian / sigma ** 2
    covariance = np.linalg.pinv(information)
    a = np.zeros((2, 6))
    a[0, 0] = a[1, 1] = 1.0
    a[0, 2] = a[1, 3] = duration
    return a @ covariance @ a.T


def shape_posterior_knowing_the_pose(world: WorldConfig, shapes: ShapeCatalog,
                                     truths: np.ndarray, readings: list,
                                     floor: float = camera_model.DEFAULT_FLOOR) -> np.ndarray:
    """(F, S) posterior over the S shapes after each of F frames, for an observer who knows
    the pose of every frame (``truths`` (F, 7) rows x, y, phi, ...) and starts from a uniform
    prior: each shape's silhouette at that pose, weighed by the camera's likelihood of the
    frame's reading (the filter's own model, outlier floor included)."""
    count = len(shapes)
    candidates = np.arange(count)
    log_posterior = np.zeros(count)
    posteriors = np.empty((len(truths), count))
    for k, (truth, reading) in enumerate(zip(truths, readings)):
        poses = (np.tile(truth[:2], (count, 1)), np.full(count, truth[2]), candidates)
        u_low, u_high, in_front = camera_model.project(shapes, poses, world.camera)
        log_posterior += camera_model.log_likelihood(reading, u_low, u_high, in_front,
                                                     world.camera, floor)
        weights = np.exp(log_posterior - log_posterior.max())
        posteriors[k] = weights / weights.sum()
    return posteriors


def shape_posterior_knowing_the_start(simulator: Simulator, world: WorldConfig,
                                      start: np.ndarray, start_time: float,
                                      frame_times: np.ndarray, readings: list,
                                      bat: JointTrack, rng: np.random.Generator,
                                      samples: int = 64, step: float = 0.005,
                                      floor: float = camera_model.DEFAULT_FLOOR) -> np.ndarray:
    """(F, S) posterior over the S shapes after each frame, for an observer who knows the state
    ``start`` (7,) at ``start_time`` and the bat's motion ``bat``, and starts from a uniform
    prior. Each shape is simulated ``samples`` times from ``start`` in steps of ``step``
    (the world's physics period) with the world's impact noise; its likelihood of the readings
    is the mean over those samples (no resampling: a few seconds of bounces keep enough of
    them near the truth)."""
    count = len(simulator.shapes)
    rows = np.repeat(np.asarray(start, dtype=float)[None, :], count * samples, axis=0)
    rows[:, 6] = np.repeat(np.arange(count), samples)
    bodies = BodyState.from_matrix(rows)
    log_likelihood = np.zeros(count * samples)
    posteriors = np.empty((len(frame_times), count))
    time = start_time
    for k, (frame_time, reading) in enumerate(zip(frame_times, readings)):
        simulator.step_through(bodies, bat, time, frame_time, step, rng)
        time = max(time, frame_time)
        u_low, u_high, in_front = camera_model.project(simulator.shapes, bodies, world.camera)
        log_likelihood += camera_model.log_likelihood(reading, u_low, u_high, in_front,
                                                      world.camera, floor)
        per_shape = np.array([log_mean_exp(block) for block in
                              log_likelihood.reshape(count, samples)])
        posteriors[k] = normalized_weights(per_shape)
    return posteriors


def position_posteriors_knowing_the_rest(simulator: Simulator, world: WorldConfig,
                                         start: np.ndarray, start_time: float,
                                         frame_times: np.ndarray, readings: list,
                                         bat: JointTrack, box: tuple, spacing: float = 0.02,
                                         step: float = 0.005, floor: float = 0.0
                                         ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The position posterior, after each of ``frame_times``, of an observer who knows all of
    the state ``start`` (7,) at ``start_time`` but its position, and the bat's motion ``bat``,
    in a world whose impacts are exact (simulated without impact noise).

    The prior is uniform over ``box`` (x_low, x_high, y_low, y_high [m]), on a grid of
    ``spacing`` [m] without the points where the body would overlap a wall or the bat; each
    point is simulated through the frames in steps of ``step`` (the world's physics period)
    and weighed by the camera's likelihood of the readings (``floor``: 0 is the world's own
    camera, which has no outliers). A spacing of 0.02 m resolves the posterior of this world's
    camera: halving it moved :func:`largest_disk_mass` by at most 0.003 on its serves.

    Yields, after each frame, ``(positions (M, 2) [m], weights (M,))``: the grid points where
    they are then and their posterior weights (summing to one). ``positions`` is the
    simulation's own array, valid until the next frame is asked for.
    """
    x_low, x_high, y_low, y_high = box
    xs, ys = np.meshgrid(np.arange(x_low, x_high + 1e-9, spacing),
                         np.arange(y_low, y_high + 1e-9, spacing))
    rows = np.repeat(np.asarray(start, dtype=float)[None, :], xs.size, axis=0)
    rows[:, 0], rows[:, 1] = xs.ravel(), ys.ravel()
    bodies = BodyState.from_matrix(rows)
    bodies = bodies.take(np.flatnonzero(~simulator.overlapping(bodies,
                                                               bat.state_at(start_time)[0])))
    iterations = camera_model.newton_iterations(
        simulator.shapes, world.camera, world.table_box(),
        IMAGE_TOLERANCE * world.camera.noise_stddev)
    log_likelihood = np.zeros(len(bodies))
    time = start_time
    for frame_time, reading in zip(frame_times, readings):
        simulator.step_through(bodies, bat, time, frame_time, step, None, 0.0)
        time = max(time, frame_time)
        log_likelihood += camera_model.image_log_likelihood(
            simulator.shapes, bodies, world.camera, reading, floor, iterations)
        yield bodies.position, normalized_weights(log_likelihood)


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
