"""Compile the core's numba kernels ahead of use, or load them from numba's on-disk cache.

The physics step (:mod:`~planar_batting_ros.core.event_loop` and the kernels it calls: the
narrow phase of :mod:`~planar_batting_ros.core.contact_geometry`, ballistic flight of
:mod:`~planar_batting_ros.core.flight`, the impact law of :mod:`~planar_batting_ros.core.impact`,
the end-of-step projection of :mod:`~planar_batting_ros.core.projection`), the bat's bounds
(:mod:`~planar_batting_ros.core.bat`), the support function and point distance
(:mod:`~planar_batting_ros.core.shapes`), the camera projection, the crossing of two cameras'
rays, the filter's tempering and its members' kernels
(:mod:`~planar_batting_ros.core.estimator`), its move step's window likelihood
(:mod:`~planar_batting_ros.core.resample_move`), the particle set's moments
(:mod:`~planar_batting_ros.core.moments`) and covariance
(:mod:`~planar_batting_ros.core.roughening`) are compiled on their first call: about 15 s from
scratch, about 0.5 s from the cache that numba keeps next to the sources (``__pycache__``). A
real-time node must not pay that at the first contact, so nodes call :func:`compile_kernels` at
start-up, and the install step runs ``python -m planar_batting_ros.core.warm_up`` once so that
the cache exists before any node starts. Every kernel is called here with the argument types the
core passes it, so nothing is compiled again later.
"""

from __future__ import annotations

import numpy as np

from planar_batting_ros.core import camera, resample_move
from planar_batting_ros.core.bat import BatMotion
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import _member_kernels, _tempering_search
from planar_batting_ros.core.moments import weighted_moments
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.rays import cross_rays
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
    # Without and with impact noise (the step is compiled for each: no generator, one).
    simulator.step(state.copy(), BatMotion(0.0, 0.5, 0.01, 0.5, 0.02), noise_stddev=0.0,
                   target=config.goal.center)
    simulator.step(state, BatMotion(0.0, 0.5, 0.01, 0.5, 0.02), np.random.default_rng(0))
    in_flight = BodyState.from_arrays([4.0], [4.0], 0.0, [0.5], [0.5], 0.0, [1])  # nothing near
    simulator.step(in_flight, BatMotion.hold(0.0, 0.005), noise_stddev=0.0,
                   target=config.goal.center)
    simulator.gaps(state, 0.0)
    shapes.support(state.shape, state.angle, order=2)
    shapes.point_distance(state.position + 1.0, state.position, state.angle, state.shape)
    side = config.cameras[0]
    camera.project(shapes, state, side)
    on_screen = camera.CameraReading(True, -0.1, 0.1)
    camera.image_log_likelihood(shapes, state, side, on_screen, camera.DEFAULT_FLOOR, 0)
    camera.log_likelihood(on_screen, *camera.project(shapes, state, side), side)
    cross_rays(config.cameras[0], np.zeros(1), config.cameras[-1], np.zeros(1))
    _tempering_search(np.zeros(2), np.zeros(2), 1, 1.0, 1.0, 1, 0.05)
    window = resample_move.FrameWindow(config.cameras)
    window.add(0.0, [on_screen] * len(config.cameras))
    turn = (state.angle, state.angular_velocity)
    resample_move.window_log_likelihood(window, shapes, [0] * len(config.cameras),
                                        camera.DEFAULT_FLOOR, 0.0, 1.0, simulator.gravity, 1,
                                        np.arange(len(state)), state.position, state.velocity,
                                        turn, state.shape, np.zeros(len(state)))
    _member_kernels(np.full(len(state), 1.0 / len(state)), state.angle, state.angular_velocity,
                    state.shape.astype(np.intp), np.ones(len(shapes)))
    weighted_state_covariance(state, np.full(len(state), 1.0 / len(state)))
    weighted_moments(np.full(len(state), 1.0 / len(state)), state.position, state.angle,
                     state.velocity, state.angular_velocity, state.shape, len(shapes))
    _compiled = True


if __name__ == "__main__":
    compile_kernels()
