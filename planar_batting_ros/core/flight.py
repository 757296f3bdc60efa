"""Ballistic flight of centres of mass: the exact advance, and the closest approach to a point.

Between impacts a body's centre of mass follows ``p(s) = p + v s + g s^2 / 2`` and it spins at a
constant rate. Both are compiled (numba) and loop over the bodies: the filter advances 20,000
particles every step (as numpy passes over (N, 2) arrays, 0.2 ms a call), and the world asks its
one body 200 times a second for its closest approach to the goal (as numpy passes over arrays
of one, half a millisecond a step).

Closest approach: over a flight, ``|p(s) - target|^2`` is a quartic in s. Newton's method on its
derivative, from the minimiser of the straight-line approximation and from 0, T/2 and T, finds
the interior minima (a parabola passing the target twice has two), and the endpoints bound it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

NEWTON_STEPS = 8


@njit(cache=True, inline="always")
def ballistic(x, y, vx, vy, gx, gy, tau):
    """Position after a flight of ``tau`` from (x, y) at velocity (vx, vy) under gravity."""
    return x + vx * tau + 0.5 * gx * tau * tau, y + vy * tau + 0.5 * gy * tau * tau


@njit(cache=True)
def fly_bodies(position, velocity, angle, spin, index, duration, gravity):
    """Advance the bodies ``index[j]`` by ``duration[j]`` [s] of exact flight, in place."""
    for j in range(len(index)):
        fly_body(position, velocity, angle, spin, index[j], duration[j], gravity[0], gravity[1])


@njit(cache=True, inline="always")
def fly_body(position, velocity, angle, spin, i, tau, gx, gy):
    """Advance body i by ``tau`` [s] of exact flight, in place (for compiled callers)."""
    position[i, 0], position[i, 1] = ballistic(position[i, 0], position[i, 1], velocity[i, 0],
                                               velocity[i, 1], gx, gy, tau)
    velocity[i, 0] += gx * tau
    velocity[i, 1] += gy * tau
    angle[i] += spin[i] * tau


@njit(cache=True)
def fly_all(position, velocity, angle, spin, duration, gravity, target, track):
    """Every body by ``duration`` [s] of exact flight, in place; with ``track``, each centre
    of mass's closest distance to ``target`` over it first ((N,) [m]; else empty). The
    physics step of bodies that nothing can reach (most of the world's object's steps), in
    one call instead of two behind their argument preparation."""
    distance = np.empty(len(position) if track else 0)
    for i in range(len(position)):
        if track:
            distance[i] = closest_distance(position[i, 0], position[i, 1], velocity[i, 0],
                                           velocity[i, 1], duration, target[0], target[1],
                                           gravity[0], gravity[1])
        fly_body(position, velocity, angle, spin, i, duration, gravity[0], gravity[1])
    return distance


@njit(cache=True)
def closest_distances(position, velocity, duration, target, gravity):
    """(N,) closest distance [m] of each centre of mass to ``target`` (2,) over its flight of
    ``duration[i]`` [s]; position, velocity (N, 2) [m, m/s], gravity (2,) [m/s^2]."""
    distance = np.empty(len(duration))
    for i in range(len(duration)):
        distance[i] = closest_distance(position[i, 0], position[i, 1], velocity[i, 0],
                                       velocity[i, 1], duration[i], target[0], target[1],
                                       gravity[0], gravity[1])
    return distance


@njit(cache=True, inline="always")
def closest_distance(x, y, vx, vy, duration, target_x, target_y, gx, gy):
    """Closest distance [m] to (target_x, target_y) of a centre of mass flying from (x, y) at
    (vx, vy) for ``duration`` [s] (for compiled callers)."""
    rx, ry = x - target_x, y - target_y
    ex, ey = ballistic(rx, ry, vx, vy, gx, gy, duration)
    best = min(rx * rx + ry * ry, ex * ex + ey * ey)
    line = -(rx * vx + ry * vy) / max(vx * vx + vy * vy, 1e-30)
    for start in (min(max(line, 0.0), duration), 0.0, 0.5 * duration, duration):
        s = start
        for _ in range(NEWTON_STEPS):
            px, py = ballistic(rx, ry, vx, vy, gx, gy, s)
            dx, dy = vx + gx * s, vy + gy * s
            curvature = max(dx * dx + dy * dy + px * gx + py * gy, 1e-12)
            s = min(max(s - (px * dx + py * dy) / curvature, 0.0), duration)
        px, py = ballistic(rx, ry, vx, vy, gx, gy, s)
        best = min(best, px * px + py * py)
    return math.sqrt(best)
