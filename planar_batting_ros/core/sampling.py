"""Random initial states: the world's serve, and the filter's uniform prior over free space.

Both draw whole arrays at once and reject (re-draw) the bodies that would overlap a wall or the
bat, so every body starts clear of everything.
"""

from __future__ import annotations

import numpy as np

from planar_batting_ros.core.config import ServeConfig
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.state import BodyState

MAX_REDRAWS = 100


def draw_clear(simulator: Simulator, count: int, bat_angle: float, draw) -> BodyState:
    """Bodies from ``draw(n) -> BodyState``, re-drawing those that overlap anything.

    Each round checks only the bodies the last one re-drew: the others are clear already. (A
    filter's first frames draw half its set from the readings, and checking all 10,000 bodies
    in each of the seven or so rounds took three quarters of the 7 ms.)
    """
    state = draw(count)
    drawn = np.arange(count)
    for _ in range(MAX_REDRAWS):
        bad = drawn[simulator.overlapping(state.take(drawn), bat_angle)]
        if not len(bad):
            return state
        state.put(bad, draw(len(bad)))
        drawn = bad
    raise RuntimeError("could not place bodies clear of the walls and the bat")


def sample_serve(simulator: Simulator, serve: ServeConfig, count: int, bat_angle: float,
                 rng: np.random.Generator) -> BodyState:
    """Bodies drawn from the serve distribution of DESIGN §3, clear of the walls and bat."""
    shapes = len(simulator.shapes)

    def draw(n: int) -> BodyState:
        return BodyState.from_arrays(
            rng.uniform(*serve.x_range, n), rng.uniform(*serve.y_range, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-serve.speed_range, serve.speed_range, n),
            rng.uniform(-serve.speed_range, serve.speed_range, n),
            rng.uniform(-serve.spin_range, serve.spin_range, n), rng.integers(0, shapes, n))

    return draw_clear(simulator, count, bat_angle, draw)


def sample_free_space(simulator: Simulator, count: int, bat_angle: float,
                      rng: np.random.Generator, speed: float = 1.0, spin: float = 2.0,
                      shape_weights: np.ndarray | None = None) -> BodyState:
    """Bodies uniform over the table's free space, all shapes, bounded velocities.

    The box spans the walls and reaches from the drain height to the ceiling; positions that
    overlap a wall or the bat are re-drawn. Velocities are uniform in [-speed, speed] per
    component [m/s], spins in [-spin, spin] [rad/s]; shapes uniform unless weighted.
    """
    x_lo, x_hi, y_lo, y_hi = simulator.config.table_box()
    shapes = len(simulator.shapes)

    def draw(n: int) -> BodyState:
        shape = rng.choice(shapes, size=n, p=shape_weights)
        return BodyState.from_arrays(
            rng.uniform(x_lo, x_hi, n), rng.uniform(y_lo, y_hi, n), rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-speed, speed, n), rng.uniform(-speed, speed, n),
            rng.uniform(-spin, spin, n), shape)

    return draw_clear(simulator, count, bat_angle, draw)
