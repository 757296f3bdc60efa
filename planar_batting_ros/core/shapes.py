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
cubic Hermite interpolation: a few gathers per call, whatever the shape. The derivatives
returned are the cubic's own, so h' is exactly the slope of the interpolated h.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BOUNDARY_SAMPLES = 8192
TABLE_SAMPLES = 4096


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
    min_width : smallest caliper width over all orientations [m].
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
        # Central differences of h' give h'' for Newton iterations; h + h'' >= 0 (curvature).
        self._ddh = (np.roll(self._dh[:, :-1], -1, axis=1)
                     - np.roll(self._dh[:, :-1], 1, axis=1)) / (2 * self._step)
        self._ddh = np.concatenate([self._ddh, self._ddh[:, :1]], axis=1)
        self._h_flat, self._dh_flat, self._ddh_flat = (
            table.ravel() for table in (self._h, self._dh, self._ddh))
        self.radius = np.linalg.norm(self.outlines, axis=2).max(axis=1)
        widths = self._h[:, :TABLE_SAMPLES // 2] + self._h[:, TABLE_SAMPLES // 2:TABLE_SAMPLES]
        self.min_width = widths.min(axis=1)
        self.max_radius = float(self.radius.max())

    def __len__(self) -> int:
        return len(self.names)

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
        s = angle * (1.0 / self._step)
        s -= np.floor(s * (1.0 / TABLE_SAMPLES)) * TABLE_SAMPLES
        i = np.minimum(s.astype(np.intp), TABLE_SAMPLES - 1)
        f = s - i
        flat = shape * (TABLE_SAMPLES + 1) + i
        h0, h1 = self._h_flat.take(flat), self._h_flat.take(flat + 1)
        d0, d1 = self._dh_flat.take(flat), self._dh_flat.take(flat + 1)
        # Cubic Hermite in the form h0 + f (d0' + f (c2 + f c3)), with d' = step * dh.
        delta = h1 - h0
        d0s, d1s = d0 * self._step, d1 * self._step
        c2 = 3.0 * delta - 2.0 * d0s - d1s
        c3 = d0s + d1s - 2.0 * delta
        h = h0 + f * (d0s + f * (c2 + f * c3))
        if order == 0:
            return h, None, None
        # The derivatives are those of the same cubic, so that h' is exactly the slope of h
        # (Newton's method and root finding on gaps built from h need that consistency).
        dh = (d0s + f * (2.0 * c2 + 3.0 * f * c3)) * (1.0 / self._step)
        if order == 1:
            return h, dh, None
        # h'' only steers Newton steps, which need it smooth more than exact: the cubic's own
        # second derivative jumps between table intervals (by ~100 % on the ellipses' ends,
        # measured), which made Newton in the tip distance fall back to bisection. The table's
        # central differences of h', interpolated linearly, do not.
        dd0 = self._ddh_flat.take(flat)
        ddh = dd0 + f * (self._ddh_flat.take(flat + 1) - dd0)
        return h, dh, ddh

    def support_point(self, shape: np.ndarray, angle: np.ndarray, with_value: bool = False):
        """(N, 2) body-frame boundary point farthest along ``u(angle)`` [m].

        With ``with_value`` also returns the support value h (N,) computed on the way.
        """
        h, dh, _ = self.support(shape, angle, order=1)
        c, s = np.cos(angle), np.sin(angle)
        point = np.stack([h * c - dh * s, h * s + dh * c], axis=-1)
        return (point, h) if with_value else point
