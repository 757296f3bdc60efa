"""Roughening of a resampled particle set: Gaussian jitter scaled to the set's spread.

Flight is deterministic, so copies made by resampling would stay copies; the jitter keeps the
set diverse. Each coordinate (x, y, phi, vx, vy, omega) gets independent noise of standard
deviation ``max(scale * spread, floor)``, the spread being the set's standard deviation in that
coordinate (the angle's over its offsets from the first particle's, wrapped to a half turn
either side, so that a set straddling +-pi is not taken for a wide one).

At N = 20,000 this ran 7 ms as numpy passes (the strided standard deviations, the angles'
complex exponentials, the jitter added column by column), as long as a whole update; compiled,
two passes over the set take a fraction of a millisecond, and the normal draws (from the
filter's seeded generator, 1.5 ms) are most of what is left.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planar_batting_ros.core.state import BodyState


def roughen(particles: BodyState, scale: float, floor: np.ndarray,
            rng: np.random.Generator) -> None:
    """Jitter ``particles`` in place (see the module docstring); ``floor`` (6,) per coordinate."""
    if len(particles) < 2:
        return
    sigma = np.maximum(scale * spreads(particles.position, particles.angle, particles.velocity,
                                       particles.angular_velocity), floor)
    add_jitter(particles.position, particles.angle, particles.velocity,
               particles.angular_velocity, rng.standard_normal((len(particles), 6)), sigma)


@njit(cache=True)
def spreads(position, angle, velocity, angular_velocity):
    """(6,) standard deviations of N equally weighted states: x, y, phi, vx, vy, omega."""
    count = len(angle)
    mean = np.zeros(6)
    for i in range(count):
        row = _row(position, angle, velocity, angular_velocity, i)
        for c in range(6):
            mean[c] += row[c]
    mean /= count
    # Second pass about the mean, as numpy's std: the one-pass formula loses the digits of a
    # collapsed set.
    variance = np.zeros(6)
    for i in range(count):
        row = _row(position, angle, velocity, angular_velocity, i)
        for c in range(6):
            d = row[c] - mean[c]
            variance[c] += d * d
    return np.sqrt(variance / count)


@njit(cache=True, inline="always")
def _row(position, angle, velocity, angular_velocity, i):
    offset = angle[i] - angle[0]
    offset -= 2.0 * math.pi * math.floor((offset + math.pi) / (2.0 * math.pi))
    return (position[i, 0], position[i, 1], offset, velocity[i, 0], velocity[i, 1],
            angular_velocity[i])


@njit(cache=True)
def add_jitter(position, angle, velocity, angular_velocity, normals, sigma):
    """Add ``normals[i, c] * sigma[c]`` to coordinate c of state i, in place."""
    for i in range(len(angle)):
        position[i, 0] += normals[i, 0] * sigma[0]
        position[i, 1] += normals[i, 1] * sigma[1]
        angle[i] += normals[i, 2] * sigma[2]
        velocity[i, 0] += normals[i, 3] * sigma[3]
        velocity[i, 1] += normals[i, 4] * sigma[4]
        angular_velocity[i] += normals[i, 5] * sigma[5]
