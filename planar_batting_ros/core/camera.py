"""The planar pinhole camera: exact projection, sensor model and likelihood (paper Eq. (9)).

Projection
----------
The camera sits at ``c`` with its optical axis along the unit vector ``a`` (any direction;
``CameraConfig.direction``) and its screen axis along ``a`` turned +90 degrees. Everything below
is computed in the camera's frame, where the optical axis is +x and the screen axis +y: a world
point ``p`` is ``R(-alpha) (p - c)`` there (``alpha`` the axis's angle), and a body's angle is
``phi - alpha``. A point with ``p_x > 0`` in that frame, seen along the bearing
``b = atan2(p_y, p_x)``, lands at the screen coordinate

    u = f p_y / p_x = f tan b.

``u`` increases with ``b``, so the image of a convex body is the segment between the bearings of
its two tangent rays from ``c``. A ray at bearing ``b`` has direction ``d(b) = (cos b, sin b)`` and
upward normal ``n(b) = (-sin b, cos b)``. The body (centre of mass ``x``, angle ``phi``, support
function ``h`` in its own frame, see :mod:`planar_batting_ros.core.shapes`) touches the ray from
below when the highest body point lies on it:

    F_+(b) = n(b) . (x - c) + h(b + pi/2 - phi) = 0          (upper tangent),
    F_-(b) = -n(b) . (x - c) + h(b - pi/2 - phi) = 0         (lower tangent, downward normal),

with the analytic derivative ``F_s'(b) = -s d(b) . (x - c) + h'(b + s pi/2 - phi)``, which equals
minus the distance from ``c`` to the tangent point at the root. ``F_s`` is convex near the root
(``F_s'' = h + h'' - F_s``, the radius of curvature there), so Newton's method started on the
circumscribed circle's tangent ``b_c +- asin(r / d)`` overshoots once by a fraction of the error and
then converges monotonically and quadratically; :data:`NEWTON_ITERATIONS` steps reach machine
precision for every shape of the catalog anywhere on the table (checked by the tests). The
iterates are kept between the centre's bearing and the start, where the root lies; even so a body
that almost touches the camera's plane (depth ``< 1.5 r``; on the table both default cameras
see it at ``> 8 r``) may converge to a wrong tangent.

Sensor model
------------
A reading adds independent Gaussian noise ``sigma`` to the two endpoints, ``z1 = u_low + e1``,
``z2 = u_high + e2``, sorts the pair and clips it to the screen ``[-w, w]``: a clipped endpoint
reads exactly ``-w`` or ``w``. The body is *not visible* when it is not wholly in front of the
camera (depth along the axis ``<= r``, ``r`` its circumscribed radius) or when both noisy
endpoints fall on the same side off the screen (both ``< -w`` or both ``> w``); then
``u_min = u_max = NaN``.

Likelihood (Eq. (9), ``w_i = P(o_t | s_i)``)
--------------------------------------------
Per endpoint with true value ``mu`` let ``g(v; mu)`` be the density ``N(v; mu, sigma^2)`` for an
interior value ``-w < v < w``, the probability mass ``Phi((-w - mu) / sigma)`` for ``v = -w`` and
``Phi((mu - w) / sigma)`` for ``v = w`` (the mass the clip piles up on the screen edge). The reading
``(a, b)``, ``a <= b``, has the mixed density (density in each interior coordinate, mass in each
clipped one) summed over both assignments of the noisy endpoints to the sorted pair,

    p(a, b) = g(a; u_low) g(b; u_high) + g(a; u_high) g(b; u_low),

and "not visible" has the probability ``Phi((-w - u_low)/sigma) Phi((-w - u_high)/sigma) +
Phi((u_low - w)/sigma) Phi((u_high - w)/sigma)`` for a body in front, and 1 for a body that is not.
Everything is computed in log space (``scipy.special.log_ndtr``, ``numpy.logaddexp``), but the
common reading, both endpoints on the screen, with a floor: its mixture is exact in linear space
too, and cheaper (:func:`_log_on_screen`).

An outlier model keeps every weight finite: the reported likelihood is

    log((1 - floor) p + floor q),

where ``q`` is the reading distribution of two endpoints drawn independently and uniformly over
``[-2w, 2w]`` (the screen and one screen width on each side) and passed through the same sort, clip
and visibility map: uniform density ``1 / (8 w^2)`` over the screen's ordered pairs, ``1 / (8 w)``
for a reading with one clipped end, ``1/8`` for both ends clipped and ``1/8`` for "not visible".
``q`` is a proper distribution, so the mixture still integrates to 1, and
``log(floor q)`` bounds the log-likelihood below for every reading type.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from scipy.special import log_ndtr

from planar_batting_ros.core.bat import clip_float
from planar_batting_ros.core.config import CameraConfig
from planar_batting_ros.core.parallel_rows import ROWS_IN_PARALLEL
from planar_batting_ros.core.shapes import ShapeCatalog, support_at
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.errors import PlanarBattingError

NEWTON_ITERATIONS = 3
DEFAULT_FLOOR = 1e-3
# Bodies from which the projection runs in parallel (see parallel_rows): it takes about
# 150-200 ns a body on one core. Weighing one camera's reading, both cores against one took
# 316 against 402 us at 2,000 bodies back to back and 643 against 995 after 12 ms idle, as
# between camera frames; 117 against 121 and 428 against 434 at 600 (doc/benchmarks.md).
PARALLEL_PROJECTIONS = 1024
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


@dataclass
class CameraReading:
    """Noisy readings of N bodies (arrays) or of one body (scalars).

    Attributes
    ----------
    visible : (N,) bool ndarray or bool
    u_min, u_max : (N,) ndarrays or floats, sorted endpoints in ``[-w, w]`` [screen units];
        exactly ``+-w`` where clipped, NaN where not visible.
    """

    visible: np.ndarray | bool
    u_min: np.ndarray | float
    u_max: np.ndarray | float


def _pose_arrays(bodies):
    if isinstance(bodies, BodyState):
        return bodies.position, bodies.angle, bodies.shape
    position, angle, shape = bodies
    return (np.atleast_2d(np.asarray(position, dtype=float)),
            np.atleast_1d(np.asarray(angle, dtype=float)),
            np.atleast_1d(np.asarray(shape, dtype=np.intp)))


def project(shapes: ShapeCatalog, bodies, camera: CameraConfig,
            iterations: int = NEWTON_ITERATIONS):
    """Exact screen images of N convex bodies: the screen coordinates of their tangent rays.

    Newton's method runs in ``delta = b - b_c``, the bearing relative to the centre of mass's
    ``b_c``: ``F_s = -s rho sin(delta) + h``, ``F_s' = -s rho cos(delta) + h'`` (``rho = |x - c|``),
    started on the circumscribed circle's tangent ``sin(delta) = s r / rho``. The last
    evaluation reads ``u`` off the support point ``x + s (h n(b) - h' d(b))`` itself, which lies
    on the tangent ray up to a second-order error, instead of taking one more step and ``tan``.
    Compiled (numba), one body at a time; on all cores from PARALLEL_PROJECTIONS bodies on.

    Parameters
    ----------
    shapes : the catalog the shape ids refer to
    bodies : a :class:`BodyState`, or a tuple ``(position (N, 2) [m], angle (N,) [rad],
        shape (N,) ids)``
    camera : the camera
    iterations : Newton steps per tangent (each one support evaluation, plus one to read out)

    Returns
    -------
    u_low, u_high : (N,) ndarrays, lower and upper image endpoints [screen units]; NaN where the
        body is not in front
    in_front : (N,) bool ndarray, the whole body is in front of the camera (its depth along
        the optical axis exceeds its circumscribed radius)
    """
    position, angle, shape = _pose_arrays(bodies)
    return _project_many(*shapes.tables, shapes.radius, *_camera_pose(camera),
                         np.ascontiguousarray(position, dtype=float),
                         np.ascontiguousarray(angle, dtype=float),
                         np.ascontiguousarray(shape, dtype=np.intp), int(iterations))


def _camera_pose(camera: CameraConfig) -> tuple[float, ...]:
    """(c_x, c_y, cos a, sin a, a, f): the centre, the optical axis's direction a and the focal
    length, as the kernels take them."""
    cos_a, sin_a = camera.axis
    return (float(camera.center[0]), float(camera.center[1]), float(cos_a), float(sin_a),
            math.atan2(sin_a, cos_a), float(camera.focal_length))


def newton_iterations(shapes: ShapeCatalog, camera: CameraConfig, box, tolerance: float) -> int:
    """The fewest Newton steps of :func:`project` (at most NEWTON_ITERATIONS) whose images are
    within ``tolerance`` [screen units] of the converged ones for every shape of the catalog,
    anywhere in ``box`` (x_low, x_high, y_low, y_high [m]).

    Measured on a grid of poses over the box (12 x 12 positions, 16 angles, every shape),
    against half the tolerance, since a pose between the grid's may be a little worse. With the
    world's camera, no step at all (the readout on the circumscribed circle's tangent) is
    within 1.5e-3 anywhere on the table and 1.5e-4 for 99 % of poses, one step within 5e-7.
    """
    x_lo, x_hi, y_lo, y_hi = box
    x, y, angle, shape = np.meshgrid(np.linspace(x_lo, x_hi, 12), np.linspace(y_lo, y_hi, 12),
                                     np.linspace(-math.pi, math.pi, 16, endpoint=False),
                                     np.arange(len(shapes)), indexing="ij")
    poses = (np.column_stack([x.ravel(), y.ravel()]), angle.ravel(), shape.ravel())
    converged = project(shapes, poses, camera)[:2]
    for iterations in range(NEWTON_ITERATIONS):
        images = project(shapes, poses, camera, iterations)[:2]
        errors = [np.abs(image - exact) for image, exact in zip(images, converged)]
        if max(np.nanmax(error, initial=0.0) for error in errors) <= 0.5 * tolerance:
            return iterations
    return NEWTON_ITERATIONS


@njit(cache=True, parallel=ROWS_IN_PARALLEL)
def _project_many(h_flat, dh_flat, step, radius, cx, cy, ax, ay, axis, focal, position, angle,
                  shape, iterations):
    count = len(angle)
    u_low, u_high = np.empty(count), np.empty(count)
    in_front = np.empty(count, dtype=np.bool_)
    if count < PARALLEL_PROJECTIONS:
        for i in range(count):
            _project_one(h_flat, dh_flat, step, radius, cx, cy, ax, ay, axis, focal, position,
                         angle, shape, iterations, i, u_low, u_high, in_front)
    else:
        for i in prange(count):
            _project_one(h_flat, dh_flat, step, radius, cx, cy, ax, ay, axis, focal, position,
                         angle, shape, iterations, i, u_low, u_high, in_front)
    return u_low, u_high, in_front


@njit(cache=True, inline="always")
def _project_one(h_flat, dh_flat, step, radius, cx, cy, ax, ay, axis, focal, position, angle,
                 shape, iterations, i, u_low, u_high, in_front):
    u_low[i], u_high[i], in_front[i] = image_of(
        h_flat, dh_flat, step, radius, cx, cy, ax, ay, axis, focal, position[i, 0],
        position[i, 1], angle[i], shape[i], iterations)


@njit(cache=True, inline="always")
def image_of(h_flat, dh_flat, step, radius, cx, cy, ax, ay, axis, focal, x, y, phi, k,
             iterations):
    """(u_low, u_high, in_front) of one body of shape ``k`` at (x, y, phi), for compiled
    callers (the arguments after ``radius`` are :func:`_camera_pose`'s)."""
    # The body in the camera's frame: x along the optical axis, y along the screen axis (the
    # axis turned +90 degrees); its angle relative to the axis. The rest is the +x camera's.
    dx, dy = x - cx, y - cy
    rx, ry = ax * dx + ay * dy, ax * dy - ay * dx
    r = radius[k]
    if not rx > r:
        return np.nan, np.nan, False
    rho = math.hypot(rx, ry)
    ratio = r / rho
    # Body-frame directions of the tangents' outward normals, less delta: the upper
    # tangent's (+) and the lower's (-). The two searches are stepped together: they are
    # independent chains of dependent evaluations, which the processor then overlaps
    # (a fifth faster than one after the other).
    bearing = math.atan2(ry, rx) - (phi - axis)
    upper, lower = bearing + 0.5 * math.pi, bearing - 0.5 * math.pi
    start, cos_start = math.asin(ratio), math.sqrt(1.0 - ratio * ratio)
    du, su, cu = start, ratio, cos_start
    dl, sl, cl = -start, -ratio, cos_start
    for _ in range(iterations):
        du, su, cu = _newton_step(h_flat, dh_flat, step, k, upper, 1.0, rho, du, su, cu,
                                  0.0, start)
        dl, sl, cl = _newton_step(h_flat, dh_flat, step, k, lower, -1.0, rho, dl, sl, cl,
                                  -start, 0.0)
    u_high = _screen_coordinate(h_flat, dh_flat, step, k, upper, 1.0, rho, rx, ry, du, su, cu,
                                focal)
    u_low = _screen_coordinate(h_flat, dh_flat, step, k, lower, -1.0, rho, rx, ry, dl, sl, cl,
                               focal)
    return u_low, u_high, True


@njit(cache=True, inline="always")
def _newton_step(h_flat, dh_flat, step, k, base, sign, rho, delta, sin_d, cos_d, low, high):
    """One Newton step on F_s(delta) = h(base + delta) - s rho sin(delta); the iterate is kept
    in [low, high], between the centre's bearing (F = h > 0) and the start (F <= 0), where the
    root lies (which matters only for a body close to the camera)."""
    _, _, h, dh = support_at(h_flat, dh_flat, step, k, base + delta)
    delta = min(max(delta - (h - sign * rho * sin_d) / (dh - sign * rho * cos_d), low), high)
    return delta, math.sin(delta), math.cos(delta)


@njit(cache=True, inline="always")
def _screen_coordinate(h_flat, dh_flat, step, k, base, sign, rho, rx, ry, delta, sin_d, cos_d,
                       focal):
    """u of the tangent ray through the support point at base + delta: that point relative to
    the camera, in the frame (e_c, e_c_perp) of the centre's bearing, and then u = f tan(b_c +
    beta) with tan(beta) = across / along."""
    _, _, h, dh = support_at(h_flat, dh_flat, step, k, base + delta)
    along = rho - sign * (h * sin_d + dh * cos_d)
    across = sign * (h * cos_d - dh * sin_d)
    return focal * (ry * along + rx * across) / (rx * along - ry * across)


def observe(u_low, u_high, in_front, camera: CameraConfig,
            rng: np.random.Generator) -> CameraReading:
    """Noisy, sorted, clipped camera readings of bodies with the given true images.

    Parameters
    ----------
    u_low, u_high : (N,) ndarrays or floats, true image endpoints (from :func:`project`)
    in_front : (N,) bool ndarray or bool
    camera : its ``noise_stddev`` and ``screen_half_width`` are used
    rng : the source of the endpoint noise

    Returns
    -------
    A :class:`CameraReading` of the same shape as the inputs (scalars for scalar inputs).
    """
    if not any(np.ndim(v) for v in (u_low, u_high, in_front)):
        return _observe_one(float(u_low), float(u_high), bool(in_front), camera, rng)
    u_low, u_high, in_front = np.broadcast_arrays(
        np.asarray(u_low, dtype=float), np.asarray(u_high, dtype=float), np.asarray(in_front))
    noisy = np.stack([u_low, u_high]) + camera.noise_stddev * rng.standard_normal(
        (2,) + u_low.shape)
    low, high = noisy.min(axis=0), noisy.max(axis=0)
    w = camera.screen_half_width
    visible = in_front.astype(bool) & (high >= -w) & (low <= w)
    u_min = np.where(visible, np.clip(low, -w, w), np.nan)
    u_max = np.where(visible, np.clip(high, -w, w), np.nan)
    return CameraReading(visible, u_min, u_max)


def _observe_one(u_low: float, u_high: float, in_front: bool, camera: CameraConfig,
                 rng: np.random.Generator) -> CameraReading:
    """:func:`observe` of one body, in floats (the same draws and operations): the world's
    cameras read one object 50 times a second, and numpy's calls on scalars cost more than
    the arithmetic."""
    z = rng.standard_normal(2)
    low = u_low + camera.noise_stddev * float(z[0])
    high = u_high + camera.noise_stddev * float(z[1])
    if math.isnan(low) or math.isnan(high):
        low = high = math.nan
    elif high < low:
        low, high = high, low
    w = camera.screen_half_width
    if not (in_front and high >= -w and low <= w):
        return CameraReading(False, math.nan, math.nan)
    return CameraReading(True, clip_float(low, -w, w), clip_float(high, -w, w))


def _log_endpoint(value: float, mu: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """log g(value; mu): a Gaussian log density inside the screen, a log tail mass at an edge."""
    sigma, w = camera.noise_stddev, camera.screen_half_width
    if value <= -w:
        return log_ndtr((-w - mu) / sigma)
    if value >= w:
        return log_ndtr((mu - w) / sigma)
    z = (value - mu) / sigma
    return -0.5 * z * z - (_LOG_SQRT_2PI + math.log(sigma))


def outlier_log_density(reading_visible: bool, u_min: float, u_max: float,
                        camera: CameraConfig) -> float:
    """log q of one reading under the outlier model (see the module docstring)."""
    if not reading_visible:
        return math.log(1.0 / 8.0)
    w = camera.screen_half_width
    clipped = int(u_min <= -w) + int(u_max >= w)
    return math.log(1.0 / 8.0) - (2 - clipped) * math.log(w)


def log_likelihood(reading: CameraReading, u_low, u_high, in_front, camera: CameraConfig,
                   floor: float = DEFAULT_FLOOR) -> np.ndarray:
    """log p(reading | each hypothesis' true image), with the outlier floor (Eq. (9)).

    Parameters
    ----------
    reading : ONE reading (scalar fields), e.g. from :func:`observe`
    u_low, u_high : (N,) ndarrays, the hypotheses' true image endpoints (from :func:`project`;
        ignored where ``in_front`` is false, may be NaN there)
    in_front : (N,) bool ndarray
    camera : needs ``noise_stddev > 0``
    floor : weight in [0, 1) of the outlier distribution ``q``

    Returns
    -------
    (N,) ndarray, ``log((1 - floor) p + floor q)``: log densities in screen units for the
    interior endpoints, log masses for clipped endpoints and for "not visible"; never NaN, and
    ``>= log(floor q)`` when ``floor > 0``.
    """
    _check_likelihood(camera, floor)
    in_front = np.asarray(in_front, dtype=bool)
    visible = bool(np.asarray(reading.visible))
    a, b = float(reading.u_min), float(reading.u_max)
    w = camera.screen_half_width
    if _on_screen(reading, camera) and floor > 0.0:
        return _log_on_screen_many(np.ascontiguousarray(u_low, dtype=float),
                                   np.ascontiguousarray(u_high, dtype=float),
                                   np.ascontiguousarray(in_front), a, b,
                                   float(camera.noise_stddev), float(floor),
                                   math.exp(outlier_log_density(True, a, b, camera)))
    lo = np.where(in_front, u_low, 0.0)
    hi = np.where(in_front, u_high, 0.0)
    if visible:
        direct = _log_endpoint(a, lo, camera) + _log_endpoint(b, hi, camera)
        if -w < a and b < w:
            # Both endpoints Gaussian: the crossed assignment's log density is the direct one's
            # less (hi - lo)(b - a) / sigma^2 (>= 0, both pairs sorted), exactly.
            log_p = direct + np.log1p(np.exp(-(hi - lo) * (b - a) / camera.noise_stddev ** 2))
        else:
            log_p = np.logaddexp(direct, _log_endpoint(a, hi, camera)
                                 + _log_endpoint(b, lo, camera))
        log_p = np.where(in_front, log_p, -np.inf)
    else:
        sigma, w = camera.noise_stddev, camera.screen_half_width
        below = log_ndtr((-w - lo) / sigma) + log_ndtr((-w - hi) / sigma)
        above = log_ndtr((lo - w) / sigma) + log_ndtr((hi - w) / sigma)
        log_p = np.where(in_front, np.logaddexp(below, above), 0.0)
    if floor == 0.0:
        return log_p
    log_q = outlier_log_density(visible, a, b, camera)
    return np.logaddexp(math.log1p(-floor) + log_p, math.log(floor) + log_q)


def image_log_likelihood(shapes: ShapeCatalog, bodies, camera: CameraConfig,
                         reading: CameraReading, floor: float = DEFAULT_FLOOR,
                         iterations: int = NEWTON_ITERATIONS) -> np.ndarray:
    """``log_likelihood(reading, *project(shapes, bodies, camera, iterations), camera, floor)``.

    For the common reading, both endpoints on the screen with a floor, in one compiled pass
    that weighs each body as soon as it is imaged (on all cores from PARALLEL_PROJECTIONS
    bodies, as the projection): the likelihood, 0.7 ms of numpy passes at N = 20,000, runs
    on both cores in the projection's own loop.
    """
    _check_likelihood(camera, floor)
    if not _on_screen(reading, camera) or floor == 0.0:
        return log_likelihood(reading, *project(shapes, bodies, camera, iterations), camera,
                              floor)
    position, angle, shape = _pose_arrays(bodies)
    a, b = float(reading.u_min), float(reading.u_max)
    return _weigh_images(*shapes.tables, shapes.radius, *_camera_pose(camera),
                         np.ascontiguousarray(position, dtype=float),
                         np.ascontiguousarray(angle, dtype=float),
                         np.ascontiguousarray(shape, dtype=np.intp), int(iterations), a, b,
                         float(camera.noise_stddev), float(floor),
                         math.exp(outlier_log_density(True, a, b, camera)))


def _check_likelihood(camera: CameraConfig, floor: float) -> None:
    if not camera.noise_stddev > 0:
        raise PlanarBattingError("the camera likelihood needs camera.noise_stddev > 0")
    if not 0.0 <= floor < 1.0:
        raise PlanarBattingError(f"floor must be in [0, 1), got {floor!r}")


def _on_screen(reading: CameraReading, camera: CameraConfig) -> bool:
    """Visible, with both endpoints strictly inside the screen (neither clipped)."""
    w = camera.screen_half_width
    return bool(np.asarray(reading.visible)) and -w < float(reading.u_min) and (
        float(reading.u_max) < w)


@njit(cache=True, parallel=ROWS_IN_PARALLEL)
def _weigh_images(h_flat, dh_flat, step, radius, cx, cy, ax, ay, axis, focal, position, angle,
                  shape, iterations, a, b, sigma, floor, q):
    count = len(angle)
    u_low, u_high = np.empty(count), np.empty(count)
    in_front = np.empty(count, dtype=np.bool_)
    log_l = np.empty(count)
    if count < PARALLEL_PROJECTIONS:
        for i in range(count):
            _project_one(h_flat, dh_flat, step, radius, cx, cy, ax, ay, axis, focal, position,
                         angle, shape, iterations, i, u_low, u_high, in_front)
            log_l[i] = _log_on_screen(u_low[i], u_high[i], in_front[i], a, b, sigma, floor, q)
    else:
        for i in prange(count):
            _project_one(h_flat, dh_flat, step, radius, cx, cy, ax, ay, axis, focal, position,
                         angle, shape, iterations, i, u_low, u_high, in_front)
            log_l[i] = _log_on_screen(u_low[i], u_high[i], in_front[i], a, b, sigma, floor, q)
    return log_l


@njit(cache=True)
def _log_on_screen_many(u_low, u_high, in_front, a, b, sigma, floor, q):
    log_l = np.empty(len(u_low))
    for i in range(len(u_low)):
        log_l[i] = _log_on_screen(u_low[i], u_high[i], in_front[i], a, b, sigma, floor, q)
    return log_l


@njit(cache=True, inline="always")
def _log_on_screen(lo, hi, in_front, a, b, sigma, floor, q):
    """log((1 - floor) p + floor q) of a reading (a, b) with both endpoints on the screen.

    In linear space: ``p = g(a; lo) g(b; hi) (1 + exp(-(hi - lo)(b - a) / sigma^2))`` (the
    crossed assignment's density relative to the direct one's, exactly), two exponentials
    and one logarithm a hypothesis. Exact in floating point: ``p`` is at most ``1 / (2 pi
    sigma^2)``, far from overflow for any allowed sigma, and where it underflows, ``floor q``
    exceeds it by hundreds of orders of magnitude.
    """
    p = 0.0
    if in_front:
        z_low, z_high = (a - lo) / sigma, (b - hi) / sigma
        p = math.exp(-0.5 * (z_low * z_low + z_high * z_high)) * (
            1.0 + math.exp(-(hi - lo) * (b - a) / (sigma * sigma)))
    return math.log((1.0 - floor) / (2.0 * math.pi * sigma * sigma) * p + floor * q)
