"""Where the readings put the object (core/rays.py): points on a ray over the table, the
crossing of two cameras' rays, and the free flight fitted to recent crossings."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import kstest

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.rays import (
    TRACK_FRAMES,
    TRACK_VELOCITY_FLOOR,
    TRACK_WINDOW,
    CrossingTrack,
    cross_rays,
    on_ray,
)

WORLD = WorldConfig()


def screen_coordinate(camera, point) -> float:
    """u of ``point`` (x, y) in ``camera``: its offset across the optical axis over its depth
    along it, times the focal length."""
    (ax, ay), offset = camera.axis, np.asarray(point, dtype=float) - camera.center
    return camera.focal_length * (offset @ (-ay, ax)) / (offset @ (ax, ay))


def _stretch_on_table(u, camera, box):
    """Ends of each bearing's ray on the table: x where it crosses y_low and y_high."""
    x_lo, x_hi, y_lo, y_hi = box
    with np.errstate(divide="ignore"):
        ends = camera.center[0] + (np.array([[y_lo], [y_hi]]) - camera.center[1]) \
            * camera.focal_length / u
    return np.maximum(x_lo, ends.min(axis=0)), np.minimum(x_hi, ends.max(axis=0))


@pytest.mark.parametrize("centre", [0.53, -0.75])
def test_points_on_rays_are_on_the_table_and_uniform_along_each_rays_stretch(centre):
    """A ray whose stretch on the table is empty is re-drawn; the others keep their bearing,
    and the depth is uniform along the stretch. At 0.53 the rays leave the table through the
    ceiling, at -0.75 below the drain height."""
    camera, box = WORLD.cameras[0], WORLD.table_box()
    spread = camera.noise_stddev / math.sqrt(2.0)
    rng = np.random.default_rng(6)
    bearings = centre + spread * rng.standard_normal(40000)
    x, y = on_ray(camera, bearings, spread, box, rng)
    x_lo, x_hi, y_lo, y_hi = box
    assert np.all((x_lo - 1e-9 <= x) & (x <= x_hi + 1e-9) & (y_lo - 1e-9 <= y)
                  & (y <= y_hi + 1e-9))
    u = camera.focal_length * (y - camera.center[1]) / (x - camera.center[0])
    lo, hi = _stretch_on_table(bearings, camera, box)
    crossing = hi > lo
    assert np.allclose(u[crossing], bearings[crossing], atol=1e-9)
    lo, hi = _stretch_on_table(u, camera, box)
    assert kstest((x - lo) / (hi - lo), "uniform").pvalue > 1e-3


@settings(max_examples=50, deadline=None)
@given(x=st.floats(0.5, 6.5), y=st.floats(0.3, 5.5))
def test_two_cameras_rays_through_a_point_cross_at_it(x, y):
    """The side and overhead cameras' rays through a point of the table cross there, in front
    of both; a camera's ray crossed with itself (no angle between them) is refused."""
    side, overhead = WORLD.cameras[0], WORLD.cameras[1]
    point, ok = cross_rays(side, [screen_coordinate(side, (x, y))], overhead,
                           [screen_coordinate(overhead, (x, y))])
    assert ok[0] and np.allclose(point[0], (x, y), atol=1e-9)
    u = [screen_coordinate(side, (x, y))]
    assert not cross_rays(side, u, side, u)[1][0]


@pytest.mark.parametrize("gap", [0.02, 0.04])
def test_the_crossings_of_a_free_flight_give_its_velocity_now(gap):
    """Crossings exactly on a flight under gravity give the flight's velocity at the newest
    stamp (the fit is of a free flight, not a line), with the floor's spread; crossings of
    another flight older than the track's window do not count; too few give none."""
    gravity = np.array(WORLD.gravity, dtype=float)

    def flight(start, velocity, stamp):
        return np.asarray(start) + np.asarray(velocity) * stamp + 0.5 * gravity * stamp ** 2

    track = CrossingTrack(gravity)
    earlier = np.arange(0.0, 0.5, gap)
    for stamp in earlier:  # another object, thrown the other way
        track.add(stamp, flight([5.0, 2.0], [-1.0, 0.8], stamp))
    later = earlier[-1] + TRACK_WINDOW + gap * np.arange(1, 2 * TRACK_FRAMES)
    for k, stamp in enumerate(later):
        track.add(stamp, flight([2.0, 4.0], [0.7, -0.3], stamp))
        if k + 1 < TRACK_FRAMES and gap * (k + 1) < TRACK_WINDOW:
            assert track.velocity(stamp) is None
    fitted, spread = track.velocity(later[-1])
    assert np.allclose(fitted, np.array([0.7, -0.3]) + gravity * later[-1], atol=1e-9)
    assert spread == TRACK_VELOCITY_FLOOR
