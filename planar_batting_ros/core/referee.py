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
        entered = (closest[:, None] < self.deltas) & ~self.inside & live[:, None]
        end = np.hypot(*(position - self.center).T)
        self.inside = (end[:, None] < self.deltas) & live[:, None]
        self.passes += entered.sum(axis=0)
        return entered
