"""The simulated rig as a plant: one object on the table, the arm's joint, the referee, serves.

``world_sim`` wraps this for the node graph and the headless runners call it directly, so both
see the same world. Each :meth:`SimulatedRig.step` advances one physics period: the joint moves
towards its setpoint within its limits, the object moves with that exact bat motion, and what
happened comes back as :class:`WorldEvent` records.

Randomness: the serves and the impact noise draw from two independent streams spawned from one
seed, so a world with the impact noise switched off (strategy A) gets the very same serves
(common random numbers across strategies).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planar_batting_ros.core.bat import BatMotion, JointFollower
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.referee import Referee
from planar_batting_ros.core.sampling import sample_serve
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState

IMPACT_BAT, IMPACT_WALL, GOAL_PASS, DRAIN, SERVE = (
    "impact_bat", "impact_wall", "goal_pass", "drain", "serve")


@dataclass(frozen=True)
class WorldEvent:
    kind: str  # one of IMPACT_BAT, IMPACT_WALL, GOAL_PASS, DRAIN, SERVE
    time: float  # [s] sim time
    x: float  # contact point, or centre of mass [m]
    y: float
    detail: str


class SimulatedRig:
    """One object, a bat joint and a referee on a seeded sim clock."""

    def __init__(self, config: WorldConfig, seed: int | None = 0, impact_noise: bool = True,
                 physics_period: float = 0.005, shapes: ShapeCatalog | None = None):
        self.config = config
        self.shapes = shapes or ShapeCatalog(density=config.density)
        self.simulator = Simulator(config, self.shapes)
        self.physics_period = physics_period
        self.noise_stddev = config.impulse_noise_stddev if impact_noise else 0.0
        self._serve_rng, self._noise_rng = np.random.default_rng(seed).spawn(2)
        self.joint = JointFollower(config.bat)
        self.referee = Referee(config.goal)
        self.time = 0.0
        self.object: BodyState | None = None
        self.serve_count = 0
        self._next_serve = 0.0
        self.last_motion = BatMotion.hold(self.joint.theta, physics_period)

    @property
    def in_play(self) -> bool:
        return self.object is not None

    def step(self, target_theta: float, target_rate: float = 0.0) -> list[WorldEvent]:
        """Advance one physics period with the joint following the given setpoint."""
        events: list[WorldEvent] = []
        if self.object is None and self.time >= self._next_serve - 1e-9:
            events.append(self._serve())
        motion = self.joint.step(target_theta, target_rate, self.physics_period)
        self.last_motion = motion
        start = self.time
        self.time = start + self.physics_period
        if self.object is None:
            return events
        result = self.simulator.step(self.object, motion, self._noise_rng, self.noise_stddev,
                                     target=self.config.goal.center)
        for i in range(len(result.impacts)):
            on_bat = result.impacts.feature[i] == self.simulator.bat_feature
            name = self.simulator.feature_names[result.impacts.feature[i]]
            events.append(WorldEvent(
                IMPACT_BAT if on_bat else IMPACT_WALL, start + float(result.impacts.time[i]),
                *map(float, result.impacts.point[i]),
                f"feature={name} approach_speed={result.impacts.approach_speed[i]:.4f}"))
        live = self.simulator.in_play(self.object)
        passes = self.referee.update(result.closest_distance, self.object.position, live)[0]
        x, y = map(float, self.object.position[0])
        events.extend(WorldEvent(GOAL_PASS, self.time, x, y, f"delta={d:.2f}")
                      for d in self.referee.deltas[passes])
        if not live[0]:
            events.append(self.remove_object("drain"))
        return events

    def remove_object(self, reason: str = "kidnap") -> WorldEvent | None:
        """Take the object off the table now; the next serve follows after the usual delay.

        To whoever watches only the camera this is a drain: experiments use it to test that an
        estimator finds a re-served object again without being told.
        """
        if self.object is None:
            return None
        x, y = map(float, self.object.position[0])
        self.object = None
        self._next_serve = self.time + self.config.serve.delay_after_drain
        return WorldEvent(DRAIN, self.time, x, y, f"serve={self.serve_count} {reason}")

    def _serve(self) -> WorldEvent:
        self.object = sample_serve(self.simulator, self.config.serve, 1, self.joint.theta,
                                   self._serve_rng)
        self.referee.reset()
        self.serve_count += 1
        x, y = map(float, self.object.position[0])
        return WorldEvent(SERVE, self.time, x, y,
                          f"serve={self.serve_count} shape_id={int(self.object.shape[0])}")
