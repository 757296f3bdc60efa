"""Throughput of :meth:`Simulator.step` against a per-body Python loop over the same physics.

``python -m planar_batting_ros.bench.world_step [--seed S] [--sizes 1 1000 20000]``

Inputs are realistic and seeded: N bodies served from the world's serve distribution (all seven
shapes), a sinusoidal bat ``theta = pi/6 sin(0.6 t)``, impact noise on, and 2 s of settling
(20 ms steps) before anything is timed, so that bodies are on, under and against the bat and
the walls. Each configuration is then timed for ``--measure`` seconds of simulated time at two
step lengths: 5 ms (the world's rate) and 20 ms (the filter's camera period).

The baseline is "a straightforward per-body loop": for each body, the same simulator called with
N = 1. It is timed on a subset of the same settled bodies (``--loop-bodies``) over the same
steps, and its cost per body-step extrapolated to N; the ratio is vectorized body-steps per
second over looped body-steps per second.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from planar_batting_ros.core.bat import BatMotion
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.core.warm_up import compile_kernels

AMPLITUDE = np.pi / 6  # [rad]
OMEGA = 0.6  # [rad/s]


@dataclass
class Row:
    bodies: int
    step: float  # [s]
    vector_rate: float  # body-steps per second of Simulator.step on all N at once
    loop_rate: float  # body-steps per second of the per-body loop (measured on a subset)
    loop_bodies: int  # size of that subset

    @property
    def ratio(self) -> float:
        return self.vector_rate / self.loop_rate


def sinusoid(t: float, step: float) -> BatMotion:
    """The bat over ``[t, t + step]`` (exact endpoints and rates of the sinusoid)."""
    a, w = AMPLITUDE, OMEGA
    return BatMotion(a * np.sin(w * t), a * w * np.cos(w * t), a * np.sin(w * (t + step)),
                     a * w * np.cos(w * (t + step)), step)


def served(config: WorldConfig, shapes: ShapeCatalog, count: int,
           rng: np.random.Generator) -> BodyState:
    """``count`` bodies drawn from the world's serve distribution."""
    s = config.serve
    return BodyState.from_arrays(
        rng.uniform(*s.x_range, count), rng.uniform(*s.y_range, count),
        rng.uniform(0, 2 * np.pi, count), rng.uniform(-s.speed_range, s.speed_range, count),
        rng.uniform(-s.speed_range, s.speed_range, count),
        rng.uniform(-s.spin_range, s.spin_range, count), rng.integers(0, len(shapes), count))


def settled(sim: Simulator, count: int, settle: float, rng: np.random.Generator):
    """Served bodies after ``settle`` seconds under the sinusoidal bat; returns (state, time)."""
    state = served(sim.config, sim.shapes, count, rng)
    t, step = 0.0, 0.02
    for _ in range(int(round(settle / step))):
        sim.step(state, sinusoid(t, step), rng)
        t += step
    return state, t


def time_vectorized(sim, state, t0, step, steps, rng) -> float:
    """Body-steps per second of ``Simulator.step`` on the whole state."""
    start = time.perf_counter()
    t = t0
    for _ in range(steps):
        sim.step(state, sinusoid(t, step), rng)
        t += step
    return len(state) * steps / (time.perf_counter() - start)


def time_loop(sim, state, t0, step, steps, rng) -> float:
    """Body-steps per second of the per-body loop: the same simulator called with N = 1."""
    bodies = [state.take([i]) for i in range(len(state))]
    start = time.perf_counter()
    t = t0
    for _ in range(steps):
        bat = sinusoid(t, step)
        for body in bodies:
            sim.step(body, bat, rng)
        t += step
    return len(bodies) * steps / (time.perf_counter() - start)


def run(sizes=(1, 1_000, 20_000), step_lengths=(0.005, 0.02), seed: int = 0,
        settle: float = 2.0, measure: float = 0.5, loop_bodies: int = 200) -> list[Row]:
    """Time every (N, step) configuration; returns one :class:`Row` each."""
    compile_kernels()  # compiling is not stepping
    config = WorldConfig()
    sim = Simulator(config, ShapeCatalog(density=config.density))
    rows = []
    for count in sizes:
        rng = np.random.default_rng(seed)
        base, t0 = settled(sim, count, settle, rng)
        for step in step_lengths:
            steps = max(1, int(round(measure / step)))
            vector = time_vectorized(sim, base.copy(), t0, step, steps, np.random.default_rng(1))
            subset = base.take(np.arange(min(count, loop_bodies)))
            loop = time_loop(sim, subset, t0, step, steps, np.random.default_rng(1))
            rows.append(Row(count, step, vector, loop, len(subset)))
    return rows


def format_table(rows: list[Row]) -> str:
    lines = [f"{'N':>7} {'step':>6} {'vectorized':>14} {'per-body loop':>14} {'ratio':>7}",
             f"{'':>7} {'[ms]':>6} {'[body-steps/s]':>14} {'[body-steps/s]':>14} {'':>7}"]
    for r in rows:
        lines.append(f"{r.bodies:>7} {1e3 * r.step:>6.0f} {r.vector_rate:>14.3g} "
                     f"{r.loop_rate:>14.3g} {r.ratio:>7.1f}")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 1_000, 20_000])
    parser.add_argument("--settle", type=float, default=2.0, help="settling time [s]")
    parser.add_argument("--measure", type=float, default=0.5, help="timed sim time [s]")
    parser.add_argument("--loop-bodies", type=int, default=200,
                        help="bodies the per-body loop is timed on (then extrapolated)")
    args = parser.parse_args(argv)
    rows = run(tuple(args.sizes), seed=args.seed, settle=args.settle, measure=args.measure,
               loop_bodies=args.loop_bodies)
    print(f"Simulator.step, served bodies, bat pi/6 sin({OMEGA} t), {args.settle:g} s settled, "
          f"{args.measure:g} s timed, seed {args.seed}; the loop calls the same simulator with "
          f"N = 1 on up to {args.loop_bodies} of the bodies, rate extrapolated per body-step.")
    print(format_table(rows))


if __name__ == "__main__":
    main()
