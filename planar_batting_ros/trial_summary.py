"""What one trial of the graph did, from its messages: the tally behind ``make run``'s summary.

:class:`TrialTally` is fed plain values (the bring-up's observer node converts the messages):
world events (goal passes per delta from ``GOAL_PASS``'s ``detail`` ``delta=0.10``, drains, bat
and wall impacts, serves), the planner's plans by mode, the true state on ``world/object_state``
and the estimator's beliefs. The estimator's error is the distance between a belief's mean
position and the true centre of mass at the belief's stamp, which is the stamp of the object
state its camera frames imaged (README, Time): matched exactly, by stamp, and only while an
object is in play.
The camera-to-plan latency of a plan decided on a belief is the wall time from the last
camera segment of the belief's stamp leaving its camera to the plan leaving the planner (both
the DDS source timestamps, one machine's clock): what the graph adds between an exposure and
the bat's next instruction. Plans not decided on a belief (HOLD, open-loop sinusoids) have none.
It imports nothing of ROS, so it is tested without a graph.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

ERROR_WINDOW = 10.0  # [s of sim time] rows of the estimator's error table
SEGMENTS_KEPT = 1000  # stamps of camera segments remembered for the latency of later plans
NANOSECONDS = 1_000_000_000


@dataclass
class TrialTally:
    """Counts and samples of one trial, fed as messages arrive."""

    deltas: tuple  # the goal's tolerances [m], from the world file
    goal_passes: Counter = field(default_factory=Counter)  # {delta text '0.10': passes}
    events: Counter = field(default_factory=Counter)  # {kind: count}
    sim_time: float = 0.0  # newest /clock [s]
    truth: dict = field(default_factory=dict)  # {stamp [ns]: (x, y)} while in play
    beliefs: list = field(default_factory=list)  # [(stamp [ns], x, y)] of belief means
    plans: Counter = field(default_factory=Counter)  # {mode name: plans published}
    segments_sent: dict = field(default_factory=dict)  # {stamp [ns]: latest sent [s, wall]}
    plan_latencies: list = field(default_factory=list)  # camera-to-plan [s, wall]

    def on_clock(self, seconds: float) -> None:
        self.sim_time = max(self.sim_time, seconds)

    def on_event(self, kind: str, detail: str) -> None:
        self.events[kind] += 1
        if kind == "goal_pass" and detail.startswith("delta="):
            self.goal_passes[detail.removeprefix("delta=")] += 1

    def on_segment(self, stamp_ns: int, sent: float) -> None:
        """A camera segment stamped ``stamp_ns`` left its camera at ``sent`` [s]."""
        self.segments_sent[stamp_ns] = max(sent, self.segments_sent.get(stamp_ns, -math.inf))
        if len(self.segments_sent) > SEGMENTS_KEPT:
            del self.segments_sent[next(iter(self.segments_sent))]

    def on_plan(self, mode: str, stamp_ns: int | None = None, sent: float | None = None
                ) -> None:
        """A plan of ``mode``, stamped ``stamp_ns`` (its belief's), left the planner at
        ``sent`` [s]."""
        self.plans[mode] += 1
        exposed = self.segments_sent.get(stamp_ns)
        if exposed is not None and sent is not None:
            self.plan_latencies.append(sent - exposed)

    def on_truth(self, stamp_ns: int, x: float, y: float, in_play: bool) -> None:
        if in_play:
            self.truth[stamp_ns] = (x, y)

    def on_belief(self, stamp_ns: int, x: float, y: float) -> None:
        self.beliefs.append((stamp_ns, x, y))

    def errors(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps [s], errors [m]) of the beliefs whose stamp has a true state in play."""
        stamps, errors = [], []
        for stamp, x, y in self.beliefs:
            true = self.truth.get(stamp)
            if true is not None:
                stamps.append(stamp / NANOSECONDS)
                errors.append(math.hypot(x - true[0], y - true[1]))
        return np.asarray(stamps, dtype=float), np.asarray(errors, dtype=float)

    def latest_error(self) -> float | None:
        """The newest belief's error, for the progress line (None until there is one)."""
        for stamp, x, y in reversed(self.beliefs[-20:]):
            true = self.truth.get(stamp)
            if true is not None:
                return math.hypot(x - true[0], y - true[1])
        return None


def error_rows(stamps: np.ndarray, errors: np.ndarray, duration: float,
               window: float = ERROR_WINDOW) -> list[tuple[float, float, int, float, float]]:
    """``(start, end, beliefs, median, p90)`` per ``window`` of sim time (nan when empty)."""
    rows = []
    end_of_trial = max(duration, float(stamps.max()) if stamps.size else 0.0)
    start = 0.0
    while start < end_of_trial - 1e-9:
        end = min(start + window, end_of_trial)
        inside = errors[(stamps >= start) & (stamps < end + (end >= end_of_trial) * 1e-9)]
        if inside.size:
            rows.append((start, end, inside.size, float(np.median(inside)),
                         float(np.percentile(inside, 90))))
        else:
            rows.append((start, end, 0, math.nan, math.nan))
        start = end
    return rows


def summary_lines(tally: TrialTally, duration: float, frames: int | None = None) -> list[str]:
    """The summary's sections: goal passes per delta, events, the estimator's error
    (``frames``: the camera frames the trial had, against which the beliefs are counted)."""
    passes = "  ".join(f"{d:.2f}: {tally.goal_passes.get(f'{d:.2f}', 0)}" for d in tally.deltas)
    lines = [f"goal passes per delta [m]: {passes}",
             f"drains: {tally.events['drain']}   bat impacts: {tally.events['impact_bat']}   "
             f"wall impacts: {tally.events['impact_wall']}   serves: {tally.events['serve']}"]
    if tally.plans:
        modes = ", ".join(f"{mode} {count}" for mode, count in sorted(tally.plans.items()))
        lines.append(f"planner: {sum(tally.plans.values())} plans ({modes})")
    if tally.plan_latencies:
        ms = 1e3 * np.asarray(tally.plan_latencies)
        lines.append(f"camera-to-plan latency: p50 {np.median(ms):.0f} ms, p95 "
                     f"{np.percentile(ms, 95):.0f} ms over {ms.size} plans decided on beliefs")
    stamps, errors = tally.errors()
    of_frames = f" for {frames} camera frames" if frames is not None else ""
    lines.append(f"estimator: {len(tally.beliefs)} beliefs{of_frames}, {errors.size} scored "
                 "against the true state in play; error of the belief's mean position [m]:")
    if not tally.beliefs:
        lines.append("  no belief received")
        return lines
    lines.append("  sim time      beliefs   median      p90")
    for start, end, count, median, p90 in error_rows(stamps, errors, duration):
        figures = f"{median:8.3f} {p90:8.3f}" if count else f"{'-':>8} {'-':>8}"
        lines.append(f"  {start:5.0f}-{end:<5.0f} s {count:8d} {figures}")
    if errors.size:
        lines.append(f"  whole trial   {errors.size:8d} {np.median(errors):8.3f} "
                     f"{np.percentile(errors, 90):8.3f}")
    return lines
