"""The bat cannot carry an object into the goal: every goal pass is a flight (DESIGN §3).

For every shape and any pose of it touching the bat, at any bat angle within the joint's range,
the centre of mass stays farther from the goal's centre than the largest delta (with a margin
for a body pressed into the bat). Touching poses are built from the core's own geometry: a body
at angle phi touches the bat's face at the point ``q`` from the side ``n`` (a unit normal of the
bat) when its support point in the direction ``-n`` lies at ``q``,

    p = q - R(phi) b*(angle(-n) - phi),

and touches the tip from a direction ``u`` (within 90 degrees of the bat's own direction, so that
the body lies beyond the tip) when its support point in the direction ``-u`` lies at the tip.
``Simulator.gaps`` confirms each pose touches (gap 0). Along a face the touching centres run on
a line parallel to the bat, so the pose of that line nearest the goal is found exactly; the
property test draws poses at random along the bat too, from either side, and around the tip.

With the first bat, 8.0 long, the same search finds touching poses within the largest delta (its
sweep passed through the goal): the test can fail, and did for that world.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.projection import MAX_SQUEEZE
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState

WORLD = WorldConfig()
SHAPES = ShapeCatalog(density=WORLD.density)
# A body pressed into the bat by as much as the physics may leave it (MAX_SQUEEZE, the largest
# correction of one projection pass; a jammed body can be swept centimetres in) still stays clear.
MARGIN = MAX_SQUEEZE
TOUCH_TOLERANCE = 1e-6  # [m] |gap| of a pose built to touch, as the simulator measures it


def rotate(phi: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 2) body-frame points turned by the body angles phi (N,) into the world frame."""
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * points[:, 0] - s * points[:, 1], s * points[:, 0] + c * points[:, 1]],
                    axis=1)


def centre_touching_at(shape, phi, point, normal) -> np.ndarray:
    """(N, 2) centres of mass of bodies (shape, phi) whose outline touches ``point`` (N, 2)
    with the body on the side of the unit ``normal`` (N, 2) [m]."""
    toward_contact = np.arctan2(-normal[:, 1], -normal[:, 0])
    support = SHAPES.support_point(shape, toward_contact - phi)
    return point - rotate(phi, support)


def face_poses(world, shape, phi, theta, side, along=None) -> np.ndarray:
    """Centres of bodies touching the bat's face at ``along`` (N,) in [0, 1] of its length from
    ``side`` (+1 above, -1 below); ``along=None``: the touching pose nearest the goal."""
    direction = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    normal = side[:, None] * np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    length = world.bat.length
    at_joint = centre_touching_at(shape, phi, np.zeros_like(direction), normal)
    if along is None:
        # The centres touching along the face are at_joint + t * direction, t in [0, length].
        t = np.clip(np.sum((np.asarray(world.goal.center) - at_joint) * direction, axis=1),
                    0.0, length)
    else:
        t = along * length
    return at_joint + t[:, None] * direction


def tip_poses(world, shape, phi, theta, bearing) -> np.ndarray:
    """Centres of bodies touching the bat's tip from ``bearing`` (N,) in [-pi/2, pi/2] off the
    bat's direction (the body lies beyond the tip, clear of the face)."""
    tip = world.bat.length * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    away = np.stack([np.cos(theta + bearing), np.sin(theta + bearing)], axis=1)
    return centre_touching_at(shape, phi, tip, away)


def bat_gaps(world, centres, phi, shape, theta) -> np.ndarray:
    """(N,) the simulator's signed distance from each body to the bat at its angle [m]."""
    simulator = Simulator(world, SHAPES)
    gaps = np.empty(len(centres))
    for angle in np.unique(theta):  # gaps() takes one bat angle at a time
        rows = np.flatnonzero(theta == angle)
        state = BodyState.from_arrays(centres[rows, 0], centres[rows, 1], phi[rows], 0.0, 0.0,
                                      0.0, shape[rows])
        gaps[rows] = simulator.gaps(state, float(angle))[:, simulator.bat_feature]
    return gaps


def goal_distances(world, centres) -> np.ndarray:
    return np.hypot(*(centres - np.asarray(world.goal.center)).T)


def touching_poses(world, rng, count: int):
    """``count`` poses of each kind (along a face at random, along a face nearest the goal,
    around the tip) at random shapes, body angles and bat angles in the joint's range:
    (centres (3 count, 2), phi, shape, theta)."""
    shape = rng.integers(0, len(SHAPES), count)
    phi = rng.uniform(-math.pi, math.pi, count)
    theta = rng.uniform(world.bat.angle_min, world.bat.angle_max, count)
    side = rng.choice([-1.0, 1.0], count)
    centres = np.concatenate([
        face_poses(world, shape, phi, theta, side, rng.uniform(0.0, 1.0, count)),
        face_poses(world, shape, phi, theta, side),
        tip_poses(world, shape, phi, theta, rng.uniform(-math.pi / 2, math.pi / 2, count))])
    return centres, np.tile(phi, 3), np.tile(shape, 3), np.tile(theta, 3)


def nearest_touching_distance(world) -> float:
    """The smallest goal distance of a touching centre over a grid of shapes and body angles:
    at each face's pose nearest the goal (bat angles 1 mrad apart, both sides), and around the
    tip (bat angles 10 mrad apart, bearings 10 degrees apart)."""
    shapes = np.arange(len(SHAPES))
    phis = np.linspace(-math.pi, math.pi, 36, endpoint=False)
    shape, phi, theta, side = (a.ravel() for a in np.meshgrid(
        shapes, phis, np.arange(world.bat.angle_min, world.bat.angle_max, 1e-3), [-1.0, 1.0],
        indexing="ij"))
    face = face_poses(world, shape, phi, theta, side)
    shape, phi, theta, bearing = (a.ravel() for a in np.meshgrid(
        shapes, phis, np.arange(world.bat.angle_min, world.bat.angle_max, 1e-2),
        np.linspace(-math.pi / 2, math.pi / 2, 19), indexing="ij"))
    tip = tip_poses(world, shape, phi, theta, bearing)
    return float(min(goal_distances(world, face).min(), goal_distances(world, tip).min()))


def clear_of_goal(world) -> float:
    return max(world.goal.deltas) + MARGIN


@settings(max_examples=100, deadline=None)
@given(shape=st.integers(0, len(SHAPES) - 1), phi=st.floats(-math.pi, math.pi),
       theta=st.floats(WORLD.bat.angle_min, WORLD.bat.angle_max),
       side=st.sampled_from([-1.0, 1.0]), along=st.floats(0.0, 1.0),
       bearing=st.floats(-math.pi / 2, math.pi / 2))
def test_no_pose_touching_the_bat_is_within_a_delta_of_the_goal(shape, phi, theta, side, along,
                                                                 bearing):
    one = (np.array([shape]), np.array([phi]), np.array([theta]))
    centres = np.concatenate([face_poses(WORLD, *one, np.array([side]), np.array([along])),
                              face_poses(WORLD, *one, np.array([side])),
                              tip_poses(WORLD, *one, np.array([bearing]))])
    shapes, phis, thetas = (np.repeat(a, 3) for a in one)
    gaps = bat_gaps(WORLD, centres, phis, shapes, thetas)
    assert np.all(np.abs(gaps) < TOUCH_TOLERANCE), gaps  # the poses do touch
    assert np.all(goal_distances(WORLD, centres) > clear_of_goal(WORLD)), centres


def test_many_touching_poses_keep_clear_of_the_goal():
    rng = np.random.default_rng(13)
    centres, phi, shape, theta = touching_poses(WORLD, rng, 1000)
    gaps = bat_gaps(WORLD, centres, phi, shape, theta)
    assert np.abs(gaps).max() < TOUCH_TOLERANCE
    assert goal_distances(WORLD, centres).min() > clear_of_goal(WORLD)


def test_the_nearest_touching_pose_is_designs_bound():
    """DESIGN §3: the goal is 1.12 from the bat's sweep and no centre of mass is more than 0.75
    from its outline, so a touching centre is at least 0.37 from the goal."""
    goal = np.asarray(WORLD.goal.center)
    sweep_to_goal = np.hypot(*goal) - WORLD.bat.length  # the goal's bearing is in the range
    assert WORLD.bat.angle_min < math.atan2(goal[1], goal[0]) < WORLD.bat.angle_max
    nearest = nearest_touching_distance(WORLD)
    assert sweep_to_goal - SHAPES.max_radius - 1e-3 <= nearest
    assert nearest > clear_of_goal(WORLD)


@pytest.mark.parametrize("length", [8.0])
def test_the_first_bat_could_carry_an_object_through_the_goal(length):
    """The check can fail: with the first bat some touching pose is within the largest delta."""
    first = dataclasses.replace(WORLD, bat=dataclasses.replace(WORLD.bat, length=length))
    assert nearest_touching_distance(first) < max(first.goal.deltas)
    rng = np.random.default_rng(13)
    centres, *_ = touching_poses(first, rng, 1000)
    assert goal_distances(first, centres).min() < clear_of_goal(first)
