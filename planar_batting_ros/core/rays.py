"""Where the cameras' readings put the object: points along a reading's ray over the table,
the crossing of two cameras' rays, and the velocity of a free flight fitted to recent crossings.

The filter (:mod:`~planar_batting_ros.core.estimator`) draws fresh hypotheses here, when a set
is refilled (a re-served object, a kidnap) and at a serve's first frames: where two cameras
see the object, at the crossing of their silhouettes' central rays; with one, anywhere on its
ray over the table. A ray of screen coordinate ``u`` of a camera at ``c`` looking along ``a``
is ``c + depth (a + u / f a_perp)``, ``depth`` along the optical axis.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planar_batting_ros.core.config import CameraConfig

# Rounds of re-drawing a fresh hypothesis's ray depth until it is on the table; a reading whose
# ray barely crosses the table leaves the rest to the overlap check's rejection.
ON_TABLE_ROUNDS = 20
# Two rays crossing at less than this angle fix the range poorly: a fresh hypothesis is then
# drawn along one camera's ray [rad].
MIN_CROSSING = 0.2
# Fresh hypotheses take their velocity from a fit of a free flight (gravity known) to the
# crossings of the cameras' central rays over the last TRACK_WINDOW seconds, when at least
# TRACK_FRAMES frames had one; the fit's standard error, floored at TRACK_VELOCITY_FLOOR,
# spreads them. A bounce within the window shows in the fit's residuals, which widen it.
TRACK_WINDOW = 0.3  # [s]
TRACK_FRAMES = 6
TRACK_VELOCITY_FLOOR = 0.05  # [m/s]


def on_ray(camera: CameraConfig, u: np.ndarray, spread: float, box,
           rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Points uniform in depth along the rays ``u`` of ``camera`` over the table (``box``: x_low,
    x_high, y_low, y_high). A ray whose stretch on the table is empty has its bearing drawn
    again (about the rays' mean, with ``spread``) for at most ON_TABLE_ROUNDS rounds; a ray's
    depth range on the table is found in closed form (the slab method). The bearings keep the
    readings' distribution (they are not weighted by their stretch's length, as the uniform prior
    over the table's area would weight them, nor by depth): these draws only propose, and the
    readings that follow weigh them. Returns (x, y), (count,) each [m]."""
    u = np.array(u, dtype=float)
    mean = float(np.mean(u)) if len(u) else 0.0
    depth = np.full(len(u), np.nan)
    redo = np.arange(len(u))
    for _ in range(ON_TABLE_ROUNDS):
        low, high = ray_depths_in_box(camera, u[redo], box)
        ok = high > low
        depth[redo[ok]] = rng.uniform(low[ok], high[ok])
        redo = redo[~ok]
        if not len(redo):
            break
        u[redo] = mean + spread * rng.standard_normal(len(redo))
    if len(redo):  # rays that never cross the table: their points are wherever they fall
        depth[redo] = rng.uniform(1.0, 20.0, len(redo))
    return ray_point(camera, u, depth)


def ray_point(camera: CameraConfig, u, depth):
    """World (x, y) of the point at ``depth`` along the optical axis on the ray of screen
    coordinate ``u``."""
    ax, ay = camera.axis
    across = depth * np.asarray(u) / camera.focal_length
    return (camera.center[0] + depth * ax - across * ay,
            camera.center[1] + depth * ay + across * ax)


def ray_depths_in_box(camera: CameraConfig, u: np.ndarray, box):
    """(low, high) depths along the optical axis between which the rays ``u`` are inside the
    box (high <= low: never); the slab method on the ray ``c + depth (a + u/f a_perp)``."""
    ax, ay = camera.axis
    scale = np.asarray(u) / camera.focal_length
    direction = (ax - scale * ay, ay + scale * ax)
    low, high = np.full(len(scale), 1e-6), np.full(len(scale), np.inf)
    for d, c, lo, hi in ((direction[0], camera.center[0], box[0], box[1]),
                         (direction[1], camera.center[1], box[2], box[3])):
        d = np.broadcast_to(d, scale.shape)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - c) / d, (hi - c) / d
        parallel = np.abs(d) < 1e-12
        inside = (lo <= c) & (c <= hi)
        t_low = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
        t_high = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
        low, high = np.maximum(low, t_low), np.minimum(high, t_high)
    return low, high


def cross_rays(first: CameraConfig, u1: np.ndarray, second: CameraConfig, u2: np.ndarray):
    """Where the rays ``u1`` of ``first`` and ``u2`` of ``second`` cross: (N, 2) points, and
    (N,) bool where they cross in front of both cameras at MIN_CROSSING or more. Compiled:
    every frame crosses the two silhouettes' central rays, and as numpy passes over arrays of
    one that took 0.1 ms, a sixth of an update at N = 200."""
    return _cross_rays(*_ray_frame(first), np.ascontiguousarray(u1, dtype=float),
                       *_ray_frame(second), np.ascontiguousarray(u2, dtype=float),
                       math.sin(MIN_CROSSING))


def _ray_frame(camera: CameraConfig) -> tuple[float, float, float, float, float]:
    (ax, ay), (cx, cy) = camera.axis, camera.center
    return float(ax), float(ay), float(camera.focal_length), float(cx), float(cy)


@njit(cache=True)
def _cross_rays(ax1, ay1, f1, cx1, cy1, u1, ax2, ay2, f2, cx2, cy2, u2, min_sine):
    point = np.empty((len(u1), 2))
    ok = np.empty(len(u1), dtype=np.bool_)
    gx, gy = cx2 - cx1, cy2 - cy1
    for i in range(len(u1)):
        d1x, d1y = _ray_direction(ax1, ay1, u1[i] / f1)
        d2x, d2y = _ray_direction(ax2, ay2, u2[i] / f2)
        det = d1x * -d2y + d2x * d1y
        safe = det if abs(det) > 1e-12 else 1.0
        t1 = (gx * -d2y + d2x * gy) / safe
        t2 = (d1x * gy - d1y * gx) / safe
        ok[i] = abs(det) >= min_sine and t1 > 0 and t2 > 0
        point[i, 0], point[i, 1] = cx1 + t1 * d1x, cy1 + t1 * d1y
    return point, ok


@njit(cache=True, inline="always")
def _ray_direction(ax, ay, scale):
    """Unit direction of the ray at screen coordinate ``scale`` (u / f) of a camera looking
    along (ax, ay)."""
    dx, dy = ax - scale * ay, ay + scale * ax
    norm = math.hypot(dx, dy)
    return dx / norm, dy / norm


class CrossingTrack:
    """Recent crossings of two cameras' central rays, and the velocity of the free flight
    (gravity ``g`` known) that best fits them: per axis, the least-squares line through
    ``p(t) - g (t - now)^2 / 2`` over the last TRACK_WINDOW seconds."""

    def __init__(self, gravity: np.ndarray):
        self.gravity = gravity
        self._stamps: list[float] = []
        self._points: list[np.ndarray] = []

    def add(self, stamp: float, point: np.ndarray | None) -> None:
        if point is not None:
            self._stamps.append(stamp)
            self._points.append(point)
        while self._stamps and self._stamps[0] < stamp - TRACK_WINDOW:
            del self._stamps[0], self._points[0]

    def velocity(self, now: float) -> tuple[np.ndarray, float] | None:
        """(mean (2,) [m/s], stddev [m/s]) at ``now``, or None with too few crossings."""
        if len(self._stamps) < TRACK_FRAMES:
            return None
        t = np.asarray(self._stamps) - now
        points = np.asarray(self._points) - 0.5 * np.outer(t * t, self.gravity)
        design = np.column_stack([np.ones_like(t), t])
        coefficients, *_ = np.linalg.lstsq(design, points, rcond=None)
        residual = points - design @ coefficients
        dof = max(len(t) - 2, 1)
        noise = math.sqrt(float(np.sum(residual ** 2)) / (2 * dof))
        stddev = noise / math.sqrt(float(np.sum((t - t.mean()) ** 2)))
        return coefficients[1], max(stddev, TRACK_VELOCITY_FLOOR)
