"""Closest approach of ballistic centres of mass to a point: the goal passes' measure.

Over a flight ``p(s) = p + v s + g s^2 / 2``, ``|p(s) - target|^2`` is a quartic in s. Newton's
method on its derivative, from the minimiser of the straight-line approximation and from 0,
T/2 and T, finds the interior minima (a parabola passing the target twice has two), and the
endpoints bound it. Compiled (numba), one body at a time: the world steps one body 200 times a
second, and as numpy passes over arrays of one the search cost half a millisecond a step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

NEWTON_STEPS = 8


@njit(cache=True)
def closest_distances(position, velocity, duration, target, gravity):
    """(N,) closest distance [m] of each centre of mass to ``target`` (2,) over its flight of
    ``duration[i]`` [s]; position, velocity (N, 2) [m, m/s], gravity (2,) [m/s^2]."""
    gx, gy = gravity[0], gravity[1]
    distance = np.empty(len(duration))
    for i in range(len(duration)):
        rx, ry = position[i, 0] - target[0], position[i, 1] - target[1]
        vx, vy, T = velocity[i, 0], velocity[i, 1], duration[i]
        ex = rx + vx * T + 0.5 * gx * T * T
        ey = ry + vy * T + 0.5 * gy * T * T
        best = min(rx * rx + ry * ry, ex * ex + ey * ey)
        line = -(rx * vx + ry * vy) / max(vx * vx + vy * vy, 1e-30)
        for start in (min(max(line, 0.0), T), 0.0, 0.5 * T, T):
            s = start
            for _ in range(NEWTON_STEPS):
                px = rx + vx * s + 0.5 * gx * s * s
                py = ry + vy * s + 0.5 * gy * s * s
                dx, dy = vx + gx * s, vy + gy * s
                curvature = max(dx * dx + dy * dy + px * gx + py * gy, 1e-12)
                s = min(max(s - (px * dx + py * dy) / curvature, 0.0), T)
            px = rx + vx * s + 0.5 * gx * s * s
            py = ry + vy * s + 0.5 * gy * s * s
            best = min(best, px * px + py * py)
        distance[i] = math.sqrt(best)
    return distance
