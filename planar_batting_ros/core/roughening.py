"""Roughening of a resampled particle set: jitter shaped like the set's weighted covariance.

Flight is deterministic, so copies made by resampling would stay copies; the jitter keeps the
set diverse (a regularised particle filter, Musso, Oudjane and Le Gland 2001). It is drawn from

    N(0, S Sigma S + diag(floor^2)),

``S`` the diagonal matrix of the bandwidths ``scale``, ``Sigma`` the weighted covariance of the
set's 6-D states (x, y, phi, vx, vy, omega; the angle as offsets about its circular mean,
wrapped to a half turn either side, so that a set straddling +-pi is not taken for a wide one)
before resampling. Shaped by the whole covariance, the jitter keeps the correlations a tracked
flight builds up between position and velocity: jitter drawn per coordinate moved a particle's
position without the velocity that goes with it, and with a sharp camera such particles were all
rejected, so the set could not move to follow a posterior it had left (with two cameras of noise
0.01, sets collapsed 0.1-0.2 m off the truth and stayed there). The floors keep a collapsed set
from freezing.

Given a box, the kernel is truncated to it: a jitter that would carry a centre of mass out of
the box (beyond a wall) is not applied, and the particle stays where it was, since no state
there has prior mass. A set spread over the table (after a drain) has a covariance of metres;
without the box its jitter threw up to two thirds of a set beyond the walls, where no camera
sees it (so "not visible" fits it best), and the physics of bodies on a wall's far side took a
planner's look-ahead 40 s.

Given a speed and a spin limit, the kernel is truncated to them the same way: a jitter that
would take a state past a limit and past its own speed or spin is not applied. Jitter
compounds. A resampling from weights the readings leave flat (the object out of sight) and
its jitter widen the set by ``1 + scale^2`` in variance, so the directions no camera sees
grow at every resampling, and nothing else bounds the velocities and spins. Out of sight for
2 s, sets of the default rig reached spins of 1e16 rad/s and speeds of thousands of m/s at a
roughening of 1.0, and the filter failed.

``scale`` is the kernel's bandwidth per unit of the set's spread, one for all coordinates or
one per coordinate. The filter's bandwidths fall with the number M of hypotheses, at two rates
(:meth:`~planar_batting_ros.core.estimator.ParticleFilter._roughen` says why).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planar_batting_ros.core.state import BodyState

DIMENSIONS = 6


def weighted_state_covariance(particles: BodyState, weights: np.ndarray) -> np.ndarray:
    """(6, 6) weighted covariance of (x, y, phi, vx, vy, omega), the angle circular.

    ``weights`` (N,) sum to one. Compiled: as numpy passes (complex exponentials of the
    angles, a stacked copy of the states) it took 3-4 ms at N = 20,000 on a resampling frame.
    """
    return _covariance(np.ascontiguousarray(weights, dtype=float), particles.position,
                       particles.angle, particles.velocity, particles.angular_velocity)


@njit(cache=True)
def _covariance(weights, position, angle, velocity, angular_velocity):
    sine = cosine = 0.0
    for i in range(len(weights)):
        sine += weights[i] * math.sin(angle[i])
        cosine += weights[i] * math.cos(angle[i])
    centre = math.atan2(sine, cosine)
    row = np.empty(DIMENSIONS)
    mean = np.zeros(DIMENSIONS)
    for i in range(len(weights)):
        _state(position, angle, velocity, angular_velocity, centre, i, row)
        for a in range(DIMENSIONS):  # element by element: an array expression allocates
            mean[a] += weights[i] * row[a]
    # Second pass about the mean: the one-pass formula loses the digits of a collapsed set.
    covariance = np.zeros((DIMENSIONS, DIMENSIONS))
    for i in range(len(weights)):
        _state(position, angle, velocity, angular_velocity, centre, i, row)
        for a in range(DIMENSIONS):
            row[a] -= mean[a]
        for a in range(DIMENSIONS):
            for b in range(a, DIMENSIONS):
                covariance[a, b] += weights[i] * row[a] * row[b]
    for a in range(DIMENSIONS):
        for b in range(a):
            covariance[a, b] = covariance[b, a]
    return covariance


@njit(cache=True, inline="always")
def _state(position, angle, velocity, angular_velocity, centre, i, row):
    offset = angle[i] - centre
    row[0], row[1] = position[i, 0], position[i, 1]
    row[2] = offset - 2.0 * math.pi * math.floor((offset + math.pi) / (2.0 * math.pi))
    row[3], row[4], row[5] = velocity[i, 0], velocity[i, 1], angular_velocity[i]


def past_limit(value, jittered, limit: float) -> np.ndarray:
    """Where a jitter takes ``value`` to ``jittered`` past both ``limit`` and the value's own
    magnitude (those jitters are not applied)."""
    return np.abs(jittered) > np.maximum(np.abs(value), limit)


def _factor(kernel: np.ndarray) -> np.ndarray:
    """F with F F^T = kernel, for a kernel (k, k) or a stack of them (..., k, k), each on its
    own. An eigendecomposition, not a Cholesky factor: the covariance of a collapsed set is
    singular up to rounding, and a zero floor leaves it so."""
    values, vectors = np.linalg.eigh(0.5 * (kernel + np.swapaxes(kernel, -1, -2)))
    return vectors * np.sqrt(np.maximum(values, 0.0))[..., None, :]


def roughen(particles: BodyState, covariance: np.ndarray, scale, floor: np.ndarray,
            rng: np.random.Generator, group: int = 1, shared=tuple(range(DIMENSIONS)),
            box=None, own_kernels=None, speed_limit: float = math.inf,
            spin_limit: float = math.inf) -> None:
    """Jitter ``particles`` in place with ``N(0, S covariance S + diag(floor^2))``, ``S`` the
    diagonal of the per-coordinate bandwidths ``scale``.

    Parameters
    ----------
    particles : the resampled set, changed in place
    covariance : (6, 6) the set's weighted covariance before resampling
        (:func:`weighted_state_covariance`)
    scale : bandwidth per unit of the set's spread: one number, or (6,) one per coordinate
    floor : (6,) least jitter per coordinate (x, y [m], phi [rad], vx, vy [m/s], omega [rad/s])
    rng : the source of the jitter
    group : consecutive particles sharing one draw of the coordinates ``shared`` (a pose
        hypothesis weighed with every shape keeps its members' centres of mass together); the
        count must be a multiple of it
    shared : indices of the coordinates the members of a group share; the others get a draw
        of their own per particle
    box : (x_low, x_high, y_low, y_high) [m], or None; a particle whose jittered centre of
        mass would be outside it keeps its state (a group sharing its position, as a whole)
    own_kernels : (group, k, k) for the k coordinates not in ``shared``, or None: member j's
        own coordinates are jittered with ``N(0, S own_kernels[j] S + diag(floor^2))``
        instead of the set's covariance (the filter passes each shape's own spread: the disk's
        angle, which no camera can see, spreads over a full turn, and as part of the set's
        covariance it threw every other shape's angle as far at each resampling)
    speed_limit, spin_limit : [m/s], [rad/s]; a particle whose jittered speed would exceed
        both the limit and its speed keeps its state (as outside the box); one whose jittered
        spin would exceed both the limit and its spin keeps its angle and spin
    """
    if not len(particles):
        return
    scale = np.broadcast_to(np.asarray(scale, dtype=float), (DIMENSIONS,))
    factor = _factor(np.outer(scale, scale) * covariance + np.diag(np.square(floor)))
    jitter = np.repeat(rng.standard_normal((len(particles) // group, DIMENSIONS)) @ factor.T,
                       group, axis=0)
    own = [c for c in range(DIMENSIONS) if c not in shared]
    if group > 1 and own and own_kernels is not None:
        draws = rng.standard_normal((len(particles), len(own)))
        # One decomposition call for every member's kernel: a call costs more than a 2 x 2.
        factors = _factor(np.outer(scale[own], scale[own]) * np.asarray(own_kernels)
                          + np.diag(np.square(floor[own])))
        for member in range(group):
            jitter[member::group, own] = draws[member::group] @ factors[member].T
    elif group > 1 and own:
        jitter[:, own] = (rng.standard_normal((len(particles), DIMENSIONS)) @ factor.T)[:, own]
    if box is not None:
        x = particles.position[:, 0] + jitter[:, 0]
        y = particles.position[:, 1] + jitter[:, 1]
        jitter[(x < box[0]) | (x > box[1]) | (y < box[2]) | (y > box[3])] = 0.0
    if math.isfinite(speed_limit):
        vx, vy = particles.velocity[:, 0], particles.velocity[:, 1]
        jitter[past_limit(np.hypot(vx, vy), np.hypot(vx + jitter[:, 3], vy + jitter[:, 4]),
                          speed_limit)] = 0.0
    if math.isfinite(spin_limit):
        spin = particles.angular_velocity
        faster = past_limit(spin, spin + jitter[:, 5], spin_limit)
        jitter[faster, 2] = jitter[faster, 5] = 0.0
    particles.position += jitter[:, 0:2]
    particles.angle += jitter[:, 2]
    particles.velocity += jitter[:, 3:5]
    particles.angular_velocity += jitter[:, 5]
