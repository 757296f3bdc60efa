"""Our Table I beside the paper's: the sums side by side, and the paper's orderings tested on
paired trials.

    python -m planar_batting_ros.experiments.paper_comparison RESULTS/trials.csv

Trial ``i`` of every strategy runs on the same serves (common random numbers), so two
strategies' passes in trial ``i`` are a paired sample. An ordering "X above Y" is tested on
the per-trial difference of the passes summed over every delta: it *holds* when the 95 %
Student-t interval of the mean difference lies above 0, is *reversed* when it lies below, and
is *unresolved* when it holds 0. The paper's orderings (§VI-D): A at least B, B above C above
D, every closed-loop strategy (A-D) above every open-loop one (E-J), E the best open loop.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from planar_batting_ros.errors import ConfigError, exit_with
from planar_batting_ros.experiments.batting import PAPER_TABLE_I, confidence_interval
from planar_batting_ros.planning.strategies import STRATEGIES

CLOSED, OPEN = "ABCD", "EFGHIJ"
# (above, below, what the paper says): "at least" is tested as "not reversed".
ORDERINGS = [("A", "B", "at least"), ("B", "C", "above"), ("C", "D", "above"),
             *((c, o, "above") for c in CLOSED for o in OPEN),
             *(("E", o, "above") for o in OPEN[1:])]


def read_trials(path: Path):
    """``(deltas, {strategy: {trial: passes per delta}})`` from an experiment's
    ``trials.csv``."""
    try:
        with open(path, newline="") as stream:
            reader = csv.DictReader(stream)
            rows = list(reader)
    except OSError as error:
        raise ConfigError(f"cannot read the trials file {str(path)!r}: {error.strerror}"
                          ) from error
    columns = [k for k in reader.fieldnames or () if k.startswith("delta_")]
    if not columns:
        raise ConfigError(f"{path}: not an experiment's trials.csv (no delta_ columns)")
    deltas = [float(k.removeprefix("delta_")) for k in columns]
    out: dict[str, dict[int, np.ndarray]] = {}
    for row in rows:
        try:
            passes = np.array([int(row[k]) for k in columns])
            out.setdefault(row["strategy"], {})[int(row["trial"])] = passes
        except (KeyError, ValueError, TypeError) as error:
            raise ConfigError(f"{path}: not an experiment's trials.csv (a row without a "
                              f"strategy, a trial and whole counts: {error})") from error
    return deltas, out


def by_trial(results) -> dict[str, dict[int, np.ndarray]]:
    """``{strategy: {trial: passes per delta}}`` of the experiment's TrialResults."""
    out: dict[str, dict[int, np.ndarray]] = {}
    for r in results:
        out.setdefault(r.strategy, {})[r.trial] = np.asarray(r.passes)
    return out


def paired_difference(trials: dict[str, dict[int, np.ndarray]], above: str, below: str):
    """(mean, half-width of its 95 % interval, pairs) of the per-trial difference of the total
    passes; None when the two strategies share fewer than two trials."""
    shared = sorted(set(trials.get(above, {})) & set(trials.get(below, {})))
    if len(shared) < 2:
        return None
    diff = np.array([[trials[above][i].sum() - trials[below][i].sum()] for i in shared])
    mean, half = confidence_interval(diff)
    return float(mean[0]), float(half[0]), len(shared)


def verdict(mean: float, half: float, relation: str) -> str:
    if mean - half > 0:
        return "holds"
    if mean + half < 0:
        return "reversed"
    return "holds (not reversed)" if relation == "at least" else "unresolved"


def comparison_markdown(trials: dict[str, dict[int, np.ndarray]], deltas) -> str:
    """The side-by-side sums and the orderings' tests, as Markdown."""
    shown = [k for k, d in enumerate(deltas) if round(d, 2) in (0.07, 0.10, 0.15)]
    head = " | ".join(f"ours {deltas[k]:.2f} | paper {deltas[k]:.2f}" for k in shown)
    lines = ["Beside the paper's Table I (sums; the paper's over 10 trials of 200 s):", "",
             f"| strategy | trials | {head} |", "|---" * (2 + 2 * len(shown)) + "|"]
    for name in STRATEGIES:
        if name not in trials:
            continue
        sums = np.sum(list(trials[name].values()), axis=0)
        cells = " | ".join(f"{sums[k]} | {PAPER_TABLE_I[name][k]}" for k in shown)
        lines.append(f"| {name} | {len(trials[name])} | {cells} |")
    lines += ["", "The paper's orderings, on paired trials (total passes over every delta per "
              "trial, mean difference with its 95 % interval):", "",
              "| ordering | mean difference | pairs | verdict |", "|---|---|---|---|"]
    tallies: dict[str, list[str]] = {}
    for above, below, relation in ORDERINGS:
        tested = paired_difference(trials, above, below)
        if tested is None:
            continue
        mean, half, pairs = tested
        result = verdict(mean, half, relation)
        if above in CLOSED and below in OPEN:
            tallies.setdefault("closed above open", []).append(result)
            continue
        lines.append(f"| {above} {relation} {below} | {mean:+.1f} ± {half:.1f} | {pairs} | "
                     f"{result} |")
    for label, results in tallies.items():
        counts = ", ".join(f"{results.count(v)} {v}" for v in dict.fromkeys(results))
        lines.append(f"| {label} (each of A-D against each of E-J) | | | {counts} of "
                     f"{len(results)} pairs |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trials_csv", type=Path, help="an experiment's trials.csv")
    args = parser.parse_args(argv)
    deltas, trials = read_trials(args.trials_csv)
    if not trials:
        raise ConfigError(f"{args.trials_csv}: no trials in it")
    print(comparison_markdown(trials, deltas), end="")
    return 0


if __name__ == "__main__":
    exit_with(main, "paper_comparison")
