"""The state of N rigid bodies on the table as a structure of arrays.

One body is the world's object; N bodies are the filter's particles or the planner's rollouts.
The 7-D state of the paper (x, y, phi, xdot, ydot, phidot, d) maps to ``position`` (N, 2) [m],
``angle`` (N,) [rad], ``velocity`` (N, 2) [m/s], ``angular_velocity`` (N,) [rad/s] and ``shape``
(N,) shape ids. ``angle`` is the rotation of the body frame (centre of mass at the origin, see
:mod:`planar_batting_ros.core.shapes`) and is kept unwrapped by flight; wrap it where a reader
needs it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class BodyState:
    position: np.ndarray
    angle: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    shape: np.ndarray

    @classmethod
    def from_arrays(cls, x, y, angle, vx, vy, angular_velocity, shape) -> BodyState:
        """Bodies from per-coordinate values (scalars broadcast)."""
        x, y, angle, vx, vy, w, shape = np.broadcast_arrays(
            *(np.atleast_1d(np.asarray(v)) for v in (x, y, angle, vx, vy, angular_velocity,
                                                      shape)))
        return cls(np.stack([x, y], axis=1).astype(float), angle.astype(float),
                   np.stack([vx, vy], axis=1).astype(float), w.astype(float),
                   shape.astype(np.intp))

    def __len__(self) -> int:
        return len(self.angle)

    @classmethod
    def concatenate(cls, parts: list[BodyState]) -> BodyState:
        """The bodies of ``parts``, in order, as one state (new arrays)."""
        return cls(*(np.concatenate(arrays) for arrays in zip(*(p._arrays() for p in parts))))

    def split(self, counts) -> list[BodyState]:
        """The inverse of :meth:`concatenate`: consecutive states of ``counts`` bodies."""
        edges = np.cumsum([0, *counts])
        return [self.take(np.arange(a, b)) for a, b in zip(edges[:-1], edges[1:])]

    def copy(self) -> BodyState:
        return BodyState(self.position.copy(), self.angle.copy(), self.velocity.copy(),
                         self.angular_velocity.copy(), self.shape.copy())

    def take(self, index) -> BodyState:
        """A new state of the bodies ``index`` (an index array or boolean mask)."""
        index = _indices(index)
        return BodyState(*(np.take(array, index, axis=0) for array in self._arrays()))

    def put(self, index, other: BodyState) -> None:
        """Overwrite the bodies ``index`` with ``other``'s, in place."""
        index = _indices(index)
        for array, values in zip(self._arrays(), other._arrays()):
            _put_rows(array, index, values)

    def _arrays(self):
        return self.position, self.angle, self.velocity, self.angular_velocity, self.shape

    def as_matrix(self) -> np.ndarray:
        """(N, 7) rows (x, y, phi, vx, vy, omega, shape) in the paper's order."""
        return np.column_stack([self.position, self.angle, self.velocity,
                                self.angular_velocity, self.shape])

    @classmethod
    def from_matrix(cls, rows: np.ndarray) -> BodyState:
        rows = np.atleast_2d(rows)
        return cls.from_arrays(*rows.T[:6], rows[:, 6].round().astype(np.intp))


# Rows of the (N, 2) arrays are gathered with np.take and scattered through a complex view (one
# element a row): numpy's fancy indexing of 2-D arrays took 6-16 times as long on this machine,
# 0.45 ms to gather 20,000 positions, which a resampling and the contact search do every frame.

def _indices(index) -> np.ndarray:
    """An index array or boolean mask as row indices (np.take reads a mask as 0s and 1s)."""
    index = np.asarray(index)
    return np.flatnonzero(index) if index.dtype == bool else index


def _put_rows(array: np.ndarray, index: np.ndarray, values: np.ndarray) -> None:
    if array.ndim == 2 and array.shape[1] == 2 and array.dtype == np.float64 and (
            array.flags.c_contiguous):
        array.view(np.complex128)[:, 0][index] = np.ascontiguousarray(
            values, dtype=np.float64).view(np.complex128)[:, 0]
    else:
        array[index] = values
