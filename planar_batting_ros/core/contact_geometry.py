"""Gaps between bodies and the table's features, and the first contact time of each pair.

The narrow phase of :mod:`planar_batting_ros.core.physics`, compiled with numba: for pairs
(body, feature) it evaluates, at a time s within the step, the signed gap (negative when they
overlap), the contact normal (from the feature into the body), the contact point and the
feature's velocity there; and it finds each pair's first contact time by sampling the gap and
refining the first sign change. Both loop over pairs in compiled code: a contact-time search is
tens of gap evaluations per pair, and as numpy passes over shrinking sets of pairs each of them
cost dozens of array calls (the physics step was dominated by that overhead, not by the
arithmetic).

Each body's state is the one at its own time ``t_now[body]``; flight (exact: a parabola and a
constant spin) carries it to s. Walls are half-planes: the gap is the wall's offset of the
body's support point. The bat is a segment through the joint at the origin, its angle over the
step the cubic ``theta(s) = c0 + c1 s + c2 s^2 + c3 s^3`` of
:class:`~planar_batting_ros.core.bat.BatMotion` (one row of coefficients per body). Its gap is
the signed distance to the segment: the face's value where the body's support point lies along
the bat, else the distance to the nearer tip (:func:`~planar_batting_ros.core.shapes.
point_distance_at`) where that tip sees the body. The face's value alone is also replaced by
the tip's for a body straddling the bat's line beyond its end (a tilted ellipse can have its
deepest point within the segment's reach while the segment does not touch it), which only a
body whose bounding circle reaches past an end can do.

The arguments are two tuples, built by :class:`~planar_batting_ros.core.physics.Simulator`:

- ``world``: (h table, h' table, table step, wall normals (F, 2), wall offsets (F,), wall
  support angles (F,), the bat's feature index (= F), bat length, shape radii (S,), gravity x,
  gravity y);
- ``bodies``: (position (n, 2), velocity (n, 2), angle (n,), angular velocity (n,), shape (n,),
  t_now (n,), bat coefficients (n, 4), side (n,): +1 above the bat's line, -1 below).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from planar_batting_ros.core.flight import ballistic
from planar_batting_ros.core.parallel_rows import ROWS_IN_PARALLEL
from planar_batting_ros.core.shapes import point_distance_from, support_at

TOUCH_TOLERANCE = 1e-8  # a gap this small counts as touching [m]
ROOT_TOLERANCE = 1e-11  # contact times are refined until the gap is this small [m]
ROOT_ITERATIONS = 30
TIME_TOLERANCE = 1e-12  # [s] a bracket this narrow ends the refinement
# [m] Gap-only evaluations beyond the bat's ends report the face's value, a lower bound, above
# this; at least physics.JAM_GAP, so the jam test's answer is the exact gap's.
CLEAR_GAP = 1e-3
# Pairs from which the narrow phase's loops run in parallel (see parallel_rows). A pair's
# contact search is tens of gap evaluations, yet the few hundred pairs of 2,000 particles after
# an impact did not repay waking the other core; the thousands of 20,000 do (a quarter off).
PARALLEL_PAIRS = 1024


@njit(cache=True, inline="always")
def _flight(bodies, b, s, gx, gy):
    """Position and angle of body b at step time s."""
    position, velocity, angle, spin, _, t_now, _, _ = bodies
    tau = s - t_now[b]
    x, y = ballistic(position[b, 0], position[b, 1], velocity[b, 0], velocity[b, 1], gx, gy, tau)
    return x, y, angle[b] + spin[b] * tau


@njit(cache=True, inline="always")
def wall_pair(world, bodies, b, f, s, full, hint):
    """(gap, normal x, y, point x, y, feature velocity x, y, tip direction) of body b and
    wall f at s.

    With ``full`` false only the gap is computed (the root search needs nothing else); for the
    bat it is then exact up to :data:`CLEAR_GAP` and a lower bound above. ``hint`` is unused:
    it keeps the signature of :func:`bat_pair`, so that one search serves both.
    """
    h_flat, dh_flat, step, wall_normal, wall_offset, wall_angle, _, _, _, gx, gy = world
    px, py, phi = _flight(bodies, b, s, gx, gy)
    nx, ny = wall_normal[f, 0], wall_normal[f, 1]
    a = wall_angle[f] - phi
    _, _, h, dh = support_at(h_flat, dh_flat, step, bodies[4][b], a)
    gap = nx * px + ny * py - wall_offset[f] - h
    if not full:
        return gap, nx, ny, 0.0, 0.0, 0.0, 0.0, hint
    cx, cy = _support_point(px, py, -nx, -ny, h, dh)
    return gap, nx, ny, cx, cy, 0.0, 0.0, hint


@njit(cache=True, inline="always")
def bat_pair(world, bodies, b, f, s, full, hint):
    """:func:`wall_pair` for the bat (f is the bat's feature index). ``hint`` is the tip
    direction found for this pair at a nearby time (NaN: none); the one found now, or ``hint``
    again, is returned for the next evaluation. Everything is computed whatever ``full`` says:
    the face's support point decides whether the tip counts."""
    h_flat, dh_flat, step, _, _, _, _, length, radius, gx, gy = world
    px, py, phi = _flight(bodies, b, s, gx, gy)
    k = bodies[4][b]
    bat, side = bodies[6], bodies[7]
    c0, c1, c2, c3 = bat[b, 0], bat[b, 1], bat[b, 2], bat[b, 3]
    theta = c0 + s * (c1 + s * (c2 + s * c3))
    ax, ay = math.cos(theta), math.sin(theta)
    up = side[b]
    nx, ny = -up * ay, up * ax
    a = theta - up * (0.5 * math.pi) - phi
    _, _, h, dh = support_at(h_flat, dh_flat, step, k, a)
    gap = nx * px + ny * py - h
    cx, cy = _support_point(px, py, -nx, -ny, h, dh)
    reach = cx * ax + cy * ay
    centre_reach = px * ax + py * ay
    near_end = centre_reach < radius[k] or centre_reach > length - radius[k]
    if reach < 0.0 or reach > length or (gap < 0.0 and near_end):
        far = reach > 0.5 * length
        tx, ty = (length * ax, length * ay) if far else (0.0, 0.0)
        if not full:
            # Lower bounds of the distance, which serve when they show the pair clear by
            # CLEAR_GAP and only the gap is wanted (the root search needs exact values only
            # near a root; the tip search costs ten times the rest): beyond the end, the face's
            # value (the tip lies on the face's line); with the centre beyond it, the tip's
            # distance to the bounding circle (the tip is then the segment's point nearest the
            # centre).
            bound = gap if reach < 0.0 or reach > length else -math.inf
            if (centre_reach > length) if far else (centre_reach < 0.0):
                bound = max(bound, math.hypot(tx - px, ty - py) - radius[k])
            if bound > CLEAR_GAP:
                return bound, nx, ny, cx, cy, 0.0, 0.0, hint
        tip_gap, direction = point_distance_from(h_flat, dh_flat, step, tx - px, ty - py, phi,
                                                 k, hint)
        hint = direction
        ux, uy = math.cos(direction), math.sin(direction)
        # The tip counts only over the directions that see that end of the segment.
        sees = (1.0 if far else -1.0) * (ux * ax + uy * ay) <= 0.0
        if sees and tip_gap > gap:
            gap, nx, ny, cx, cy = tip_gap, -ux, -uy, tx, ty
    rate = c1 + s * (2.0 * c2 + 3.0 * s * c3)
    return gap, nx, ny, cx, cy, -rate * cy, rate * cx, hint


@njit(cache=True, inline="always")
def _support_point(px, py, wx, wy, h, dh):
    """World position of the support point of a body at (px, py) in the world direction
    (wx, wy), from the support value h and slope h' there: ``p + h w + h' w_perp`` (the body
    frame's ``h u(a) + h' u_perp(a)`` rotated by the body's angle, with no trigonometry)."""
    return px + h * wx - dh * wy, py + h * wy + dh * wx


@njit(cache=True)
def candidate_pairs(world, position, velocity, shape, drain_height, duration, theta, max_rate):
    """Broad phase: (body, feature) pairs whose bounding circles may touch within the step.

    A body can reach as far as its radius plus its flight in the step (speed times duration,
    plus what gravity adds); the bat sweeps at most ``max_rate`` times the lever of that reach
    about the joint. ``theta`` (the bat's angle at the step's start) and ``max_rate`` have one
    entry per body, or one shared by all. Bodies below ``drain_height`` have left the table.
    Returns (body, feature) index arrays, feature by feature, bodies in order within each.
    """
    _, _, _, wall_normal, wall_offset, _, bat_feature, length, radius, gx, gy = world
    count = len(shape)
    near = np.empty((bat_feature + 1, count), dtype=np.intp)  # per feature: its bodies
    found = np.zeros(bat_feature + 1, dtype=np.intp)
    fall = 0.5 * math.sqrt(gx * gx + gy * gy) * duration * duration + 1e-6
    shared = len(theta) == 1
    shared_cos, shared_sin = math.cos(theta[0]), math.sin(theta[0])
    for i in range(count):
        x, y = position[i, 0], position[i, 1]
        if y < drain_height:
            continue
        vx, vy = velocity[i, 0], velocity[i, 1]
        margin = radius[shape[i]] + math.sqrt(vx * vx + vy * vy) * duration + fall
        for k in range(bat_feature):
            if wall_normal[k, 0] * x + wall_normal[k, 1] * y - wall_offset[k] <= margin:
                near[k, found[k]] = i
                found[k] += 1
        j = 0 if shared else i
        c, s = (shared_cos, shared_sin) if shared else (math.cos(theta[i]), math.sin(theta[i]))
        foot = min(max(x * c + y * s, 0.0), length)
        dx, dy = x - foot * c, y - foot * s
        allowed = margin + max_rate[j] * (math.sqrt(x * x + y * y) + margin) * duration
        if dx * dx + dy * dy <= allowed * allowed:
            near[bat_feature, found[bat_feature]] = i
            found[bat_feature] += 1
    body = np.empty(found.sum(), dtype=np.intp)
    feature = np.empty(len(body), dtype=np.intp)
    row = 0
    for k in range(bat_feature + 1):
        body[row:row + found[k]] = near[k, :found[k]]
        feature[row:row + found[k]] = k
        row += found[k]
    return body, feature


@njit(cache=True, parallel=ROWS_IN_PARALLEL)
def pair_contacts(world, bodies, body, feature, s, full):
    """Gap (P,), normal (P, 2), point (P, 2) and feature velocity (P, 2) of the pairs
    ``(body[p], feature[p])`` at step times ``s[p]``."""
    count = len(body)
    gap = np.empty(count)
    normal = np.empty((count, 2))
    point = np.empty((count, 2))
    surface_velocity = np.empty((count, 2))
    bat_feature = world[6]
    # One loop per kind of feature (here and in first_contacts): numba compiles a loop whose
    # body holds both kinds' code several times slower, the walls' too (137 ns a wall gap,
    # against 31 ns in a loop of its own).
    if count < PARALLEL_PAIRS:
        for r in range(count):
            if feature[r] < bat_feature:
                _pair_row(wall_pair, world, bodies, body, feature, s, full, r, gap, normal,
                          point, surface_velocity)
        for r in range(count):
            if feature[r] == bat_feature:
                _pair_row(bat_pair, world, bodies, body, feature, s, full, r, gap, normal,
                          point, surface_velocity)
    else:
        walls, bats = _rows_by_kind(feature, bat_feature)
        for i in prange(len(walls)):
            _pair_row(wall_pair, world, bodies, body, feature, s, full, walls[i], gap,
                      normal, point, surface_velocity)
        for i in prange(len(bats)):
            _pair_row(bat_pair, world, bodies, body, feature, s, full, bats[i], gap,
                      normal, point, surface_velocity)
    return gap, normal, point, surface_velocity


@njit(cache=True, inline="always")
def _pair_row(pair, world, bodies, body, feature, s, full, r, gap, normal, point,
              surface_velocity):
    gap[r], normal[r, 0], normal[r, 1], point[r, 0], point[r, 1], \
        surface_velocity[r, 0], surface_velocity[r, 1], _ = pair(
            world, bodies, body[r], feature[r], s[r], full, math.nan)


@njit(cache=True, inline="always")
def _rows_by_kind(feature, bat_feature):
    """The rows of the wall pairs and of the bat pairs: a parallel loop over each kind splits
    it evenly over the threads."""
    bats = 0
    for r in range(len(feature)):
        bats += feature[r] == bat_feature
    wall_rows = np.empty(len(feature) - bats, dtype=np.intp)
    bat_rows = np.empty(bats, dtype=np.intp)
    walls = bats = 0
    for r in range(len(feature)):
        if feature[r] == bat_feature:
            bat_rows[bats] = r
            bats += 1
        else:
            wall_rows[walls] = r
            walls += 1
    return wall_rows, bat_rows


@njit(cache=True, parallel=ROWS_IN_PARALLEL)
def first_contacts(world, bodies, body, feature, samples, speed, duration):
    """Earliest contact time of each pair in ``[t_now[body], duration]`` (inf where none), of
    each body over its pairs, and each pair's gap at the step's end where it has no contact
    (its last sample, exact up to CLEAR_GAP and a lower bound above, as every gap the search
    takes; -inf where it has one).

    Pair p's gap is sampled from its body's time on, each sample at least ``1 / samples[p]`` of
    the rest of the step after the last (close enough that a contact cannot hide between two
    of them, see ``Simulator._sample_count``), and further when the last gap shows that no
    contact can come sooner: a gap closing at most at ``speed[p]`` (a bound over the rest of the
    step, ``Simulator._closing_speed``) needs ``g / speed`` to reach zero. A pair touching
    at its start (gap within :data:`TOUCH_TOLERANCE`) and closing is in contact at once;
    otherwise the first sign change is refined by Illinois regula falsi until the gap is within
    :data:`ROOT_TOLERANCE` of zero. The time returned is then the latest with a gap of at most
    the tolerance, so the bodies touch without measurable overlap. Each evaluation of a pair's
    tip distance starts from the direction of its previous one.
    """
    hit, end = np.empty(len(body)), np.empty(len(body))
    bat_feature = world[6]
    if len(body) < PARALLEL_PAIRS:
        for r in range(len(body)):
            if feature[r] < bat_feature:
                hit[r], end[r] = _first_contact(wall_pair, world, bodies, body[r], feature[r],
                                                samples[r], speed[r], duration)
        for r in range(len(body)):
            if feature[r] == bat_feature:
                hit[r], end[r] = _first_contact(bat_pair, world, bodies, body[r], feature[r],
                                                samples[r], speed[r], duration)
    else:
        walls, bats = _rows_by_kind(feature, bat_feature)
        for i in prange(len(walls)):
            r = walls[i]
            hit[r], end[r] = _first_contact(wall_pair, world, bodies, body[r], feature[r],
                                            samples[r], speed[r], duration)
        for i in prange(len(bats)):
            r = bats[i]
            hit[r], end[r] = _first_contact(bat_pair, world, bodies, body[r], feature[r],
                                            samples[r], speed[r], duration)
    first = np.full(len(bodies[4]), np.inf)
    for r in range(len(body)):
        first[body[r]] = min(first[body[r]], hit[r])
    return hit, first, end


@njit(cache=True)
def closing_speeds(body, feature, bat_feature, position, velocity, angular_velocity, shape,
                   slope, gravity, duration, max_rate, bat_length):
    """(P,) bound on how fast each pair's gap can change over a step of ``duration`` [m/s]
    (derived in ``Simulator._closing_speed``). ``slope`` (S,) each shape's largest |h'|,
    ``gravity`` its magnitude, ``max_rate`` (n,) each body's bat's largest |theta'|."""
    speeds = np.empty(len(body))
    for r in range(len(body)):
        b = body[r]
        speed = math.hypot(velocity[b, 0], velocity[b, 1]) + gravity * duration
        h_slope = slope[shape[b]]
        closing = speed + abs(angular_velocity[b]) * h_slope
        if feature[r] == bat_feature:
            lever = max(math.hypot(position[b, 0], position[b, 1]) + speed * duration,
                        bat_length)
            closing += max_rate[b] * (lever + h_slope)
        speeds[r] = closing
    return speeds


@njit(cache=True)
def sample_counts(body, feature, bat_feature, position, velocity, angular_velocity, shape,
                  radius, bend, gravity, duration, max_rate, max_acceleration, tolerance,
                  max_samples):
    """(P,) gap samples per pair over a step of ``duration`` so that no contact dips deeper
    than ``tolerance`` unseen (derived in ``Simulator._sample_count``). ``bend`` (S,) each
    shape's largest |h''|, ``max_acceleration`` (n,) each body's bat's largest |theta''|."""
    counts = np.empty(len(body), dtype=np.intp)
    for r in range(len(body)):
        b = body[r]
        w = abs(angular_velocity[b])
        k = shape[b]
        accel = gravity + w * w * bend[k]
        if feature[r] == bat_feature:
            rate = max_rate[b]
            lever = math.hypot(position[b, 0], position[b, 1]) + radius[k]
            speed = math.hypot(velocity[b, 0], velocity[b, 1]) + w * radius[k]
            accel += (max_acceleration[b] * lever + rate * rate * (lever + bend[k])
                      + 2.0 * rate * speed)
        count = 1
        if accel > 0.0:
            count = int(math.ceil(duration / math.sqrt(8.0 * tolerance / accel)))
        counts[r] = min(max(count, 1), max_samples)
    return counts


# The search is inlined with the pair function it is given, so that numba compiles one search
# per kind of feature with a direct call (a function passed to a compiled one is otherwise an
# indirect call, and the search took 1.7 times as long).

@njit(cache=True, inline="always")
def _first_contact(pair, world, bodies, b, f, n, speed, duration):
    """First contact time of one pair, and its gap at the step's end where it has none (see
    :func:`first_contacts`)."""
    start = bodies[5][b]
    spacing = (duration - start) / n
    t_prev = start
    g_prev, hint = _gap(pair, world, bodies, b, f, start, math.nan)
    first = True
    while t_prev < duration:
        # A gap closing at most at `speed` cannot reach zero sooner than g / speed.
        ahead = g_prev / speed if g_prev > 0.0 and speed > 0.0 else 0.0
        t = t_prev + max(spacing, ahead)
        if t > duration - 1e-3 * spacing:  # the last sample is the step's end, exactly
            t = duration
        g, hint = _gap(pair, world, bodies, b, f, t, hint)
        if first and g_prev <= TOUCH_TOLERANCE and g < g_prev:
            return start, -np.inf
        if g <= 0.0 and g_prev > 0.0:
            return _refine(pair, world, bodies, b, f, t_prev, g_prev, t, g, hint), -np.inf
        t_prev, g_prev, first = t, g, False
    return np.inf, g_prev


@njit(cache=True, inline="always")
def _gap(pair, world, bodies, b, f, s, hint):
    """(gap, tip direction) of one pair at s, from a tip direction hint."""
    result = pair(world, bodies, b, f, s, False, hint)
    return result[0], result[7]


@njit(cache=True, inline="always")
def _refine(pair, world, bodies, b, f, lo, g_lo, hi, g_hi, hint):
    """Illinois regula falsi on a bracket with g_lo > 0 >= g_hi; returns the contact time."""
    kept = 0  # which end the last step moved: +1 hi, -1 lo
    for _ in range(ROOT_ITERATIONS):
        c = min(max(hi - g_hi * (hi - lo) / (g_hi - g_lo), lo), hi)
        g, hint = _gap(pair, world, bodies, b, f, c, hint)
        if abs(g) <= ROOT_TOLERANCE:
            return c
        if hi - lo <= TIME_TOLERANCE:
            return hi
        if g <= 0.0:
            # Illinois: halve the retained end's value when the same end moves twice.
            if kept == 1:
                g_lo *= 0.5
            hi, g_hi, kept = c, g, 1
        else:
            if kept == -1:
                g_hi *= 0.5
            lo, g_lo, kept = c, g, -1
    return hi
