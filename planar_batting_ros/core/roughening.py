"""Roughening of a resampled particle set: jitter shaped like the set's weighted covariance.

Flight is deterministic, so copies made by resampling would stay copies; the jitter keeps the
set diverse (a regularised particle filter, Musso, Oudjane and Le Gland 2001). It is drawn from

    N(0, scale^2 Sigma + diag(floor^2)),

``Sigma`` the weighted covariance of the set's 6-D states (x, y, phi, vx, vy, omega; the angle
as offsets about its circular mean, wrapped to a half turn either side, so that a set straddling
+-pi is not taken for a wide one) before resampling. Shaped by the whole covariance, the jitter
keeps the correlations a tracked flight builds up between position and velocity: jitter drawn
per coordinate moved a particle's position without the velocity that goes with it, and with a
sharp camera such particles were all rejected, so the set could not move to follow a posterior
it had left (with two cameras of noise 0.01, sets collapsed 0.1-0.2 m off the truth and stayed
there). The floors keep a collapsed set from freezing.

``scale`` is the kernel's bandwidth per unit of the set's spread; the filter takes Silverman's
rule for a Gaussian kernel in d = 6 dimensions, ``scale = roughening * M^(-1/(d+4))`` over M
hypotheses.
"""

from __future__ import annotations

import numpy as np

from planar_batting_ros.core.state import BodyState

DIMENSIONS = 6


def weighted_state_covariance(particles: BodyState, weights: np.ndarray) -> np.ndarray:
    """(6, 6) weighted covariance of (x, y, phi, vx, vy, omega), the angle circular.

    ``weights`` (N,) sum to one.
    """
    mean_angle = np.angle(np.sum(weights * np.exp(1j * particles.angle)))
    offsets = np.angle(np.exp(1j * (particles.angle - mean_angle)))
    states = np.column_stack([particles.position, offsets, particles.velocity,
                              particles.angular_velocity])
    centred = states - weights @ states
    return (centred * weights[:, None]).T @ centred


def roughen(particles: BodyState, covariance: np.ndarray, scale: float, floor: np.ndarray,
            rng: np.random.Generator, group: int = 1) -> None:
    """Jitter ``particles`` in place with ``N(0, scale^2 covariance + diag(floor^2))``.

    Parameters
    ----------
    particles : the resampled set, changed in place
    covariance : (6, 6) the set's weighted covariance before resampling
        (:func:`weighted_state_covariance`)
    scale : bandwidth per unit of the set's spread
    floor : (6,) least jitter per coordinate (x, y [m], phi [rad], vx, vy [m/s], omega [rad/s])
    rng : the source of the jitter
    group : consecutive particles sharing one draw (a pose hypothesis weighed with every shape
        keeps its members on the same pose); the count must be a multiple of it
    """
    if not len(particles):
        return
    kernel = scale * scale * covariance + np.diag(np.square(floor))
    # An eigendecomposition, not a Cholesky factor: the covariance of a collapsed set is
    # singular up to rounding, and a zero floor leaves it so.
    values, vectors = np.linalg.eigh(0.5 * (kernel + kernel.T))
    factor = vectors * np.sqrt(np.maximum(values, 0.0))
    jitter = np.repeat(rng.standard_normal((len(particles) // group, DIMENSIONS)) @ factor.T,
                       group, axis=0)
    particles.position += jitter[:, 0:2]
    particles.angle += jitter[:, 2]
    particles.velocity += jitter[:, 3:5]
    particles.angular_velocity += jitter[:, 5]
