"""How well the estimator tracks the rig's object: shape, calibration, position, re-serves.

``python -m planar_batting_ros.experiments.estimation [--world FILE] [--trials N]
[--particles N ...] [--plots DIR]``

Each trial is a seeded headless run (:func:`run_lockstep`: the world's rig with the open-loop
bat theta = pi/6 sin(0.6 t), every camera of the world, the filter) of ``--duration`` seconds in
which the object is taken off the table at ``--kidnap`` seconds and re-served 2 s later without
the filter being told (as after a drain). The figures, per particle count, are the estimator
issue's, each printed next to its target and the bound it is held against (what *any*
estimator could reach, :mod:`.information`):

- shape: the posterior on the true shape 3 s after the serve (>= 0.9 counts as identified),
  against the Bayes posterior, the observer who knows only the serve's distribution: its top
  posterior bounds it (a posterior >= 0.9 names its most probable shape, and no estimator's
  most probable shape is right more often than the Bayes posterior's top says, on average),
  and how often it puts 0.9 on the true shape itself is what the exact posterior reaches (a
  filter approximates that posterior; a threshold is no proper score, so a forecast coarser
  than the posterior, pooling sure serves with unsure ones, can cross it more often and still
  be calibrated on average, at a worse log score);
  beside them the top posteriors of observers who know more (the serve's angle and spin, its
  whole state), which bound the row more loosely; the mean log score on the true shape
  at every 0.1 s from 1 to 4 s after the serve, its worst time against the score of the one
  who knows the serve's state then (the log score is proper: in expectation no posterior
  scores above the one that knows more);
- calibration: of all the filter's posteriors >= 0.9 on any shape (every frame), how many are
  on the true shape; how often the 90 % ellipse of the position covariance about the weighted
  mean holds the true position;
- position: the weighted mean's error after 2 s of impact-free flight (against the Cramér-Rao
  bound of that flight with every camera, and the heaviest disk of the posterior of an
  observer who knows all but the position), and 0.5 s after a bat impact followed by 0.5 s of
  flight (against the Van Trees bound of an observer told the state the impact left but for
  its noise);
- re-serves: the weighted mean within 0.1 m 1 s after the re-serve, against the same
  observer's heaviest 0.1 m disk then (on the serve in a twin run without impact noise);
- and the entropy's trend in flight and after impacts, and the older shape rows.

The table is printed in Markdown; ``--plots DIR`` also writes PNG figures (entropy over time
with the impacts marked, particle snapshots like the paper's Figs. 6-7, and the shape
posterior's reliability).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field, replace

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
    grid_about,
    largest_disk_mass,
    position_posteriors_knowing_the_rest,
    shape_posterior_knowing_the_pose,
    shape_posterior_knowing_the_serves,
    shape_posterior_knowing_the_spin,
    shape_posterior_knowing_the_start,
)
from planar_batting_ros.experiments.lockstep import Run, run_lockstep

IDENTIFIED = 0.9  # posterior of a shape that counts as naming it (a claim)
SHAPE_WINDOW = 3.0  # [s] after a serve by which the shape should be identified
SHAPE_TARGET = 0.9  # fraction of serves identified then
# [s] after the serve at which the mean log score is taken: it should beat the prior's at each
SCORE_TIMES = tuple(round(1.0 + 0.1 * k, 6) for k in range(31))
SILHOUETTE_WINDOW = 3.0  # [s] of impact-free flight in which silhouettes may tell the shape
BOUNCE_WINDOW = 3.0  # [s] after the first impact in which a bounce may tell the shape
CALIBRATION_TARGET = 0.85  # fraction of the claims on the true shape
COVERAGE = 0.9  # the position covariance's region
# Squared Mahalanobis radius of a 2-D Gaussian's COVERAGE region: -2 log(1 - COVERAGE)
COVERAGE_RADIUS2 = -2.0 * math.log(1.0 - COVERAGE)
COVERAGE_TARGET = (0.80, 0.97)
SETTLED = 1.0  # [s] after a serve from which the filter is judged as tracking
FLIGHT = 2.0  # [s] of impact-free flight after which the position error is measured
FLIGHT_TARGET = 0.02  # [m] median error of the weighted mean then
# [m] radii at which the observer's caps are taken after FLIGHT s of flight: where their mean
# over the flights is below one half, no estimator's median error can be that small
FLIGHT_RADII = (0.005, 0.01, FLIGHT_TARGET, 0.05, 0.1, 0.2, 0.4, 1.0)
AFTER_IMPACT = 0.5  # [s] of flight after a bat impact at which the error is measured
AFTER_IMPACT_TARGET = 0.05  # [m] median error then
FOUND = 0.1  # [m] error that counts as found again after a re-serve
FOUND_WINDOW = 1.0  # [s] after a re-serve at which it should be found
FOUND_TARGET = 0.9
# The observer knowing all but the position: grid spacing per unit of the finest camera's
# noise (at 0.1, 0.02 m resolves its posterior: 0.01 m moved its bounds by at most 0.003 on
# seeds 0, 1 and 3). Its prior is the serve's box when that grid has at most OBSERVER_POINTS
# points; else (a precise camera) a box of LOCAL_HALF_WIDTH about the object's first frame,
# ten times the posterior's spread after a second of frames (0.01 m with two cameras of
# noise 0.01), which is an exact prior when the posterior's weight on its outer ring is negligible
# (the command reports the largest, EDGE_WEIGHT at most).
OBSERVER_SPACING = 0.2  # [m per screen unit]
OBSERVER_POINTS = 250_000
LOCAL_HALF_WIDTH = 0.1  # [m]
EDGE_WEIGHT = 1e-6
# Monte Carlo samples per shape of the shape observers knowing the serve's state, its angle
# and spin, or only its distribution (--shape-samples).
# In flight its samples are all alike and its posterior exact; after a bounce seen by cameras
# of noise 0.01 the readings pin the impact noise far inside its spread, and the evidence is
# carried by the few samples nearest the truth: on seed 0's first serve (a disk), 3 s after its
# bounce, 256 and 1024 samples scored the true shape -7.2 bits, 2048 +2.2 and 4096 +1.9.
SHAPE_OBSERVER_SAMPLES = 2048
# [s] after the serve to which that observer runs: the last of SCORE_TIMES (its cost, 14,000
# bodies a frame, is the command's largest); so its figures within BOUNCE_WINDOW of the first
# impact exist only for serves whose first impact came within the first second
OBSERVER_HORIZON = 4.0
# Lowest posterior of the true shape the log score counts: a shape left without particles
# would score minus infinity; this caps the penalty of one serve at log2(7e-3) = -7.2 bits.
SCORE_FLOOR = 1e-3
# Posterior from which an observer's shape counts when its draws' quality is reported.
MATTERS = 0.01


@dataclass
class ServeRecord:
    """One serve's figures (times in seconds since the serve; nan where the serve ended too
    soon or the figure does not apply)."""

    trial: int
    index: int  # 1 for the trial's first serve, 2 for the re-serve, ...
    start: float  # [s] sim time of the serve
    shape: int
    first_impact: float  # inf when none
    shape_posterior: np.ndarray  # (F, S) the filter's, every frame of the serve
    elapsed: np.ndarray  # (F,)
    in_region: np.ndarray  # (F,) bool: the truth in the COVERAGE ellipse
    window_shape_probability: float  # the filter's p(true shape) SHAPE_WINDOW after the serve
    # The largest posterior of the observer knowing the serve's state then
    start_known_window_top: float
    scores: np.ndarray  # (len(SCORE_TIMES),) the filter's shape_score at each [bits]
    start_known_scores: np.ndarray  # the same observer's
    shape_time: float  # until the filter's p(true shape) >= IDENTIFIED; inf: never
    claim_right: bool | None  # the filter's first claim named the true shape; None: no claim
    # until an observer knowing the pose identifies it in the impact-free flight (at most
    # SILHOUETTE_WINDOW); inf when it does not
    pose_known_shape_time: float
    # until the observer knowing the serve's state identifies it, within BOUNCE_WINDOW of the
    # first impact (inf when it does not; nan without an impact), its first claim's rightness
    start_known_shape_time: float
    start_known_claim_right: bool | None
    # shape_score BOUNCE_WINDOW after the first impact (or at the serve's end if sooner),
    # filter's and observer's; nan without an impact
    shape_score: float
    start_known_shape_score: float
    # [m] the weighted mean's and the best particle's error FOUND_WINDOW after the serve
    found_mean_error: float
    found_best_error: float
    # Re-serves: at most the chance that any estimate is within FOUND then (the observer
    # knowing all but the position, no impact noise)
    rest_known_found_chance: float
    # At most the chance that any estimate is within each of FLIGHT_RADII after FLIGHT s of
    # impact-free flight (the same observer; exact, as no impact came yet); () when not in
    # flight or not run
    rest_known_flight_chances: tuple
    flight_mean_error: float  # [m] the weighted mean after FLIGHT s of impact-free flight
    flight_best_error: float  # [m] the best particle, same instant
    flight_bound: float  # [m] Cramer-Rao sqrt(trace), same instant
    # Per bat impact followed by AFTER_IMPACT s of flight: the weighted mean's error then [m],
    # and the Van Trees bound's sqrt(trace) [m]
    impact_errors: list = field(default_factory=list)
    impact_bounds: list = field(default_factory=list)
    # The observer knowing the serve's angle and spin but not where the object is (run as
    # the one knowing the serve's state): until it identifies the shape in the impact-free
    # flight (at most SILHOUETTE_WINDOW; inf: not then), its top posterior SHAPE_WINDOW after
    # the serve, and the fewest effective importance draws of its shapes in that flight
    spin_known_shape_time: float = math.nan
    spin_known_window_top: float = math.nan
    spin_known_effective: float = math.nan
    # The same of the observer knowing only the serve's distribution (the Bayes posterior),
    # and its posterior on the true shape SHAPE_WINDOW after the serve
    bayes_shape_time: float = math.nan
    bayes_window_top: float = math.nan
    bayes_window_true: float = math.nan
    bayes_effective: float = math.nan
    entropy_slope: float = math.nan  # [nat/s] least-squares slope in impact-free flight
    entropy_jumps: list = field(default_factory=list)  # per impact: max rise within 0.5 s


def serve_records(run: Run, trial: int, world: WorldConfig, shapes: ShapeCatalog,
                  run_seed: int, observers: dict | None = None,
                  position_known: dict | None = None,
                  shape_samples: int = SHAPE_OBSERVER_SAMPLES) -> list[ServeRecord]:
    """Per-serve figures of one run. The observers' figures depend on the world's run alone
    (not on the filter), so ``observers``, if given, keeps them by (run_seed, serve) for
    other particle counts to reuse. ``position_known``: :func:`position_observer_chances`
    for this run (nan where missing); ``shape_samples``: per shape, of the shape observer
    knowing the serve's state."""
    observers = {} if observers is None else observers
    position_known = {} if position_known is None else position_known
    serves = [e for e in run.events if e.kind == SERVE]
    ends = [e.time for e in run.events if e.kind == DRAIN] + [math.inf]
    impacts = np.array([e.time for e in run.events if e.kind in (IMPACT_BAT, IMPACT_WALL)])
    bat_impacts = np.array([e.time for e in run.events if e.kind == IMPACT_BAT])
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
        truth = np.array([f.truth for f in frames])
        posterior = np.array([f.belief.shape_probability for f in frames])
        p_true = posterior[:, shape]
        mean_error = np.hypot(*(np.array([f.belief.mean[:2] for f in frames])
                                - truth[:, :2]).T)
        best_error = np.hypot(*(np.array([f.belief.best.position[0] for f in frames])
                                - truth[:, :2]).T)
        key = (run_seed, index)
        if key not in observers:
            observers[key] = _shape_observers(run, frames, elapsed, shape, first_impact, world,
                                              shapes, np.random.default_rng([run_seed, index]),
                                              shape_samples)
        seen = observers[key]
        score = math.nan
        if math.isfinite(first_impact):
            score = shape_score(p_true[elapsed <= first_impact + BOUNCE_WINDOW][-1],
                                posterior.shape[1])
        _, claim_right = _first_claim(posterior, shape)
        record = ServeRecord(
            trial, index, serve.time, shape, first_impact, posterior, elapsed,
            _in_region(frames), _at(elapsed, p_true, SHAPE_WINDOW), seen["window_top"],
            np.array([_at(elapsed, shape_scores(p_true, posterior.shape[1]), t)
                      for t in SCORE_TIMES]),
            seen["scores"], _first(elapsed, p_true >= IDENTIFIED), claim_right,
            seen["pose_known_time"], seen["start_known_time"], seen["start_known_claim"],
            score, seen["start_known_score"],
            _at(elapsed, mean_error, FOUND_WINDOW), _at(elapsed, best_error, FOUND_WINDOW),
            position_known.get((index, FOUND_WINDOW), math.nan),
            position_known.get((index, FLIGHT), ()), math.nan, math.nan, math.nan,
            spin_known_shape_time=seen["spin_known_time"],
            spin_known_window_top=seen["spin_known_window_top"],
            spin_known_effective=seen["spin_known_effective"],
            bayes_shape_time=seen["bayes_time"], bayes_window_top=seen["bayes_window_top"],
            bayes_window_true=seen["bayes_window_true"],
            bayes_effective=seen["bayes_effective"])
        if first_impact > FLIGHT and elapsed[-1] >= FLIGHT:
            record.flight_mean_error = _at(elapsed, mean_error, FLIGHT)
            record.flight_best_error = _at(elapsed, best_error, FLIGHT)
            bound = flight_position_bound(world, shapes, truth[0], FLIGHT - elapsed[0])
            record.flight_bound = float(np.sqrt(np.trace(bound)))
        _after_bat_impacts(record, world, shapes, serve.time, end, truth, elapsed, mean_error,
                           bat_impacts, impacts)
        _entropy_figures(record, run, serve.time, end, first_impact, after)
        records.append(record)
    return records


def _in_region(frames: list) -> np.ndarray:
    """(F,) bool: the truth lies in the COVERAGE ellipse of each frame's position covariance
    about its weighted mean."""
    flags = np.zeros(len(frames), dtype=bool)
    for k, frame in enumerate(frames):
        offset = frame.truth[:2] - frame.belief.mean[:2]
        covariance = np.asarray(frame.belief.position_covariance) + 1e-12 * np.eye(2)
        flags[k] = float(offset @ np.linalg.solve(covariance, offset)) <= COVERAGE_RADIUS2
    return flags


def _after_bat_impacts(record: ServeRecord, world: WorldConfig, shapes: ShapeCatalog,
                       serve_time: float, end: float, truth: np.ndarray, elapsed: np.ndarray,
                       mean_error: np.ndarray, bat_impacts: np.ndarray,
                       impacts: np.ndarray) -> None:
    """The weighted mean's error AFTER_IMPACT s after each bat impact of the serve that is
    followed by that much flight, and the Van Trees bound then: an observer told the state at
    the first frame after the impact but its velocity, which it knows but for the impact
    noise (sigma_P / m per component)."""
    velocity_noise = max(world.impulse_noise_stddev / float(shapes.mass[record.shape]), 1e-9)
    for t in bat_impacts[(bat_impacts > serve_time) & (bat_impacts <= end)]:
        later = impacts[impacts > t]
        if (len(later) and later[0] <= t + AFTER_IMPACT) or end <= t + AFTER_IMPACT:
            continue
        error = _at(elapsed, mean_error, t - serve_time + AFTER_IMPACT)
        first = np.flatnonzero(elapsed > t - serve_time)
        if math.isnan(error) or not len(first):
            continue
        k = int(first[0])
        bound = flight_position_bound(world, shapes, truth[k],
                                      t - serve_time + AFTER_IMPACT - elapsed[k],
                                      velocity_prior_stddev=velocity_noise)
        record.impact_errors.append(error)
        record.impact_bounds.append(float(np.sqrt(np.trace(bound))))


def _entropy_figures(record: ServeRecord, run: Run, serve_time: float, end: float,
                     first_impact: float, impacts: np.ndarray) -> None:
    """The entropy's least-squares slope in the serve's impact-free flight (from 0.5 s on) and
    its largest rise within 0.5 s of each impact."""
    times = np.array([f.time for f in run.frames])
    entropy = np.array([f.belief.entropy for f in run.frames])
    flight = (times > serve_time + 0.5) & (times < serve_time + min(first_impact, 30.0)) & (
        times <= end)
    if flight.sum() >= 25:
        record.entropy_slope = float(np.polyfit(times[flight], entropy[flight], 1)[0])
    for t in impacts:
        before = np.flatnonzero(times < t)
        window = (times > t) & (times <= t + 0.5)
        if len(before) and window.any():
            record.entropy_jumps.append(float(entropy[window].max() - entropy[before[-1]]))


def _shape_observers(run: Run, frames: list, elapsed: np.ndarray, shape: int,
                     first_impact: float, world: WorldConfig, shapes: ShapeCatalog,
                     rng: np.random.Generator, samples: int = SHAPE_OBSERVER_SAMPLES) -> dict:
    """The two shape observers of :mod:`.information` on one serve: ``pose_known_time``, when
    the one knowing the pose identifies the shape within the impact-free flight (at most
    SILHOUETTE_WINDOW); and of the one knowing the serve's state (run to OBSERVER_HORIZON
    after the serve, or its end): ``start_known_time`` and ``start_known_claim`` (within
    BOUNCE_WINDOW of the first impact, nan / None without an impact or when that window ends
    after its run), ``start_known_score`` at its end, ``window_top`` (its largest
    posterior SHAPE_WINDOW after the serve) and ``scores`` (at SCORE_TIMES); ``samples`` per
    shape."""
    readings = [f.readings for f in frames]
    window = elapsed <= min(first_impact, SILHOUETTE_WINDOW)
    pose_known = shape_posterior_knowing_the_pose(
        world, shapes, np.array([f.truth for f in frames])[window],
        [r for r, w in zip(readings, window) if w])
    reach = elapsed <= OBSERVER_HORIZON + 1e-9
    times, reached = np.array([f.time for f in frames])[reach], [
        r for r, w in zip(readings, reach) if w]
    spin_rng, bayes_rng = rng.spawn(2)  # the observer knowing the start keeps its own draws
    posterior = shape_posterior_knowing_the_start(
        Simulator(world, shapes), world, frames[0].truth, frames[0].time, times, reached,
        run.bat_history, rng, samples=samples)
    flying = window[reach]  # the impact-free flight's frames, leading the reached ones
    seen = {"pose_known_time": _first(elapsed[window], pose_known[:, shape] >= IDENTIFIED)}
    for name, observer, observer_rng in (("spin_known", shape_posterior_knowing_the_spin,
                                          spin_rng),
                                         ("bayes", shape_posterior_knowing_the_serves,
                                          bayes_rng)):
        inferred, effective = observer(
            Simulator(world, shapes), world, frames[0].truth, frames[0].time, times, reached,
            run.bat_history, int(np.count_nonzero(flying)), observer_rng, samples=samples)
        seen.update(_flight_observer_figures(name, inferred, effective, shape,
                                             elapsed[reach], flying))
    seen |= {"start_known_time": math.nan, "start_known_claim": None,
             "start_known_score": math.nan,
             "window_top": _at(elapsed[reach], posterior.max(axis=1), SHAPE_WINDOW),
             "scores": np.array([_at(elapsed[reach], shape_scores(posterior[:, shape],
                                                                  posterior.shape[1]), t)
                                 for t in SCORE_TIMES])}
    if first_impact + BOUNCE_WINDOW <= min(OBSERVER_HORIZON, elapsed[-1]) + 1e-9:
        bounce = elapsed[reach] <= first_impact + BOUNCE_WINDOW
        seen["start_known_time"] = _first(elapsed[reach][bounce],
                                          posterior[bounce, shape] >= IDENTIFIED)
        seen["start_known_claim"] = _first_claim(posterior[bounce], shape)[1]
        seen["start_known_score"] = shape_score(posterior[bounce][-1, shape],
                                                posterior.shape[1])
    return seen


def _flight_observer_figures(name: str, posterior: np.ndarray, effective: np.ndarray,
                             shape: int, elapsed: np.ndarray, flying: np.ndarray) -> dict:
    """The figures of an observer that infers the flight, ``posterior`` (F, S) at the frames
    ``elapsed`` after the serve, ``flying`` those of the impact-free flight: when it identifies
    the shape in that flight, its top and true-shape posterior SHAPE_WINDOW after the serve,
    and the fewest effective draws of the shapes left with MATTERS or more of its posterior
    at the flight's end (a shape the readings rule out bends the likelihood away from its
    fit, and its few count for nothing); keyed ``name`` + ``_time``, ``_window_top``,
    ``_window_true``, ``_effective``."""
    end = max(int(np.count_nonzero(flying)) - 1, 0)
    matters = posterior[end] >= MATTERS
    return {f"{name}_time": _first(elapsed[flying], posterior[flying, shape] >= IDENTIFIED),
            f"{name}_window_top": _at(elapsed, posterior.max(axis=1), SHAPE_WINDOW),
            f"{name}_window_true": _at(elapsed, posterior[:, shape], SHAPE_WINDOW),
            f"{name}_effective": (float(effective[matters].min()) if matters.any()
                                  else math.nan)}


def observer_spacing(world: WorldConfig) -> float:
    """[m] grid spacing of the observer knowing all but the position, for these cameras."""
    return OBSERVER_SPACING * min(camera.noise_stddev for camera in world.cameras)


def observer_grid_points(world: WorldConfig) -> int:
    """Grid points of that observer over the serve's box."""
    spacing = observer_spacing(world)
    (x_low, x_high), (y_low, y_high) = world.serve.x_range, world.serve.y_range
    return int((math.floor((x_high - x_low) / spacing + 1e-9) + 1)
               * (math.floor((y_high - y_low) / spacing + 1e-9) + 1))


def observer_is_local(world: WorldConfig) -> bool:
    """Whether the observer's prior is a box about the object (LOCAL_HALF_WIDTH), the serve's
    box needing more than OBSERVER_POINTS grid points."""
    return observer_grid_points(world) > OBSERVER_POINTS


def position_observer_chances(world: WorldConfig, shapes: ShapeCatalog, run_seed: int,
                              duration: float, kidnaps: tuple,
                              spacing: float | None = None) -> dict:
    """What the observer who knows all but the position could achieve on the serves of run
    ``run_seed``'s twin without impact noise (the same serves: the world draws them from a
    stream of its own), as the upper bounds of :func:`largest_disk_mass`, by (serve index,
    seconds after the serve):

    - ``(index, FLIGHT)``: a tuple, within each of FLIGHT_RADII after FLIGHT s of impact-free
      flight, for every serve that flies that long (the twin's flight is the run's, so these
      are exact);
    - ``(index, FOUND_WINDOW)``: within FOUND of the truth FOUND_WINDOW s after a re-serve
      that lasts so long;
    - ``("edge", index)``: the largest posterior weight on the grid's outer ring at those
      times.

    The observer's prior is the serve's box, moved by the object's displacement between the
    serve and the first frame, or (:func:`observer_is_local`) the box of LOCAL_HALF_WIDTH about
    the first frame's position; ``spacing`` defaults to :func:`observer_spacing`."""
    spacing = observer_spacing(world) if spacing is None else spacing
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
                ends.setdefault(within[-1], []).append((window, radii))
        if not ends:
            continue  # the serve ended sooner
        frames = frames[:max(ends) + 1]
        start = frames[0].truth
        if observer_is_local(world):
            box = grid_about(start[:2], LOCAL_HALF_WIDTH, spacing)
        else:
            dx, dy = start[0] - serve.x, start[1] - serve.y
            box = (x_range[0] + dx, x_range[1] + dx, y_range[0] + dy, y_range[1] + dy)
        posteriors = position_posteriors_knowing_the_rest(
            simulator, quiet, start, frames[0].time, np.array([f.time for f in frames]),
            [f.readings for f in frames], twin.bat_history, box, spacing)
        for k, (positions, weights, edge) in enumerate(posteriors):
            for window, radii in ends.get(k, ()):
                caps = tuple(largest_disk_mass(positions, weights, r)[1] for r in radii)
                chances[(index, window)] = caps if window == FLIGHT else caps[0]
                chances[("edge", index)] = max(chances.get(("edge", index), 0.0), edge)
    return chances


def shape_score(p_true: float, shapes: int) -> float:
    """The log score of a shape posterior against the uniform prior [bits]: log2(p_true *
    shapes), p_true floored at SCORE_FLOOR. Its mean over serves is a proper score: no
    posterior earns more on average than the one calibrated on what it was shown, and an
    overconfident one loses on its wrong bets more than it gains on its right ones."""
    return math.log2(max(float(p_true), SCORE_FLOOR) * shapes)


def shape_scores(p_true: np.ndarray, shapes: int) -> np.ndarray:
    """:func:`shape_score` of each of ``p_true`` (F,)."""
    return np.log2(np.maximum(np.asarray(p_true, dtype=float), SCORE_FLOOR) * shapes)


def _first_claim(posterior: np.ndarray, shape: int) -> tuple[int | None, bool | None]:
    """The first row of an (F, S) posterior in which some shape reaches IDENTIFIED, and whether
    that shape is ``shape``; ``(None, None)`` when none does."""
    claims = np.flatnonzero(posterior.max(axis=1) >= IDENTIFIED)
    if not len(claims):
        return None, None
    return int(claims[0]), int(np.argmax(posterior[claims[0]])) == shape


def window_top_shape(record) -> float:
    """The filter's most probable shape SHAPE_WINDOW after the serve (nan when it ended
    sooner)."""
    return _at(record.elapsed, np.argmax(record.shape_posterior, axis=1).astype(float),
               SHAPE_WINDOW)


def _at(elapsed: np.ndarray, values: np.ndarray, when: float) -> float:
    """``values`` at the frame nearest ``when`` [s since the serve]; nan when the frames end
    before it."""
    if not len(elapsed) or elapsed[-1] < when - 1e-6:
        return math.nan
    return float(values[np.argmin(np.abs(elapsed - when))])


def _first(elapsed: np.ndarray, reached: np.ndarray) -> float:
    hits = np.flatnonzero(reached)
    return float(elapsed[hits[0]]) if len(hits) else math.inf


def trial_records(world: WorldConfig, estimators: list[EstimatorConfig], duration: float,
                  kidnap: float, run_seed: int, position_observer: bool = True,
                  shape_samples: int = SHAPE_OBSERVER_SAMPLES, keep_run: bool = False
                  ) -> tuple[list, list, float]:
    """One seeded trial with each of ``estimators``: per estimator, the serves' figures and
    (``keep_run``, with particle snapshots at 10 Hz for the figures) the run, else None. The
    observers, which depend on the world's run alone, are run once for all estimators;
    ``position_observer`` False leaves out the one who knows all but the position (its
    figures nan)."""
    shapes = ShapeCatalog(density=world.density)
    observers = {}
    position_known = (position_observer_chances(world, shapes, run_seed, duration, (kidnap,))
                      if position_observer else {})
    records, runs = [], []
    for estimator in estimators:
        run = run_lockstep(world, estimator, duration, run_seed, kidnap_times=(kidnap,),
                           snapshot_every=5 if keep_run else 0)
        records.append(serve_records(run, run_seed, world, shapes, run_seed, observers,
                                     position_known, shape_samples))
        run.estimator = None  # the filter and its simulator stay in this process
        runs.append(run if keep_run else None)
    edges = [v for k, v in position_known.items() if k[0] == "edge"]
    return records, runs, max(edges, default=math.nan)


def evaluate(world: WorldConfig, estimators: list[EstimatorConfig], trials: int,
             duration: float, kidnap: float, seed: int, progress=None,
             position_observer: bool = True, shape_samples: int = SHAPE_OBSERVER_SAMPLES,
             jobs: int = 1) -> tuple[list[list[ServeRecord]], list[Run], float]:
    """Trials ``seed``, ``seed + 1``, ... (:func:`trial_records`), in ``jobs`` processes.
    Returns, per estimator, every serve's figures and the first trial's run; and the largest
    posterior weight on the position observer's grid edge (nan when not run)."""
    arguments = [(world, estimators, duration, kidnap, seed + trial, position_observer,
                  shape_samples, trial == 0) for trial in range(trials)]
    records = [[] for _ in estimators]
    first_runs, edge = None, math.nan
    if jobs > 1:
        import multiprocessing
        # spawn: the compiled kernels' OpenMP runtime is not fork-safe (core/parallel_rows.py)
        pool = multiprocessing.get_context("spawn").Pool(jobs)
        results = pool.imap(_trial_star, arguments)
    else:
        pool, results = None, map(_trial_star, arguments)
    try:
        for done, (per_estimator, runs, trial_edge) in enumerate(results, start=1):
            for column, serve_figures in zip(records, per_estimator):
                column.extend(serve_figures)
            first_runs = runs if first_runs is None else first_runs
            edge = trial_edge if math.isnan(edge) else max(edge, trial_edge)
            if progress:
                progress(done, trials)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return records, first_runs, edge


def _trial_star(arguments):
    return trial_records(*arguments)


# The table's rows: (key, figure, unit, target). Units: "%" a fraction, "m", "bits", "s", "n"
# a count; a target "" is a row kept for context.
ROWS = (
    ("identified", "shape: p(true shape) >= 0.9, 3 s after the serve", "%", ">= 90 %"),
    ("identified_calibrated", "... the Bayes posterior itself (the serve's distribution "
     "known, no more): what the posterior a filter approximates reaches", "%", ""),
    ("identified_spin_known", "... for an observer who also knows the serve's angle and spin",
     "%", ""),
    ("identified_start_known", "... for an observer who also knows where the object is",
     "%", ""),
    ("top_right", "... serves whose most probable shape then is the true one: a forecast that "
     "puts that frequency on its most probable shape is calibrated, and reaches the row from "
     "90 %", "%", ""),
    ("worst_score", "shape: mean log score on the true shape, at its worst time 1-4 s after "
     "the serve (0 = the prior)", "bits", "> 0"),
    ("worst_score_time", "... that worst time, after the serve", "s", ""),
    ("claims_right", "calibration: posteriors >= 0.9 on any shape (all frames) that are on "
     "the true shape", "%", ">= 85 %"),
    ("claims_expected", "... what a calibrated filter would reach on them (their mean "
     "posterior)", "%", ""),
    ("claims", "... such posteriors (frames)", "n", ""),
    ("coverage", "calibration: true position inside the 90 % ellipse of the position "
     "covariance, all in-play frames", "%", "80-97 %"),
    ("coverage_settled", "... frames 1 s or more after the serve", "%", "80-97 %"),
    ("flight_error", "position: median error of the weighted mean after 2 s of impact-free "
     "flight", "m", "<= 0.02 m"),
    ("flight_within", "... flights with the weighted mean within 0.02 m then", "%", ""),
    ("flight_floor", "... below this no estimator's median error can be", "m", ""),
    ("flight_best_error", "... the best particle's median error then", "m", ""),
    ("flights", "... impact-free flights of 2 s", "n", ""),
    ("impact_error", "position: median error of the weighted mean 0.5 s after a bat impact "
     "(0.5 s of flight)", "m", "<= 0.05 m"),
    ("impacts", "... such bat impacts", "n", ""),
    ("found", "re-serve: weighted mean within 0.1 m, 1 s after the re-serve", "%", ">= 90 %"),
    ("found_best", "... the best particle within 0.1 m then", "%", ""),
    ("reserves", "... re-serves", "n", ""),
    ("bounce_identified", "shape identified (0.9) within 3 s of the first impact (serves with "
     "one)", "%", ""),
    ("bounce_score", "mean log score 3 s after the first impact", "bits", ""),
    ("first_claim_right", "serves whose first claim (0.9) named the true shape", "%", ""),
    ("flight_identified", "shape identified in the impact-free flight (at most 3 s)", "%", ""),
    ("entropy_falls", "serves whose entropy falls in impact-free flight", "%", ""),
    ("entropy_rises", "impacts after which the entropy rises within 0.5 s", "%", ""),
    ("serves", "serves", "n", ""),
)


def summary(records: list[ServeRecord]) -> dict:
    """The filter's figures over all serves, by the keys of ROWS."""
    reserves = [r for r in records if r.index > 1]
    flights = [r for r in records if not math.isnan(r.flight_mean_error)]
    bounced = [r for r in records if math.isfinite(r.first_impact)]
    slopes = [r.entropy_slope for r in records if not math.isnan(r.entropy_slope)]
    jumps = [j for r in records for j in r.entropy_jumps]
    scores = _mean_over_serves([r.scores for r in records])
    worst = int(np.nanargmin(scores)) if np.isfinite(scores).any() else None
    claimed = np.concatenate([r.shape_posterior.max(axis=1)[r.shape_posterior.max(axis=1)
                                                            >= IDENTIFIED] for r in records])
    right = np.concatenate([(np.argmax(r.shape_posterior, axis=1) == r.shape)[
        r.shape_posterior.max(axis=1) >= IDENTIFIED] for r in records])
    settled = [r.in_region[r.elapsed >= SETTLED] for r in records]
    return {
        "identified": _fraction([r.window_shape_probability >= IDENTIFIED for r in records
                                 if not math.isnan(r.window_shape_probability)]),
        "identified_calibrated": None,
        "identified_spin_known": None,
        "identified_start_known": None,
        "top_right": _fraction([top == r.shape for r in records
                                if not math.isnan(top := window_top_shape(r))]),
        "worst_score": scores[worst] if worst is not None else math.nan,
        "worst_score_time": SCORE_TIMES[worst] if worst is not None else math.nan,
        "claims_right": _fraction(right),
        "claims_expected": _mean(claimed),
        "claims": len(claimed),
        "coverage": _fraction(np.concatenate([r.in_region for r in records])),
        "coverage_settled": _fraction(np.concatenate(settled)),
        "flight_error": _median([r.flight_mean_error for r in flights]),
        "flight_within": _fraction([r.flight_mean_error <= FLIGHT_TARGET for r in flights]),
        "flight_floor": math.nan,
        "flight_best_error": _median([r.flight_best_error for r in flights]),
        "flights": len(flights),
        "impact_error": _median([e for r in records for e in r.impact_errors]),
        "impacts": sum(len(r.impact_errors) for r in records),
        "found": _fraction([r.found_mean_error <= FOUND for r in reserves
                            if not math.isnan(r.found_mean_error)]),
        "found_best": _fraction([r.found_best_error <= FOUND for r in reserves
                                 if not math.isnan(r.found_best_error)]),
        "reserves": len(reserves),
        "bounce_identified": _fraction([r.shape_time <= r.first_impact + BOUNCE_WINDOW
                                        for r in bounced]),
        "bounce_score": _mean([r.shape_score for r in bounced]),
        "first_claim_right": _fraction([r.claim_right for r in records
                                        if r.claim_right is not None]),
        "flight_identified": _fraction([r.shape_time <= min(r.first_impact, SILHOUETTE_WINDOW)
                                        for r in records]),
        "entropy_falls": _fraction([s < 0 for s in slopes]),
        "entropy_rises": _fraction([j > 0 for j in jumps]),
        "serves": len(records),
    }


def bounds(records: list[ServeRecord], worst_score_time: float = math.nan) -> dict:
    """The bound each row is held against, by the keys of ROWS: ``(what it is, value)``. They
    depend on the world's runs alone, not on the filter (``worst_score_time``: the filter's
    worst time, at which the observer's score is quoted)."""
    reserves = [r for r in records if r.index > 1]
    flights = [r for r in records if not math.isnan(r.flight_mean_error)]
    bounced = [r for r in records if math.isfinite(r.first_impact)]
    caps = [r.rest_known_flight_chances for r in flights if r.rest_known_flight_chances]
    flight_caps = np.mean(caps, axis=0) if caps else np.full(len(FLIGHT_RADII), math.nan)
    scores = _mean_over_serves([r.start_known_scores for r in records])
    at_worst = (scores[SCORE_TIMES.index(worst_score_time)]
                if worst_score_time in SCORE_TIMES else math.nan)
    return {
        "identified": ("at most (any estimator), the Bayes posterior's top", _mean(
            [r.bayes_window_top for r in records if not math.isnan(r.bayes_window_top)])),
        "identified_calibrated": ("the exact posterior", _fraction(
            [r.bayes_window_true >= IDENTIFIED for r in records
             if not math.isnan(r.bayes_window_true)])),
        # The true shape's posterior is the top one exactly when the true shape is the top.
        "top_right": ("the Bayes posterior's", _fraction(
            [r.bayes_window_true == r.bayes_window_top for r in records
             if not math.isnan(r.bayes_window_top)])),
        "identified_spin_known": ("at most", _mean(
            [r.spin_known_window_top for r in records
             if not math.isnan(r.spin_known_window_top)])),
        "identified_start_known": ("at most", _mean(
            [r.start_known_window_top for r in records
             if not math.isnan(r.start_known_window_top)])),
        "worst_score": ("at most, at that time (first column)", at_worst),
        "claims_right": ("calibrated", IDENTIFIED),
        "coverage": ("calibrated", COVERAGE),
        "coverage_settled": ("calibrated", COVERAGE),
        "flight_error": ("Cramér-Rao (unbiased, no prior)", _median(
            [r.flight_bound for r in flights])),
        "flight_within": ("at most", flight_caps[FLIGHT_RADII.index(FLIGHT_TARGET)]),
        "flight_floor": ("observer's caps", _median_error_exceeds(flight_caps)),
        "impact_error": ("Van Trees, rms (any estimator)", _median(
            [b for r in records for b in r.impact_bounds])),
        "found": ("at most", _mean([r.rest_known_found_chance for r in reserves
                                    if not math.isnan(r.rest_known_found_chance)])),
        "bounce_identified": ("observer knowing the serve's state (bounced in 1 s)", _fraction(
            [r.start_known_shape_time <= r.first_impact + BOUNCE_WINDOW for r in bounced
             if not math.isnan(r.start_known_shape_time)])),
        "bounce_score": ("the same observer", _mean(
            [r.start_known_shape_score for r in bounced
             if not math.isnan(r.start_known_shape_score)])),
        "first_claim_right": ("the same observer", _fraction(
            [r.start_known_claim_right for r in bounced
             if r.start_known_claim_right is not None])),
        "flight_identified": ("the Bayes posterior", _fraction(
            [math.isfinite(r.bayes_shape_time) for r in records])),
    }


def _mean_over_serves(rows: list) -> np.ndarray:
    """(T,) the mean over serves of per-serve (T,) figures, each time over the serves lasting
    that long; nan where fewer than half of them do."""
    values = np.array(rows, dtype=float).reshape(len(rows), -1)
    lasting = np.isfinite(values).sum(axis=0)
    with np.errstate(invalid="ignore"):
        mean = np.nansum(values, axis=0) / np.maximum(lasting, 1)
    return np.where(lasting >= 0.5 * max(len(rows), 1), mean, math.nan)


def reliability(records: list[ServeRecord], bins: int = 10
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The shape posterior's reliability over every frame and shape of ``records``: the
    probabilities the filter gave each shape, binned in ``bins`` equal bins of [0, 1], and how
    often the shape was the true one. Returns (edges (bins + 1,), mean claimed (bins,),
    observed frequency (bins,), counts (bins,)); nan in empty bins. Frames are not
    independent (one serve gives hundreds), so the counts overstate the evidence."""
    claimed = np.concatenate([r.shape_posterior.ravel() for r in records])
    true = np.concatenate([(np.arange(r.shape_posterior.shape[1]) == r.shape)[None, :]
                           .repeat(len(r.shape_posterior), axis=0).ravel() for r in records])
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.searchsorted(edges, claimed, side="right") - 1, 0, bins - 1)
    counts = np.bincount(which, minlength=bins)
    with np.errstate(invalid="ignore"):
        mean = np.bincount(which, claimed, bins) / counts
        frequency = np.bincount(which, true.astype(float), bins) / counts
    return edges, mean, frequency, counts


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


def _cell(value, unit: str) -> str:
    if value is None:
        return ""
    if isinstance(value, float) and math.isnan(value):
        return "n/a"
    if unit == "%":
        return f"{100 * value:.1f} %"
    if unit == "m":
        return f"{value:.3f} m"
    if unit == "bits":
        return f"{value:+.2f} bits"
    if unit == "s":
        return f"{value:.1f} s"
    return f"{int(value):,}"


def format_table(columns: dict, bound: dict, title: str) -> str:
    """A Markdown table: rows = ROWS' figures, columns = the target, the filter at each
    particle count (``columns``: {count: :func:`summary`}), and the bound (:func:`bounds`)."""
    header = ["figure", "target", *(f"N = {count:,}" for count in columns), "bound"]
    lines = [title, "", "| " + " | ".join(header) + " |",
             "|" + " --- |" * len(header)]
    for key, figure, unit, target in ROWS:
        what, value = bound.get(key, ("", None))
        cells = [figure, target, *(_cell(figures[key], unit) if key != "flight_floor" else "—"
                                   for figures in columns.values()),
                 f"{what}: {_cell(value, unit)}" if what else ""]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog="python -m planar_batting_ros.experiments.estimation",
        description="Measure the particle filter on seeded headless serves of the rig.")
    parser.add_argument("--world", default=None, metavar="FILE",
                        help="world YAML, e.g. config/paper_world.yaml (default: "
                             "config/world.yaml's defaults)")
    parser.add_argument("--trials", type=int, default=20, help="seeded runs (default 20)")
    parser.add_argument("--particles", type=int, nargs="+", default=[2000, 200],
                        help="particle counts to measure (default 2000 200)")
    parser.add_argument("--duration", type=float, default=12.0,
                        help="sim seconds per run (default 12)")
    parser.add_argument("--kidnap", type=float, default=6.0,
                        help="sim second at which the object is taken off the table (default 6)")
    parser.add_argument("--seed", type=int, default=0, help="first trial's seed (default 0)")
    parser.add_argument("--plots", default=None, metavar="DIR",
                        help="directory for PNG figures")
    parser.add_argument("--no-position-observer", dest="position_observer",
                        action="store_false",
                        help="leave out the observer who knows all but the position (seconds "
                             "a serve; its bounds print n/a)")
    parser.add_argument("--shape-samples", type=int, default=SHAPE_OBSERVER_SAMPLES,
                        help="Monte Carlo samples per shape of the shape observers knowing "
                             "the serve's state, its angle and spin, or only its distribution "
                             f"(default {SHAPE_OBSERVER_SAMPLES})")
    parser.add_argument("--jobs", type=int, default=1,
                        help="worker processes, one trial each at a time (default 1)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="set a filter parameter (config/estimator.yaml lists them), e.g. "
                             "roughening=0.4; repeatable")
    args = parser.parse_args(argv)
    args.param = _filter_parameters(parser, args.param)
    if args.trials < 1 or args.duration <= 0 or min(args.particles) < 7 or (
            args.shape_samples < 1) or args.jobs < 1:
        parser.error("--trials >= 1, --duration > 0, --particles >= 7, --shape-samples >= 1 "
                     "and --jobs >= 1 are required")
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


def _observer_note(world: WorldConfig, position_observer: bool) -> str:
    """How the observer knowing all but the position is run, for the user."""
    if not position_observer:
        return ("note: the observer who knows all but the position is not run (its bounds "
                "print n/a): --no-position-observer")
    spacing = observer_spacing(world)
    if observer_is_local(world):
        return (f"note: the observer who knows all but the position runs on a grid of "
                f"{spacing:g} m over the box of {LOCAL_HALF_WIDTH:g} m about the object "
                f"(the serve's box would need {observer_grid_points(world):,} points)")
    return (f"note: the observer who knows all but the position runs on a grid of "
            f"{spacing:g} m over the serve's box ({observer_grid_points(world):,} points)")


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        world = load_world_config(args.world).validate()
        estimators = [EstimatorConfig(**{"particle_count": count, **args.param}).validate()
                      for count in args.particles]
        print(_observer_note(world, args.position_observer), file=sys.stderr)
        records, runs, edge = evaluate(world, estimators, args.trials, args.duration,
                                       args.kidnap, args.seed, _progress,
                                       args.position_observer, args.shape_samples, args.jobs)
        if not math.isnan(edge):
            verdict = "negligible" if edge <= EDGE_WEIGHT else "NOT negligible: widen the box"
            print(f"note: largest observer posterior weight on its grid's edge: {edge:.1e} "
                  f"({verdict})", file=sys.stderr)
        for who, key in (("the angle and spin", "spin_known_effective"),
                         ("only the serve's distribution", "bayes_effective")):
            effective = [getattr(r, key) for r in records[0]]
            if effective:
                print(f"note: the observer knowing {who} keeps at least "
                      f"{min(effective):.0f} effective samples of {args.shape_samples} per "
                      f"shape that keeps {MATTERS:.0%} of its posterior in flight (median over "
                      f"serves of its fewest: "
                      f"{np.median(effective):.0f})", file=sys.stderr)
        columns = {count: summary(serves) for count, serves in zip(args.particles, records)}
        first = args.particles[0]
        cameras = ", ".join(f"{c.name} (noise {c.noise_stddev:g})" for c in world.cameras)
        print(format_table(columns, bounds(records[0], columns[first]["worst_score_time"]),
                           f"{args.world or 'default world'}: cameras {cameras}; "
                           f"{args.trials} trials from seed {args.seed}"
                           + "".join(f", {k} {v}" for k, v in args.param.items())),
              flush=True)
        if args.plots:
            _write_plots(args.plots, world, args.particles, records, runs)
    except PlanarBattingError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


def _write_plots(directory: str, world: WorldConfig, counts: list, records: list,
                 runs: list) -> None:
    from planar_batting_ros.plotting import reliability_figure, write_estimation_figures
    for count, run in zip(counts, runs):
        for path in write_estimation_figures(run, world, directory, f"n{count}"):
            print(f"  wrote {path}", file=sys.stderr)
    path = reliability_figure({count: reliability(serves) for count, serves in
                               zip(counts, records)}, f"{directory}/reliability.png")
    print(f"  wrote {path}", file=sys.stderr)


def _progress(done: int, total: int) -> None:
    print(f"\r  trial {done}/{total}", end="" if done < total else "\n", file=sys.stderr,
          flush=True)


if __name__ == "__main__":
    sys.exit(main())
