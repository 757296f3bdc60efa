"""Benchmark: the planner's decision times (wall clock) at the filter's real particle sets.

``python -m planar_batting_ros.bench.planner_decision [--strategy B] [--particles 200]
[--states 12] [--seed 0]``

The inputs are real: a seeded headless run (rig, cameras, filter with ``--particles``, the
open-loop bat of Eq. (10) at omega = 0.6) keeps the filter's belief, particles and weights at
``--states`` frames spread over its first minute, each taken while the object is in play. At
each, the planner of ``--strategy`` makes both of its decisions from scratch: the strike of
§V-B (grid, Nelder-Mead polish and, for B, Eq. (12) over its noise samples) and the information
look-ahead of §V-A. Printed: median, 95th percentile and maximum of each, and of a closed-loop
decision as the cycle makes them (one look-ahead and one strike, plus one re-plan of the
strike, per bat). The machine is shared: the figures are for this run on this machine. Each is
the decision's wall time, and in brackets its CPU time (the process's, all threads), which
waiting for a loaded machine's cores does not inflate, so that runs on a loaded machine
compare.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from planar_batting_ros.core.config import WorldConfig, load_world_config
from planar_batting_ros.experiments.batting import estimator_for
from planar_batting_ros.experiments.lockstep import run_lockstep, sinusoid
from planar_batting_ros.planning.planner import Planner


def collect_states(world: WorldConfig, particles: int, count: int, seed: int):
    """``count`` (belief, particles, weights, joint state, time) from a seeded run."""
    kept = []
    period = 60.0 / count

    def on_frame(frame, pf):
        if frame.belief is None or frame.truth is None or frame.time < 1.0:
            return
        if len(kept) < count and frame.time >= period * (len(kept) + 0.5):
            kept.append((frame.belief, pf.particles.copy(), pf.weights.copy(),
                         frame.time))

    run = run_lockstep(world, estimator_for(world, particles), 62.0, seed,
                       command=sinusoid(math.pi / 6, 0.6), on_frame=on_frame)
    history = run.bat_history
    return [(b, p, w, history.state_at(t), t) for b, p, w, t in kept]


def summary(label: str, wall: list[float], cpu: list[float]) -> str:
    """One line: median, p95 and max of the wall times [s], and (in brackets) of the CPU
    times [s], in ms."""
    def figures(seconds):
        s = np.asarray(seconds) * 1e3
        return np.median(s), np.percentile(s, 95), s.max()

    in_ms = "  ".join(f"{name} {v:7.1f} ms"
                      for name, v in zip(("median", "p95", "max"), figures(wall)))
    in_cpu = " / ".join(f"{v:.0f}" for v in figures(cpu))
    return f"{label:<30} n={len(wall):3d}  {in_ms}  (CPU {in_cpu} ms)"


def timed(call):
    """(wall, CPU) seconds of ``call()``; the CPU time is the process's, all threads."""
    wall, cpu = time.perf_counter(), time.process_time()
    call()
    return time.perf_counter() - wall, time.process_time() - cpu


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--strategy", default="B")
    parser.add_argument("--particles", type=int, default=200)
    parser.add_argument("--states", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--world", default=None)
    args = parser.parse_args(argv)
    world = load_world_config(args.world)
    states = collect_states(world, args.particles, args.states, args.seed)
    planner = Planner(args.strategy, world, estimator_for(world, args.particles),
                      rng=np.random.default_rng(args.seed))
    strikes, looks = [], []
    for belief, particles, weights, joint, now in states:
        strikes.append(timed(lambda: planner.plan_strike(
            planner.strike_bodies(belief, particles, weights), joint, now)))
        looks.append(timed(lambda: planner.plan_information(belief, particles, weights, joint,
                                                            now)))
    print(f"strategy {args.strategy}, {len(states)} states, {args.particles} particles "
          f"({len(states[0][1]) if states else 0} in the set)")
    for label, times in (("strike (§V-B)", strikes), ("information look-ahead (§V-A)", looks),
                         ("all decisions", strikes * 2 + looks)):
        print(summary(label, [w for w, _ in times], [c for _, c in times]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
