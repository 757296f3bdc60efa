"""visualization_msgs/MarkerArray of the rig, so that Foxglove or RViz draws the scene, live or
from a bag, with no plugin: the table's walls, the bat, the goal and its delta circles, the true
outline (world_sim), the best particle's outline and the particle cloud (estimator).

Only message building: the outlines are the shape catalog's, placed at a pose. Markers are in
the world frame, z = 0; each kind has its own namespace (``ns``) so a viewer can toggle it.
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.nodes.conversions import WORLD_FRAME, to_time

OUTLINE_POINTS = 96  # vertices of a drawn outline (the catalog keeps thousands)
CIRCLE_POINTS = 64
LINE_WIDTH = 0.03  # [m]


def _marker(namespace: str, kind: int, stamp: float, colour, width: float = LINE_WIDTH,
            ident: int = 0) -> Marker:
    marker = Marker()
    marker.header.frame_id = WORLD_FRAME
    marker.header.stamp = to_time(stamp)
    marker.ns, marker.id, marker.type, marker.action = namespace, ident, kind, Marker.ADD
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = width
    marker.color = ColorRGBA(r=colour[0], g=colour[1], b=colour[2], a=colour[3])
    return marker


def _points(xy) -> list[Point]:
    return [Point(x=float(x), y=float(y), z=0.0) for x, y in xy]


def _circle(center, radius: float) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * math.pi, CIRCLE_POINTS + 1)
    return np.column_stack([center[0] + radius * np.cos(t), center[1] + radius * np.sin(t)])


def outline(shapes: ShapeCatalog, shape: int, x: float, y: float, phi: float) -> np.ndarray:
    """(K + 1, 2) closed world outline of ``shape`` at pose (x, y, phi)."""
    body = shapes.outlines[shape][:: max(1, len(shapes.outlines[shape]) // OUTLINE_POINTS)]
    body = np.vstack([body, body[:1]])
    c, s = math.cos(phi), math.sin(phi)
    return np.column_stack([x + c * body[:, 0] - s * body[:, 1],
                            y + s * body[:, 0] + c * body[:, 1]])


def scene(world: WorldConfig, bat_angle: float, stamp: float) -> list[Marker]:
    """The walls, the bat at ``bat_angle`` [rad], the goal and its delta circles."""
    walls = _marker("walls", Marker.LINE_LIST, stamp, (0.8, 0.8, 0.8, 1.0))
    walls.points = _points([p for wall in world.walls for p in (wall.start, wall.end)])
    bat = _marker("bat", Marker.LINE_STRIP, stamp, (0.2, 0.4, 1.0, 1.0), 2 * LINE_WIDTH)
    bat.points = _points([(0.0, 0.0), (world.bat.length * math.cos(bat_angle),
                                       world.bat.length * math.sin(bat_angle))])
    goal = _marker("goal", Marker.LINE_STRIP, stamp, (1.0, 0.2, 0.2, 1.0))
    goal.points = _points(_circle(world.goal.center, world.goal.radius))
    deltas = []
    for i, delta in enumerate(world.goal.deltas):
        ring = _marker("goal_deltas", Marker.LINE_STRIP, stamp, (1.0, 0.6, 0.2, 0.6),
                       0.005, ident=i)
        ring.points = _points(_circle(world.goal.center, delta))
        deltas.append(ring)
    return [walls, bat, goal, *deltas]


def body_outline(shapes: ShapeCatalog, row, stamp: float, namespace: str,
                 colour) -> Marker:
    """The outline of a body given as a (7,) row (x, y, phi, vx, vy, omega, shape)."""
    marker = _marker(namespace, Marker.LINE_STRIP, stamp, colour)
    marker.points = _points(outline(shapes, int(row[6]), *map(float, row[:3])))
    return marker


def world_markers(world: WorldConfig, shapes: ShapeCatalog, bat_angle: float, row,
                  stamp: float) -> MarkerArray:
    """world_sim's markers: the scene and the true outline (``row`` None: no object)."""
    markers = scene(world, bat_angle, stamp)
    if row is not None:
        markers.append(body_outline(shapes, row, stamp, "truth", (0.1, 0.9, 0.1, 1.0)))
    return MarkerArray(markers=markers)


def estimator_markers(shapes: ShapeCatalog, best_row, positions: np.ndarray,
                      stamp: float) -> MarkerArray:
    """The estimator's markers: the best particle's outline and the particle cloud."""
    best = body_outline(shapes, best_row, stamp, "best_particle", (1.0, 0.9, 0.1, 1.0))
    cloud = _marker("particles", Marker.POINTS, stamp, (0.9, 0.3, 0.9, 0.8), 0.04)
    cloud.points = _points(positions)
    return MarkerArray(markers=[best, cloud])
