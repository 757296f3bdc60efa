"""The rig's markers: what a viewer draws is where the world says it is."""

import math

import numpy as np
from visualization_msgs.msg import Marker

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.nodes import markers

WORLD = WorldConfig()
SHAPES = ShapeCatalog(density=WORLD.density)


def by_namespace(array):
    return {m.ns: m for m in array.markers}


def xy(marker):
    return np.array([(p.x, p.y) for p in marker.points])


def test_the_scene_and_the_true_outline_are_the_world_s():
    row = np.array([4.0, 5.0, 0.7, 0.0, 0.0, 0.0, 2])
    drawn = by_namespace(markers.world_markers(WORLD, SHAPES, 0.3, row, 1.5))
    walls = xy(drawn["walls"])
    assert drawn["walls"].type == Marker.LINE_LIST and len(walls) == 2 * len(WORLD.walls)
    assert np.allclose(walls[::2], [w.start for w in WORLD.walls])
    tip = xy(drawn["bat"])[-1]
    assert np.allclose(tip, WORLD.bat.length * np.array([math.cos(0.3), math.sin(0.3)]))
    goal = xy(drawn["goal"])
    assert np.allclose(np.hypot(*(goal - WORLD.goal.center).T), WORLD.goal.radius)
    rings = [m for m in markers.world_markers(WORLD, SHAPES, 0.3, None, 1.5).markers
             if m.ns == "goal_deltas"]
    assert np.allclose(sorted(np.hypot(*(xy(m)[0] - WORLD.goal.center)) for m in rings),
                       sorted(WORLD.goal.deltas))
    # The true outline: on the body's boundary (its gap to itself is zero), closed.
    outline = xy(drawn["truth"])
    assert np.allclose(outline[0], outline[-1])
    body = BodyState.from_matrix(row)
    distance = SHAPES.point_distance(outline, np.repeat(body.position, len(outline), axis=0),
                                     np.repeat(body.angle, len(outline)),
                                     np.repeat(body.shape, len(outline)))[0]
    assert np.abs(distance).max() < 1e-3
    assert drawn["truth"].header.frame_id == "world"


def test_the_estimator_markers_show_the_best_particle_and_the_cloud():
    positions = np.random.default_rng(0).uniform(0, 5, (50, 2))
    drawn = by_namespace(markers.estimator_markers(SHAPES, [1.0, 2.0, 0.0, 0, 0, 0, 0],
                                                   positions, 2.0))
    assert np.allclose(xy(drawn["particles"]), positions)
    assert np.allclose(np.hypot(*(xy(drawn["best_particle"]) - [1.0, 2.0]).T), 0.5,
                       atol=1e-3)
