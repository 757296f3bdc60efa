"""Benchmark: particle-updates per second of one particle-filter step.

``python -m planar_batting_ros.bench.filter_step [--counts 200 2000 20000] [--repeats 15]``

The inputs are real: for each particle count a seeded headless run (rig, cameras, filter) goes
for ``--warmup`` sim seconds, so the set is what the filter holds mid-serve; then the next
update (prediction over one 20 ms frame with the measured bat, likelihood of every camera's
reading of the frame, summaries, resampling when due) is timed ``--repeats`` times from that
same state (median reported), back to back and again "paced", each repeat after the idle time
the node has between two camera frames (the kernels' threads fall asleep then, and their waking
costs). With the default 3 s that state is just after a bat impact, the expensive case; the
run's own updates (flight, impacts, the first frames' draws) are reported too, as their median,
95th percentile and maximum. The floor is what any update of that set must do: the prediction,
and one weighing of every particle by every camera's reading, nothing else. The baseline is a
straightforward per-particle Python loop over the same work on the same particles (the
simulator, the projection and the likelihood called with one particle at a time), timed on a
subset and reported per particle. Figures are ratios measured in the same run, since the
machine is shared.
"""

from __future__ import annotations

import argparse
import copy
import sys
import time

import numpy as np

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import EstimatorConfig
from planar_batting_ros.core.warm_up import compile_kernels
from planar_batting_ros.experiments.lockstep import run_lockstep

# [s] idle before each paced repeat: what the node has between two frames at 50 Hz, less the
# update. The kernels' threads sleep then, and waking them costs (core/parallel_rows.py).
PACED_IDLE = 0.012


def _median_seconds(function, repeats: int, idle: float = 0.0, setup=None) -> float:
    """Median time of ``function()`` over ``repeats`` calls, each after ``idle`` seconds of
    sleep and ``setup()``, which are not timed."""
    times = []
    for _ in range(repeats):
        time.sleep(idle)
        if setup is not None:
            setup()
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def measure(count: int, warmup: float, repeats: int, loop_subset: int, seed: int = 0) -> dict:
    compile_kernels()  # compiling is not filtering
    world = WorldConfig()
    run = run_lockstep(world, EstimatorConfig(particle_count=count, random_seed=seed), warmup,
                       seed)
    pf, track = run.estimator, run.track
    readings = run.frames[-1].readings
    # The filter's whole state (the move step's window, impact times and last search too:
    # assigning ``particles`` would start the set's past afresh, and the move would weigh
    # nothing).
    saved = (pf.particles.copy(), pf.log_weights.copy(), pf.time,
             copy.deepcopy((pf._recovery, pf._track, pf.frames, pf._window, pf._flying_since,
                            pf._searched_at)))
    stamp = pf.time + 1.0 / world.cameras[0].rate

    def restore():
        pf._particles, pf.log_weights, pf.time = saved[0].copy(), saved[1].copy(), saved[2]
        (pf._recovery, pf._track, pf.frames, pf._window, pf._flying_since,
         pf._searched_at) = copy.deepcopy(saved[3])

    def vectorized():
        pf.update(readings, stamp, track)

    def lightest():
        """What any update of this set does at the least: the prediction, and one weighing of
        every particle by every camera (no tempering, resampling, move or summary)."""
        pf._predict(stamp, track)
        for k, reading in enumerate(readings):
            pf._log_likelihood(k, reading)

    vector_seconds = _median_seconds(vectorized, repeats, setup=restore)
    paced_seconds = _median_seconds(vectorized, repeats, PACED_IDLE, restore)
    floor_seconds = _median_seconds(lightest, repeats, setup=restore)

    motion = track.motion(saved[2], stamp)
    # The set holds count // 7 pose hypotheses of seven shapes: rates are per particle held.
    count = len(saved[0])
    subset = min(loop_subset, count)

    # The particles are split up, and each repeat's copies made, before the clock starts: the
    # vectorized update does not gather them either, and its own restore is not timed.
    singles = [saved[0].take([i]) for i in range(subset)]
    copies = []

    def fresh_copies():
        copies[:] = [single.copy() for single in singles]

    def per_particle():
        for one in copies:
            pf.simulator.step(one, motion, pf.rng, pf.config.process_noise_stddev)
            for camera, reading, iterations in zip(pf.cameras, readings,
                                                   pf.projection_iterations):
                u_low, u_high, in_front = camera_model.project(pf.shapes, one, camera,
                                                               iterations)
                camera_model.log_likelihood(reading, u_low, u_high, in_front, camera,
                                            pf.config.likelihood_floor)

    loop_seconds = _median_seconds(per_particle, max(1, repeats // 5),
                                   setup=fresh_copies) / subset * count
    restore()
    # Every update of the run: flight, impacts, the first frames' draws, resampling.
    updates = np.array([frame.update_seconds for frame in run.frames])
    return {"count": count, "vectorized_s": vector_seconds, "paced_s": paced_seconds,
            "floor_s": floor_seconds, "floor_rate": count / floor_seconds,
            "loop_s": loop_seconds,
            "rate": count / vector_seconds, "loop_rate": count / loop_seconds,
            "speedup": loop_seconds / vector_seconds, "run_p50_s": float(np.median(updates)),
            "run_p95_s": float(np.percentile(updates, 95)), "run_max_s": float(updates.max())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m planar_batting_ros.bench.filter_step",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[200, 2000, 20000])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--warmup", type=float, default=3.0,
                        help="sim seconds of filtering before the timed step (default 3)")
    parser.add_argument("--loop-subset", type=int, default=200,
                        help="particles the per-particle loop is timed on (default 200)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if min(args.counts) < 10 or args.repeats < 1 or args.warmup <= 0:
        parser.error("--counts >= 10, --repeats >= 1 and --warmup > 0 are required")
    print(f"{'particles':>10} {'step [ms]':>10} {'paced':>6} {'updates/s':>12} "
          f"{'floor [ms]':>11} {'floor /s':>10} {'loop updates/s':>15} "
          f"{'speed-up':>9} {'run p50 [ms]':>13} {'p50 speed-up':>13} {'run p95':>8} "
          f"{'run max':>8}")
    for count in args.counts:
        r = measure(count, args.warmup, args.repeats, args.loop_subset)
        print(f"{r['count']:>10} {1e3 * r['vectorized_s']:>10.2f} "
              f"{1e3 * r['paced_s']:>6.2f} {r['rate']:>12,.0f} "
              f"{1e3 * r['floor_s']:>11.2f} {r['floor_rate']:>10.2e} "
              f"{r['loop_rate']:>15,.0f} {r['speedup']:>8.0f}x {1e3 * r['run_p50_s']:>13.2f} "
              f"{r['loop_s'] / r['run_p50_s']:>12.0f}x {1e3 * r['run_p95_s']:>8.2f} "
              f"{1e3 * r['run_max_s']:>8.2f}", flush=True)
    print(f"(step: median of {args.repeats} repeats of the update after {args.warmup:g} s of "
          f"filtering, just after a bat impact, back to back; paced: the same with "
          f"{1e3 * PACED_IDLE:g} ms idle before each, as between the camera's frames; floor: "
          f"the prediction and one weighing by every camera alone, what any update does; run: "
          f"every update of those {args.warmup:g} s; loop timed on {args.loop_subset} particles)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
