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
   ``max|g''| ds^2 / 8``, kept below :data:`GRAZE_TOLERANCE`), and further apart where the last
   gap shows that no contact can come sooner (``g`` over a bound on its rate); the first sign
   change is then refined by the Illinois method to ~1e-12 s. Walls are half-planes (their
   open ends lie where bodies have already drained); the bat is a segment through the joint
   at the origin, so its gap is the distance to its face where the body's support point lies
   along it, and the distance to the nearer tip (:meth:`ShapeCatalog.point_distance`) where
   it does not.
3. *Impact.* At the earliest contact of each body the Chatterjee-Ruina impulse of
   :mod:`planar_batting_ros.core.impact` is applied with the relative velocity of the contact
   points (the bat's contact point moves at ``theta_dot x r``), plus the Eq. (6) noise; then
   the search resumes from that time for the rest of the step.

All of it is compiled: the per-pair work (the broad phase, gaps, contact times, tip
distances) in :mod:`planar_batting_ros.core.contact_geometry`, the end-of-step projection and
the two-contact law in :mod:`planar_batting_ros.core.projection`, and the event loop that
drives them in :mod:`planar_batting_ros.core.event_loop`; this module holds the method and the
:class:`Simulator` that every user of the physics calls.

Resting and chattering contact: an approach slower than ``resting_speed`` is met with a plastic,
sticking impulse (e = e_t = 0, friction still bounded by the cone) and that pair is not searched
again in the step; at the end of every step any overlap (at most ``|g| T^2 / 2``, from gravity
pressing a resting body in) is removed by moving the body out along the contact normal and
cancelling its approach velocity. So a body comes to rest, or rolls, instead of bouncing forever
within one step, and the state at every step's end has no penetration. A body past
``PLASTIC_AFTER`` impacts in a step is chattering (a closing wedge makes infinitely many bounces
in finite time); its further impacts are plastic and settle. Each body resolves at most
``max_events`` impacts per step; past that it flies out the step and is projected.

Jams (a body wedged between the bat's tip and the right wall, or in the corner by the joint):

- *At an impact.* If the body also touches another feature (gap below ``JAM_GAP``), the single-
  contact law is replaced by the plastic two-contact impulse: the 2x2 linear complementarity
  problem ``l >= 0, w = v + W l >= 0, l.w = 0`` on the normal velocities with the Delassus
  matrix W of the two contacts (solved by trying its four cases), then Coulomb friction at each
  contact bounded by mu times its normal impulse (it stops the slip that would spin a jammed body
  up). Both pairs settle for the rest of the step.
- *At the step's end.* A body overlapping two features (or overlapping one and touching another)
  moves by the translation zeroing both linearised gaps, ``n_k . d = -g_k`` (Cramer's rule). When
  the normals are nearly opposite (a true squeeze: the body barely fits) that translation is a
  large move along the wedge, the way the body is squeezed out; the determinant is floored at
  ``projection.SQUEEZE_SINE`` and each pass moves at most ``projection.MAX_SQUEEZE``. The
  approach velocities at both contacts are then cancelled by the same two-contact impulse. (A
  Gauss-Seidel projection of one contact per pass pushed such a body into the other feature and
  back, leaving overlaps of ~1e-3 m.) Known limit: settled pairs are not searched again in the
  step, so a fast tip (8 m/s) sweeps up to centimetres into a jammed body within a 20 ms step
  before this projection squeezes it out; ``StepResult.max_correction`` reports it.

The bat's gap is the signed distance to a segment: the larger of the face's value and the
distance to the nearer tip (over the directions that see that end). The tip distance is a 1-D
maximisation, solved by a coarse scan and safeguarded regula falsi to 1e-13 m, so gaps are smooth
in time and the contact-time search (Illinois, to ``ROOT_TOLERANCE``) converges in a few steps.

A body whose centre of mass is below ``drain_height`` has left the table: it only flies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planar_batting_ros.core.bat import BatMotion
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.contact_geometry import (
    candidate_pairs,
    closing_speeds,
    pair_contacts,
    sample_counts,
)
from planar_batting_ros.core.event_loop import step_bodies
from planar_batting_ros.core.flight import closest_distances, fly_all, fly_bodies
from planar_batting_ros.core.parallel_rows import start_threads
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState

GRAZE_TOLERANCE = 1e-4  # deepest overlap a contact may reach unseen between two samples [m]
# A spinning body's gap to a line bends at omega^2 h'' (h'' = radius of curvature minus h): the
# dip bound takes each shape's largest |h''|, capped here. The flat-sided shapes exceed the cap
# on thin arcs (the squircles' |h''| reaches 34-53 m at their nearly flat sides), where a rare
# missed graze is caught by the end-of-step projection.
SUPPORT_BEND_CAP = 2.0  # [m]
MAX_SAMPLES = 32
PLASTIC_AFTER = 4
JAM_GAP = 1e-3  # a second contact this close at an impact makes the body jammed [m]
PROJECTION_PASSES = 12  # the end-of-step projection's passes over a body's pairs at most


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
    def none(cls) -> Impacts:
        return cls(np.zeros(0, np.intp), np.zeros(0), np.zeros(0, np.intp), np.zeros((0, 2)),
                   np.zeros(0), np.zeros((0, 2)))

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
        start_threads()
        self.config = config
        self.shapes = shapes
        self.max_events = max_events
        self.gravity = np.asarray(config.gravity, dtype=float)
        self._wall_normal = np.stack([w.inward_normal for w in config.walls])
        self._wall_offset = np.array([w.offset for w in config.walls])
        # Direction, in the world, of the body's point nearest each wall: minus the wall normal.
        self._wall_support_angle = np.arctan2(-self._wall_normal[:, 1], -self._wall_normal[:, 0])
        self._support_bend = np.minimum(shapes.max_support_bend, SUPPORT_BEND_CAP)
        self._support_slope = shapes.max_support_slope
        self._gravity_norm = float(np.hypot(*self.gravity))
        self.bat_feature = len(config.walls)
        self.feature_names = tuple(w.name for w in config.walls) + ("bat",)
        self._shape_tables = (self._support_slope, self._support_bend, shapes.mass,
                              shapes.inertia)
        # The impact law's constants as the compiled loop takes them (the noise's sigma,
        # which each step may set, is appended per step).
        self._impact_law = (float(config.restitution), float(config.tangential_restitution),
                            float(config.friction), float(config.resting_speed))
        self._event_limits = (int(max_events), PLASTIC_AFTER, JAM_GAP, GRAZE_TOLERANCE,
                              MAX_SAMPLES, PROJECTION_PASSES)
        self._geometry = (*shapes.tables, np.ascontiguousarray(self._wall_normal),
                          self._wall_offset, self._wall_support_angle, self.bat_feature,
                          float(config.bat.length), shapes.radius, float(self.gravity[0]),
                          float(self.gravity[1]))

    # -- flight -----------------------------------------------------------------------------

    def fly(self, state: BodyState, duration, index=slice(None)) -> None:
        """Exact ballistic flight of the bodies ``index`` (a slice, indices or a mask) by
        ``duration`` [s] (a scalar, or one per body), in place
        (:func:`~planar_batting_ros.core.flight.fly_bodies`)."""
        rows = np.arange(len(state))[index]
        fly_bodies(state.position, state.velocity, state.angle, state.angular_velocity, rows,
                   self._per_body(duration, len(rows)), self.gravity)

    def closest_approach(self, position, velocity, duration, target) -> np.ndarray:
        """Closest distance of each centre of mass to ``target`` over a flight of ``duration``
        (:func:`~planar_batting_ros.core.flight.closest_distances`). position, velocity
        (N, 2) [m, m/s]; duration (N,) or scalar [s]; target (2,) [m]. Returns (N,) [m]."""
        position = np.ascontiguousarray(position, dtype=float)
        return closest_distances(position, np.ascontiguousarray(velocity, dtype=float),
                                 self._per_body(duration, len(position)),
                                 np.asarray(target, dtype=float), self.gravity)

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

    def overlapping(self, state: BodyState, bat_angle: float) -> np.ndarray:
        """(N,) bool: the body overlaps a wall or the bat at rest at ``bat_angle``.

        Only the pairs whose bounding circles touch (the broad phase over a step of no
        duration) are evaluated: drawing a prior of 20,000 bodies checked all of its 80,000
        pairs with :meth:`gaps`, which made a filter's first frames take 60-170 ms.
        """
        body, feature = candidate_pairs(
            self._geometry, np.ascontiguousarray(state.position),
            np.ascontiguousarray(state.velocity), state.shape, float(self.config.drain_height),
            0.0, np.array([float(bat_angle)]), np.zeros(1))
        gap = self._contact(state, np.zeros(len(state)), body, feature, np.zeros(len(body)),
                            BatMotion.hold(bat_angle, 1.0), self._bat_side(state, bat_angle),
                            full=False).gap
        overlaps = np.zeros(len(state), dtype=bool)
        overlaps[body[gap < 0.0]] = True
        return overlaps

    def _bat_side(self, state: BodyState, theta) -> np.ndarray:
        """+1 where a body's centre of mass is on the bat's upper side, -1 below."""
        up = -np.sin(theta) * state.position[:, 0] + np.cos(theta) * state.position[:, 1]
        return np.where(up >= 0.0, 1.0, -1.0)

    def _contact(self, state, t_now, body, feature, s, bat, side, full=True) -> _Contact:
        """Gap, normal, point and surface velocity of pairs (body, feature) at step time s.

        Each body's state is the one at its own time ``t_now[body]``; flight carries it to s.
        With ``full=False`` only the gap is meaningful (the root search needs nothing else), and
        it is exact only up to ``contact_geometry.CLEAR_GAP``, a lower bound above.
        """
        return _Contact(*pair_contacts(self._geometry, self._bodies(state, t_now, bat, side),
                                       body, feature, np.asarray(s, dtype=float), full))

    def _bodies(self, state, t_now, bat, side):
        """The bodies as :mod:`~planar_batting_ros.core.contact_geometry` takes them."""
        return (state.position, state.velocity, state.angle, state.angular_velocity, state.shape,
                np.asarray(t_now, dtype=float), bat.coefficient_table(len(state)),
                np.asarray(side, dtype=float))

    # -- the step ---------------------------------------------------------------------------

    def _candidates(self, state: BodyState, bat: BatMotion):
        """Broad phase: (body, feature) pairs whose bounding circles may touch in the step."""
        return candidate_pairs(self._geometry, np.ascontiguousarray(state.position),
                               np.ascontiguousarray(state.velocity), state.shape,
                               float(self.config.drain_height), float(bat.duration),
                               np.atleast_1d(np.asarray(bat.theta0, dtype=float)),
                               np.atleast_1d(np.asarray(bat.max_rate(), dtype=float)))

    def _closing_speed(self, state, body, feature, bat) -> np.ndarray:
        """(P,) bound on how fast each pair's gap can change over the rest of the step [m/s].

        By the envelope theorem the gap's rate is the relative velocity of the feature's and the
        body's support points along the normal: the body's speed |v| (plus what gravity adds in
        the step), its outline's spin |omega| |h'| (|h'| is the support point's offset across
        the normal, at most the shape's largest), and for the bat, turning at ``rate`` at most,
        its surface's speed at the contact, ``rate`` times the contact's distance from the joint
        (at most the larger of the bat's length and the body's distance, as far as it gets in
        the step), and the outline's turn relative to the face, ``rate |h'|``. Compiled
        (:func:`~planar_batting_ros.core.contact_geometry.closing_speeds`).
        """
        return closing_speeds(body, feature, self.bat_feature, state.position, state.velocity,
                              state.angular_velocity, state.shape, self._support_slope,
                              self._gravity_norm, float(bat.duration), self._per_body(
                                  bat.max_rate(), len(state)), float(self.config.bat.length))

    def _sample_count(self, state, bat, body, feature) -> np.ndarray:
        """(P,) samples per pair so that no contact dips more than GRAZE_TOLERANCE unseen: a
        gap's second derivative is at most gravity, the spin's ``omega^2 |h''|`` and, for the
        bat, its angular acceleration and rate times the lever, ``alpha l + rate^2 (l + |h''|)
        + 2 rate |v|`` (the relative speed's Coriolis term). Compiled
        (:func:`~planar_batting_ros.core.contact_geometry.sample_counts`)."""
        n = len(state)
        return sample_counts(body, feature, self.bat_feature, state.position, state.velocity,
                             state.angular_velocity, state.shape, self.shapes.radius,
                             self._support_bend, self._gravity_norm, float(bat.duration),
                             self._per_body(bat.max_rate(), n),
                             self._per_body(bat.max_acceleration(), n), GRAZE_TOLERANCE,
                             MAX_SAMPLES)

    @staticmethod
    def _per_body(value, count: int) -> np.ndarray:
        """A value shared by all bodies or one per body (a duration, a bat's per-step bound)
        as (count,) contiguous, writable floats, as the kernels take it (a read-only array,
        which broadcasting one value to one body gives, is a numba type of its own)."""
        value = np.asarray(value, dtype=float)
        if value.ndim == 0:
            return np.full(count, float(value))
        return np.array(np.broadcast_to(value, (count,)))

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
        cfg = self.config
        table, max_rate, max_acceleration = bat.bounds()
        if len(table) not in (1, len(state)):  # compiled code does not check its indices
            raise ValueError(f"a bat per body needs {len(state)} motions, got {len(table)}")
        _check_finite(state)
        duration = float(bat.duration)
        body, feature = candidate_pairs(self._geometry, state.position, state.velocity,
                                        state.shape, float(cfg.drain_height), duration,
                                        np.ascontiguousarray(table[:, 0]), max_rate)
        track = target is not None
        if not len(body):  # nothing within reach: flight (most steps of the world's object)
            closest = fly_all(state.position, state.velocity, state.angle,
                              state.angular_velocity, duration, self.gravity,
                              np.asarray(target, dtype=float) if track else self.gravity, track)
            return StepResult(Impacts.none(), closest if track else None, 0.0)
        impacts, closest, correction = step_bodies(
            self._geometry, state.position, state.velocity, state.angle, state.angular_velocity,
            state.shape, body, feature, (table, max_rate, max_acceleration, duration),
            self._shape_tables, (*self._impact_law, float(sigma)), self._event_limits,
            self.gravity, self._gravity_norm, rng if sigma > 0 else None,
            np.asarray(target, dtype=float) if track else self.gravity, track)
        return StepResult(Impacts(*impacts), closest if track else None, correction)

    def step_through(self, state: BodyState, track, start: float, end: float,
                     max_step: float, rng: np.random.Generator | None = None,
                     noise_stddev: float | None = None) -> np.ndarray:
        """Advance every body from ``start`` to ``end`` [s] in place, in equal steps of at most
        ``max_step``, with the bat's motion over each step from ``track`` (anything with
        ``motion(t0, t1) -> BatMotion``, e.g. a JointTrack); nothing when ``end <= start``.
        Returns (N,) bool: the bodies that had an impact on the way."""
        struck = np.zeros(len(state), dtype=bool)
        if end <= start:
            return struck
        edges = np.linspace(start, end, max(1, math.ceil((end - start) / max_step - 1e-9)) + 1)
        for t0, t1 in zip(edges[:-1], edges[1:]):
            struck[self.step(state, track.motion(t0, t1), rng, noise_stddev).impacts.body] = True
        return struck


def _check_finite(state: BodyState) -> None:
    """ValueError naming the first body whose state is NaN or infinite: the compiled step
    carries such a state on silently (and a non-finite contact once raised numba's
    ZeroDivisionError from deep in it), so a bug upstream would surface far from its cause."""
    # One sum is non-finite exactly when a term is (or when the sum overflows, which the
    # row test then clears): a pass over each array instead of a copy of all of them.
    if math.isfinite(state.position.sum() + state.velocity.sum() + state.angle.sum()
                     + state.angular_velocity.sum()):
        return
    bad = ~(np.isfinite(state.position).all(axis=1) & np.isfinite(state.velocity).all(axis=1)
            & np.isfinite(state.angle) & np.isfinite(state.angular_velocity))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"Simulator.step: body {i} of {len(state)} has a non-finite state "
                         f"(position {state.position[i].tolist()}, angle "
                         f"{float(state.angle[i])!r}, velocity {state.velocity[i].tolist()}, "
                         f"angular velocity {float(state.angular_velocity[i])!r}); "
                         f"{int(bad.sum())} such bodies")
