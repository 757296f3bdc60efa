"""Readings of several cameras gathered by stamp, for one fused filter update each.

In the manner of message_filters' synchronizers, but exact for cameras that image the same
instants: a stamp's set is released once, for every camera, its reading is in, or that camera
has moved past the stamp (a newer reading of it came: each camera's readings arrive in order,
so the missing one is lost), or that camera has gone silent (nothing from it for ``silence``
seconds of the caller's clock, the wall clock in a node). So a camera that stops costs its
information and ``silence`` of latency, never a stall, and a camera that merely lags (its
process starved on a loaded machine, or its readings queued behind a slow update) is waited
for: a deadline on the readings' own clock did not tell the two apart, and with half a frame
period on a loaded machine 105 of 180 frames lost their second camera. Sets are released in
stamp order, each as a list in the fixed camera order (``None`` for a missing reading), so the
fused update does not depend on the order in which the readings arrived. A reading for a stamp
at or before the last one released, or not after its own camera's newest, comes too late: it
is counted, not used. Stamps are integer nanoseconds.

With ``paced``, a set also waits for a *pacing* stream (:meth:`StampSynchronizer.pace`: the
joint states, whose motion the fused update predicts through): it is released only once that
stream has reached its stamp, or gone silent by the same rule as a camera. Without that wait
the update would extrapolate the bat's motion whenever a joint state happened to arrive after
the segments of its instant, so the belief would depend on the arrival order of two topics,
and a replay of a recorded run would not reproduce its beliefs.
"""

from __future__ import annotations

import math

NANOSECONDS = 1_000_000_000
NEVER = -(2 ** 63)


class StampSynchronizer:
    """Gathers the readings of ``count`` cameras by stamp.

    Parameters
    ----------
    count : number of cameras (readings are indexed 0 .. count - 1)
    silence : seconds without a reading after which a camera counts as silent [s]
    paced : whether sets also wait for the pacing stream (:meth:`pace`)
    """

    def __init__(self, count: int, silence: float, paced: bool = False):
        self.count = count
        self.silence = silence
        self.paced = paced
        self.late_count = 0
        self.reset()

    def reset(self) -> None:
        """Forget everything (sim time jumped back)."""
        self._pending: dict[int, list] = {}
        self._released_ns = NEVER
        self._latest = [NEVER] * self.count
        self._heard = [-math.inf] * self.count
        self._paced_ns = NEVER
        self._pace_heard = -math.inf

    def add(self, camera: int, stamp_ns: int, reading, now: float) -> list[tuple[int, list]]:
        """Take camera ``camera``'s reading stamped ``stamp_ns``, received at ``now`` [s];
        return the sets now released, oldest first, as ``(stamp_ns, readings)``."""
        # A stream not heard from yet has been silent since the first reading of any.
        self._heard = [now if heard == -math.inf else heard for heard in self._heard]
        if self._pace_heard == -math.inf:
            self._pace_heard = now
        self._heard[camera] = now
        if stamp_ns <= max(self._released_ns, self._latest[camera]):
            self.late_count += 1
            return []
        self._pending.setdefault(stamp_ns, [None] * self.count)[camera] = reading
        self._latest[camera] = max(self._latest[camera], stamp_ns)
        return self.expire(now)

    def pace(self, stamp_ns: int, now: float) -> list[tuple[int, list]]:
        """The pacing stream reached ``stamp_ns`` at ``now`` [s]; return the sets now
        released, oldest first."""
        self._paced_ns = max(self._paced_ns, stamp_ns)
        self._pace_heard = now
        return self.expire(now)

    def expire(self, now: float) -> list[tuple[int, list]]:
        """The sets that are ready at ``now`` [s], oldest first (call it now and then: a set
        waiting for a camera that went silent is released only by a call after ``silence``)."""
        released = []
        for stamp in sorted(self._pending):
            if not self._ready(stamp, now):
                break
            self._released_ns = stamp
            released.append((stamp, self._pending.pop(stamp)))
        return released

    def _ready(self, stamp_ns: int, now: float) -> bool:
        if (self.paced and self._paced_ns < stamp_ns
                and now - self._pace_heard <= self.silence):
            return False
        return all(reading is not None or latest > stamp_ns or now - heard > self.silence
                   for reading, latest, heard in zip(self._pending[stamp_ns], self._latest,
                                                     self._heard))
