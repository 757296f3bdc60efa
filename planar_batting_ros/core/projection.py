"""Resting contact at a step's end, and the two-contact law: compiled, one body at a time.

At the end of every step of :class:`~planar_batting_ros.core.physics.Simulator` any overlap left
between a body and the table's features (at most ``|g| T^2 / 2``, from gravity pressing a resting
body in, or from a settled pair that the event search no longer watches) is removed and the
approach velocity cancelled (:func:`project_overlaps`):

- a body overlapping one feature moves out along its normal (exact for a wall or the bat's
  face), then takes the plastic impulse with friction of :mod:`~planar_batting_ros.core.impact`
  (e = e_t = 0);
- a body overlapping two (jammed between the bat and a wall, or in a corner), or overlapping one
  and touching another (gap below :data:`PROJECT_TOUCH`: projecting out of one alone would push
  it into the other, and the passes would alternate), moves by the translation that zeroes both
  linearised gaps, ``n_k . d = -g_k``. Where the two normals are nearly opposite (a squeeze,
  where the body barely fits) that translation is a large move along the wedge, the way the
  body is squeezed out: the determinant is floored at :data:`SQUEEZE_SINE` and a pass moves at
  most :data:`MAX_SQUEEZE`. Then the two-contact law cancels the approach at both.

The passes repeat, for the bodies that still overlapped, up to ``passes`` times. A projected body
lands :data:`PROJECT_MARGIN` clear, so rounding cannot leave it a hair inside.

The two-contact law (:func:`settle_two_contacts`; also the impact of a jammed body in the event
loop): the plastic, frictionless impulses of the 2x2 linear complementarity problem
``l >= 0, w = v + W l >= 0, l.w = 0`` on the normal velocities, with the Delassus matrix W of
the two contacts (:func:`two_contact_impulses`), then Coulomb friction at each contact, bounded
by mu times its normal impulse: it stops the slip that would otherwise spin a jammed body up
(and its outline would sweep into the features it is settled against).

Why compiled: as numpy passes over the few bodies in contact, a projection cost some forty array
calls a pass, and the look-ahead's filter copies, with hypotheses resting on the bat, spent a
quarter of their time there. The arithmetic is the numpy version's, operation for operation.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planar_batting_ros.core.contact_geometry import bat_pair, wall_pair
from planar_batting_ros.core.impact import contact_impulse, impulse_at

PROJECT_TOUCH = 1e-6  # a gap below this joins a two-contact projection [m]
MAX_SQUEEZE = 0.05  # [m]
SQUEEZE_SINE = 1e-3  # floor of |n1 x n2| in the two-contact projection
PROJECT_MARGIN = 1e-12  # [m] clearance a projected body is left with


@njit(cache=True)
def project_overlaps(world, bodies, body, feature, mass, inertia, friction, passes):
    """Project the bodies of the pairs ``(body[p], feature[p])`` out of their features, in
    place (module docstring). ``bodies`` as :mod:`~planar_batting_ros.core.contact_geometry`
    takes them, each at its own time ``t_now``; mass, inertia (S,) per shape. Returns the
    deepest overlap removed [m]."""
    position, velocity, _, spin, shape, _, _, _ = bodies
    count = len(body)
    order = np.argsort(body, kind="mergesort")  # each body's pairs together, in their order
    gap = np.empty(count)
    normal = np.empty((count, 2))
    point = np.empty((count, 2))
    surface = np.empty((count, 2))
    deepest = 0.0
    start = 0
    while start < count:
        b = body[order[start]]
        stop = start
        while stop < count and body[order[stop]] == b:
            stop += 1
        m, i = mass[shape[b]], inertia[shape[b]]
        for _ in range(passes):
            _evaluate(world, bodies, b, feature, order[start:stop], gap, normal, point, surface)
            first, second = _deepest_two(order[start:stop], gap)
            if first < 0 or not gap[first] < 0.0:
                break
            deepest = max(deepest, -gap[first])
            if second < 0:
                _project_single(position, velocity, spin, b, m, i, friction, gap[first],
                                normal[first], point[first], surface[first])
            else:
                _project_double(position, velocity, spin, b, m, i, friction, gap[first],
                                normal[first], point[first], surface[first], gap[second],
                                normal[second], point[second], surface[second])
        start = stop
    return deepest


@njit(cache=True, inline="always")
def _evaluate(world, bodies, b, feature, rows, gap, normal, point, surface):
    """Gap, normal, point and feature velocity of body b's pairs ``rows``, at its time."""
    bat_feature, t = world[6], bodies[5][b]
    # One loop per kind of feature, as in contact_geometry.pair_contacts.
    for r in rows:
        if feature[r] < bat_feature:
            gap[r], normal[r, 0], normal[r, 1], point[r, 0], point[r, 1], surface[r, 0], \
                surface[r, 1], _ = wall_pair(world, bodies, b, feature[r], t, True, math.nan)
    for r in rows:
        if feature[r] == bat_feature:
            gap[r], normal[r, 0], normal[r, 1], point[r, 0], point[r, 1], surface[r, 0], \
                surface[r, 1], _ = bat_pair(world, bodies, b, feature[r], t, True, math.nan)


@njit(cache=True, inline="always")
def _deepest_two(rows, gap):
    """The deepest pair of ``rows`` and the next (-1 where none; ties to the earlier pair),
    among those touching (gap below PROJECT_TOUCH)."""
    first = second = -1
    for r in rows:
        if not gap[r] < PROJECT_TOUCH:
            continue
        if first < 0 or gap[r] < gap[first]:
            first, second = r, first
        elif second < 0 or gap[r] < gap[second]:
            second = r
    return first, second


@njit(cache=True, inline="always")
def _project_single(position, velocity, spin, b, m, i, friction, gap, n, point, surface):
    shift_x, shift_y = (PROJECT_MARGIN - gap) * n[0], (PROJECT_MARGIN - gap) * n[1]
    position[b, 0] += shift_x
    position[b, 1] += shift_y
    vx, vy, rx, ry = _relative_velocity(position, velocity, spin, b, point[0] + shift_x,
                                        point[1] + shift_y, surface)
    px, py = contact_impulse(vx, vy, n[0], n[1], rx, ry, m, i, 0.0, 0.0, friction)
    velocity[b, 0], velocity[b, 1], spin[b] = impulse_at(velocity[b, 0], velocity[b, 1],
                                                         spin[b], px, py, rx, ry, m, i)


@njit(cache=True, inline="always")
def _project_double(position, velocity, spin, b, m, i, friction, gap1, n1, point1, surface1,
                    gap2, n2, point2, surface2):
    det = n1[0] * n2[1] - n1[1] * n2[0]
    g1, g2 = gap1 - PROJECT_MARGIN, gap2 - PROJECT_MARGIN
    # Cramer's rule for n1.d = -g1, n2.d = -g2, with |det| floored so that an exact squeeze
    # stays finite.
    safe = (1.0 if det >= 0.0 else -1.0) * max(abs(det), SQUEEZE_SINE)
    dx = (-g1 * n2[1] + g2 * n1[1]) / safe
    dy = (-g2 * n1[0] + g1 * n2[0]) / safe
    # A squeeze moves the body at most MAX_SQUEEZE per pass; the passes continue it.
    length = math.hypot(dx, dy)
    scale = min(length, MAX_SQUEEZE) / max(length, 1e-300)
    dx, dy = dx * scale, dy * scale
    position[b, 0] += dx
    position[b, 1] += dy
    _settle_two(position, velocity, spin, b, m, i, friction, n1, point1[0] + dx,
                point1[1] + dy, surface1, n2, point2[0] + dx, point2[1] + dy, surface2)


@njit(cache=True)
def settle_two_contacts(position, velocity, spin, shape, mass, inertia, friction, index,
                        normal1, point1, surface1, normal2, point2, surface2):
    """The two-contact law for the bodies ``index`` (P,) at the contacts (normal, point,
    feature velocity; (P, 2) each) 1 and 2, in place; mass, inertia (S,) per shape."""
    for p in range(len(index)):
        b = index[p]
        _settle_two(position, velocity, spin, b, mass[shape[b]], inertia[shape[b]], friction,
                    normal1[p], point1[p, 0], point1[p, 1], surface1[p], normal2[p],
                    point2[p, 0], point2[p, 1], surface2[p])


@njit(cache=True, inline="always")
def _settle_two(position, velocity, spin, b, m, i, friction, n1, x1, y1, surface1, n2, x2, y2,
                surface2):
    v1x, v1y, r1x, r1y = _relative_velocity(position, velocity, spin, b, x1, y1, surface1)
    v2x, v2y, r2x, r2y = _relative_velocity(position, velocity, spin, b, x2, y2, surface2)
    p1x, p1y, p2x, p2y = _two_impulses(n1[0] * v1x + n1[1] * v1y, n2[0] * v2x + n2[1] * v2y,
                                       n1[0], n1[1], n2[0], n2[1], r1x, r1y, r2x, r2y, m, i)
    velocity[b, 0], velocity[b, 1], spin[b] = impulse_at(velocity[b, 0], velocity[b, 1],
                                                         spin[b], p1x, p1y, r1x, r1y, m, i)
    velocity[b, 0], velocity[b, 1], spin[b] = impulse_at(velocity[b, 0], velocity[b, 1],
                                                         spin[b], p2x, p2y, r2x, r2y, m, i)
    # Then Coulomb friction at each contact, bounded by mu times its normal impulse.
    _friction(position, velocity, spin, b, m, i, friction, n1, x1, y1, surface1, p1x, p1y)
    _friction(position, velocity, spin, b, m, i, friction, n2, x2, y2, surface2, p2x, p2y)


@njit(cache=True, inline="always")
def _friction(position, velocity, spin, b, m, i, friction, n, x, y, surface, px, py):
    vx, vy, rx, ry = _relative_velocity(position, velocity, spin, b, x, y, surface)
    tx, ty = -n[1], n[0]
    arm = rx * ty - ry * tx
    compliance = 1.0 / m + arm * arm / i
    bound = friction * math.hypot(px, py)
    size = min(max(-(tx * vx + ty * vy) / compliance, -bound), bound)
    velocity[b, 0], velocity[b, 1], spin[b] = impulse_at(
        velocity[b, 0], velocity[b, 1], spin[b], size * tx, size * ty, rx, ry, m, i)


@njit(cache=True, inline="always")
def _relative_velocity(position, velocity, spin, b, x, y, surface):
    """Velocity of body b's material point at (x, y) relative to the feature's there, and that
    point's offset from the centre of mass."""
    rx, ry = x - position[b, 0], y - position[b, 1]
    return (velocity[b, 0] + spin[b] * -ry - surface[0],
            velocity[b, 1] + spin[b] * rx - surface[1], rx, ry)


@njit(cache=True)
def two_contact_impulses(v1, v2, n1, n2, r1, r2, mass, inertia):
    """The two-contact LCP's impulses of P bodies (module docstring): normal relative
    velocities v1, v2 (P,), normals and offsets (P, 2), mass and inertia (P,). Returns the two
    (P, 2) impulses [N s]."""
    impulse1, impulse2 = np.empty((len(v1), 2)), np.empty((len(v1), 2))
    for p in range(len(v1)):
        impulse1[p, 0], impulse1[p, 1], impulse2[p, 0], impulse2[p, 1] = _two_impulses(
            v1[p], v2[p], n1[p, 0], n1[p, 1], n2[p, 0], n2[p, 1], r1[p, 0], r1[p, 1], r2[p, 0],
            r2[p, 1], mass[p], inertia[p])
    return impulse1, impulse2


@njit(cache=True, inline="always")
def _two_impulses(v1, v2, n1x, n1y, n2x, n2y, r1x, r1y, r2x, r2y, m, i):
    """Find ``l >= 0`` with ``w = v + W l >= 0`` and ``l . w = 0``, where v are the normal
    relative velocities and ``W_jk = n_j.n_k / m + (r_j x n_j)(r_k x n_k) / I`` gives the normal
    velocities after the impulses; the four cases (none, one, the other, both) are tried and
    the valid one taken."""
    c1 = r1x * n1y - r1y * n1x
    c2 = r2x * n2y - r2y * n2x
    w11 = 1.0 / m + c1 * c1 / i
    w22 = 1.0 / m + c2 * c2 / i
    w12 = (n1x * n2x + n1y * n2y) / m + c1 * c2 / i
    det = w11 * w22 - w12 * w12
    safe = det if det > 1e-12 * w11 * w22 else math.inf
    both1 = (-v1 * w22 + v2 * w12) / safe
    both2 = (-v2 * w11 + v1 * w12) / safe
    only1 = max(-v1 / w11, 0.0)
    only2 = max(-v2 / w22, 0.0)
    ok1 = v2 + w12 * only1 >= -1e-15
    ok2 = v1 + w12 * only2 >= -1e-15
    if both1 >= 0.0 and both2 >= 0.0 and math.isfinite(safe):
        l1, l2 = both1, both2
    elif ok1:
        l1, l2 = only1, 0.0
    elif ok2:
        l1, l2 = 0.0, only2
    else:
        l1, l2 = only1, 0.0
    return l1 * n1x, l1 * n1y, l2 * n2x, l2 * n2y
