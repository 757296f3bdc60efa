"""How well *any* estimator can know the object in flight, from what the camera gives.

Two measures, both optimistic for any real estimator:

- the Cramér–Rao bound on the position (:func:`flight_position_bound`);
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

import numpy as np

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.config import WorldConfig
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
