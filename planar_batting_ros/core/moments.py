"""Weighted moments of a particle set, in one compiled pass over the particles.

A filter update summarises its whole set every frame: the weighted mean state (the angle's as
a circular mean), the 2x2 position covariance, the shape posterior and Kish's effective sample
size. As a dozen numpy passes this took 1.3 ms at N = 20,000 (the sines and cosines of the
angles and the covariance's strided product most of it); one loop took 0.6 ms, most of it
libm's sine and cosine of the (unwrapped) angles, 25-30 ns a particle on this machine, which
:func:`_sin_cos` computes in about half that.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Cody-Waite reduction by pi/2 in two parts (the first with 33 bits, so k * _PIO2_HIGH is exact
# for any angle of a run) and fdlibm's minimax polynomials of sin and cos on [-pi/4, pi/4].
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_HIGH = 1.57079632673412561417e+00
_PIO2_LOW = 6.07710050650619224932e-11
_SIN = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
        2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_COS = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
        -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)


@njit(cache=True)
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
    mean = np.zeros(6)
    shape_probability = np.zeros(shape_count)
    sine = cosine = squares = 0.0
    for i in range(len(weights)):
        w = weights[i]
        mean[0] += w * position[i, 0]
        mean[1] += w * position[i, 1]
        mean[3] += w * velocity[i, 0]
        mean[4] += w * velocity[i, 1]
        mean[5] += w * angular_velocity[i]
        sin_phi, cos_phi = _sin_cos(angle[i])
        sine += w * sin_phi
        cosine += w * cos_phi
        shape_probability[shape[i]] += w
        squares += w * w
    mean[2] = math.atan2(sine, cosine)
    # Second pass about the mean: the one-pass formula loses the digits of a collapsed set.
    covariance = np.zeros((2, 2))
    for i in range(len(weights)):
        dx, dy = position[i, 0] - mean[0], position[i, 1] - mean[1]
        covariance[0, 0] += weights[i] * dx * dx
        covariance[0, 1] += weights[i] * dx * dy
        covariance[1, 1] += weights[i] * dy * dy
    covariance[1, 0] = covariance[0, 1]
    return mean, covariance, shape_probability, 1.0 / squares


@njit(cache=True, inline="always")
def _sin_cos(x):
    """(sin x, cos x) to within an ulp or two for |x| up to about 1e6 rad (a test checks 1e4),
    without branches a particle's quadrant would mispredict."""
    k = math.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - k * _PIO2_HIGH) - k * _PIO2_LOW
    z = r * r
    s1, s2, s3, s4, s5, s6 = _SIN
    c1, c2, c3, c4, c5, c6 = _COS
    sin_r = r + r * z * (s1 + z * (s2 + z * (s3 + z * (s4 + z * (s5 + z * s6)))))
    cos_r = 1.0 - 0.5 * z + z * z * (c1 + z * (c2 + z * (c3 + z * (c4 + z * (c5 + z * c6)))))
    # x = k pi/2 + r: the quadrant k mod 4 swaps the pair on odd k and flips the signs.
    quadrant = int(k)
    odd = quadrant & 1
    sine = cos_r if odd else sin_r
    cosine = sin_r if odd else cos_r
    return sine * (1 - (quadrant & 2)), cosine * (1 - ((quadrant + 1) & 2))
