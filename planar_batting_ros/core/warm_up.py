"""Compile the core's numba kernels ahead of use, or load them from numba's on-disk cache.

The narrow phase of the physics (:mod:`~planar_batting_ros.core.contact_geometry`), the support
function and point distance (:mod:`~planar_batting_ros.core.shapes`), the camera projection, the
particle set's moments (:mod:`~planar_batting_ros.core.moments`) and covariance
(:mod:`~planar_batting_ros.core.roughening`), ballistic flight
(:mod:`~planar_batting_ros.core.flight`), the impact law
(:mod:`~planar_batting_ros.core.impact`) and the end-of-step projection
(:mod:`~planar_batting_ros.core.projection`) are compiled on their first call: about 15 s from
scratch, about 0.5 s from the cache that numba keeps next to the sources (``__pycache__``). A
real-time node must not pay that at the first contact, so nodes call :func:`compile_kernels` at
start-up, and the install step runs ``python -m planar_batting_ros.core.warm_up`` once so that
the cache exists before any node starts. Every kernel is called here with the argument types the
core passes it, so nothing is compiled again later.
"""

from __future__ import annotations

import numpy as np

from planar_batting_ros.core import camera, projection
from planar_batting_ros.core.bat import BatMotion
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.moments import weighted_moments
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.roughening import weighted_state_covariance
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState

_compiled = False


def compile_kernels() -> None:
    """Compile or load every kernel of the core in this process (once; later calls return)."""
    global _compiled
    if _compiled:
        return
    config = WorldConfig()
    shapes = ShapeCatalog(density=config.density)
    simulator = Simulator(config, shapes)
    # Bodies falling onto the bat's face, onto its far end and against the left wall, so that
    # the step runs every kind of contact.
    length = config.bat.length
    state = BodyState.from_arrays([3.0, length + 0.1, config.walls[0].start[0] + 0.51],
                                  [0.51, 0.3, 1.0], 0.3, [0.0, 0.0, -0.5], -0.5, 0.2, [0, 2, 4])
    simulator.step(state, BatMotion(0.0, 0.5, 0.01, 0.5, 0.02), noise_stddev=0.0,
                   target=config.goal.center)
    simulator.gaps(state, 0.0)
    # A jammed impact is rare; its two-contact law is compiled here all the same.
    contact = np.array([[0.0, 1.0]])
    projection.settle_two_contacts(state.position, state.velocity, state.angular_velocity,
                                   state.shape, shapes.mass, shapes.inertia,
                                   float(config.friction), np.zeros(1, dtype=np.intp), contact,
                                   state.position[:1] - 0.5, np.zeros((1, 2)), -contact,
                                   state.position[:1] + 0.5, np.zeros((1, 2)))
    shapes.support(state.shape, state.angle, order=2)
    shapes.point_distance(state.position + 1.0, state.position, state.angle, state.shape)
    side = config.cameras[0]
    camera.project(shapes, state, side)
    on_screen = camera.CameraReading(True, -0.1, 0.1)
    camera.image_log_likelihood(shapes, state, side, on_screen, camera.DEFAULT_FLOOR, 0)
    camera.log_likelihood(on_screen, *camera.project(shapes, state, side), side)
    weighted_state_covariance(state, np.full(len(state), 1.0 / len(state)))
    weighted_moments(np.full(len(state), 1.0 / len(state)), state.position, state.angle,
                     state.velocity, state.angular_velocity, state.shape, len(shapes))
    _compiled = True


if __name__ == "__main__":
    compile_kernels()
