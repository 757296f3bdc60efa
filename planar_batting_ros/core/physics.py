"""Event-accurate rigid-body simulation of N convex bodies on the table, vectorized over N.

One simulator serves the world (N = 1), the particle filter (N particles) and the planner's
rollouts (N rollouts): :meth:`Simulator.step` advances every body by one step of the bat's
motion, in place.

Between impacts a body's flight is exact: under gravity g its centre of mass follows
``x(s) = x + v s + g s^2 / 2`` and it spins at a constant rate. Contacts are found, never
waited for:

1. *Broad phase.* A body is a candidate for a feature (a wall, or the bat) only if its bounding
   circle can reach the feature within the step, allowing for its own motion and the bat's sweep.
2. *Narrow phase.* For each candidate pair the signed gap ``g(s)`` (distance between the body's
   outline and the feature, negative when they overlap) is sampled at times so close that a
   contact cannot hide between two samples (the dip of ``g`` below the chord is at most
   ``max|g''| ds^2 / 8``, kept below :data:`GRAZE_TOLERANCE`); the first sign change is then
   refined by the Illinois method to ~1e-12 s. Walls are half-planes (their open ends lie where
   bodies have already drained); the bat is a segment through the joint at the origin, so its
   gap is the distance to its face where the body's support point lies along it, and the
   distance to the nearer tip (maximised over directions by Newton's method) where it does not.
3. *Impact.* At the earliest contact of each body the Chatterjee-Ruina impulse of
   :mod:`planar_batting_ros.core.impact` is applied with the relative velocity of the contact
   points (the bat's contact point moves at ``theta_dot x r``), plus the Eq. (6) noise; then
   the search resumes from that time for the rest of the step.

Resting and chattering contact: an approach slower than ``resting_speed`` is met with a plastic,
sticking impulse (e = e_t = 0, friction still bounded by the cone) and that pair is not searched
again in the step; at the end of every step any overlap (at most ``|g| T^2 / 2``, from gravity
pressing a resting body in) is removed by moving the body out along the contact normal and
cancelling its approach velocity. So a body comes to rest, or rolls, instead of bouncing forever
within one step, and the state at every step's end has no penetration. Each body resolves at
most ``max_events`` impacts per step; past that it flies out the step and is projected.

A body whose centre of mass is below ``drain_height`` has left the table: it only flies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planar_batting_ros.core.bat import BatMotion
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.impact import apply_impulse, impact_impulse, impulse_noise
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState

GRAZE_TOLERANCE = 1e-4  # deepest overlap a contact may reach unseen between two samples [m]
TOUCH_TOLERANCE = 1e-8  # a gap this small counts as touching [m]
# The radius of curvature entering the dip bound for a spinning body. Flat-sided shapes have
# larger radii on thin arcs, where a rare missed graze is caught by the end-of-step projection.
CURVATURE_RADIUS_BOUND = 2.0  # [m]
MAX_SAMPLES = 32
ROOT_ITERATIONS = 30


def _perp(v: np.ndarray) -> np.ndarray:
    return np.stack([-v[:, 1], v[:, 0]], axis=1)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]


def _rotate(v: np.ndarray, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], axis=1)


def _unit(angle: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(angle), np.sin(angle)], axis=1)


@dataclass
class Impacts:
    """Impacts resolved in one step (E of them), in the order they were resolved.

    body (E,) body index; time (E,) since the step's start [s]; feature (E,) wall index or
    :attr:`Simulator.bat_feature`; point (E, 2) contact point [m]; approach_speed (E,) normal
    approach speed before the impact [m/s]; impulse (E, 2) on the body, noise included [N s].
    """

    body: np.ndarray
    time: np.ndarray
    feature: np.ndarray
    point: np.ndarray
    approach_speed: np.ndarray
    impulse: np.ndarray

    @classmethod
    def concatenate(cls, parts: list[Impacts]) -> Impacts:
        if not parts:
            return cls(np.zeros(0, np.intp), np.zeros(0), np.zeros(0, np.intp), np.zeros((0, 2)),
                       np.zeros(0), np.zeros((0, 2)))
        return cls(*(np.concatenate([getattr(p, f) for p in parts])
                     for f in ("body", "time", "feature", "point", "approach_speed", "impulse")))

    def __len__(self) -> int:
        return len(self.body)


@dataclass
class StepResult:
    impacts: Impacts
    closest_distance: np.ndarray | None  # (N,) closest approach to ``target`` in the step [m]
    max_correction: float  # deepest overlap removed at the step's end [m]


@dataclass
class _Contact:
    gap: np.ndarray  # (P,) signed distance [m]
    normal: np.ndarray  # (P, 2) from the feature into the body
    point: np.ndarray  # (P, 2) contact point [m]
    surface_velocity: np.ndarray  # (P, 2) the feature's velocity at the point [m/s]


class Simulator:
    """The table's physics for N bodies: flight, contact detection, impacts, projection."""

    def __init__(self, config: WorldConfig, shapes: ShapeCatalog, max_events: int = 12):
        self.config = config
        self.shapes = shapes
        self.max_events = max_events
        self.gravity = np.asarray(config.gravity, dtype=float)
        self._wall_normal = np.stack([w.inward_normal for w in config.walls])
        self._wall_offset = np.array([w.offset for w in config.walls])
        # Direction, in the world, of the body's point nearest each wall: minus the wall normal.
        self._wall_support_angle = np.arctan2(-self._wall_normal[:, 1], -self._wall_normal[:, 0])
        self.bat_feature = len(config.walls)
        self.feature_names = tuple(w.name for w in config.walls) + ("bat",)

    # -- flight -----------------------------------------------------------------------------

    def fly(self, state: BodyState, duration, index=slice(None)) -> None:
        """Exact ballistic flight of the bodies ``index`` by ``duration`` [s], in place."""
        tau = np.asarray(duration, dtype=float)
        tau_col = tau[..., None] if tau.ndim else tau
        state.position[index] += (state.velocity[index] * tau_col
                                  + 0.5 * self.gravity * tau_col * tau_col)
        state.velocity[index] += self.gravity * tau_col
        state.angle[index] += state.angular_velocity[index] * tau

    def closest_approach(self, position, velocity, duration, target) -> np.ndarray:
        """Closest distance of each centre of mass to ``target`` over a flight of ``duration``.

        ``|p(s) - target|^2`` is a quartic in s; Newton's method on its derivative, started at
        the minimiser of the straight-line approximation, finds the interior minimum, and the
        endpoints bound it. (N,) ndarray [m].
        """
        rel = position - np.asarray(target, dtype=float)
        g = self.gravity
        speed2 = np.maximum(_dot(velocity, velocity), 1e-30)
        s = np.clip(-_dot(rel, velocity) / speed2, 0.0, duration)
        for _ in range(3):
            p = rel + velocity * s[:, None] + 0.5 * g * (s * s)[:, None]
            dp = velocity + g * s[:, None]
            slope = _dot(p, dp)
            curvature = np.maximum(_dot(dp, dp) + _dot(p, np.broadcast_to(g, p.shape)), 1e-12)
            s = np.clip(s - slope / curvature, 0.0, duration)
        end = rel + velocity * np.asarray(duration)[..., None] + 0.5 * g * (
            np.asarray(duration) ** 2)[..., None]
        mid = rel + velocity * s[:, None] + 0.5 * g * (s * s)[:, None]
        return np.sqrt(np.minimum.reduce([_dot(rel, rel), _dot(end, end), _dot(mid, mid)]))

    # -- geometry ---------------------------------------------------------------------------

    def in_play(self, state: BodyState) -> np.ndarray:
        """(N,) bool: centre of mass still above the drain height."""
        return state.position[:, 1] >= self.config.drain_height

    def gaps(self, state: BodyState, bat_angle: float) -> np.ndarray:
        """(N, F) signed distance of every body to every feature (walls, then the bat) [m]."""
        n, features = len(state), self.bat_feature + 1
        body = np.repeat(np.arange(n), features)
        feature = np.tile(np.arange(features), n)
        side = self._bat_side(state, bat_angle)
        contact = self._contact(state, np.zeros(n), body, feature, np.zeros(len(body)),
                                BatMotion.hold(bat_angle, 1.0), side)
        return contact.gap.reshape(n, features)

    def _bat_side(self, state: BodyState, theta) -> np.ndarray:
        """+1 where a body's centre of mass is on the bat's upper side, -1 below."""
        up = -np.sin(theta) * state.position[:, 0] + np.cos(theta) * state.position[:, 1]
        return np.where(up >= 0.0, 1.0, -1.0)

    def _contact(self, state, t_now, body, feature, s, bat, side, full=True) -> _Contact:
        """Gap, normal, point and surface velocity of pairs (body, feature) at step time s.

        Each body's state is the one at its own time ``t_now[body]``; flight carries it to s.
        With ``full=False`` only the gap is meaningful (the root search needs nothing else).
        """
        tau = s - t_now[body]
        p = (state.position[body] + state.velocity[body] * tau[:, None]
             + 0.5 * self.gravity * (tau * tau)[:, None])
        phi = state.angle[body] + state.angular_velocity[body] * tau
        shape = state.shape[body]
        count = len(body)
        gap = np.empty(count)
        normal = np.empty((count, 2))
        point = np.empty((count, 2))
        surface_velocity = np.zeros((count, 2))

        wall = np.flatnonzero(feature < self.bat_feature)
        if len(wall):
            f = feature[wall]
            angle = self._wall_support_angle[f]
            if full:
                local, h = self.shapes.support_point(shape[wall], angle - phi[wall], True)
                normal[wall] = self._wall_normal[f]
                point[wall] = p[wall] + _rotate(local, phi[wall])
            else:
                h = self.shapes.support(shape[wall], angle - phi[wall], order=0)[0]
            gap[wall] = _dot(self._wall_normal[f], p[wall]) - self._wall_offset[f] - h

        on_bat = np.flatnonzero(feature == self.bat_feature)
        if len(on_bat):
            self._bat_contact(on_bat, p[on_bat], phi[on_bat], shape[on_bat], s[on_bat],
                              bat.take(body[on_bat]) if np.ndim(bat.theta0) else bat,
                              side[body[on_bat]], gap, normal, point, surface_velocity)
        return _Contact(gap, normal, point, surface_velocity)

    def _bat_contact(self, rows, p, phi, shape, s, bat, side, gap, normal, point, surface_vel):
        """Fill the bat pairs ``rows``: the face where the support point lies along the bat,
        else the nearer tip."""
        length = self.config.bat.length
        theta = bat.angle(s)
        along = _unit(theta)
        face_normal = side[:, None] * _perp(along)
        support_angle = theta - side * (np.pi / 2)
        local, h = self.shapes.support_point(shape, support_angle - phi, with_value=True)
        face_point = p + _rotate(local, phi)
        reach = _dot(face_point, along)
        face_gap = _dot(face_normal, p) - h
        on_face = (reach >= 0.0) & (reach <= length)

        g = face_gap
        n = face_normal
        c = face_point
        tips = np.flatnonzero(~on_face)
        if len(tips):
            tip = np.where((reach[tips] > length)[:, None], length * along[tips], 0.0)
            tip_gap, direction = self._point_distance(tip, p[tips], phi[tips], shape[tips])
            g = g.copy()
            n = n.copy()
            c = c.copy()
            g[tips] = tip_gap
            n[tips] = -direction
            c[tips] = tip
        gap[rows] = g
        normal[rows] = n
        point[rows] = c
        surface_vel[rows] = bat.rate(s)[..., None] * _perp(c)

    def _point_distance(self, q, p, phi, shape, iterations: int = 6):
        """Signed distance from points q to the bodies, and the maximising direction.

        ``dist(q, body) = max_a u(a).(q - p) - h(a - phi)`` for a convex body; the maximiser
        ``u`` is the body's outward normal at its point nearest q. Newton's method from the
        direction of q seen from the centre of mass; the objective is concave near the optimum
        (its second derivative is minus the gap minus the radius of curvature).
        """
        rel = q - p
        a = np.arctan2(rel[:, 1], rel[:, 0])
        for _ in range(iterations):
            h, dh, ddh = self.shapes.support(shape, a - phi)
            u = _unit(a)
            slope = _dot(_perp(u), rel) - dh
            curvature = np.minimum(-_dot(u, rel) - ddh, -1e-3)
            a = a - np.clip(slope / curvature, -0.5, 0.5)
        h = self.shapes.support(shape, a - phi, order=0)[0]
        u = _unit(a)
        return _dot(u, rel) - h, u

    # -- the step ---------------------------------------------------------------------------

    def _candidates(self, state: BodyState, bat: BatMotion, live: np.ndarray):
        """Broad phase: (body, feature) pairs whose bounding circles may touch in the step."""
        T = bat.duration
        radius = self.shapes.radius[state.shape]
        reach = (np.hypot(state.velocity[:, 0], state.velocity[:, 1]) * T
                 + 0.5 * np.hypot(*self.gravity) * T * T + 1e-6)
        wall_clear = (state.position @ self._wall_normal.T - self._wall_offset
                      - radius[:, None] - reach[:, None])
        near_wall = (wall_clear <= 0.0) & live[:, None]

        theta = bat.theta0
        along = np.stack(np.broadcast_arrays(np.cos(theta), np.sin(theta)), axis=-1)
        along = np.broadcast_to(along, state.position.shape)
        length = self.config.bat.length
        foot = np.clip(_dot(state.position, along), 0.0, length)
        distance = np.hypot(*(state.position - foot[:, None] * along).T)
        lever = np.hypot(*state.position.T) + radius + reach
        sweep = bat.max_rate() * lever * T
        near_bat = (distance - radius - reach - sweep <= 0.0) & live

        body, feature = np.nonzero(near_wall)
        bat_body = np.flatnonzero(near_bat)
        body = np.concatenate([body, bat_body])
        feature = np.concatenate([feature, np.full(len(bat_body), self.bat_feature)])
        return body, feature

    def _reachable(self, state, t_now, body, feature, bat, side):
        """Mid phase: keep the pairs whose exact gap can close within the step.

        The gap changes no faster than the body's point speed plus the feature's: |v| (plus what
        gravity adds in the step), the spin of the outline (|omega| + bat rate) r, and the bat's
        rotation at the reach of the contact, rate (|p| + r + gap).
        """
        T = bat.duration
        gap = self._contact(state, t_now, body, feature, np.zeros(len(body)), bat, side,
                            full=False).gap
        radius = self.shapes.radius[state.shape[body]]
        spin = np.abs(state.angular_velocity[body])
        speed = np.hypot(*state.velocity[body].T) + np.hypot(*self.gravity) * T + spin * radius
        rate = np.broadcast_to(bat.max_rate(), state.angle.shape)[body]
        reach = np.hypot(*state.position[body].T) + radius + np.maximum(gap, 0.0)
        speed = speed + (feature == self.bat_feature) * rate * (radius + reach)
        keep = gap <= speed * T + 1e-6
        return body[keep], feature[keep]

    def _sample_count(self, state, bat, body, feature) -> np.ndarray:
        """(P,) samples per pair so that no contact dips more than GRAZE_TOLERANCE unseen."""
        w = np.abs(state.angular_velocity[body])
        radius = self.shapes.radius[state.shape[body]]
        accel = np.hypot(*self.gravity) + w * w * CURVATURE_RADIUS_BOUND
        on_bat = feature == self.bat_feature
        if on_bat.any():
            rate = np.broadcast_to(bat.max_rate(), state.angle.shape)[body]
            alpha = np.broadcast_to(bat.max_acceleration(), state.angle.shape)[body]
            lever = np.hypot(*state.position[body].T) + radius
            speed = np.hypot(*state.velocity[body].T) + w * radius
            accel = accel + on_bat * (alpha * lever + rate * rate * (lever + CURVATURE_RADIUS_BOUND)
                                      + 2 * rate * speed)
        spacing = np.sqrt(8 * GRAZE_TOLERANCE / accel)
        return np.clip(np.ceil(bat.duration / spacing), 1, MAX_SAMPLES).astype(np.intp)

    def _first_contact(self, state, t_now, body, feature, bat, side, samples):
        """Earliest contact time of each pair in [t_now, T]; inf where none. (P,) ndarray.

        Pair p is sampled at ``samples[p] + 1`` evenly spaced times; the samples of all pairs
        lie in one flat array, pair after pair.
        """
        T = bat.duration
        count = len(body)
        per_pair = samples + 1
        first_row = np.concatenate([[0], np.cumsum(per_pair)[:-1]])
        pair = np.repeat(np.arange(count), per_pair)
        k = np.arange(len(pair)) - first_row[pair]
        start = t_now[body]
        times = start[pair] + (T - start[pair]) * (k / samples[pair])
        g = self._contact(state, t_now, body[pair], feature[pair], times, bat, side,
                          full=False).gap
        hit = np.full(count, np.inf)
        g0, g1 = g[first_row], g[first_row + 1]
        touching = (g0 <= TOUCH_TOLERANCE) & (g1 < g0)
        hit[touching] = start[touching]
        # A crossing between rows r and r + 1 of the same pair.
        crossing = np.flatnonzero((g[1:] <= 0.0) & (g[:-1] > 0.0) & (k[1:] > 0))
        crossing = crossing[~touching[pair[crossing]]]
        if len(crossing):
            # The first crossing of each pair: rows are in time order within a pair.
            crossing = crossing[np.unique(pair[crossing], return_index=True)[1]]
            rows = pair[crossing]
            hit[rows] = self._refine(state, t_now, body[rows], feature[rows], bat, side,
                                     times[crossing], g[crossing], times[crossing + 1],
                                     g[crossing + 1])
        return hit

    def _refine(self, state, t_now, body, feature, bat, side, a, ga, b, gb):
        """Illinois regula falsi on brackets ga > 0 >= gb; returns the contact times.

        A pair is done when its gap is within TOUCH_TOLERANCE of zero or its bracket is
        narrower than 1e-10 s; the time returned is the latest with a gap of at most the
        tolerance, so the bodies touch without measurable overlap.
        """
        a, ga, b, gb = a.copy(), ga.copy(), b.copy(), gb.copy()
        last = np.zeros(len(a), dtype=np.int8)
        done = np.zeros(len(a), dtype=bool)
        result = b.copy()
        for _ in range(ROOT_ITERATIONS):
            open_ = np.flatnonzero(~done)
            if not len(open_):
                break
            c = b[open_] - gb[open_] * (b[open_] - a[open_]) / (gb[open_] - ga[open_])
            c = np.clip(c, a[open_], b[open_])
            gc = self._contact(state, t_now, body[open_], feature[open_], c, bat, side,
                               full=False).gap
            close = (np.abs(gc) <= TOUCH_TOLERANCE) | (b[open_] - a[open_] <= 1e-10)
            result[open_[close]] = np.where(np.abs(gc[close]) <= TOUCH_TOLERANCE, c[close],
                                            b[open_[close]])
            done[open_[close]] = True
            inside = gc <= 0.0
            i_in, i_out = open_[inside], open_[~inside]
            # Illinois: halve the retained endpoint's value when the same side moves twice.
            ga[i_in] = np.where(last[i_in] == 1, 0.5 * ga[i_in], ga[i_in])
            b[i_in], gb[i_in], last[i_in] = c[inside], gc[inside], 1
            gb[i_out] = np.where(last[i_out] == -1, 0.5 * gb[i_out], gb[i_out])
            a[i_out], ga[i_out], last[i_out] = c[~inside], gc[~inside], -1
        result[~done] = b[~done]
        return result

    def step(self, state: BodyState, bat: BatMotion, rng: np.random.Generator | None = None,
             noise_stddev: float | None = None, target=None) -> StepResult:
        """Advance every body by ``bat.duration`` in place.

        Parameters
        ----------
        state : BodyState of N bodies, changed in place.
        bat : BatMotion over the step (shared, or one per body).
        rng : Generator for the impact noise (required when the noise is on).
        noise_stddev : Eq. (6) sigma [N s]; ``None`` takes the world's, 0 switches noise off.
        target : optional (2,) point; the step then reports each body's closest approach to it.
        """
        sigma = self.config.impulse_noise_stddev if noise_stddev is None else noise_stddev
        if sigma > 0 and rng is None:
            raise ValueError("impact noise needs a numpy.random.Generator")
        T = bat.duration
        body, feature = self._candidates(state, bat, self.in_play(state))
        # Bodies that cannot touch anything fly the whole step at once; the event search runs
        # on a compact copy of the others, so its cost scales with the contacts, not with N.
        involved, body = np.unique(body, return_inverse=True)
        closest = None
        if target is not None:
            closest = self.closest_approach(state.position, state.velocity, np.full(len(state), T),
                                            target)
        sub = state.take(involved)
        self.fly(state, T)
        if not len(involved):
            return StepResult(Impacts.concatenate([]), closest, 0.0)
        sub_bat = bat.take(involved) if np.ndim(bat.theta0) else bat
        result = self._step_in_contact(sub, sub_bat, body, feature, rng, sigma, target)
        state.put(involved, sub)
        if closest is not None:
            closest[involved] = result.closest_distance
        result.impacts.body = involved[result.impacts.body]
        return StepResult(result.impacts, closest, result.max_correction)

    def _step_in_contact(self, state, bat, body, feature, rng, sigma, target) -> StepResult:
        """The event loop of :meth:`step` for bodies that have candidate pairs."""
        n, T = len(state), bat.duration
        t_now = np.zeros(n)
        closest = np.full(n, np.inf) if target is not None else None
        side = self._bat_side(state, bat.theta0)
        body, feature = self._reachable(state, t_now, body, feature, bat, side)
        samples = self._sample_count(state, bat, body, feature)
        searching = np.ones(len(body), dtype=bool)
        impacts = []
        for _ in range(self.max_events):
            rows = np.flatnonzero(searching)
            if not len(rows):
                break
            hit = self._first_contact(state, t_now, body[rows], feature[rows], bat, side,
                                      samples[rows])
            first = np.full(n, np.inf)
            np.minimum.at(first, body[rows], hit)
            winner = rows[np.isfinite(hit) & (hit == first[body[rows]])]
            winner = winner[np.unique(body[winner], return_index=True)[1]]  # one per body
            hitting = body[winner]
            # Bodies without a contact left in the step stop searching.
            searching &= np.isfinite(first[body])
            if not len(winner):
                break
            self._advance(state, t_now, hitting, first[hitting], target, closest)
            resolved = self._resolve(state, t_now, winner, body, feature, bat, side, rng, sigma)
            searching[winner[resolved["settled"]]] = False
            impacts.append(resolved["impacts"])
        self._advance(state, t_now, np.flatnonzero(t_now < T), T, target, closest)
        correction = self._project(state, t_now, body, feature, bat, side)
        return StepResult(Impacts.concatenate(impacts), closest, correction)

    def _advance(self, state, t_now, index, t_new, target, closest) -> None:
        duration = np.broadcast_to(np.asarray(t_new, dtype=float) - t_now[index], index.shape)
        if closest is not None and len(index):
            closest[index] = np.minimum(closest[index], self.closest_approach(
                state.position[index], state.velocity[index], duration, target))
        self.fly(state, duration, index)
        t_now[index] += duration

    def _relative_velocity(self, state, index, contact: _Contact):
        offset = contact.point - state.position[index]
        velocity = (state.velocity[index]
                    + state.angular_velocity[index][:, None] * _perp(offset))
        return velocity - contact.surface_velocity, offset

    def _resolve(self, state, t_now, winner, body, feature, bat, side, rng, sigma):
        """Apply the impulse at each winning pair; returns the impacts and which pairs settled."""
        index = body[winner]
        contact = self._contact(state, t_now, index, feature[winner], t_now[index], bat, side)
        relative, offset = self._relative_velocity(state, index, contact)
        approach = -_dot(contact.normal, relative)
        cfg = self.config
        bouncing = approach > cfg.resting_speed
        e = np.where(bouncing, cfg.restitution, 0.0)
        e_t = np.where(bouncing, cfg.tangential_restitution, 0.0)
        mass = self.shapes.mass[state.shape[index]]
        inertia = self.shapes.inertia[state.shape[index]]
        impulse = impact_impulse(relative, contact.normal, offset, mass, inertia, e, e_t,
                                 cfg.friction)
        if sigma > 0 and bouncing.any():
            impulse[bouncing] += impulse_noise(int(bouncing.sum()), sigma, rng)
        state.velocity[index], state.angular_velocity[index] = apply_impulse(
            state.velocity[index], state.angular_velocity[index], impulse, offset, mass, inertia)
        b = np.flatnonzero(bouncing)
        return {"settled": ~bouncing,
                "impacts": Impacts(index[b], t_now[index][b], feature[winner][b],
                                   contact.point[b], approach[b], impulse[b])}

    def _project(self, state, t_now, body, feature, bat, side, passes: int = 6) -> float:
        """Remove any overlap left at the step's end and cancel the approach velocity."""
        deepest = 0.0
        cfg = self.config
        for _ in range(passes):
            if not len(body):
                break
            contact = self._contact(state, t_now, body, feature, t_now[body], bat, side)
            over = np.flatnonzero(contact.gap < 0.0)
            if not len(over):
                break
            deepest = max(deepest, float(-contact.gap[over].min()))
            # One correction per body per pass; a corner's second contact waits for the next.
            over = over[np.unique(body[over], return_index=True)[1]]
            index = body[over]
            normal = contact.normal[over]
            state.position[index] -= contact.gap[over][:, None] * normal
            moved = _Contact(contact.gap[over], normal, contact.point[over]
                             - contact.gap[over][:, None] * normal,
                             contact.surface_velocity[over])
            relative, offset = self._relative_velocity(state, index, moved)
            mass = self.shapes.mass[state.shape[index]]
            inertia = self.shapes.inertia[state.shape[index]]
            impulse = impact_impulse(relative, normal, offset, mass, inertia, 0.0, 0.0,
                                     cfg.friction)
            state.velocity[index], state.angular_velocity[index] = apply_impulse(
                state.velocity[index], state.angular_velocity[index], impulse, offset, mass,
                inertia)
        return deepest
