"""Measured joint states, and the bat's motion between two stamps taken from them."""

from __future__ import annotations

import bisect

import numpy as np

from planar_batting_ros.core.bat import BatMotion


class JointTrack:
    """Recent measured joint states, from which the bat's motion between two stamps is taken.

    Joint states arrive at a higher rate than camera frames and not always before them; the
    track interpolates linearly between samples and extrapolates at constant velocity beyond
    the newest one (or holds the oldest one before the first), so any interval gets a motion.
    """

    def __init__(self, horizon: float = 5.0):
        self.horizon = horizon
        self._t: list[float] = []
        self._theta: list[float] = []
        self._rate: list[float] = []

    def __len__(self) -> int:
        return len(self._t)

    def add(self, stamp: float, theta: float, rate: float) -> bool:
        """Record a sample; returns False (and keeps nothing) for a stale or non-finite one."""
        if not (np.isfinite(stamp) and np.isfinite(theta) and np.isfinite(rate)):
            return False
        if self._t and stamp <= self._t[-1]:
            return False
        self._t.append(float(stamp))
        self._theta.append(float(theta))
        self._rate.append(float(rate))
        while self._t[-1] - self._t[0] > self.horizon and len(self._t) > 2:
            del self._t[0], self._theta[0], self._rate[0]
        return True

    def state_at(self, stamp: float) -> tuple[float, float]:
        """(theta, rate) at ``stamp``; (0, 0) for an empty track."""
        if not self._t:
            return 0.0, 0.0
        if stamp >= self._t[-1]:
            return self._theta[-1] + self._rate[-1] * (stamp - self._t[-1]), self._rate[-1]
        if stamp <= self._t[0]:
            return self._theta[0], self._rate[0]
        # np.interp's formula, bit for bit, found by bisection: np.interp would first copy
        # the lists into arrays, 270 us a motion for the thousand samples of a 5 s horizon at
        # 200 Hz. A node's frames fall inside the track (joint states come faster), as do the
        # information observers' replays of a whole run.
        j = bisect.bisect_right(self._t, stamp) - 1
        span = self._t[j + 1] - self._t[j]
        return (_interpolate(self._theta, j, span, stamp - self._t[j]),
                _interpolate(self._rate, j, span, stamp - self._t[j]))

    def motion(self, start: float, end: float) -> BatMotion:
        """The bat's motion over [start, end] as a cubic Hermite through the two states."""
        theta0, rate0 = self.state_at(start)
        theta1, rate1 = self.state_at(end)
        return BatMotion(theta0, rate0, theta1, rate1, end - start)


def _interpolate(values: list[float], j: int, span: float, offset: float) -> float:
    return (values[j + 1] - values[j]) / span * offset + values[j]


class TracksPerBody:
    """Several bats' tracks as one bat per body: bodies stacked in ``counts`` (a run of
    ``counts[i]`` bodies per track, in order) move with ``tracks[i]``, so one simulator call
    moves sets that each follow a bat of their own (the information look-ahead's candidates)."""

    def __init__(self, tracks, counts):
        self.tracks = list(tracks)
        self.counts = np.asarray(counts, dtype=np.intp)

    def motion(self, start: float, end: float) -> BatMotion:
        motions = [track.motion(start, end) for track in self.tracks]

        def per_body(name):
            return np.repeat([float(getattr(m, name)) for m in motions], self.counts)

        return BatMotion(per_body("theta0"), per_body("rate0"), per_body("theta1"),
                         per_body("rate1"), end - start)

