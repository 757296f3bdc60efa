"""The seven convex objects, their mass properties and support functions (DESIGN §3).

Each shape is given by its boundary in polar form ``r(t)`` about a polar origin. From a dense
boundary polygon we compute the area, centre of mass and polar moment (Green's theorem, exact
for the polygon), and then re-express the outline in the *body frame*: origin at the centre of
mass, the shape's own axes. A body's pose is (x, y, phi): the body frame rotated by phi and
placed with its centre of mass at (x, y).

Contact and camera computations need the support function of the outline,

    h(a) = max_{b in outline} u(a) . b,     u(a) = (cos a, sin a),

and its derivatives. For a smooth convex outline the support point is

    b*(a) = h(a) u(a) + h'(a) u_perp(a),    u_perp(a) = (-sin a, cos a),

and h + h'' is the radius of curvature there. We tabulate h and h' on a fine grid of angles (from
the exact support vertices of the dense polygon) once, and evaluate them for N bodies at once by
cubic Hermite interpolation (compiled with numba: one scalar evaluation that every caller
shares). The derivatives returned are the cubic's own, so h' is exactly the slope of the
interpolated h.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

BOUNDARY_SAMPLES = 8192
TABLE_SAMPLES = 4096  # a power of two: support_at wraps the table's index with a mask
SYMMETRY_TOLERANCE = 1e-6  # [m] support functions this close are one outline turned
LARGEST_SYMMETRY = 8  # the most-fold rotational symmetry looked for


@dataclass(frozen=True)
class ShapeSpec:
    """A named star-shaped outline ``r(t)`` about its polar origin."""

    name: str
    polar_radius: object  # callable: (K,) angles -> (K,) radii [m]


def _superellipse(a: float, b: float, p: float):
    return lambda t: (np.abs(np.cos(t) / a) ** p + np.abs(np.sin(t) / b) ** p) ** (-1.0 / p)


STANDARD_SHAPES = (
    ShapeSpec("disk", lambda t: np.full_like(t, 0.5)),
    ShapeSpec("ellipse_0.60x0.42", _superellipse(0.60, 0.42, 2.0)),
    ShapeSpec("ellipse_0.75x0.33", _superellipse(0.75, 0.33, 2.0)),
    ShapeSpec("squircle_0.46", _superellipse(0.46, 0.46, 4.0)),
    ShapeSpec("superellipse_0.60x0.36", _superellipse(0.60, 0.36, 4.0)),
    ShapeSpec("egg", lambda t: 0.5 * (1.0 + 0.25 * np.cos(t))),
    ShapeSpec("rounded_triangle", lambda t: 0.5 * (1.0 + 0.08 * np.cos(3.0 * t))),
)


def polygon_mass_properties(vertices: np.ndarray) -> tuple[float, np.ndarray, float]:
    """Area, centroid and polar second moment about the origin of a CCW polygon.

    Parameters
    ----------
    vertices : (K, 2) ndarray, counter-clockwise [m]

    Returns
    -------
    area [m^2], centroid (2,) [m], polar moment ``integral of |p|^2 dA`` about the origin [m^4]
    """
    x, y = vertices[:, 0], vertices[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    centroid = np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)
    polar = (cross * (x * x + x * xn + xn * xn + y * y + y * yn + yn * yn)).sum() / 12.0
    return float(area), centroid, float(polar)


def _support_table(outline: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Support value and derivative of a smooth convex outline, sampled CCW, at given angles.

    The support vertex for direction ``a`` is the vertex between the edges whose outward normal
    angles bracket ``a``; those angles increase around a convex polygon, so a sorted search finds
    it for every angle at once. The smooth outline's support point lies between that vertex's
    neighbours: a parabola through the three projections locates it (the vertex alone makes
    h' a staircase, and its differences, h'', noise of the order of h'' itself).
    """
    count = len(outline)
    edge = np.roll(outline, -1, axis=0) - outline
    normal_angle = np.unwrap(np.arctan2(-edge[:, 0], edge[:, 1]))
    start = normal_angle[0]
    wrapped = start + np.mod(angles - start, 2 * np.pi)
    vertex = np.searchsorted(normal_angle, wrapped) % count
    before, here, after = (outline[(vertex + k) % count] for k in (-1, 0, 1))
    u = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    g_before, g_here, g_after = (np.sum(u * b, axis=1) for b in (before, here, after))
    curvature = g_before - 2.0 * g_here + g_after  # <= 0 about a maximum
    with np.errstate(divide="ignore", invalid="ignore"):
        offset = np.where(curvature < 0.0, 0.5 * (g_before - g_after) / curvature, 0.0)
    offset = np.clip(offset, -0.5, 0.5)
    points = (here + offset[:, None] * 0.5 * (after - before)
              + (offset * offset)[:, None] * 0.5 * (after - 2.0 * here + before))
    h = np.sum(u * points, axis=1)
    dh = -points[:, 0] * u[:, 1] + points[:, 1] * u[:, 0]
    return h, dh


class ShapeCatalog:
    """Mass properties and tabulated support functions of a set of shapes, indexed by id.

    Attributes (each an (S,) ndarray indexed by shape id)
    ----------
    mass [kg], inertia about the centre of mass [kg m^2], area [m^2],
    radius : farthest boundary point from the centre of mass [m],
    min_width : smallest caliper width over all orientations [m],
    max_support_slope : largest |h'| over all directions [m] (the support point's offset
    across the normal: a body spinning at omega moves its gap to a fixed line at omega h'),
    max_support_bend : largest |h''| over all directions [m] (h'' is the radius of curvature
    minus h: a body spinning at omega bends its gap to a fixed line at omega^2 h'').
    symmetry_period : the smallest turn that maps the outline onto itself [rad]: 2 pi for none,
        pi for an ellipse, 2 pi / 3 for the rounded triangle; 0 for the disk, which any turn
        maps onto itself (its angle cannot be seen, only its spin felt at an impact).
    """

    def __init__(self, specs=STANDARD_SHAPES, density: float = 0.0025):
        self.names = tuple(spec.name for spec in specs)
        t = np.linspace(0.0, 2 * np.pi, BOUNDARY_SAMPLES, endpoint=False)
        self._step = 2 * np.pi / TABLE_SAMPLES
        table_angles = np.arange(TABLE_SAMPLES + 1) * self._step
        outlines, masses, inertias, areas = [], [], [], []
        h_rows, dh_rows, polar_origins = [], [], []
        for spec in specs:
            r = spec.polar_radius(t)
            polygon = np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
            area, centroid, polar = polygon_mass_properties(polygon)
            outline = polygon - centroid
            h, dh = _support_table(outline, table_angles)
            outlines.append(outline)
            areas.append(area)
            masses.append(density * area)
            inertias.append(density * (polar - area * centroid @ centroid))
            polar_origins.append(-centroid)
            h_rows.append(h)
            dh_rows.append(dh)
        self.outlines = np.stack(outlines)  # (S, K, 2) body frame [m]
        self.area = np.array(areas)
        self.mass = np.array(masses)
        self.inertia = np.array(inertias)
        self.polar_origin = np.stack(polar_origins)  # polar origin in the body frame [m]
        self._h = np.stack(h_rows)
        self._dh = np.stack(dh_rows)
        # Central differences of h' give h'' (h + h'' >= 0 is the radius of curvature).
        self._ddh = (np.roll(self._dh[:, :-1], -1, axis=1)
                     - np.roll(self._dh[:, :-1], 1, axis=1)) / (2 * self._step)
        self._ddh = np.concatenate([self._ddh, self._ddh[:, :1]], axis=1)
        self._h_flat, self._dh_flat, self._ddh_flat = (
            table.ravel() for table in (self._h, self._dh, self._ddh))
        self.radius = np.linalg.norm(self.outlines, axis=2).max(axis=1)
        widths = self._h[:, :TABLE_SAMPLES // 2] + self._h[:, TABLE_SAMPLES // 2:TABLE_SAMPLES]
        self.min_width = widths.min(axis=1)
        self.max_radius = float(self.radius.max())
        self.max_support_slope = np.abs(self._dh).max(axis=1)
        self.max_support_bend = np.abs(self._ddh).max(axis=1)
        self.symmetry_period = np.array([_symmetry_period(h, table_angles) for h in self._h])

    def __len__(self) -> int:
        return len(self.names)

    @property
    def tables(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(h, h', angle step) tables as :func:`support_at` and :func:`point_distance_at`
        take them, for kernels compiled elsewhere."""
        return self._h_flat, self._dh_flat, self._step

    def support(self, shape: np.ndarray, angle: np.ndarray, order: int = 2):
        """Support function and its first ``order`` derivatives at body-frame angles.

        Parameters
        ----------
        shape : (N,) int ndarray of shape ids
        angle : (N,) ndarray, direction in the body frame [rad]
        order : 0, 1 or 2: how many derivatives to return

        Returns
        -------
        h, dh, ddh : (N,) ndarrays [m, m/rad, m/rad^2]; ``dh``/``ddh`` are ``None`` beyond
        ``order``.
        """
        shape, angle = np.broadcast_arrays(np.asarray(shape, dtype=np.intp),
                                           np.asarray(angle, dtype=np.float64))
        h, dh, ddh = _support_many(self._h_flat, self._dh_flat, self._ddh_flat, self._step,
                                   np.ascontiguousarray(shape).ravel(),
                                   np.ascontiguousarray(angle).ravel(), order)
        return (h.reshape(angle.shape), dh.reshape(angle.shape) if order >= 1 else None,
                ddh.reshape(angle.shape) if order >= 2 else None)

    def point_distance(self, q: np.ndarray, p: np.ndarray, phi: np.ndarray, shape: np.ndarray):
        """Signed distance from points to bodies, and the direction that realises it.

        Parameters
        ----------
        q : (N, 2) points [m]; p : (N, 2) centres of mass [m]; phi : (N,) body angles [rad];
        shape : (N,) shape ids.

        Returns
        -------
        distance : (N,) [m], negative inside the body;
        direction : (N,) angle [rad] of the body's outward normal at its point nearest q.

        ``dist(q, body) = max_a f(a)``, ``f(a) = u(a).(q - p) - h(a - phi)`` for a convex body.
        f is concave where it is positive (a minimum of sinusoids, each concave where
        positive), but it can have a second, negative local maximum on the far side of a thin
        body. Where q lies outside the body the maximiser is within 90 degrees of the direction
        of q from the centre of mass (``u.(q - p) = h + dist > 0``), and so it is for overlaps
        shallower than :data:`HALF_TURN_DEPTH`: a scan of :data:`HALF_TURN_DIRECTIONS` over
        that half-turn picks the maximum's basin; deeper overlaps are redone from a scan of
        :data:`SCAN_DIRECTIONS` over the whole turn. In the basin, Illinois regula falsi on the
        sign of f' (with a bisection whenever one end has been kept :data:`STALL_STEPS` times:
        near a flat side f'' changes by orders of magnitude within a milliradian, where Newton
        oscillates and regula falsi crawls) runs until ``|f'| * bracket``, which bounds the
        error of a concave f, is below :data:`DISTANCE_TOLERANCE`, or the bracket is below
        :data:`DIRECTION_TOLERANCE`. The distance is thus exact to 1e-13 m and smooth in q,
        which the contact-time search relies on (an unconverged iteration made gaps jump by
        millimetres between nearby times).

        It is compiled (numba) and loops over the rows: the search is a few dozen scalar
        support evaluations per row, which as numpy passes over shrinking sets of rows cost
        tens of array calls each.
        """
        q = np.asarray(q, dtype=np.float64)
        p = np.asarray(p, dtype=np.float64)
        return _point_distance_many(self._h_flat, self._dh_flat, self._step,
                                    np.ascontiguousarray(q[:, 0] - p[:, 0]),
                                    np.ascontiguousarray(q[:, 1] - p[:, 1]),
                                    np.ascontiguousarray(phi, dtype=np.float64),
                                    np.ascontiguousarray(shape, dtype=np.intp))

    def support_point(self, shape: np.ndarray, angle: np.ndarray, with_value: bool = False):
        """(N, 2) body-frame boundary point farthest along ``u(angle)`` [m].

        With ``with_value`` also returns the support value h (N,) computed on the way.
        """
        h, dh, _ = self.support(shape, angle, order=1)
        c, s = np.cos(angle), np.sin(angle)
        point = np.stack([h * c - dh * s, h * s + dh * c], axis=-1)
        return (point, h) if with_value else point


# -- compiled kernels -------------------------------------------------------------------------
# One scalar support evaluation serves every vectorized caller (ShapeCatalog.support) and the
# per-row searches (ShapeCatalog.point_distance), so there is one copy of the interpolation.

HALF_TURN_DIRECTIONS = 32  # first scan: the half-turn facing q, where a positive maximum lies
HALF_TURN_DEPTH = 0.05  # [m] overlaps deeper than this search the whole turn
SCAN_DIRECTIONS = 16  # directions of the whole-turn scan
DIRECTION_TOLERANCE = 1e-8  # [rad] convergence of the distance's direction
DISTANCE_TOLERANCE = 1e-13  # [m] ... or of the distance itself
STALL_STEPS = 3  # regula falsi steps keeping one end before a bisection
MAX_SEARCH_STEPS = 200
WARM_STEP = 0.02  # [rad] first step of the bracket search from a hinted direction
WARM_EXPANSIONS = 8  # doublings of that step before the search falls back to the scan


@njit(cache=True, inline="always")
def support_at(h_flat, dh_flat, step, shape, angle):
    """Table row index, fraction and the cubic's h, h' at one body-frame angle."""
    # One floor and a mask, multiplications instead of divisions: the evaluation is on the
    # critical path of every search (a Newton step waits for the previous one's value), and
    # inlined, 1 / step is hoisted out of the caller's loop.
    per_step = 1.0 / step
    s = angle * per_step
    whole = math.floor(s)
    f = s - whole
    k = shape * (TABLE_SAMPLES + 1) + (whole & (TABLE_SAMPLES - 1))
    h0 = h_flat[k]
    d0s, d1s = dh_flat[k] * step, dh_flat[k + 1] * step
    # Cubic Hermite in the form h0 + f (d0' + f (c2 + f c3)), with d' = step * dh. The
    # derivative is the same cubic's, so that h' is exactly the slope of h (root finding on
    # gaps built from h needs that consistency).
    delta = h_flat[k + 1] - h0
    c2 = 3.0 * delta - 2.0 * d0s - d1s
    c3 = d0s + d1s - 2.0 * delta
    h = h0 + f * (d0s + f * (c2 + f * c3))
    dh = (d0s + f * (2.0 * c2 + 3.0 * f * c3)) * per_step
    return k, f, h, dh


@njit(cache=True)
def _support_many(h_flat, dh_flat, ddh_flat, step, shape, angle, order):
    count = len(angle)
    h = np.empty(count)
    dh = np.empty(count if order >= 1 else 0)
    ddh = np.empty(count if order >= 2 else 0)
    for r in range(count):
        k, f, h[r], slope = support_at(h_flat, dh_flat, step, shape[r], angle[r])
        if order >= 1:
            dh[r] = slope
        if order >= 2:
            # h'' only steers searches, which need it smooth more than exact: the cubic's own
            # second derivative jumps between table intervals (by ~100 % on the ellipses'
            # ends). The table's central differences of h', interpolated linearly, do not.
            ddh[r] = ddh_flat[k] + f * (ddh_flat[k + 1] - ddh_flat[k])
    return h, dh, ddh


@njit(cache=True, inline="always")
def _distance_along(h_flat, dh_flat, step, rx, ry, phi, shape, a):
    """f(a) and f'(a) of the point distance (see ShapeCatalog.point_distance)."""
    _, _, h, dh = support_at(h_flat, dh_flat, step, shape, a - phi)
    c, s = math.cos(a), math.sin(a)
    return c * rx + s * ry - h, c * ry - s * rx - dh


@njit(cache=True)
def _scan_and_maximise(h_flat, dh_flat, step, rx, ry, phi, shape, span, directions):
    """The maximum of f from a scan of ``directions`` over ``span`` about the direction of q,
    refined between the best direction and the neighbour its slope points to."""
    spacing = span / directions
    start = math.atan2(ry, rx) - 0.5 * (directions - 1) * spacing
    best, best_value, best_slope = 0, -math.inf, 0.0
    for k in range(directions):
        value, slope = _distance_along(h_flat, dh_flat, step, rx, ry, phi, shape,
                                       start + k * spacing)
        if value > best_value:
            best, best_value, best_slope = k, value, slope
    other = min(max(best + (1 if best_slope > 0.0 else -1), 0), directions - 1)
    if other == best:
        return start + best * spacing, best_value
    lo, hi = start + min(best, other) * spacing, start + max(best, other) * spacing
    s_lo = _distance_along(h_flat, dh_flat, step, rx, ry, phi, shape, lo)[1]
    s_hi = _distance_along(h_flat, dh_flat, step, rx, ry, phi, shape, hi)[1]
    if not (s_lo > 0.0 and s_hi < 0.0):
        # No sign change (f not concave here: q inside a thin body): the better end.
        a = lo if s_lo <= 0.0 else hi
        return a, _distance_along(h_flat, dh_flat, step, rx, ry, phi, shape, a)[0]
    return _maximise_in_bracket(h_flat, dh_flat, step, rx, ry, phi, shape, lo, hi, s_lo, s_hi)


@njit(cache=True)
def _maximise_in_bracket(h_flat, dh_flat, step, rx, ry, phi, shape, lo, hi, s_lo, s_hi):
    """The maximiser of f in [lo, hi], where f' > 0 at lo and < 0 at hi; returns (a, f(a))."""
    w_lo, w_hi = s_lo, s_hi  # Illinois-weighted slopes; s_lo, s_hi stay true for the bound
    kept = 0  # consecutive steps that kept the same end, signed by which
    for _ in range(MAX_SEARCH_STEPS):
        width = hi - lo
        if max(s_lo, -s_hi) * width <= DISTANCE_TOLERANCE or width <= DIRECTION_TOLERANCE:
            break
        if abs(kept) >= STALL_STEPS:
            c, kept = lo + 0.5 * width, 0
        else:
            c = lo + w_lo * width / (w_lo - w_hi)
        s_c = _distance_along(h_flat, dh_flat, step, rx, ry, phi, shape, c)[1]
        if s_c > 0.0:
            lo, s_lo, w_lo = c, s_c, s_c
            kept = kept + 1 if kept > 0 else 1
            if kept > 1:
                w_hi *= 0.5
        else:
            hi, s_hi, w_hi = c, s_c, s_c
            kept = kept - 1 if kept < 0 else -1
            if kept < -1:
                w_lo *= 0.5
    a = lo + s_lo * (hi - lo) / (s_lo - s_hi)
    return a, _distance_along(h_flat, dh_flat, step, rx, ry, phi, shape, a)[0]


@njit(cache=True)
def point_distance_at(h_flat, dh_flat, step, rx, ry, phi, shape):
    """(distance, direction) of one point at ``(rx, ry)`` from the centre of mass (see
    :meth:`ShapeCatalog.point_distance`)."""
    a, v = _scan_and_maximise(h_flat, dh_flat, step, rx, ry, phi, shape, math.pi,
                              HALF_TURN_DIRECTIONS)
    if v < -HALF_TURN_DEPTH:
        # Overlaps shallower than the body's inner support radius (every h >= 0.33 m here)
        # still have u.(q - p) = h + dist > 0, so their maximiser is in the half-turn: only
        # deep ones need the whole turn.
        a, v = _scan_and_maximise(h_flat, dh_flat, step, rx, ry, phi, shape, 2.0 * math.pi,
                                  SCAN_DIRECTIONS)
    return v, a


@njit(cache=True)
def point_distance_from(h_flat, dh_flat, step, rx, ry, phi, shape, hint):
    """:func:`point_distance_at`, searched first from a guessed direction.

    From the guess, steps growing from :data:`WARM_STEP` bracket the maximum of f in one or two
    evaluations, where the scan takes :data:`HALF_TURN_DIRECTIONS`. The guess is ``hint``, the
    direction found for a nearby q (a root search evaluates one pair at a sequence of nearby
    times), or, when ``hint`` is NaN, the direction of q from the centre of mass. The answer of
    a guess is trusted when it is positive (f is concave on the one arc where it is positive,
    so a positive local maximum is the maximum) or, from a hint, a shallow overlap facing q
    (the hint's basin, followed continuously); anything else, or no bracket, falls back to
    the scan.
    """
    cold = math.isnan(hint)
    a = math.atan2(ry, rx) if cold else hint
    slope = _distance_along(h_flat, dh_flat, step, rx, ry, phi, shape, a)[1]
    width = WARM_STEP
    for _ in range(WARM_EXPANSIONS):
        b = a + width if slope > 0.0 else a - width
        slope_b = _distance_along(h_flat, dh_flat, step, rx, ry, phi, shape, b)[1]
        if (slope_b > 0.0) != (slope > 0.0):
            lo, hi, s_lo, s_hi = (a, b, slope, slope_b) if slope > 0.0 else (b, a, slope_b,
                                                                              slope)
            found, value = _maximise_in_bracket(h_flat, dh_flat, step, rx, ry, phi, shape, lo,
                                                hi, s_lo, s_hi)
            if value > 0.0 or (not cold and value >= -HALF_TURN_DEPTH
                               and math.cos(found - math.atan2(ry, rx)) > 0.0):
                return value, found
            break
        a, slope = b, slope_b
        width *= 2.0
    return point_distance_at(h_flat, dh_flat, step, rx, ry, phi, shape)


@njit(cache=True)
def _point_distance_many(h_flat, dh_flat, step, rx, ry, phi, shape):
    value = np.empty(len(rx))
    angle = np.empty(len(rx))
    for r in range(len(rx)):
        value[r], angle[r] = point_distance_from(h_flat, dh_flat, step, rx[r], ry[r], phi[r],
                                                 shape[r], math.nan)
    return value, angle


def _symmetry_period(h: np.ndarray, angles: np.ndarray) -> float:
    """The smallest turn 2 pi / k (k <= LARGEST_SYMMETRY) under which the support function
    ``h`` (sampled at ``angles`` over a full turn) is unchanged; 0 when every turn is."""
    if np.ptp(h) < SYMMETRY_TOLERANCE:
        return 0.0
    for k in range(LARGEST_SYMMETRY, 1, -1):
        turned = np.interp(angles + 2 * np.pi / k, angles, h, period=2 * np.pi)
        if np.max(np.abs(turned - h)) < SYMMETRY_TOLERANCE:
            return 2 * np.pi / k
    return 2 * np.pi
