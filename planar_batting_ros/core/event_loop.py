"""The event loop of one physics step, compiled: impacts in time order, then the projection.

:meth:`~planar_batting_ros.core.physics.Simulator.step` hands this loop the bodies that may
touch something in the step (the broad phase's candidates) and the method is the one its
module docstring describes: keep the pairs whose gap can close within the step, find each
body's earliest contact (:func:`~planar_batting_ros.core.contact_geometry.first_contacts`),
fly the bodies to their contacts, apply the impulses (the Chatterjee-Ruina law, plastic for a
slow approach or a chattering body, the two-contact law for a jammed one), and search again
from each body's time until no contact is left or ``max_events`` passed; then fly every body
to the step's end and project what still overlaps
(:func:`~planar_batting_ros.core.projection.project_overlaps`).

The loop was numpy passes over the bodies in contact. A step of a few bodies cost 0.5-0.7 ms of
numpy calls (some 740 of them) on an idle machine, whatever the arithmetic, and the planner's
rollouts, the filter's prediction and the world's one body all take many such steps. Compiled, the
arithmetic is the same operation for operation and the impulse noise is drawn from the same
``numpy.random.Generator`` in the same order (numba draws its streams bit for bit as numpy
does), so every step's result is what the numpy loop gave.

The arguments, beside ``world`` and ``bodies`` (as :mod:`~planar_batting_ros.core.
contact_geometry` takes them; ``t_now`` zeros, each body's time, advanced here):

- ``bat``: (max_rate (n,), max_acceleration (n,), duration) of each body's bat over the step;
- ``tables``: per shape (S,) its largest |h'|, its largest |h''| (capped), mass, inertia;
- ``law``: (restitution, tangential restitution, friction, resting speed, noise sigma [N s]);
- ``limits``: (max_events, plastic_after, jam_gap, graze_tolerance, max_samples, passes);
- ``gravity`` (2,) and its magnitude; ``rng`` the noise's generator, or None where the step
  has none (numba then compiles the loop without it: a generator costs 10 us a call to hand
  over); ``target`` (2,) and ``track``: report each body's closest approach to it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planar_batting_ros.core.contact_geometry import (
    closing_speeds,
    first_contacts,
    pair_contacts,
    sample_counts,
)
from planar_batting_ros.core.flight import closest_distance, fly_body
from planar_batting_ros.core.impact import contact_impulse, impulse_at
from planar_batting_ros.core.projection import (
    PROJECT_TOUCH,
    project_overlaps,
    settle_two_contacts,
)


@njit(cache=True)
def step_bodies(world, position, velocity, angle, spin, shape, body, feature, motion, tables,
                law, limits, gravity, gravity_norm, rng, target, track):
    """One step of every body, in place, given the broad phase's candidate pairs (body,
    feature; at least one): the bodies without a pair fly the whole step and the others go
    through :func:`step_in_contact` as a compact batch, so that its cost scales with the
    contacts, not with the bodies.

    ``motion`` = (coefficients (M, 4), max_rate (M,), max_acceleration (M,), duration) of the
    bat (:meth:`~planar_batting_ros.core.bat.BatMotion.bounds`), M = 1 when every body shares
    it. ``rng`` is None where the step has no noise. Returns what :func:`step_in_contact`
    does, for all the bodies.
    """
    table, max_rate, max_acceleration, duration = motion
    gx, gy = gravity[0], gravity[1]
    n = len(shape)
    closest = np.full(n, np.inf)
    if track:
        for i in range(n):
            closest[i] = closest_distance(position[i, 0], position[i, 1], velocity[i, 0],
                                          velocity[i, 1], duration, target[0], target[1], gx, gy)
    involved = np.zeros(n, dtype=np.bool_)
    involved[body] = True
    for i in range(n):
        if not involved[i]:
            fly_body(position, velocity, angle, spin, i, duration, gx, gy)
    index = np.flatnonzero(involved)
    count = len(index)
    compact = np.cumsum(involved) - 1
    rows = index if len(table) > 1 else np.zeros(count, dtype=np.intp)
    sub_table = table[rows]
    side = np.empty(count)
    for j in range(count):
        b = index[j]
        theta = sub_table[j, 0]
        up = -math.sin(theta) * position[b, 0] + math.cos(theta) * position[b, 1]
        side[j] = 1.0 if up >= 0.0 else -1.0
    sub = (position[index], velocity[index], angle[index], spin[index], shape[index],
           np.zeros(count), sub_table, side)
    impacts, sub_closest, correction = step_in_contact(
        world, sub, compact[body], feature, (max_rate[rows], max_acceleration[rows], duration),
        tables, law, limits, gravity, gravity_norm, rng, target, track)
    position[index], velocity[index], angle[index], spin[index] = sub[0], sub[1], sub[2], sub[3]
    if track:
        closest[index] = sub_closest
    impact_body = index[impacts[0]]
    return ((impact_body, impacts[1], impacts[2], impacts[3], impacts[4], impacts[5]), closest,
            correction)


@njit(cache=True)
def step_in_contact(world, bodies, body, feature, bat, tables, law, limits, gravity,
                    gravity_norm, rng, target, track):
    """Advance the bodies through one step in place (module docstring).

    Returns ``(impacts, closest, correction)``: the impacts in the order resolved, a tuple of
    body (E,), time (E,) since the step's start, feature (E,), point (E, 2), approach speed
    (E,) and impulse (E, 2) with the noise; each body's closest approach to ``target`` (n,)
    (inf without ``track``); the deepest overlap the projection removed [m].
    """
    position, velocity, angle, spin, shape, t_now, _, _ = bodies
    max_rate, max_acceleration, duration = bat
    slope, bend, mass, inertia = tables
    restitution, tangential_restitution, friction, resting_speed, sigma = law
    max_events, plastic_after, jam_gap, graze_tolerance, max_samples, passes = limits
    bat_feature, bat_length = world[6], world[7]
    n = len(shape)
    closest = np.full(n, np.inf)

    # Mid phase: the pairs whose exact gap can close within the step.
    gap = pair_contacts(world, bodies, body, feature, np.zeros(len(body)), False)[0]
    speed = closing_speeds(body, feature, bat_feature, position, velocity, spin, shape, slope,
                           gravity_norm, duration, max_rate, bat_length)
    keep = gap <= speed * duration + 1e-6
    body, feature, speed = body[keep], feature[keep], speed[keep]
    samples = sample_counts(body, feature, bat_feature, position, velocity, spin, shape,
                            world[8], bend, gravity_norm, duration, max_rate, max_acceleration,
                            graze_tolerance, max_samples)
    pairs = len(body)
    searching = np.ones(pairs, dtype=np.bool_)
    end_gap = np.full(pairs, -np.inf)
    events = np.zeros(n, dtype=np.intp)
    capacity = n * max_events
    impact_body = np.empty(capacity, dtype=np.intp)
    impact_time = np.empty(capacity)
    impact_feature = np.empty(capacity, dtype=np.intp)
    impact_point = np.empty((capacity, 2))
    impact_approach = np.empty(capacity)
    impact_impulse = np.empty((capacity, 2))
    impacts = 0
    winner_of = np.full(n, -1, dtype=np.intp)
    for _ in range(max_events):
        rows = np.flatnonzero(searching)
        if not len(rows):
            break
        hit, first, end = first_contacts(world, bodies, body[rows], feature[rows],
                                         samples[rows], speed[rows], duration)
        end_gap[rows] = end
        winner = _winners(body, rows, hit, first, winner_of)
        # Bodies without a contact left in the step stop searching.
        for r in range(pairs):
            if not math.isfinite(first[body[r]]):
                searching[r] = False
        if not len(winner):
            break
        hitting = body[winner]
        for b in hitting:
            _advance(position, velocity, angle, spin, t_now, b, first[b], gravity, target,
                     track, closest)
            events[b] += 1
        impacts = _resolve(world, bodies, body, feature, winner, events, tables, law,
                           plastic_after, jam_gap, rng, searching, impact_body, impact_time,
                           impact_feature, impact_point, impact_approach, impact_impulse,
                           impacts)
        # The bound holds for the whole step from each body's state at its start; the bodies
        # the impacts changed need it again from their new state.
        changed = np.zeros(n, dtype=np.bool_)
        changed[hitting] = True
        rows = np.flatnonzero(changed[body])
        speed[rows] = closing_speeds(body[rows], feature[rows], bat_feature, position, velocity,
                                     spin, shape, slope, gravity_norm, duration, max_rate,
                                     bat_length)
    for b in range(n):
        if t_now[b] < duration:
            _advance(position, velocity, angle, spin, t_now, b, duration, gravity, target,
                     track, closest)
    correction = _project(world, bodies, body, feature, events, end_gap, mass, inertia,
                          friction, passes)
    return ((impact_body[:impacts], impact_time[:impacts], impact_feature[:impacts],
             impact_point[:impacts], impact_approach[:impacts], impact_impulse[:impacts]),
            closest, correction)


@njit(cache=True)
def _winners(body, rows, hit, first, winner_of):
    """Each body's winning pair, bodies in order: the first of its searched ``rows`` whose
    contact ``hit`` is the body's earliest, ``first``. ``winner_of`` (n,) all -1, left so."""
    for j in range(len(rows)):
        b = body[rows[j]]
        if math.isfinite(hit[j]) and hit[j] == first[b] and winner_of[b] < 0:
            winner_of[b] = rows[j]
    winner = np.empty(len(winner_of), dtype=np.intp)
    count = 0
    for b in range(len(winner_of)):
        if winner_of[b] >= 0:
            winner[count] = winner_of[b]
            winner_of[b] = -1
            count += 1
    return winner[:count]


@njit(cache=True)
def _project(world, bodies, body, feature, events, end_gap, mass, inertia, friction, passes):
    """The end-of-step projection of the pairs that may overlap; the deepest overlap [m].

    A body without an impact flew the whole step as the search sampled it, and the search's
    last sample of a pair is the step's end: a body whose every pair ended clear overlaps
    nothing, and the projection need not evaluate its pairs again (after an impact at
    N = 20,000, some 2,000 of 2,800 pairs).
    """
    clear = events == 0
    for r in range(len(body)):
        if not end_gap[r] > PROJECT_TOUCH:
            clear[body[r]] = False
    checked = np.flatnonzero(~clear[body])
    if not len(checked):
        return 0.0
    return project_overlaps(world, bodies, body[checked], feature[checked], mass, inertia,
                            friction, passes)


@njit(cache=True, inline="always")
def _advance(position, velocity, angle, spin, t_now, b, t_new, gravity, target, track,
             closest):
    """Fly body b from its time to ``t_new``, keeping its closest approach to the target."""
    tau = t_new - t_now[b]
    if track:
        closest[b] = min(closest[b], closest_distance(
            position[b, 0], position[b, 1], velocity[b, 0], velocity[b, 1], tau, target[0],
            target[1], gravity[0], gravity[1]))
    fly_body(position, velocity, angle, spin, b, tau, gravity[0], gravity[1])
    t_now[b] += tau


@njit(cache=True)
def _resolve(world, bodies, body, feature, winner, events, tables, law, plastic_after,
             jam_gap, rng, searching, impact_body, impact_time, impact_feature, impact_point,
             impact_approach, impact_impulse, impacts):
    """Apply the impulse at each winning pair (rows ``winner``, bodies in order), record the
    bouncing ones' impacts from row ``impacts`` on and return the new count; a pair whose
    impact was plastic stops searching, and so do both pairs of a jammed body.

    A body that touches a second feature at the moment of its impact (gap below ``jam_gap``)
    is jammed: instead of the single-contact law it gets the plastic two-contact impulse
    (:func:`~planar_batting_ros.core.projection.settle_two_contacts`). A body past
    ``plastic_after`` impacts in the step is chattering (a wedge that closes, as between the
    bat's tip and a wall, makes an infinite sequence of bounces): its impact is plastic.
    """
    position, velocity, _, spin, shape, t_now, _, _ = bodies
    _, _, mass, inertia = tables
    restitution, tangential_restitution, friction, resting_speed, sigma = law
    count = len(winner)
    index = body[winner]
    _, normal, point, surface = pair_contacts(world, bodies, index, feature[winner],
                                              t_now[index], True)
    impulse = np.empty((count, 2))
    offset = np.empty((count, 2))
    approach = np.empty(count)
    bouncing = np.empty(count, dtype=np.bool_)
    for w in range(count):
        b = index[w]
        ox, oy = point[w, 0] - position[b, 0], point[w, 1] - position[b, 1]
        vx = velocity[b, 0] + spin[b] * -oy - surface[w, 0]
        vy = velocity[b, 1] + spin[b] * ox - surface[w, 1]
        approach[w] = -(normal[w, 0] * vx + normal[w, 1] * vy)
        bouncing[w] = approach[w] > resting_speed and not events[b] > plastic_after
        e = restitution if bouncing[w] else 0.0
        e_t = tangential_restitution if bouncing[w] else 0.0
        k = shape[b]
        impulse[w, 0], impulse[w, 1] = contact_impulse(vx, vy, normal[w, 0], normal[w, 1], ox, oy,
                                                       mass[k], inertia[k], e, e_t, friction)
        offset[w, 0], offset[w, 1] = ox, oy
    _add_noise(impulse, bouncing, rng, sigma)
    jam, partner = _partners(world, bodies, body, feature, winner, jam_gap)
    if len(jam):
        # Jammed bodies: their single-contact impulse is replaced by the two-contact one.
        _, other_normal, other_point, other_surface = pair_contacts(
            world, bodies, body[partner], feature[partner], t_now[body[partner]], True)
        for j in jam:
            impulse[j, 0] = impulse[j, 1] = 0.0
            bouncing[j] = False
        settle_two_contacts(position, velocity, spin, shape, mass, inertia, friction, index[jam],
                            normal[jam], point[jam], surface[jam], other_normal, other_point,
                            other_surface)
        for p in partner:
            searching[p] = False
    for w in range(count):
        b = index[w]
        k = shape[b]
        velocity[b, 0], velocity[b, 1], spin[b] = impulse_at(
            velocity[b, 0], velocity[b, 1], spin[b], impulse[w, 0], impulse[w, 1],
            offset[w, 0], offset[w, 1], mass[k], inertia[k])
        if bouncing[w]:
            impact_body[impacts] = b
            impact_time[impacts] = t_now[b]
            impact_feature[impacts] = feature[winner[w]]
            impact_point[impacts] = point[w]
            impact_approach[impacts] = approach[w]
            impact_impulse[impacts] = impulse[w]
            impacts += 1
        else:
            searching[winner[w]] = False
    return impacts


@njit(cache=True)
def _add_noise(impulse, bouncing, rng, sigma):
    """Eq. (6): the bouncing impacts' impulses plus N(0, sigma^2) per component, drawn in
    order (as ``rng.normal(0, sigma, (count, 2))`` does); nothing without a generator (numba
    then compiles none of this)."""
    if rng is not None:
        if sigma > 0.0:
            for w in range(len(bouncing)):
                if bouncing[w]:
                    impulse[w, 0] += rng.normal(0.0, sigma)
                    impulse[w, 1] += rng.normal(0.0, sigma)


@njit(cache=True)
def _partners(world, bodies, body, feature, winner, jam_gap):
    """Winners (positions in ``winner``) whose body touches another feature, and that pair
    (rows of ``body``): the nearest other pair of the same body within ``jam_gap``, the first
    in order among equally near ones."""
    t_now = bodies[5]
    n = len(bodies[4])
    position_of = np.full(n, -1, dtype=np.intp)
    for w in range(len(winner)):
        position_of[body[winner[w]]] = w
    is_winner = np.zeros(len(body), dtype=np.bool_)
    is_winner[winner] = True
    others = np.flatnonzero((position_of[body] >= 0) & ~is_winner)
    nearest = np.full(n, -1, dtype=np.intp)
    if len(others):
        index = body[others]
        gap = pair_contacts(world, bodies, index, feature[others], t_now[index], False)[0]
        best = np.full(n, np.inf)
        for j in range(len(others)):
            b = index[j]
            if gap[j] <= jam_gap and (nearest[b] < 0 or gap[j] < best[b]):
                nearest[b], best[b] = others[j], gap[j]
    jam = np.empty(len(winner), dtype=np.intp)
    partner = np.empty(len(winner), dtype=np.intp)
    count = 0
    for w in range(len(winner)):
        b = body[winner[w]]
        if nearest[b] >= 0:
            jam[count], partner[count] = w, nearest[b]
            count += 1
    return jam[:count], partner[:count]
