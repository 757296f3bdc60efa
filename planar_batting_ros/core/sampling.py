"""Random initial states: the world's serve.

Serves are drawn as whole arrays at once, and the bodies that would overlap a wall or the bat
re-drawn, so every body starts clear of everything. (The filter draws its own prior: pose
hypotheses with every shape each, :mod:`planar_batting_ros.core.estimator`.)
"""

from __future__ import annotations

import numpy as np

from planar_batting_ros.core.config import ServeConfig
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.errors import ConfigError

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
    raise ConfigError(f"could not place {len(drawn)} bodies clear of the walls and the bat in "
                      f"{MAX_REDRAWS} draws: the serve box must have room clear of them")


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
