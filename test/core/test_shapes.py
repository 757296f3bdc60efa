"""Mass properties and support functions of the seven shapes (DESIGN §3), against analytic values
and against brute force over the outline, at thousands of seeded random angles."""

import math

import numpy as np
import pytest

from planar_batting_ros.core.shapes import STANDARD_SHAPES, ShapeCatalog

DENSITY = 0.0025
ANGLES = 2000

# (shape id, semi-axes a, b) of the shapes with closed-form mass properties.
ELLIPSES = ((0, 0.5, 0.5), (1, 0.60, 0.42), (2, 0.75, 0.33))
SUPERELLIPSES = ((3, 0.46, 0.46, 4.0), (4, 0.60, 0.36, 4.0))


@pytest.fixture(scope="module")
def catalog():
    return ShapeCatalog(density=DENSITY)


@pytest.mark.parametrize("shape, a, b", ELLIPSES)
def test_ellipse_mass_properties_are_analytic(catalog, shape, a, b):
    mass = DENSITY * math.pi * a * b
    # The boundary polygon of 8192 vertices under-estimates the area by about (2 pi / K)^2 / 6.
    assert catalog.mass[shape] == pytest.approx(mass, rel=1e-6)
    assert catalog.inertia[shape] == pytest.approx(mass * (a * a + b * b) / 4, rel=1e-6)
    # Symmetric about its polar origin: the centre of mass is there.
    np.testing.assert_allclose(catalog.polar_origin[shape], 0.0, atol=1e-12)


@pytest.mark.parametrize("shape, a, b, p", SUPERELLIPSES)
def test_superellipse_area_formula(catalog, shape, a, b, p):
    area = 4 * a * b * math.gamma(1 + 1 / p) ** 2 / math.gamma(1 + 2 / p)
    assert catalog.area[shape] == pytest.approx(area, rel=1e-6)
    np.testing.assert_allclose(catalog.polar_origin[shape], 0.0, atol=1e-12)


def test_egg_centre_of_mass_is_off_its_polar_origin(catalog):
    # Limacon r = R (1 + c cos t): area pi R^2 (1 + c^2 / 2), centroid x = pi R^3 (c + c^3/4) /
    # area (Green's theorem: x_bar = (1/3A) integral r^3 cos t dt).
    radius, c = 0.5, 0.25
    area = math.pi * radius ** 2 * (1 + c * c / 2)
    centroid_x = math.pi * radius ** 3 * (c + c ** 3 / 4) / area
    egg = catalog.names.index("egg")
    assert catalog.area[egg] == pytest.approx(area, rel=1e-6)
    np.testing.assert_allclose(catalog.polar_origin[egg], [-centroid_x, 0.0], atol=1e-6)


def test_all_shapes_have_about_the_design_area_and_mass(catalog):
    assert len(catalog) == len(STANDARD_SHAPES) == 7
    np.testing.assert_allclose(catalog.area, 0.785, rtol=0.04)
    np.testing.assert_allclose(catalog.mass, DENSITY * catalog.area)
    assert np.all(catalog.inertia > 0)


def _random_queries(seed):
    rng = np.random.default_rng(seed)
    shape = rng.integers(0, 7, ANGLES)
    # Angles far outside [0, 2 pi) too: the table must wrap.
    angle = rng.uniform(-50.0, 50.0, ANGLES)
    return shape, angle


@pytest.mark.parametrize("seed", (0, 1))
def test_support_matches_brute_force_over_the_outline(catalog, seed):
    shape, angle = _random_queries(seed)
    u = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    brute = np.einsum("nkj,nj->nk", catalog.outlines[shape], u).max(axis=1)
    h, dh, ddh = catalog.support(shape, angle)
    # Cubic Hermite from a 4096-entry table: micrometres, worst on the squircles' flat sides where
    # the radius of curvature grows without bound (a contact tolerance is 1e-4 m).
    np.testing.assert_allclose(h, brute, atol=1e-5)
    assert np.median(np.abs(h - brute)) < 1e-7
    # The derivative is the component of the support point along u_perp.
    outline = catalog.outlines[shape]
    best = np.einsum("nkj,nj->nk", outline, u).argmax(axis=1)
    point = outline[np.arange(ANGLES), best]
    along_perp = -point[:, 0] * u[:, 1] + point[:, 1] * u[:, 0]
    # On a nearly flat side the support point slides fast with the angle, so the polygon's
    # vertex and the table's interpolated point may be a few millimetres apart there.
    error = np.abs(dh - along_perp)
    assert np.quantile(error, 0.99) < 1e-3 and error.max() < 0.05  # edges ~4e-4 m
    # The derivative is that of the interpolated h (central differences), except at the
    # squircles' axis points, where h'' is unbounded (infinite radius of curvature).
    step = 1e-6
    slope = (catalog.support(shape, angle + step, 0)[0]
             - catalog.support(shape, angle - step, 0)[0]) / (2 * step)
    assert np.quantile(np.abs(dh - slope), 0.99) < 1e-4
    assert np.all(np.isfinite(ddh))


@pytest.mark.parametrize("seed", (2, 3))
def test_support_point_lies_on_the_outline_and_attains_the_support(catalog, seed):
    shape, angle = _random_queries(seed)
    point, h = catalog.support_point(shape, angle, with_value=True)
    u = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    np.testing.assert_allclose(np.einsum("nj,nj->n", point, u), h, atol=1e-12)
    distance = np.linalg.norm(catalog.outlines[shape] - point[:, None, :], axis=2).min(axis=1)
    # Nearest outline vertex: within one polygon edge (2 pi r / 8192 ~ 5e-4 m).
    assert distance.max() < 5e-4


def test_support_function_is_convex(catalog):
    # h + h'' is the radius of curvature: never negative for a convex outline.
    radius_of_curvature = catalog._h + catalog._ddh
    assert radius_of_curvature.min() > -1e-6


def test_radius_and_min_width_match_the_outline(catalog):
    np.testing.assert_allclose(catalog.radius, np.linalg.norm(catalog.outlines, axis=2).max(1))
    expected = {0: 1.00, 1: 0.84, 2: 0.66}
    for shape, width in expected.items():
        assert catalog.min_width[shape] == pytest.approx(width, abs=1e-4)
    assert np.all(catalog.min_width > 0.6)


def test_each_shape_is_unchanged_by_its_symmetry_turn_and_by_no_smaller_one(catalog):
    """The symmetry period is the smallest turn that maps the outline onto itself: the support
    function repeats after it and after no smaller turn 2 pi / k (the disk: after any)."""
    angles = np.linspace(-math.pi, math.pi, 997)
    for shape, period in enumerate(catalog.symmetry_period):
        ids = np.full(len(angles), shape)
        h = catalog.support(ids, angles, order=0)[0]

        def change(turn):
            return np.abs(catalog.support(ids, angles + turn, order=0)[0] - h).max()

        if period == 0.0:
            assert all(change(t) < 1e-6 for t in (0.1, 1.0, 2.5)), catalog.names[shape]
            continue
        assert change(period) < 1e-6, catalog.names[shape]
        smaller = [2 * math.pi / k for k in range(2, 9) if 2 * math.pi / k < period - 1e-9]
        assert all(change(t) > 1e-3 for t in smaller), (catalog.names[shape], period)
    # The catalog's own: the disk, the ellipses and the superellipse, the squircle, the egg,
    # the rounded triangle.
    assert np.allclose(catalog.symmetry_period, [0, math.pi, math.pi, math.pi / 2, math.pi,
                                                 2 * math.pi, 2 * math.pi / 3])
