"""The referee: goal passes per delta, counted from the closest approach within each step.

A pass at tolerance delta is an *entry* into the delta-disk about the goal's centre: the centre of
mass comes within delta during a step (the exact closest approach of the step's flight, from
:meth:`Simulator.step` with ``target=goal``) while it was outside at the step's start. One entry
counts once however long the body stays inside. Vectorized over N bodies (the world's object,
or the planner's rollouts) and D tolerances.
"""

from __future__ import annotations

import numpy as np

from planar_batting_ros.core.config import GoalConfig


class Referee:
    def __init__(self, goal: GoalConfig, count: int = 1):
        self.center = np.asarray(goal.center, dtype=float)
        self.deltas = np.asarray(goal.deltas, dtype=float)
        self.inside = np.zeros((count, len(self.deltas)), dtype=bool)
        self.passes = np.zeros(len(self.deltas), dtype=np.int64)

    def reset(self, index=slice(None)) -> None:
        """Forget where bodies ``index`` were (a new serve starts outside every disk)."""
        self.inside[index] = False

    def update(self, closest: np.ndarray, position: np.ndarray, live: np.ndarray) -> np.ndarray:
        """Score one step.

        Parameters
        ----------
        closest : (N,) closest approach of each centre of mass to the goal in the step [m]
        position : (N, 2) centres of mass at the step's end [m]
        live : (N,) bool, bodies still on the table

        Returns
        -------
        (N, D) bool: a new pass of body i at tolerance j in this step.
        """
        if len(closest) == 1:
            return self._update_one(float(closest[0]), position[0], bool(live[0]))
        entered = (closest[:, None] < self.deltas) & ~self.inside & live[:, None]
        end = np.hypot(*(position - self.center).T)
        self.inside = (end[:, None] < self.deltas) & live[:, None]
        self.passes += entered.sum(axis=0)
        return entered

    def _update_one(self, closest: float, position: np.ndarray, live: bool) -> np.ndarray:
        # The world's one object, every physics step: numpy's passes over arrays of one cost
        # 25 us a step, as much as the object's flight.
        end = float(np.hypot(position[0] - self.center[0], position[1] - self.center[1]))
        deltas = self.deltas.tolist()
        entered = [live and closest < d and not was
                   for d, was in zip(deltas, self.inside[0].tolist())]
        self.inside = np.array([[live and end < d for d in deltas]])
        self.passes += entered
        return np.array([entered])
