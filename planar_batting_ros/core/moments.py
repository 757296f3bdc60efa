"""Weighted moments of a particle set, in compiled passes over the particles.

A filter update summarises its whole set every frame: the weighted mean state (the angle's as
a circular mean), the 2x2 position covariance, the shape posterior and Kish's effective sample
size. As a dozen numpy passes this took 1.3 ms at N = 20,000 (the sines and cosines of the
angles and the covariance's strided product most of it); one loop took 0.6 ms, and from
PARALLEL_MOMENTS particles on the loop's chunks run on all cores (see parallel_rows). The sums
are taken chunk by chunk (CHUNK particles each) and the chunks' sums added in order, for any
number of particles, so the moments are the same bit for bit on any number of threads.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from planar_batting_ros.core.parallel_rows import ROWS_IN_PARALLEL

CHUNK = 2048
PARALLEL_MOMENTS = 8192
# Columns of a chunk's first sums: w x, w y, w vx, w vy, w omega, w sin(phi), w cos(phi), w^2,
# then the weight of each shape.
_SUMS = 8


@njit(cache=True, parallel=ROWS_IN_PARALLEL)
def weighted_moments(weights, position, angle, velocity, angular_velocity, shape, shape_count):
    """Moments of N weighted states.

    Parameters
    ----------
    weights : (N,) normalised weights (summing to one)
    position (N, 2), angle (N,), velocity (N, 2), angular_velocity (N,), shape (N,) ids
    shape_count : number of shapes S

    Returns
    -------
    mean : (6,) weighted mean (x, y, phi, vx, vy, omega), phi the circular mean in (-pi, pi]
    covariance : (2, 2) weighted position covariance [m^2]
    shape_probability : (S,) total weight per shape
    effective_sample_size : ``1 / sum(w^2)`` [particles]
    """
    n = len(weights)
    chunks = max(1, (n + CHUNK - 1) // CHUNK)
    first = np.zeros((chunks, _SUMS + shape_count))
    if n < PARALLEL_MOMENTS:
        for c in range(chunks):
            _first_sums(c, weights, position, angle, velocity, angular_velocity, shape, first)
    else:
        for c in prange(chunks):
            _first_sums(c, weights, position, angle, velocity, angular_velocity, shape, first)
    total = _in_order(first)
    mean = np.array([total[0], total[1], math.atan2(total[5], total[6]), total[2], total[3],
                     total[4]])
    # Second pass about the mean: the one-pass formula loses the digits of a collapsed set.
    second = np.zeros((chunks, 3))
    if n < PARALLEL_MOMENTS:
        for c in range(chunks):
            _second_sums(c, weights, position, mean[0], mean[1], second)
    else:
        for c in prange(chunks):
            _second_sums(c, weights, position, mean[0], mean[1], second)
    spread = _in_order(second)
    covariance = np.array([[spread[0], spread[1]], [spread[1], spread[2]]])
    return mean, covariance, total[_SUMS:], 1.0 / total[7]


@njit(cache=True, inline="always")
def _first_sums(c, weights, position, angle, velocity, angular_velocity, shape, sums):
    for i in range(c * CHUNK, min((c + 1) * CHUNK, len(weights))):
        w = weights[i]
        sums[c, 0] += w * position[i, 0]
        sums[c, 1] += w * position[i, 1]
        sums[c, 2] += w * velocity[i, 0]
        sums[c, 3] += w * velocity[i, 1]
        sums[c, 4] += w * angular_velocity[i]
        sums[c, 5] += w * math.sin(angle[i])
        sums[c, 6] += w * math.cos(angle[i])
        sums[c, 7] += w * w
        sums[c, _SUMS + shape[i]] += w


@njit(cache=True, inline="always")
def _second_sums(c, weights, position, mean_x, mean_y, sums):
    for i in range(c * CHUNK, min((c + 1) * CHUNK, len(weights))):
        dx, dy = position[i, 0] - mean_x, position[i, 1] - mean_y
        sums[c, 0] += weights[i] * dx * dx
        sums[c, 1] += weights[i] * dx * dy
        sums[c, 2] += weights[i] * dy * dy


@njit(cache=True)
def _in_order(rows):
    """The rows' sum, added first to last (a reduction's order would vary with the threads)."""
    total = np.zeros(rows.shape[1])
    for c in range(rows.shape[0]):
        total += rows[c]
    return total
