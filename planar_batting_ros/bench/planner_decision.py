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
strike, per bat). The machine is shared: the figures are for this run on this machine, and
each is also given in units of a baseline measured between the decisions, the filter's
prediction of its set over one camera frame (one ``Simulator.step`` of every particle with the
measured bat), so that runs on a loaded machine compare.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from planar_batting_ros.core.bat import BatMotion
from planar_batting_ros.core.config import WorldConfig, load_world_config
from planar_batting_ros.core.physics import Simulator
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


def summary(label: str, seconds: list[float], unit: float) -> str:
    """One line: median, p95 and max in ms and (in brackets) in units of ``unit`` [s]."""
    s = np.asarray(seconds)
    figures = [np.median(s), np.percentile(s, 95), s.max()]
    in_ms = "  ".join(f"{name} {v * 1e3:7.1f} ms"
                      for name, v in zip(("median", "p95", "max"), figures))
    in_units = " / ".join(f"{v / unit:.0f}" for v in figures)
    return f"{label:<30} n={len(s):3d}  {in_ms}  ({in_units} baselines)"


def prediction_step(simulator: Simulator, particles, seed: int, repeats: int = 5) -> float:
    """The baseline [s]: one camera frame's prediction of the set (module docstring), the
    fastest of ``repeats``."""
    period = 1.0 / simulator.config.cameras[0].rate
    rng = np.random.default_rng(seed)
    times = []
    for _ in range(repeats):
        state = particles.copy()
        started = time.perf_counter()
        simulator.step(state, BatMotion(0.0, 0.3, 0.3 * period, 0.3, period), rng)
        times.append(time.perf_counter() - started)
    return min(times)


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
    strikes, looks, baselines = [], [], []
    for belief, particles, weights, joint, now in states:
        baselines.append(prediction_step(planner.simulator, particles, args.seed))
        started = time.perf_counter()
        planner.plan_strike(planner.strike_bodies(belief, particles, weights), joint, now)
        strikes.append(time.perf_counter() - started)
        started = time.perf_counter()
        planner.plan_information(belief, particles, weights, joint, now)
        looks.append(time.perf_counter() - started)
    print(f"strategy {args.strategy}, {len(states)} states, {args.particles} particles "
          f"({len(states[0][1]) if states else 0} in the set)")
    unit = float(np.median(baselines))
    print(f"baseline: the set's prediction over one camera frame, median {unit * 1e3:.2f} ms")
    print(summary("strike (§V-B)", strikes, unit))
    print(summary("information look-ahead (§V-A)", looks, unit))
    print(summary("all decisions", strikes * 2 + looks, unit))
    return 0


if __name__ == "__main__":
    sys.exit(main())
