"""``planar-batting experiment``: the paper's Table I, headless (§VI-D).

    planar-batting experiment [--strategies all] [--trials 10] [--duration 200] [--seed 0]
        [--world FILE] [--particles 200] [--amplitude pi/6] [--workers 2]
        [--scheduler ADDRESS] [--out DIR] [--no-plot]

Each trial is one seeded run of the lockstep twin of the node graph (:func:`run_trial`): the rig
(``world_sim``), the camera, the particle filter (``estimator``, closed-loop strategies only),
the :class:`Planner` (``planner``) and the :class:`BatController` (``bat_controller``), called
in the graph's order on one sim clock: the physics at 200 Hz, with the controller's setpoint for
each period; the camera and the filter at the camera's rate, each belief then handed to the
planner. Trial ``i`` of every strategy runs on the same serves (common random numbers): the
world's seed depends on ``(seed, i)`` alone, and its serves and impact noise are separate
streams (strategy A switches the noise off without changing the serves).

Trials go through an executor: local processes (``--workers``, default 2) with a progress bar on
stderr, or a Dask distributed cluster (``--scheduler ADDRESS``). Outputs in ``--out``:

- ``table1.md``: Table I's layout (rows A-J, columns delta = 0.07 ... 0.15), sums over trials,
  then per-delta means with 95 % confidence intervals (Student t over trials), then ours
  beside the paper's and the paper's orderings tested on paired trials
  (:mod:`planar_batting_ros.experiments.paper_comparison`);
- ``trials.csv``: one row per trial (strategy, trial, seed, serves, counts per delta, wall time,
  decision times);
- ``table1.png``: counts against delta per strategy, beside the paper's numbers (unless
  ``--no-plot``).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from planar_batting_ros.core.config import WorldConfig, load_world_config
from planar_batting_ros.core.estimator import EstimatorConfig, ParticleFilter
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.rig import GOAL_PASS, IMPACT_BAT, IMPACT_WALL, SimulatedRig
from planar_batting_ros.core.warm_up import compile_kernels
from planar_batting_ros.errors import ConfigError, exit_with
from planar_batting_ros.planning.planner import Planner, PlannerConfig
from planar_batting_ros.planning.readings import camera_readings, fold_in
from planar_batting_ros.planning.strategies import (
    CAPTION_AMPLITUDE,
    PAPER_AMPLITUDE,
    STRATEGIES,
    parse_strategies,
)

PHYSICS_PERIOD = 0.005  # [s], world_sim's

# Table I of the paper: passes at delta = 0.07 ... 0.15, sums over 10 trials of 200 s.
PAPER_TABLE_I = {
    "A": (19, 22, 26, 33, 39, 44, 50, 55, 58),
    "B": (11, 15, 21, 25, 29, 32, 37, 45, 50),
    "C": (10, 11, 14, 18, 21, 25, 30, 32, 35),
    "D": (4, 5, 5, 10, 10, 13, 15, 18, 23),
    "E": (8, 12, 16, 16, 16, 18, 18, 20, 22),
    "F": (6, 6, 6, 8, 8, 10, 11, 11, 12),
    "G": (5, 5, 7, 7, 7, 11, 13, 14, 14),
    "H": (4, 5, 6, 7, 10, 13, 14, 15, 15),
    "I": (3, 4, 6, 9, 9, 13, 14, 18, 19),
    "J": (0, 0, 0, 0, 0, 1, 1, 1, 1),
}


@dataclass(frozen=True)
class TrialSpec:
    """One trial: everything a worker process needs (picklable)."""

    strategy: str
    trial: int
    seed: int
    duration: float
    world: WorldConfig
    particles: int
    planner: PlannerConfig


@dataclass
class TrialResult:
    strategy: str
    trial: int
    seed: int
    passes: tuple[int, ...]  # per delta of the world's goal
    serves: int
    goal_events: int  # GOAL_PASS events of the rig (equals sum(passes))
    wall_seconds: float
    decision_times: list[float] = field(default_factory=list)  # [s]
    impacts: int = 0  # bat and wall impacts of the world (a fingerprint of the trajectory)
    first_serve: tuple[float, float] = (math.nan, math.nan)  # where the first object appeared


def estimator_for(world: WorldConfig, particles: int) -> EstimatorConfig:
    """The filter of the experiment: the defaults, ``particles`` of them, the world's impact
    noise as process noise (the likelihood takes each camera's noise from the world)."""
    return EstimatorConfig(particle_count=particles,
                           process_noise_stddev=world.impulse_noise_stddev).validate()


def trial_seeds(seed: int, trial: int):
    """(world, camera, filter, planner) seeds of trial ``trial``: the world's depends on
    ``(seed, trial)`` alone, so every strategy gets the same serves."""
    return np.random.SeedSequence([seed, trial]).spawn(4)


def _controller(bat_config):
    from planar_batting_ros.planning.controller import BatController
    return BatController(bat_config)


def run_trial(spec: TrialSpec, controller_factory=None) -> TrialResult:
    """One trial of one strategy, in lockstep (module docstring)."""
    # Compiled (or loaded from numba's cache) before the clock starts: in a checkout without
    # the cache, each worker's first trial compiled the kernels inside its first decisions,
    # which the trials file then showed as decisions of 100 s.
    compile_kernels()
    started = time.perf_counter()
    world = spec.world
    world_seed, camera_seed, filter_seed, planner_seed = trial_seeds(spec.seed, spec.trial)
    strategy = STRATEGIES[spec.strategy]
    rig = SimulatedRig(world, seed=world_seed, impact_noise=strategy.world_noise,
                       physics_period=PHYSICS_PERIOD)
    camera_rngs = [np.random.default_rng(s) for s in camera_seed.spawn(len(world.cameras))]
    estimator = estimator_for(world, spec.particles)
    planner = Planner(strategy, world, estimator, spec.planner,
                      np.random.default_rng(planner_seed), rig.simulator)
    pf = None
    if planner.needs_filter:
        pf = ParticleFilter(estimator, world, rig.simulator, np.random.default_rng(filter_seed))
    controller = (controller_factory or _controller)(world.bat)
    track = JointTrack()
    per_frame = max(1, round(1.0 / (world.cameras[0].rate * PHYSICS_PERIOD)))
    plan = planner.decide(None, None, None, (rig.joint.theta, rig.joint.rate), rig.time)
    controller.set_plan(plan, rig.time, rig.joint.theta, rig.joint.rate)
    goal_events = impacts = 0
    first_serve = (math.nan, math.nan)
    for k in range(round(spec.duration / PHYSICS_PERIOD)):
        setpoint = controller.command(rig.time, rig.joint.theta, rig.joint.rate)
        events = rig.step(*setpoint)
        goal_events += sum(e.kind == GOAL_PASS for e in events)
        impacts += sum(e.kind in (IMPACT_BAT, IMPACT_WALL) for e in events)
        if rig.serve_count == 1 and not math.isfinite(first_serve[0]):
            first_serve = tuple(float(v) for v in rig.object.position[0])
        track.add(rig.time, rig.joint.theta, rig.joint.rate)
        if pf is None or (k + 1) % per_frame:
            continue
        readings = camera_readings(rig.shapes, rig.object, world, camera_rngs)
        belief = fold_in(pf, readings, rig.time, track)
        if belief is None:
            continue
        new = planner.decide(belief, pf.particles, pf.weights, (rig.joint.theta, rig.joint.rate),
                             rig.time)
        if new is not plan:
            plan = new
            controller.set_plan(plan, rig.time, rig.joint.theta, rig.joint.rate)
    passes = tuple(int(p) for p in rig.referee.passes)
    return TrialResult(spec.strategy, spec.trial, spec.seed, passes, rig.serve_count,
                       goal_events, time.perf_counter() - started, list(planner.decision_times),
                       impacts, first_serve)


# -- executors --------------------------------------------------------------------------------

class Progress:
    """A one-line progress bar on stderr: trials done, elapsed and remaining wall time."""

    def __init__(self, total: int, stream=None, width: int = 30):
        self.total, self.done, self.width = total, 0, width
        self.stream = stream if stream is not None else sys.stderr
        self.started = time.perf_counter()
        self._draw()

    def advance(self, label: str = "") -> None:
        self.done += 1
        self._draw(label)

    def _draw(self, label: str = "") -> None:
        elapsed = time.perf_counter() - self.started
        filled = round(self.width * self.done / max(self.total, 1))
        left = elapsed / self.done * (self.total - self.done) if self.done else math.nan
        eta = f" ~{left:4.0f}s left" if math.isfinite(left) else ""
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] "
                          f"{self.done}/{self.total} trials {elapsed:5.0f}s{eta} {label:<8}")
        if self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def run_local(specs: list[TrialSpec], workers: int, progress: Progress | None = None,
              deadline: float = math.inf, on_result=None) -> list[TrialResult]:
    """The trials in ``workers`` local processes (1: in this process). No trial starts after
    ``deadline`` seconds of wall time (those running finish). ``on_result(result)`` sees each
    result as it comes (the command line appends it to ``trials.partial.csv``)."""
    results = []
    started = time.perf_counter()

    def report(result: TrialResult) -> None:
        results.append(result)
        if on_result:
            on_result(result)
        if progress:
            progress.advance(f"{result.strategy}{result.trial}")

    if workers <= 1:
        _run_serial(specs, started, deadline, report)
        return results
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_trial, spec) for spec in specs]
        for future in as_completed(futures):
            if future.cancelled():
                continue
            report(future.result())
            if time.perf_counter() - started > deadline:
                for other in futures:
                    other.cancel()
    return results


def _run_serial(specs, started: float, deadline: float, report) -> None:
    for spec in specs:
        if time.perf_counter() - started > deadline:
            return
        report(run_trial(spec))


def run_dask(specs: list[TrialSpec], scheduler: str, progress: Progress | None = None
             ) -> list[TrialResult]:
    """The trials on the Dask distributed cluster whose scheduler is at ``scheduler``."""
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as error:
        raise ConfigError(f"--scheduler needs dask.distributed: {error}") from None
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError, ValueError) as error:
        raise ConfigError(f"cannot reach the Dask scheduler at {scheduler}: {error}") from None
    try:
        futures = client.map(run_trial, specs, pure=False)
        labels = {f.key: f"{s.strategy}{s.trial}" for f, s in zip(futures, specs)}
        results = []
        for future in dask_completed(futures):
            results.append(future.result())
            if progress:
                progress.advance(labels[future.key])
        return results
    finally:
        client.close()


def make_specs(strategies, trials: int, duration: float, seed: int, world: WorldConfig,
               particles: int, planner: PlannerConfig) -> list[TrialSpec]:
    """Round by round (trial 0 of every strategy, then trial 1, ...), closed loop first within
    a round (the long ones), so that a run cut short by ``--deadline`` still holds whole
    rounds: every strategy on the same serves."""
    specs = [TrialSpec(s.name, i, seed, duration, world, particles, planner)
             for s in strategies for i in range(trials)]
    return sorted(specs, key=lambda s: (s.trial, not STRATEGIES[s.strategy].closed_loop,
                                        s.strategy))


def whole_rounds(results: list[TrialResult], strategies) -> list[TrialResult]:
    """The results of the trials that every strategy completed (common random numbers)."""
    names = {s.name for s in strategies}
    done: dict[int, set] = {}
    for r in results:
        done.setdefault(r.trial, set()).add(r.strategy)
    complete = {t for t, got in done.items() if got >= names}
    return [r for r in results if r.trial in complete]


def run_experiment(specs: list[TrialSpec], workers: int = 2, scheduler: str | None = None,
                   progress: Progress | None = None, deadline: float = math.inf,
                   on_result=None) -> list[TrialResult]:
    """Every trial through the chosen executor; results sorted by (strategy, trial)."""
    if scheduler:
        results = run_dask(specs, scheduler, progress)
    else:
        results = run_local(specs, workers, progress, deadline, on_result)
    return sorted(results, key=lambda r: (r.strategy, r.trial))


# -- tables -----------------------------------------------------------------------------------

def counts_by_strategy(results: list[TrialResult]) -> dict[str, np.ndarray]:
    """Strategy -> (trials, D) pass counts, in Table I's order."""
    out: dict[str, list] = {}
    for r in results:
        out.setdefault(r.strategy, []).append(r.passes)
    return {s: np.array(out[s], dtype=int) for s in STRATEGIES if s in out}


def confidence_interval(counts: np.ndarray, level: float = 0.95):
    """Per-delta mean over trials and the half-width of its Student-t interval; (D,) each."""
    from scipy.stats import t as student
    n = len(counts)
    mean = counts.mean(axis=0)
    if n < 2:
        return mean, np.full(mean.shape, np.nan)
    half = student.ppf(0.5 + level / 2, n - 1) * counts.std(axis=0, ddof=1) / math.sqrt(n)
    return mean, half


def markdown_table(results: list[TrialResult], deltas, caption: str = "") -> str:
    """Table I's layout (sums over trials), then the per-delta means with 95 % intervals."""
    by = counts_by_strategy(results)
    columns = "| strategy | " + " | ".join(f"{d:.2f}" for d in deltas) + " |"
    head = columns + " trials |"
    rule = "|---" * (len(deltas) + 2) + "|"
    lines = [caption, "", head, rule] if caption else [head, rule]
    for name, counts in by.items():
        sums = counts.sum(axis=0)
        label = f"{name}. {STRATEGIES[name].description}"
        lines.append(f"| {label} | " + " | ".join(str(int(v)) for v in sums)
                     + f" | {len(counts)} |")
    lines += ["", "Per-trial mean, with 95 % confidence interval (Student t over trials):", "",
              columns, "|---" * (len(deltas) + 1) + "|"]
    for name, counts in by.items():
        mean, half = confidence_interval(counts)
        cells = [f"{m:.2f} ± {h:.2f}" if np.isfinite(h) else f"{m:.2f}"
                 for m, h in zip(mean, half)]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def trials_csv(results: list[TrialResult], deltas) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["strategy", "trial", "seed", "serves", *(f"delta_{d:.2f}" for d in deltas),
                     "impacts", "wall_seconds", "decisions", "decision_median_s",
                     "decision_max_s"])
    for r in results:
        times = np.array(r.decision_times)
        median = f"{np.median(times):.4f}" if len(times) else ""
        top = f"{times.max():.4f}" if len(times) else ""
        writer.writerow([r.strategy, r.trial, r.seed, r.serves, *r.passes, r.impacts,
                         f"{r.wall_seconds:.2f}", len(times), median, top])
    return buffer.getvalue()


# -- command line -----------------------------------------------------------------------------

def _amplitude(text: str) -> float:
    named = {"pi/6": PAPER_AMPLITUDE, "paper": PAPER_AMPLITUDE, "caption": CAPTION_AMPLITUDE}
    if text.strip().lower() in named:
        return named[text.strip().lower()]
    try:
        return float(text)
    except ValueError:
        raise ConfigError(f"--amplitude must be a number [rad], pi/6 or caption, got {text!r}"
                          ) from None


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, as every bad input
        raise ConfigError(message)


def parse_args(argv):
    parser = _Parser(prog="planar-batting experiment", description=__doc__.splitlines()[0])
    parser.add_argument("--strategies", default="all",
                        help="letters A-J, comma-separated, ranges like E-J, or all (default)")
    parser.add_argument("--trials", type=int, default=10, help="trials per strategy (10)")
    parser.add_argument("--duration", type=float, default=None,
                        help="seconds of sim time per trial (the world's trial_duration, 200)")
    parser.add_argument("--seed", type=int, default=0, help="experiment seed (0)")
    parser.add_argument("--world", default=None, help="world YAML (default: the defaults)")
    parser.add_argument("--particles", type=int, default=200, help="filter particles (200)")
    parser.add_argument("--amplitude", default="pi/6",
                        help="A of Eqs. (10), (13) [rad]: pi/6 (default, §VI.1), caption "
                             "(0.4, Table I's caption) or a number")
    parser.add_argument("--workers", type=int, default=2, help="local processes (2)")
    parser.add_argument("--scheduler", default=None,
                        help="Dask scheduler address (tcp://host:port): run there instead")
    parser.add_argument("--out", default="results/experiment", help="output directory")
    parser.add_argument("--no-plot", dest="plot", action="store_false", help="no PNG")
    parser.add_argument("--deadline", type=float, default=math.inf,
                        help="start no trial after this many seconds of wall time; the tables "
                             "keep the rounds every strategy completed (local executor)")
    args = parser.parse_args(argv)
    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1, got {args.trials}")
    if args.particles < 10:
        raise ConfigError(f"--particles must be >= 10, got {args.particles}")
    if args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration must be > 0 [s], got {args.duration}")
    args.strategies = parse_strategies(args.strategies)
    args.amplitude = _amplitude(args.amplitude)
    args.world_config = load_world_config(args.world)
    if args.duration is None:
        args.duration = args.world_config.trial_duration
    args.planner = replace(PlannerConfig(), amplitude=args.amplitude).validate()
    return args


def caption_of(args) -> str:
    return (f"Goal passes in {args.duration:g} s, sums over {args.trials} trials per strategy; "
            f"world {args.world or 'default'}, {args.particles} particles, amplitude "
            f"A = {args.amplitude:.4f} rad, seed {args.seed}.")


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else list(argv))
    specs = make_specs(args.strategies, args.trials, args.duration, args.seed,
                       args.world_config, args.particles, args.planner)
    deltas = args.world_config.goal.deltas
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    partial = out / "trials.partial.csv"
    partial.write_text(trials_csv([], deltas))

    def keep(result):  # every finished trial on disk at once: a cut-short run loses nothing
        with partial.open("a") as stream:
            stream.write(trials_csv([result], deltas).split("\n", 1)[1])

    started = time.perf_counter()
    results = run_experiment(specs, args.workers, args.scheduler, Progress(len(specs)),
                             args.deadline, keep)
    wall = time.perf_counter() - started
    ran = len(results)
    results = whole_rounds(results, args.strategies)
    args.trials = len({r.trial for r in results})
    if not results:
        raise ConfigError("no round of trials completed before the deadline")
    table = markdown_table(results, deltas, caption_of(args))
    table += (f"\nWall time {wall:.0f} s for {ran} trials ({len(results)} in whole rounds) "
              f"with {args.workers if not args.scheduler else 'a Dask cluster'} workers.\n")
    from planar_batting_ros.experiments.paper_comparison import by_trial, comparison_markdown
    table += "\n" + comparison_markdown(by_trial(results), deltas)
    (out / "table1.md").write_text(table)
    (out / "trials.csv").write_text(trials_csv(results, deltas))
    if args.plot:
        from planar_batting_ros.experiments.batting_plot import plot_table
        plot_table(counts_by_strategy(results), deltas, PAPER_TABLE_I, out / "table1.png",
                   caption_of(args))
    print(table)
    print(f"wrote {out / 'table1.md'}, {out / 'trials.csv'}"
          + (f", {out / 'table1.png'}" if args.plot else ""))
    return 0


if __name__ == "__main__":
    exit_with(main, "planar-batting experiment")
