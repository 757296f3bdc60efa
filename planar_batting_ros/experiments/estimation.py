"""How well the estimator tracks the rig's object: shape, position, entropy, recovery.

``python -m planar_batting_ros.experiments.estimation [--trials N] [--particles N ...]``

Each trial is a seeded headless run (:func:`run_lockstep`: the rig's world with the open-loop
bat theta = pi/6 sin(0.6 t), the camera model, the filter) of ``--duration`` seconds in which the
object is taken off the table at ``--kidnap`` seconds and re-served 2 s later without the filter
being told (as after a drain). Per serve it measures:

- shape identification: the first time after the serve at which the posterior of the true shape
  reaches 0.9; and, over the impact-free flight (at most 3 s), the same for the filter and for
  an observer who knows the pose (:func:`.information.shape_posterior_knowing_the_pose`): how
  much the silhouettes can say at all;
- position error of the best particle after 2 s of flight (serves with no impact in their first
  2 s), next to the Cramér–Rao bound of that flight (:mod:`.information`): no unbiased
  estimator can do better than the bound on average; and the most often any estimate could be
  within 0.05 m then (the observer below, whose prior is the serve's);
- claims: the first time the posterior of any shape reaches 0.9, and whether that shape is the
  true one. A filter whose posterior is calibrated is right in about 9 of 10 claims; a set that
  collapsed onto one shape by resampling luck is right about as often as chance (1 in 7);
- entropy: whether it falls during impact-free flight and rises after impacts;
- recovery: for re-served objects, the first time the best particle is within 0.1 m, and
  whether it is within 0.1 m 3 s after the serve; next to the most any estimate could achieve
  then: the heaviest 0.1 m disk of the position posterior of an observer who knows everything
  but the position (:func:`.information.position_posteriors_knowing_the_rest`), on the same
  serve in a twin run of the world without impact noise.

The figures are printed as a table; ``--plots DIR`` also writes PNG figures (entropy over time
with the impacts marked, particle snapshots like the paper's Figs. 6-7).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, replace

import numpy as np
import yaml

from planar_batting_ros.core.config import WorldConfig, load_world_config
from planar_batting_ros.core.estimator import EstimatorConfig
from planar_batting_ros.core.physics import Simulator
from planar_batting_ros.core.rig import DRAIN, IMPACT_BAT, IMPACT_WALL, SERVE
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.errors import PlanarBattingError
from planar_batting_ros.experiments.information import (
    flight_position_bound,
    largest_disk_mass,
    position_posteriors_knowing_the_rest,
    shape_posterior_knowing_the_pose,
    shape_posterior_knowing_the_start,
)
from planar_batting_ros.experiments.lockstep import Run, run_lockstep

IDENTIFIED = 0.9  # posterior of the true shape that counts as identified
FOUND = 0.1  # [m] best-particle error that counts as found again
FOUND_WINDOW = 3.0  # [s] after a re-serve in which to find the object again
FLIGHT = 2.0  # [s] of flight after which the position error is measured
FLIGHT_TARGET = 0.05  # [m] the estimator issue's median error after FLIGHT s of flight
# [m] radii at which the observer's caps are taken after FLIGHT s of flight: where their mean
# over the flights is below one half, no estimator's median error can be that small
FLIGHT_RADII = (FLIGHT_TARGET, 0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0)
SILHOUETTE_WINDOW = 3.0  # [s] of impact-free flight in which silhouettes may tell the shape
SHAPE_WINDOW = SILHOUETTE_WINDOW  # [s] after a serve by which the shape should be identified
BOUNCE_WINDOW = 3.0  # [s] after the first impact in which a bounce may tell the shape
# Grid spacing of the observer knowing all but the position, per unit of camera noise: at 0.1
# a spacing of 0.02 m resolves its posterior (0.01 m moved its bounds by at most 0.003 on the
# serves of seeds 0, 1 and 3). A finer camera would need more grid points than
# OBSERVER_POINTS, and the observer is skipped.
OBSERVER_SPACING = 0.2  # [m per screen unit]
OBSERVER_POINTS = 250_000
# Lowest posterior of the true shape the log score counts: a shape left without particles
# would score minus infinity; this caps the penalty of one serve at log2(7e-3) = -7.2 bits.
SCORE_FLOOR = 1e-3


@dataclass
class ServeRecord:
    trial: int
    index: int  # 1 for the trial's first serve, 2 for the re-serve, ...
    start: float  # [s]
    shape: int
    first_impact: float  # [s] since the serve; inf when none
    shape_time: float  # [s] since the serve until identified; inf when never
    claim_time: float  # [s] since the serve until any shape's posterior reaches 0.9; inf: never
    claim_right: bool  # that first claim was the true shape (False when there was none)
    # [s] until an observer knowing the pose identifies it from the silhouettes of the
    # impact-free flight (at most SILHOUETTE_WINDOW s); inf when it does not in that window
    pose_known_shape_time: float
    # [s] until an observer knowing the serve's state (and the bat) identifies it from the
    # readings up to BOUNCE_WINDOW s after the first impact; inf when it does not by then, nan
    # without an impact
    start_known_shape_time: float
    # that observer's first claim in the same window: None without one (or without an impact),
    # else whether it named the true shape
    start_known_claim_right: bool | None
    # log2 of (posterior of the true shape x number of shapes) BOUNCE_WINDOW s after the first
    # impact (or at the serve's end, if sooner), floored at SCORE_FLOOR [bits]: what the
    # posterior gained on the uniform prior, negative when it bet on a wrong shape; nan without
    # an impact. The same for the observer knowing the serve's state.
    shape_score: float
    start_known_shape_score: float
    # Posterior of the true shape SHAPE_WINDOW s after the serve; nan when the serve ended sooner
    window_shape_probability: float
    # The largest shape posterior of the observer knowing the serve's state at that time (the
    # one knowing the pose, if no impact came before the serve's end): the chance that any
    # estimator's most probable shape is the true one is at most its mean over the serves, and
    # a posterior >= IDENTIFIED names its most probable shape; nan as above
    start_known_window_top: float
    found_time: float  # [s] since the serve until the best particle is within FOUND
    # [m] best particle FOUND_WINDOW s after the serve; nan when the serve ended sooner
    window_error: float
    # Re-serves only (nan otherwise, or when the serve ended sooner): at most the chance that
    # any estimate is within FOUND of the truth FOUND_WINDOW s after the serve, for an observer
    # who knows everything but the position, on the same serve in a world without impact noise
    rest_known_found_chance: float
    # At most the chance that any estimate is within each of FLIGHT_RADII after FLIGHT s of
    # flight (the same observer; exact in this world, as no impact came yet); () when not in
    # flight
    rest_known_flight_chances: tuple
    flight_error: float  # [m] best particle after FLIGHT s of flight; nan when not in flight
    flight_mean_error: float  # [m] weighted mean, same instant
    flight_bound: float  # [m] Cramer-Rao sqrt(trace) at the same instant; nan as above
    entropy_slope: float  # [nat/s] least-squares slope over the impact-free flight; nan if short
    entropy_jumps: list  # per impact: max entropy in the 0.5 s after minus the value before


def serve_records(run: Run, trial: int, world: WorldConfig, shapes: ShapeCatalog,
                  run_seed: int, observers: dict | None = None,
                  position_known: dict | None = None) -> list[ServeRecord]:
    """Per-serve figures of one run. The observers' figures depend on the world's run alone
    (not on the filter), so ``observers``, if given, keeps them by (run_seed, serve) for
    other particle counts to reuse. ``position_known``: :func:`position_observer_chances`
    for this run (nan where missing)."""
    observers = {} if observers is None else observers
    position_known = {} if position_known is None else position_known
    times = np.array([f.time for f in run.frames])
    entropy = np.array([f.belief.entropy for f in run.frames])
    serves = [e for e in run.events if e.kind == SERVE]
    ends = [e.time for e in run.events if e.kind == DRAIN] + [math.inf]
    impacts = np.array([e.time for e in run.events if e.kind in (IMPACT_BAT, IMPACT_WALL)])
    records = []
    for index, serve in enumerate(serves, start=1):
        end = min(t for t in ends if t > serve.time)
        frames = [f for f in run.frames if serve.time < f.time <= end and f.truth is not None]
        if not frames:
            continue
        shape = int(frames[0].truth[6])
        after = impacts[(impacts > serve.time) & (impacts <= end)]
        first_impact = (after[0] - serve.time) if len(after) else math.inf
        elapsed = np.array([f.time - serve.time for f in frames])
        posterior = np.array([f.belief.shape_probability for f in frames])
        p_true = posterior[:, shape]
        claim, claim_right = _first_claim(posterior, shape)
        error = np.array([np.hypot(*(f.belief.best.position[0] - f.truth[:2])) for f in frames])
        window_error = _at(elapsed, error, FOUND_WINDOW)
        mean_error = np.array([np.hypot(*(f.belief.mean[:2] - f.truth[:2])) for f in frames])
        key = (run_seed, index)
        if key not in observers:
            observers[key] = _observer_times(run, frames, elapsed, shape, first_impact, world,
                                             shapes, np.random.default_rng([run_seed, index]))
        pose_known, start_known, start_known_claim, start_known_score, window_top = (
            observers[key])
        score = math.nan
        if math.isfinite(first_impact):
            score = shape_score(p_true[elapsed <= first_impact + BOUNCE_WINDOW][-1],
                                posterior.shape[1])
        record = ServeRecord(trial, index, serve.time, shape, first_impact,
                             _first(elapsed, p_true >= IDENTIFIED),
                             elapsed[claim] if claim is not None else math.inf,
                             bool(claim_right),
                             pose_known, start_known, start_known_claim, score,
                             start_known_score, _at(elapsed, p_true, SHAPE_WINDOW), window_top,
                             _first(elapsed, error <= FOUND), window_error,
                             position_known.get((index, FOUND_WINDOW), math.nan),
                             position_known.get((index, FLIGHT), ()),
                             math.nan, math.nan, math.nan, math.nan, [])
        if first_impact > FLIGHT and elapsed[-1] >= FLIGHT:
            record.flight_error = _at(elapsed, error, FLIGHT)
            record.flight_mean_error = _at(elapsed, mean_error, FLIGHT)
            first_frame = frames[0]
            bound = flight_position_bound(world, shapes, first_frame.truth,
                                          FLIGHT - elapsed[0])
            record.flight_bound = float(np.sqrt(np.trace(bound)))
        flight = (times > serve.time + 0.5) & (times < serve.time + min(first_impact, 30.0))
        if flight.sum() >= 25:
            record.entropy_slope = float(np.polyfit(times[flight], entropy[flight], 1)[0])
        for t in after:
            before = np.flatnonzero(times < t)
            window = (times > t) & (times <= t + 0.5)
            if len(before) and window.any():
                record.entropy_jumps.append(float(entropy[window].max() - entropy[before[-1]]))
        records.append(record)
    return records


def _observer_times(run: Run, frames: list, elapsed: np.ndarray, shape: int,
                    first_impact: float, world: WorldConfig, shapes: ShapeCatalog,
                    rng: np.random.Generator
                    ) -> tuple[float, float, bool | None, float, float]:
    """When the two observers of :mod:`.information` identify the shape: the one knowing the
    pose within the impact-free flight, the one knowing the serve's state within
    BOUNCE_WINDOW s of the first impact (nan without an impact); whether the latter's first
    claim named the true shape (None without a claim), and its :func:`shape_score` at the end
    of that window (nan without an impact); the largest shape posterior SHAPE_WINDOW s after
    the serve (ServeRecord.start_known_window_top)."""
    window = elapsed <= min(first_impact, SILHOUETTE_WINDOW)
    truths = np.array([f.truth for f in frames])
    readings = [f.reading for f in frames]
    pose_known = shape_posterior_knowing_the_pose(
        world, shapes, truths[window], [r for r, w in zip(readings, window) if w])
    start_known, start_known_claim, start_known_score = math.nan, None, math.nan
    if math.isfinite(first_impact):
        reach = elapsed <= first_impact + BOUNCE_WINDOW
        posterior = shape_posterior_knowing_the_start(
            Simulator(world, shapes), world, frames[0].truth, frames[0].time,
            np.array([f.time for f in frames])[reach],
            [r for r, w in zip(readings, reach) if w], run.bat_history, rng)
        start_known = _first(elapsed[reach], posterior[:, shape] >= IDENTIFIED)
        _, start_known_claim = _first_claim(posterior, shape)
        start_known_score = shape_score(posterior[-1, shape], posterior.shape[1])
        # Its frames reach past SHAPE_WINDOW unless the serve ended sooner.
        window_top = _at(elapsed[reach], posterior.max(axis=1), SHAPE_WINDOW)
    else:  # never an impact: in flight, knowing the start is knowing the pose
        # (its last frame is the last one within SILHOUETTE_WINDOW = SHAPE_WINDOW s)
        window_top = (float(pose_known[-1].max()) if elapsed[-1] >= SHAPE_WINDOW - 1e-6
                      else math.nan)
    return (_first(elapsed[window], pose_known[:, shape] >= IDENTIFIED), start_known,
            start_known_claim, start_known_score, window_top)


def position_observer_chances(world: WorldConfig, shapes: ShapeCatalog, run_seed: int,
                               duration: float, kidnaps: tuple) -> dict:
    """What the observer who knows all but the position could achieve on the serves of run
    ``run_seed``'s twin without impact noise (the same serves: the world draws them from a
    stream of its own), as the upper bounds of :func:`largest_disk_mass`, by (serve index,
    seconds after the serve):

    - ``(index, FLIGHT)``: a tuple, within each of FLIGHT_RADII after FLIGHT s of impact-free
      flight, for every serve that flies that long (the twin's flight is the run's, so these
      are exact);
    - ``(index, FOUND_WINDOW)``: within FOUND of the truth FOUND_WINDOW s after a re-serve
      that lasts so long.

    The observer's prior is the serve's box, moved by the object's displacement between the
    serve and the first frame. Empty when the camera is so precise that the grid would exceed
    OBSERVER_POINTS."""
    if observer_grid_points(world) > OBSERVER_POINTS:
        return {}
    spacing = OBSERVER_SPACING * world.camera.noise_stddev
    x_range, y_range = world.serve.x_range, world.serve.y_range
    quiet = replace(world, impulse_noise_stddev=0.0)
    twin = run_lockstep(quiet, None, duration, run_seed, kidnap_times=kidnaps)
    simulator = Simulator(quiet, shapes)
    serves = [e for e in twin.events if e.kind == SERVE]
    impacts = np.array([e.time for e in twin.events if e.kind in (IMPACT_BAT, IMPACT_WALL)])
    chances = {}
    for index, serve in enumerate(serves, start=1):
        windows = {FOUND_WINDOW: (FOUND,)} if index > 1 else {}
        if not np.any((impacts > serve.time) & (impacts <= serve.time + FLIGHT)):
            windows[FLIGHT] = FLIGHT_RADII
        frames = [f for f in twin.frames
                  if serve.time < f.time <= serve.time + max(windows, default=0.0) + 1e-9]
        # The frame that ends each window the serve lasts (one simulation serves them all).
        ends = {}
        for window, radii in windows.items():
            within = [k for k, f in enumerate(frames) if f.time <= serve.time + window + 1e-9]
            if within and frames[within[-1]].time - serve.time >= window - 1e-6 and all(
                    frames[k].truth is not None for k in within):
                ends[within[-1]] = (window, radii)
        if not ends:
            continue  # the serve ended sooner
        frames = frames[:max(ends) + 1]
        start = frames[0].truth
        dx, dy = start[0] - serve.x, start[1] - serve.y
        box = (x_range[0] + dx, x_range[1] + dx, y_range[0] + dy, y_range[1] + dy)
        posteriors = position_posteriors_knowing_the_rest(
            simulator, quiet, start, frames[0].time, np.array([f.time for f in frames]),
            [f.reading for f in frames], twin.bat_history, box, spacing)
        for k, (positions, weights) in enumerate(posteriors):
            if k in ends:
                window, radii = ends[k]
                caps = tuple(largest_disk_mass(positions, weights, r)[1] for r in radii)
                chances[(index, window)] = caps if window == FLIGHT else caps[0]
    return chances


def observer_grid_points(world: WorldConfig) -> int:
    """Grid points of the observer who knows all but the position, for this camera."""
    spacing = OBSERVER_SPACING * world.camera.noise_stddev
    (x_low, x_high), (y_low, y_high) = world.serve.x_range, world.serve.y_range
    return int((math.floor((x_high - x_low) / spacing + 1e-9) + 1)
               * (math.floor((y_high - y_low) / spacing + 1e-9) + 1))


def shape_score(p_true: float, shapes: int) -> float:
    """The log score of a shape posterior against the uniform prior [bits]: log2(p_true *
    shapes), p_true floored at SCORE_FLOOR. Its mean over serves is a proper score: no
    posterior earns more on average than the one calibrated on what it was shown, and an
    overconfident one loses on its wrong bets more than it gains on its right ones."""
    return math.log2(max(float(p_true), SCORE_FLOOR) * shapes)


def _first_claim(posterior: np.ndarray, shape: int) -> tuple[int | None, bool | None]:
    """The first row of an (F, S) posterior in which some shape reaches IDENTIFIED, and whether
    that shape is ``shape``; ``(None, None)`` when none does."""
    claims = np.flatnonzero(posterior.max(axis=1) >= IDENTIFIED)
    if not len(claims):
        return None, None
    return int(claims[0]), int(np.argmax(posterior[claims[0]])) == shape


def _at(elapsed: np.ndarray, values: np.ndarray, when: float) -> float:
    """``values`` at the frame nearest ``when`` [s since the serve]; nan when the frames end
    before it."""
    if not len(elapsed) or elapsed[-1] < when - 1e-6:
        return math.nan
    return float(values[np.argmin(np.abs(elapsed - when))])


def _first(elapsed: np.ndarray, reached: np.ndarray) -> float:
    hits = np.flatnonzero(reached)
    return float(elapsed[hits[0]]) if len(hits) else math.inf


def evaluate(world: WorldConfig, estimator: EstimatorConfig, trials: int, duration: float,
             kidnap: float, seed: int, progress=None, observers: dict | None = None,
             position_observer: bool = True) -> tuple[list[ServeRecord], list[Run]]:
    """Seeded runs and their serves' figures; ``position_observer`` False leaves out the
    observer who knows all but the position (its figures nan), which costs about 2 s a serve."""
    shapes = ShapeCatalog(density=world.density)
    observers = {} if observers is None else observers
    records, runs = [], []
    for trial in range(trials):
        # The first trial keeps particle snapshots (10 Hz) for the figures.
        run = run_lockstep(world, estimator, duration, seed + trial, kidnap_times=(kidnap,),
                           snapshot_every=5 if trial == 0 else 0)
        runs.append(run)
        key = ("knowing all but the position", seed + trial)
        if position_observer and key not in observers:
            observers[key] = position_observer_chances(world, shapes, seed + trial, duration,
                                                       (kidnap,))
        records.extend(serve_records(run, trial, world, shapes, seed + trial, observers,
                                     observers.get(key)))
        if progress:
            progress(trial + 1, trials)
    return records, runs


def summary(records: list[ServeRecord]) -> dict:
    """The measured figures of the estimator issue, over all serves."""
    firsts = [r for r in records if r.index == 1]
    reserves = [r for r in records if r.index > 1]
    flights = [r for r in records if not math.isnan(r.flight_error)]
    slopes = [r.entropy_slope for r in records if not math.isnan(r.entropy_slope)]
    jumps = [j for r in records for j in r.entropy_jumps]
    caps = [r.rest_known_flight_chances for r in flights if r.rest_known_flight_chances]
    flight_caps = np.mean(caps, axis=0) if caps else np.full(len(FLIGHT_RADII), math.nan)
    return {
        "serves": len(records),
        "shape identified within 3 s": _fraction(
            [r.shape_time <= SHAPE_WINDOW for r in records]),
        "shape identified within 3 s (first serves)": _fraction(
            [r.shape_time <= SHAPE_WINDOW for r in firsts]),
        "median time to identify the shape [s]": _median([r.shape_time for r in records]),
        "shape identified 3 s after the serve (posterior >= 0.9 then)": _fraction(
            [r.window_shape_probability >= IDENTIFIED for r in records
             if not math.isnan(r.window_shape_probability)]),
        "... at most, for any estimate (observer knowing the serve's state)": _mean(
            [r.start_known_window_top for r in records
             if not math.isnan(r.start_known_window_top)]),
        # Silhouettes barely tell the shapes apart; bounces should (the paper, Sec. VII).
        "shape identified within 3 s of the first impact (serves with one)": _fraction(
            [r.shape_time <= r.first_impact + BOUNCE_WINDOW for r in records
             if math.isfinite(r.first_impact)]),
        "... by an observer knowing the serve's state": _fraction(
            [r.start_known_shape_time <= r.first_impact + BOUNCE_WINDOW for r in records
             if math.isfinite(r.first_impact)]),
        "shape identified before the serve ends": _fraction(
            [math.isfinite(r.shape_time) for r in records]),
        # What the silhouettes can say: the filter and an observer knowing the pose, over the
        # same impact-free flight (at most 3 s).
        "shape identified in impact-free flight (<= 3 s)": _fraction(
            [r.shape_time <= min(r.first_impact, SILHOUETTE_WINDOW) for r in records]),
        "... by an observer knowing the pose": _fraction(
            [math.isfinite(r.pose_known_shape_time) for r in records]),
        # Calibration: how often the first confident claim names the true shape.
        "serves in which a shape was claimed (posterior >= 0.9)": _fraction(
            [math.isfinite(r.claim_time) for r in records]),
        "... and the first claim was the true shape": _fraction(
            [r.claim_right for r in records if math.isfinite(r.claim_time)]),
        "... the observer knowing the serve's state: first claims true": _fraction(
            [r.start_known_claim_right for r in records
             if r.start_known_claim_right is not None]),
        "mean shape score 3 s after the first impact [bits, 0 = prior]": _mean(
            [r.shape_score for r in records if math.isfinite(r.first_impact)]),
        "... of the observer knowing the serve's state": _mean(
            [r.start_known_shape_score for r in records if math.isfinite(r.first_impact)]),
        "serves with 2 s of flight": len(flights),
        "median best-particle error after 2 s of flight [m]": _median(
            [r.flight_error for r in flights]),
        "median mean error after 2 s of flight [m]": _median(
            [r.flight_mean_error for r in flights]),
        "median Cramer-Rao bound after 2 s of flight [m]": _median(
            [r.flight_bound for r in flights]),
        "within 0.05 m after 2 s of flight: at most, knowing all but the position": (
            flight_caps[0]),
        "... so the median error then exceeds, for any estimate [m]": (
            _median_error_exceeds(flight_caps)),
        "entropy falls in flight (fraction of serves)": _fraction([s < 0 for s in slopes]),
        "entropy rises after an impact (fraction of impacts)": _fraction([j > 0 for j in jumps]),
        "re-serves": len(reserves),
        "found again within 3 s of a re-serve (error <= 0.1 m)": _fraction(
            [r.found_time <= FOUND_WINDOW for r in reserves]),
        "median time to find a re-served object [s]": _median(
            [r.found_time for r in reserves]),
        "within 0.1 m 3 s after a re-serve": _fraction(
            [r.window_error <= FOUND for r in reserves if not math.isnan(r.window_error)]),
        "... at most, knowing all but the position (no impact noise)": _mean(
            [r.rest_known_found_chance for r in reserves
             if not math.isnan(r.rest_known_found_chance)]),
    }


def _median_error_exceeds(mean_caps: np.ndarray) -> float:
    """The largest of FLIGHT_RADII within which, by the observer's caps averaged over the
    flights, fewer than half of them could be: no estimator's median error is that small
    (nan without caps, 0 when even the smallest radius might hold half)."""
    if np.isnan(mean_caps).any():
        return math.nan
    below = [r for r, cap in zip(FLIGHT_RADII, mean_caps) if cap < 0.5]
    return float(max(below)) if below else 0.0


def _fraction(flags) -> float:
    return float(np.mean(flags)) if len(flags) else math.nan


def _mean(values) -> float:
    return float(np.mean(values)) if len(values) else math.nan


def _median(values) -> float:
    return float(np.median(values)) if len(values) else math.nan


def format_summary(figures: dict, title: str) -> str:
    width = max(map(len, figures))
    lines = [title]
    for key, value in figures.items():
        text = f"{value:.3f}" if isinstance(value, float) else str(value)
        lines.append(f"  {key:<{width}}  {text}")
    return "\n".join(lines)


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog="python -m planar_batting_ros.experiments.estimation",
        description="Measure the particle filter on seeded headless serves of the rig.")
    parser.add_argument("--trials", type=int, default=20, help="seeded runs (default 20)")
    parser.add_argument("--particles", type=int, nargs="+", default=[2000, 200],
                        help="particle counts to measure (default 2000 200)")
    parser.add_argument("--duration", type=float, default=12.0,
                        help="sim seconds per run (default 12)")
    parser.add_argument("--kidnap", type=float, default=6.0,
                        help="sim second at which the object is taken off the table (default 6)")
    parser.add_argument("--seed", type=int, default=0, help="first trial's seed (default 0)")
    parser.add_argument("--world", default=None, help="world YAML (default: the defaults)")
    parser.add_argument("--camera-noise", type=float, default=None,
                        help="override the camera's endpoint noise (world and filter)")
    parser.add_argument("--plots", default=None, help="directory for PNG figures")
    parser.add_argument("--no-position-observer", dest="position_observer",
                        action="store_false",
                        help="leave out the observer who knows all but the position (about "
                             "2 s a serve; its rows print nan)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="set a filter parameter (config/estimator.yaml lists them), e.g. "
                             "shape_switch_probability=0.02; repeatable")
    args = parser.parse_args(argv)
    args.param = _filter_parameters(parser, args.param)
    if args.trials < 1 or args.duration <= 0 or min(args.particles) < 10:
        parser.error("--trials >= 1, --duration > 0 and --particles >= 10 are required")
    if not 0 < args.kidnap < args.duration:
        parser.error("--kidnap must lie inside (0, --duration)")
    return args


# Set by the command's own options, not by --param.
_OWN_OPTIONS = {"particle_count": "--particles"}


def _filter_parameters(parser, settings: list[str]) -> dict:
    """``NAME=VALUE`` strings as EstimatorConfig fields (values read as YAML scalars or lists);
    their ranges are checked with the rest of the configuration."""
    names = sorted(set(EstimatorConfig.__dataclass_fields__) - set(_OWN_OPTIONS))
    values = {}
    for setting in settings:
        name, equals, text = setting.partition("=")
        if name in _OWN_OPTIONS:
            parser.error(f"--param {name}: use {_OWN_OPTIONS[name]}")
        if not equals or name not in names:
            parser.error(f"--param {setting!r}: expected NAME=VALUE with NAME one of "
                         f"{', '.join(names)}")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            parser.error(f"--param {name}: {text!r} is not a number, word or list")
        values[name] = tuple(value) if isinstance(value, list) else value
    return values


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        world = load_world_config(args.world)
        if args.camera_noise is not None:
            world = replace(world, camera=replace(world.camera, noise_stddev=args.camera_noise))
        world.validate()
        observers = {}  # the same world runs for every particle count
        skipped = "--no-position-observer" if not args.position_observer else None
        if args.position_observer and observer_grid_points(world) > OBSERVER_POINTS:
            skipped = (f"camera noise {world.camera.noise_stddev:g} would need "
                       f"{observer_grid_points(world):,} grid points, more than "
                       f"{OBSERVER_POINTS:,}")
        if skipped:
            print(f"note: the observer who knows all but the position is not run (its rows "
                  f"print nan): {skipped}", file=sys.stderr)
        for count in args.particles:
            estimator = EstimatorConfig(**{
                "particle_count": count, "measurement_noise_stddev": world.camera.noise_stddev,
                **args.param}).validate()
            records, runs = evaluate(world, estimator, args.trials, args.duration, args.kidnap,
                                     args.seed, progress=_progress, observers=observers,
                                     position_observer=args.position_observer)
            print(format_summary(summary(records),
                                 f"N = {count} particles, {args.trials} trials, camera noise "
                                 f"{world.camera.noise_stddev:g}"
                                 + "".join(f", {k} {v}" for k, v in args.param.items())),
                  flush=True)
            if args.plots:
                from planar_batting_ros.plotting import write_estimation_figures
                for path in write_estimation_figures(runs[0], world, args.plots,
                                                     f"n{count}"):
                    print(f"  wrote {path}")
    except PlanarBattingError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


def _progress(done: int, total: int) -> None:
    print(f"\r  trial {done}/{total}", end="" if done < total else "\n", file=sys.stderr,
          flush=True)


if __name__ == "__main__":
    sys.exit(main())
