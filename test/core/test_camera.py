"""The pinhole camera: exact projection, the noisy sensor and its likelihood (DESIGN §3, §5).

The projection is checked against the densely sampled outline (an independent computation from
the shape's boundary polygon, not its support table), the sensor's statistics against closed forms,
and the likelihood by integrating it over every kind of reading.
"""

import math

import numpy as np
import pytest
from scipy.special import ndtr

from planar_batting_ros.core.camera import (
    PARALLEL_PROJECTIONS,
    CameraReading,
    image_log_likelihood,
    log_likelihood,
    observe,
    outlier_log_density,
    project,
)
from planar_batting_ros.core.config import CameraConfig, WorldConfig
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.errors import PlanarBattingError

pytestmark = pytest.mark.filterwarnings("error")

SHAPES = ShapeCatalog()
# The sensor and likelihood tests use the paper's camera (noise 0.1): its readings clip and swap
# often enough to exercise every case.
CAMERA = CameraConfig(noise_stddev=0.1)
W = CAMERA.screen_half_width
SIGMA = CAMERA.noise_stddev


def random_poses(rng, n, x=(-0.3, 8.5), y=(-5.0, 8.0)):
    position = np.column_stack([rng.uniform(*x, n), rng.uniform(*y, n)])
    return position, rng.uniform(-np.pi, np.pi, n), np.arange(n) % len(SHAPES)


def outline_bearings(position, angle, shape, camera=CAMERA):
    """(N, K) bearings, in the camera's frame (0 on its optical axis, positive towards its
    screen axis), of every vertex of each body's dense outline."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    body = SHAPES.outlines[shape]
    wx = position[:, :1] + c * body[..., 0] - s * body[..., 1] - camera.center[0]
    wy = position[:, 1:] + s * body[..., 0] + c * body[..., 1] - camera.center[1]
    axis = np.asarray(camera.direction) / np.hypot(*camera.direction)
    depth = axis[0] * wx + axis[1] * wy
    across = axis[0] * wy - axis[1] * wx  # along the axis turned +90 degrees
    return np.arctan2(across, depth)


def random_camera(rng):
    """A camera anywhere around the table, looking roughly at it, at any focal length."""
    angle = rng.uniform(-np.pi, np.pi)
    center = np.array([4.0, 1.5]) + 16.0 * np.array([np.cos(angle), np.sin(angle)])
    look = angle + np.pi + rng.uniform(-0.3, 0.3)
    return CameraConfig("random", tuple(center), (np.cos(look), np.sin(look)),
                        rng.uniform(0.8, 2.0))


CAMERAS = [*WorldConfig().cameras, *(random_camera(np.random.default_rng(s)) for s in range(4))]


def reading(a, b):
    return CameraReading(True, a, b)


INVISIBLE = CameraReading(False, math.nan, math.nan)


# --- projection --------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("camera", CAMERAS, ids=lambda c: f"{c.name}{c.center}")
def test_projection_is_the_extent_of_the_dense_outline(seed, camera):
    """For every camera of the world and cameras at random poses around the table."""
    rng = np.random.default_rng(seed)
    position, angle, shape = random_poses(rng, 1400)
    u_low, u_high, in_front = project(SHAPES, (position, angle, shape), camera)
    assert in_front.all()
    for block in np.array_split(np.arange(len(angle)), 7):
        u = camera.focal_length * np.tan(outline_bearings(position[block], angle[block],
                                                          shape[block], camera))
        np.testing.assert_allclose(u_low[block], u.min(axis=1), rtol=0, atol=1e-6)
        np.testing.assert_allclose(u_high[block], u.max(axis=1), rtol=0, atol=1e-6)


def test_a_camera_turned_with_the_world_sees_the_same_images():
    """Rotating the camera and the bodies together about any point changes no image."""
    rng = np.random.default_rng(17)
    position, angle, shape = random_poses(rng, 500)
    turn = rng.uniform(-np.pi, np.pi)
    rotation = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    for camera in WorldConfig().cameras:
        turned = CameraConfig("turned", tuple(rotation @ np.asarray(camera.center)),
                              tuple(rotation @ np.asarray(camera.direction)),
                              camera.focal_length)
        before = project(SHAPES, (position, angle, shape), camera)
        after = project(SHAPES, (position @ rotation.T, angle + turn, shape), turned)
        for a, b in zip(before[:2], after[:2]):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)


def test_a_large_set_projects_bit_for_bit_as_its_parts():
    """From PARALLEL_PROJECTIONS bodies on the projection runs on all cores
    (core/parallel_rows.py); each body's image must not depend on that."""
    rng = np.random.default_rng(3)
    position, angle, shape = random_poses(rng, PARALLEL_PROJECTIONS + 1000, x=(-9.0, 8.5))
    whole = project(SHAPES, (position, angle, shape), CAMERA, iterations=1)
    blocks = np.array_split(np.arange(len(angle)), 20)
    parts = [project(SHAPES, (position[b], angle[b], shape[b]), CAMERA, iterations=1)
             for b in blocks]
    for whole_array, part_arrays in zip(whole, zip(*parts)):
        np.testing.assert_array_equal(whole_array, np.concatenate(part_arrays))
    assert not whole[2].all() and whole[2].any()  # bodies behind the camera are in the test


def test_projection_close_to_the_camera_follows_the_outline():
    rng = np.random.default_rng(3)
    shape = np.arange(700) % len(SHAPES)
    r = SHAPES.radius[shape]
    position = np.column_stack([CAMERA.center[0] + r * rng.uniform(2.0, 6.0, 700),
                                CAMERA.center[1] + rng.uniform(-3.0, 3.0, 700)])
    angle = rng.uniform(-np.pi, np.pi, 700)
    u_low, u_high, in_front = project(SHAPES, (position, angle, shape), CAMERA)
    assert in_front.all()
    bearings = outline_bearings(position, angle, shape)
    f = CAMERA.focal_length
    np.testing.assert_allclose(np.arctan(u_low / f), bearings.min(axis=1), rtol=0, atol=1e-5)
    np.testing.assert_allclose(np.arctan(u_high / f), bearings.max(axis=1), rtol=0, atol=1e-5)


def test_newton_has_converged_to_machine_precision():
    rng = np.random.default_rng(4)
    bodies = random_poses(rng, 7000)
    u_low, u_high, _ = project(SHAPES, bodies, CAMERA)
    more_low, more_high, _ = project(SHAPES, bodies, CAMERA, iterations=12)
    np.testing.assert_allclose(u_low, more_low, rtol=0, atol=1e-11)
    np.testing.assert_allclose(u_high, more_high, rtol=0, atol=1e-11)
    # The tangency condition F(b) = s n(b).(x - c) + h(b + s pi/2 - phi) = 0 itself.
    position, angle, shape = bodies
    r = position - np.asarray(CAMERA.center)
    for sign, u in ((1.0, u_high), (-1.0, u_low)):
        b = np.arctan(u / CAMERA.focal_length)
        h, _, _ = SHAPES.support(shape, b + sign * math.pi / 2 - angle, order=0)
        residual = sign * (-np.sin(b) * r[:, 0] + np.cos(b) * r[:, 1]) + h
        assert np.abs(residual).max() < 1e-11


def test_disk_projection_has_the_closed_form():
    rng = np.random.default_rng(5)
    n = 2000
    position = np.column_stack([rng.uniform(-0.3, 8.5, n), rng.uniform(-5, 8, n)])
    angle = rng.uniform(-10, 10, n)
    u_low, u_high, in_front = project(SHAPES, (position, angle, np.zeros(n, int)), CAMERA)
    r = position - np.asarray(CAMERA.center)
    centre, half = np.arctan2(r[:, 1], r[:, 0]), np.arcsin(0.5 / np.hypot(r[:, 0], r[:, 1]))
    f = CAMERA.focal_length
    np.testing.assert_allclose(u_low, f * np.tan(centre - half), rtol=0, atol=1e-12)
    np.testing.assert_allclose(u_high, f * np.tan(centre + half), rtol=0, atol=1e-12)
    assert in_front.all()


def test_body_state_input_and_bodies_not_in_front():
    rng = np.random.default_rng(6)
    x = np.array([CAMERA.center[0] + 0.2, CAMERA.center[0] - 3.0, 4.0, CAMERA.center[0]])
    state = BodyState.from_arrays(x, rng.uniform(-2, 6, 4), rng.uniform(-3, 3, 4), 0, 0, 0,
                                  [0, 2, 4, 6])
    u_low, u_high, in_front = project(SHAPES, state, CAMERA)
    np.testing.assert_array_equal(in_front, [False, False, True, False])
    assert np.isnan(u_low[~in_front]).all() and np.isnan(u_high[~in_front]).all()
    same = project(SHAPES, (state.position, state.angle, state.shape), CAMERA)
    np.testing.assert_array_equal(same[0][2:3], u_low[2:3])
    assert u_low[2] < u_high[2]


# --- sensor ------------------------------------------------------------------------------------


def test_noise_statistics_match_the_model():
    rng = np.random.default_rng(7)
    m = 200_000
    lo, hi = np.full(m, -0.15), np.full(m, 0.05)
    r = observe(lo, hi, np.ones(m, bool), CAMERA, rng)
    assert r.visible.all() and (r.u_min <= r.u_max).all()
    # Sorting keeps the sum: mean -0.1 and variance 2 sigma^2.
    total = r.u_min + r.u_max
    assert abs(total.mean() + 0.1) < 5 * math.sqrt(2) * SIGMA / math.sqrt(m)
    assert abs(total.std() / (math.sqrt(2) * SIGMA) - 1) < 0.01
    # The minimum of two Gaussians: E = mu1 Phi(D/t) + mu2 Phi(-D/t) - t phi(D/t), t = sigma sqrt2.
    t, d = SIGMA * math.sqrt(2), 0.2
    phi = math.exp(-0.5 * (d / t) ** 2) / math.sqrt(2 * math.pi)
    expected_min = -0.15 * ndtr(d / t) + 0.05 * ndtr(-d / t) - t * phi
    assert abs(r.u_min.mean() - expected_min) < 5 * SIGMA / math.sqrt(m)
    # A quiet camera: no swaps, each endpoint its own Gaussian.
    quiet = CameraConfig(noise_stddev=0.01)
    q = observe(lo, hi, np.ones(m, bool), quiet, rng)
    assert abs(q.u_min.mean() + 0.15) < 5 * 0.01 / math.sqrt(m)
    assert abs(q.u_max.std() / 0.01 - 1) < 0.01


def test_readings_at_the_screen_edge_are_clipped_exactly():
    rng = np.random.default_rng(8)
    m = 100_000
    r = observe(np.full(m, 0.5), np.full(m, 0.97), np.ones(m, bool), CAMERA, rng)
    assert r.visible.all()
    assert (r.u_min >= -W).all() and (r.u_max <= W).all()
    clipped = r.u_max == W
    # P(max of the two endpoints > w), nearly all from the upper one.
    p = 1 - ndtr((W - 0.97) / SIGMA) * ndtr((W - 0.5) / SIGMA)
    assert abs(clipped.mean() - p) < 5 * math.sqrt(p * (1 - p) / m)
    assert (r.u_max[~clipped] < W).all()
    spanning = observe(np.full(1000, -1.5), np.full(1000, 1.5), np.ones(1000, bool), CAMERA, rng)
    assert (spanning.u_min == -W).all() and (spanning.u_max == W).all()


def test_bodies_off_screen_or_behind_are_not_visible():
    rng = np.random.default_rng(9)
    bodies = random_poses(rng, 2000)
    for camera in (CameraConfig(center=(-8.0, 40.0)), CameraConfig(center=(9.0, 2.5))):
        r = observe(*project(SHAPES, bodies, camera), camera, rng)
        assert not r.visible.any()
        assert np.isnan(r.u_min).all() and np.isnan(r.u_max).all()
    seen = observe(*project(SHAPES, bodies, CAMERA), CAMERA, rng)
    assert seen.visible.mean() > 0.5


def test_scalar_readings_and_reproducibility():
    one = observe(0.1, 0.3, True, CAMERA, np.random.default_rng(10))
    assert isinstance(one.visible, bool) and isinstance(one.u_min, float)
    again = observe(0.1, 0.3, True, CAMERA, np.random.default_rng(10))
    assert (one.u_min, one.u_max) == (again.u_min, again.u_max)
    assert not observe(0.1, 0.3, False, CAMERA, np.random.default_rng(10)).visible


# --- likelihood --------------------------------------------------------------------------------

HYPOTHESES = np.array([
    [-0.1, 0.1],  # central
    [0.85, 0.97],  # near the top edge
    [-1.05, -0.9],  # half off the bottom
    [-1.2, 1.3],  # spanning the screen
    [1.9, 2.3],  # off the screen
    [0.0, 0.0],  # not in front
])
IN_FRONT = np.array([True, True, True, True, True, False])


def gauss_legendre(panels=16, order=8):
    """Composite Gauss-Legendre nodes and weights on [-w, w]."""
    x, wt = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(-W, W, panels + 1)
    half = np.diff(edges)[:, None] / 2
    nodes = (edges[:-1, None] + half * (x + 1)).ravel()
    return nodes, (half * wt).ravel()


def total_probability(lo, hi, in_front, floor):
    """Integral of the likelihood over every reading: pairs, one end clipped, both, invisible."""
    nodes, weights = gauss_legendre()
    def p(a, b):
        return np.exp(log_likelihood(reading(a, b), lo, hi, in_front, CAMERA, floor=floor))
    # The density is symmetric in (a, b), so the ordered pairs are half the square.
    square = sum(wa * wb * p(min(a, b), max(a, b))
                 for a, wa in zip(nodes, weights) for b, wb in zip(nodes, weights))
    low_edge = sum(wb * p(-W, b) for b, wb in zip(nodes, weights))
    high_edge = sum(wa * p(a, W) for a, wa in zip(nodes, weights))
    invisible = np.exp(log_likelihood(INVISIBLE, lo, hi, in_front, CAMERA, floor=floor))
    return square / 2 + low_edge + high_edge + p(-W, W) + invisible


def test_likelihood_integrates_to_one_over_all_readings():
    edge_body = project(SHAPES, (np.array([[0.0, 7.6]]), np.array([0.3]), np.array([2])), CAMERA)
    assert 0.9 < edge_body[1][0] < 1.05
    lo = np.append(HYPOTHESES[:, 0], edge_body[0])
    hi = np.append(HYPOTHESES[:, 1], edge_body[1])
    in_front = np.append(IN_FRONT, True)
    np.testing.assert_allclose(total_probability(lo, hi, in_front, 0.0), 1.0, atol=1e-6)
    np.testing.assert_allclose(total_probability(lo, hi, in_front, 0.3), 1.0, atol=1e-6)


def test_outlier_distribution_is_proper():
    nodes, weights = gauss_legendre(4, 4)
    q = lambda a, b: math.exp(outlier_log_density(True, a, b, CAMERA))  # noqa: E731
    square = sum(wa * wb * q(min(a, b), max(a, b))
                 for a, wa in zip(nodes, weights) for b, wb in zip(nodes, weights)) / 2
    edges = sum(wb * (q(-W, b) + q(b, W)) for b, wb in zip(nodes, weights))
    total = square + edges + q(-W, W) + math.exp(outlier_log_density(False, 0, 0, CAMERA))
    assert abs(total - 1) < 1e-12


def test_likelihood_masses_match_the_sensor_frequencies():
    rng = np.random.default_rng(11)
    m = 200_000
    for (lo, hi), kind in (((1.9, 1.98), "invisible"), ((-1.2, 1.3), "both clipped")):
        r = observe(np.full(m, lo), np.full(m, hi), np.ones(m, bool), CAMERA, rng)
        if kind == "invisible":
            freq, event = (~r.visible).mean(), INVISIBLE
        else:
            freq, event = ((r.u_min == -W) & (r.u_max == W)).mean(), reading(-W, W)
        p = math.exp(log_likelihood(event, np.array([lo]), np.array([hi]), np.array([True]),
                                    CAMERA, floor=0.0)[0])
        assert abs(freq - p) < 5 * math.sqrt(p * (1 - p) / m) + 1e-9


def test_true_pose_scores_higher_than_a_displaced_one():
    rng = np.random.default_rng(12)
    position, angle, shape = random_poses(rng, 400, x=(1.0, 7.0), y=(0.0, 5.0))
    true = project(SHAPES, (position, angle, shape), CAMERA)
    # 1 m across the line of sight moves both endpoints by about 1.2 sigma: an expected
    # log-likelihood ratio (the KL divergence) of about 1.5.
    displaced = project(SHAPES, (position + [0.0, 1.0], angle, shape), CAMERA)
    readings = observe(*true, CAMERA, rng)
    gain = []
    for i in range(len(angle)):
        one = CameraReading(bool(readings.visible[i]), readings.u_min[i], readings.u_max[i])
        ll = log_likelihood(one, np.array([true[0][i], displaced[0][i]]),
                            np.array([true[1][i], displaced[1][i]]), np.array([True, True]),
                            CAMERA)
        gain.append(ll[0] - ll[1])
    gain = np.array(gain)
    assert gain.mean() > 0.8 and (gain > 0).mean() > 0.7


def test_floor_bounds_the_log_likelihood_and_nothing_is_nan():
    rng = np.random.default_rng(13)
    n = 5000
    lo = rng.uniform(-3, 3, n)
    hi = lo + rng.exponential(0.3, n)
    lo[:5], hi[:5] = [-1e6, 1e6, np.nan, -np.inf, 0.0], [1e6, 2e6, np.nan, np.inf, 0.0]
    in_front = rng.random(n) < 0.9
    in_front[2:4] = False
    readings = [reading(-0.3, 0.2), reading(-W, 0.5), reading(0.1, W), reading(-W, W),
                reading(0.4, 0.4), INVISIBLE]
    for floor in (1e-3, 0.2):
        for r in readings:
            ll = log_likelihood(r, lo, hi, in_front, CAMERA, floor=floor)
            bound = math.log(floor) + outlier_log_density(r.visible, r.u_min, r.u_max, CAMERA)
            assert not np.isnan(ll).any()
            assert (ll >= bound - 1e-12).all()
    for r in readings:
        ll = log_likelihood(r, lo, hi, in_front, CAMERA, floor=0.0)
        assert not np.isnan(ll).any()
        if r.visible:
            assert (ll[~in_front] == -np.inf).all()
        else:
            assert (ll[~in_front] == 0.0).all()


def test_likelihood_rejects_a_noiseless_camera_and_a_bad_floor():
    args = (reading(0.0, 0.1), np.zeros(1), np.ones(1), np.ones(1, bool))
    with pytest.raises(PlanarBattingError):
        log_likelihood(*args, CameraConfig(noise_stddev=0.0))
    with pytest.raises(PlanarBattingError):
        log_likelihood(*args, CAMERA, floor=1.0)


@pytest.mark.parametrize("count", [500, PARALLEL_PROJECTIONS + 500])
def test_weighing_bodies_as_they_are_imaged_is_weighing_their_images(count):
    """The one-pass likelihood of the filter (serial, and in parallel for a large set) is the
    likelihood of the projected images, for every kind of reading and with or without a floor;
    bodies off the table's side of the camera included."""
    rng = np.random.default_rng(21)
    bodies = random_poses(rng, count, x=(-10.0, 8.5))
    readings = [reading(-0.3, 0.2), reading(0.1, 0.1), reading(-W, 0.5), reading(0.1, W),
                reading(-W, W), INVISIBLE]
    for floor in (1e-3, 0.2, 0.0):
        for r in readings:
            for iterations in (0, 3):
                images = project(SHAPES, bodies, CAMERA, iterations)
                expected = log_likelihood(r, *images, CAMERA, floor)
                got = image_log_likelihood(SHAPES, bodies, CAMERA, r, floor, iterations)
                assert np.allclose(got, expected, rtol=1e-12, atol=1e-12)
                assert np.array_equal(np.isfinite(got), np.isfinite(expected))
