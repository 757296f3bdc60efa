r"""Chatterjee–Ruina rigid-body impact law (paper §III, Eqs. (1)–(6)), vectorized over N contacts.

One contact between a moving object and a surface (a wall, or the bat, a kinematic body whose
contact-point velocity is subtracted from the object's) is described by

- ``V``: the relative velocity of the contact point, object minus surface, before impact;
- ``n``: the unit contact normal, pointing from the surface into the object, so that the bodies
  approach when ``n^T V < 0``;
- ``K = M^-1 = I_2 / m + r_perp r_perp^T / I``: the object's local inverse mass matrix at the
  contact point (``r`` the offset of the contact point from the centre of mass,
  ``r_perp = (-r_y, r_x)``), the change of the contact point's velocity per unit impulse.

The impulse on the object is built from two plastic (zero-restitution) impulses:

    P_I  = -(n^T V / n^T K n) n                          (1)  frictionless, normal only
    P_II = -M V                                          (2)  sticking: contact point stops
    Pbar = (1 + e) P_I + (1 + e_t) (P_II - P_I)          (3)  candidate
    P    = (1 + e) P_I + k (P_II - P_I)                  (4)

    k = 1 + e_t                                          if ||Pbar - n n^T Pbar|| <= mu n^T Pbar
    k = mu (1 + e) n^T P_I
        / (||P_II - n n^T P_II|| - mu n^T (P_II - P_I))  otherwise                        (5)

with restitution ``0 <= e <= 1``, tangential restitution ``-1 <= e_t <= 1`` and friction ``mu``
(defaults of the world: 0.95, 0.75, 0.8). Eq. (6) then adds isotropic Gaussian noise to P
(sigma 1e-4 N s per component by default), see :func:`impulse_noise`.

Correction: the paper prints the cone test of Eq. (5) as ``||Pbar - n n^T P_II|| <= mu n^T Pbar``.
That subtracts the wrong normal part from the candidate; taken literally it sends some in-cone
candidates to the projection branch, whose k then falls outside [0, 1 + e_t] (above 2, or
negative), and about one random impact in a hundred gains energy (``test/core/test_impact.py``
keeps a counterexample). The test above is the one that means "Pbar lies in the friction cone".
The projection branch's k is right as printed: it is the k at which P of Eq. (4) reaches the
cone's surface.

Why the law behaves (what the tests check): ``n^T K (P_II - P_I) = 0``, so the tangential part
never changes the normal velocity: after the impact it is ``-e`` times the one before. In the
metric of K the two parts are orthogonal, and the kinetic energy changes by
``((e^2 - 1) ||P_I||_K^2 + ((k - 1)^2 - 1) ||P_II - P_I||_K^2) / 2``, which is never positive for
``0 <= e <= 1`` and ``0 <= k <= 2``, and zero for ``e = 1, k = 2`` (``e_t = 1`` in the cone).

All functions take arrays over N contacts: vectors as ``(N, 2)`` ndarrays, per-contact scalars as
``(N,)`` ndarrays or plain scalars, which broadcast. A single contact is passed as N = 1.

The law is compiled (numba), one contact at a time in scalars: an impact resolves a handful of
contacts, for which some fifty numpy calls cost about 230 us however few the contacts were.
"""

import numpy as np
from numba import njit

from planar_batting_ros.errors import ConfigError


def local_inverse_mass(offset, mass, inertia):
    """Local inverse mass matrix of a planar rigid body at a point of it.

    Parameters
    ----------
    offset : (N, 2) ndarray
        Contact point minus the body's centre of mass [m].
    mass : (N,) ndarray or float
        Mass of the body [kg].
    inertia : (N,) ndarray or float
        Moment of inertia about the centre of mass [kg m^2].

    Returns
    -------
    (N, 2, 2) ndarray
        ``K = M^-1 = I_2 / m + r_perp r_perp^T / I`` [1/kg]: the change of the point's velocity
        [m/s] per unit impulse [N s] applied there. Symmetric positive definite.
    """
    offset, mass, inertia = _rows(offset, mass, inertia)
    return _inverse_mass_matrices(offset, mass, inertia)


def impact_impulse(relative_velocity, normal, offset, mass, inertia, restitution,
                   tangential_restitution, friction):
    """Impulse on the object at each contact, Eqs. (1)–(5) with the corrected cone test.

    Parameters
    ----------
    relative_velocity : (N, 2) ndarray
        Velocity of the object's contact point minus the surface's contact-point velocity,
        before the impact [m/s].
    normal : (N, 2) ndarray
        Unit contact normal, pointing from the surface into the object.
    offset : (N, 2) ndarray
        Contact point minus the object's centre of mass [m].
    mass : (N,) ndarray or float
        Object mass [kg].
    inertia : (N,) ndarray or float
        Object moment of inertia about its centre of mass [kg m^2].
    restitution : (N,) ndarray or float
        Coefficient of restitution e, in [0, 1].
    tangential_restitution : (N,) ndarray or float
        Coefficient of tangential restitution e_t, in [-1, 1].
    friction : (N,) ndarray or float
        Coefficient of friction mu, >= 0.

    Returns
    -------
    (N, 2) ndarray
        Impulse on the object [N s]; the surface receives its negative. Contacts whose bodies
        separate or slide along each other (``n^T V >= 0``) get exactly zero.
    """
    velocity = np.ascontiguousarray(relative_velocity, dtype=float)
    normal = np.ascontiguousarray(normal, dtype=float)
    offset, mass, inertia, e, e_t, mu = _rows(offset, mass, inertia, restitution,
                                              tangential_restitution, friction)
    return _impulses(velocity, normal, offset, mass, inertia, e, e_t, mu)


def apply_impulse(velocity, angular_velocity, impulse, offset, mass, inertia):
    """Velocities of a planar rigid body just after an impulse at a point of it.

    Parameters
    ----------
    velocity : (N, 2) ndarray
        Velocity of the centre of mass before [m/s].
    angular_velocity : (N,) ndarray
        Spin before [rad/s], counter-clockwise positive.
    impulse : (N, 2) ndarray
        Impulse on the body [N s].
    offset : (N, 2) ndarray
        Point of application minus the centre of mass [m].
    mass : (N,) ndarray or float
        Mass [kg].
    inertia : (N,) ndarray or float
        Moment of inertia about the centre of mass [kg m^2].

    Returns
    -------
    new_velocity : (N, 2) ndarray
        ``v + P / m`` [m/s].
    new_angular_velocity : (N,) ndarray
        ``w + (r x P) / I`` [rad/s], with the 2-D cross product ``r_x P_y - r_y P_x``.
    """
    impulse = np.asarray(impulse, dtype=float)
    offset = np.asarray(offset, dtype=float)
    mass = np.asarray(mass, dtype=float)
    inertia = np.asarray(inertia, dtype=float)
    new_velocity = np.asarray(velocity, dtype=float) + impulse / mass[..., None]
    angular_impulse = offset[:, 0] * impulse[:, 1] - offset[:, 1] * impulse[:, 0]
    new_angular_velocity = np.asarray(angular_velocity, dtype=float) + angular_impulse / inertia
    return new_velocity, new_angular_velocity


def impulse_noise(count, stddev, rng):
    """Additive impact noise epsilon of Eq. (6), ``P' = P + epsilon``.

    Parameters
    ----------
    count : int
        Number of contacts N.
    stddev : float
        Standard deviation of each impulse component [N s], >= 0.
    rng : numpy.random.Generator
        Source of the draws.

    Returns
    -------
    (N, 2) ndarray
        Independent zero-mean Gaussian components [N s]. For ``stddev == 0`` (the noise-free
        world of strategy A) zeros, drawn without touching ``rng``, so switching the noise off
        leaves every other random stream unchanged.

    Raises
    ------
    ConfigError
        If ``stddev`` is negative.
    """
    if stddev < 0.0:
        raise ConfigError(f"impulse noise stddev must be >= 0, got {stddev}")
    if stddev == 0.0:
        return np.zeros((count, 2))
    return rng.normal(0.0, stddev, size=(count, 2))


def _rows(offset, *per_contact):
    """The offsets as contiguous (N, 2) floats and each per-contact value as contiguous (N,)
    floats (a scalar filled in), as the kernels take them. (``np.broadcast_to`` would be
    simpler, but costs 7 us a call and hands the kernels read-only arrays, a type of its own
    that numba would compile again.)"""
    offset = np.ascontiguousarray(offset, dtype=float)
    count = offset.shape[0]
    return (offset, *(np.full(count, float(value)) if np.ndim(value) == 0
                      else np.ascontiguousarray(value, dtype=float) for value in per_contact))


@njit(cache=True, inline="always")
def _inverse_mass(rx, ry, mass, inertia):
    """Entries (K_xx, K_xy, K_yy) of ``K = I_2 / m + r_perp r_perp^T / I``, r_perp = (-ry, rx)."""
    return (1.0 / mass + ry * ry / inertia, -ry * rx / inertia, 1.0 / mass + rx * rx / inertia)


@njit(cache=True)
def _inverse_mass_matrices(offset, mass, inertia):
    matrices = np.empty((len(mass), 2, 2))
    for i in range(len(mass)):
        kxx, kxy, kyy = _inverse_mass(offset[i, 0], offset[i, 1], mass[i], inertia[i])
        matrices[i, 0, 0], matrices[i, 0, 1] = kxx, kxy
        matrices[i, 1, 0], matrices[i, 1, 1] = kxy, kyy
    return matrices


@njit(cache=True)
def _impulses(velocity, normal, offset, mass, inertia, e, e_t, mu):
    impulse = np.zeros((len(mass), 2))
    for i in range(len(mass)):
        impulse[i, 0], impulse[i, 1] = contact_impulse(
            velocity[i, 0], velocity[i, 1], normal[i, 0], normal[i, 1], offset[i, 0],
            offset[i, 1], mass[i], inertia[i], e[i], e_t[i], mu[i])
    return impulse


@njit(cache=True, inline="always")
def contact_impulse(vx, vy, nx, ny, rx, ry, mass, inertia, e, e_t, mu):
    """:func:`impact_impulse` of one contact in scalars, for compiled callers: relative
    velocity (vx, vy), normal (nx, ny), offset (rx, ry). Returns the impulse (x, y) [N s]."""
    normal_velocity = nx * vx + ny * vy
    if not normal_velocity < 0.0:
        return 0.0, 0.0  # separating or sliding along: no impulse
    kxx, kxy, kyy = _inverse_mass(rx, ry, mass, inertia)
    # (1) P_I, frictionless and plastic: -(n^T V / n^T K n) n.
    normal_compliance = nx * (kxx * nx + kxy * ny) + ny * (kxy * nx + kyy * ny)
    size = -normal_velocity / normal_compliance
    plastic_x, plastic_y = size * nx, size * ny
    # (2) P_II = -K^-1 V, the sticking impulse (the adjugate over det K = (1/m) (1/m +
    # |r|^2 / I) > 0).
    det = kxx * kyy - kxy * kxy
    sticking_x = -(kyy * vx - kxy * vy) / det
    sticking_y = -(kxx * vy - kxy * vx) / det
    tangential_x, tangential_y = sticking_x - plastic_x, sticking_y - plastic_y
    k = _tangential_factor(nx, ny, plastic_x, plastic_y, sticking_x, sticking_y,
                           tangential_x, tangential_y, e, e_t, mu)
    # (4)
    return (1.0 + e) * plastic_x + k * tangential_x, (1.0 + e) * plastic_y + k * tangential_y


@njit(cache=True, inline="always")
def impulse_at(vx, vy, w, px, py, rx, ry, mass, inertia):
    """:func:`apply_impulse` of one body in scalars: velocity (vx, vy) and spin w after the
    impulse (px, py) at offset (rx, ry)."""
    return vx + px / mass, vy + py / mass, w + (rx * py - ry * px) / inertia


@njit(cache=True, inline="always")
def _tangential_factor(nx, ny, plastic_x, plastic_y, sticking_x, sticking_y, tangential_x,
                       tangential_y, e, e_t, mu):
    """k of Eq. (5), the weight of ``P_II - P_I`` in Eq. (4); ``||P - n n^T P||`` is computed
    as ``|n x P|`` (n is a unit vector)."""
    stick = 1.0 + e_t
    # (3) the candidate Pbar, and the corrected cone test.
    candidate_x = (1.0 + e) * plastic_x + stick * tangential_x
    candidate_y = (1.0 + e) * plastic_y + stick * tangential_y
    if abs(nx * candidate_y - ny * candidate_x) <= mu * (nx * candidate_x + ny * candidate_y):
        return stick
    numerator = mu * (1.0 + e) * (nx * plastic_x + ny * plastic_y)
    denominator = (abs(nx * sticking_y - ny * sticking_x)
                   - mu * (nx * tangential_x + ny * tangential_y))
    # Outside the cone (1 + e_t) * denominator > numerator >= 0, so the denominator is positive
    # there; it reaches zero only for head-on impacts and rounding-level cone misses, where the
    # candidate is in the cone and k = 1 + e_t is the answer. The projected k is below 1 + e_t
    # whenever the candidate leaves the cone; the minimum only absorbs rounding at the cone's
    # surface, so a rounding-level disagreement between the cone test and the projection can
    # never pick a k outside [0, 1 + e_t].
    if not denominator > 0.0:
        return stick
    return min(numerator / denominator, stick)
