"""The experiment: strategies by name, bad input, reproducible tables, the Dask executor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planar_batting_ros import cli
from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.errors import ConfigError
from planar_batting_ros.experiments import batting as experiment
from planar_batting_ros.experiments import paper_comparison as comparison
from planar_batting_ros.planning.planner import PlannerConfig
from planar_batting_ros.planning.strategies import parse_strategies, strategy

# Open-loop trials are the cheap ones; two strategies x two trials of 4 s keep this short
# (seconds on a quiet machine; the limit allows for a shared one).
pytestmark = pytest.mark.timeout(900)
SPEC = dict(duration=4.0, world=WorldConfig(), particles=70, planner=PlannerConfig())


def specs(seed=0, names="E,I", trials=2):
    return experiment.make_specs(parse_strategies(names), trials, SPEC["duration"], seed,
                                 SPEC["world"], SPEC["particles"], SPEC["planner"])


def fingerprint(results):
    return [(r.strategy, r.trial, r.passes, r.serves, r.impacts, r.first_serve) for r in results]


def test_strategies_by_name_and_ranges():
    assert [s.name for s in parse_strategies("a, E-G ,J")] == ["A", "E", "F", "G", "J"]
    assert len(parse_strategies("all")) == 10
    assert strategy("B").planning_noise and not strategy("A").world_noise
    assert strategy("D").objective == "whole_set" and strategy("J").omega == 0.0
    with pytest.raises(ConfigError, match="unknown strategy"):
        parse_strategies("A,K")


@pytest.mark.parametrize("argv", [["--strategies", "Z"], ["--trials", "-1"],
                                  ["--world", "/nonexistent/world.yaml"], ["--bogus"],
                                  ["--amplitude", "big"]])
def test_bad_input_is_one_line_and_exit_2(argv, capsys, tmp_path):
    assert cli.main(["experiment", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]


def test_same_seed_same_table_and_every_strategy_on_the_same_serves():
    first = experiment.run_experiment(specs(), workers=1)
    again = experiment.run_experiment(specs(), workers=1)
    other = experiment.run_experiment(specs(seed=1), workers=1)
    assert fingerprint(first) == fingerprint(again)
    assert fingerprint(first) != fingerprint(other)
    deltas = SPEC["world"].goal.deltas
    assert experiment.markdown_table(first, deltas) == experiment.markdown_table(again, deltas)
    # Common random numbers: trial i of E and of I is served the same first object, and the
    # two trials differ.
    by = {(r.strategy, r.trial): r for r in first}
    for i in range(2):
        assert by[("E", i)].first_serve == by[("I", i)].first_serve
    assert by[("E", 0)].first_serve != by[("E", 1)].first_serve


def test_dask_local_cluster_gives_the_local_table():
    import distributed  # a pinned requirement: its absence is a broken install, not a skip
    local = experiment.run_experiment(specs(), workers=1)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        remote = experiment.run_experiment(specs(), scheduler=cluster.scheduler_address)
    assert fingerprint(remote) == fingerprint(local)


def test_confidence_interval_and_table_layout():
    counts = np.array([[1, 2], [3, 2], [2, 2]])
    mean, half = experiment.confidence_interval(counts)
    np.testing.assert_allclose(mean, [2, 2])
    assert half[1] == 0 and math.isclose(half[0], 4.302652729911275 * 1 / math.sqrt(3))
    results = [experiment.TrialResult("B", i, 0, tuple(c), 1, int(sum(c)), 0.0)
               for i, c in enumerate(counts)]
    table = experiment.markdown_table(results, (0.07, 0.08))
    assert "| B. bat best particle, with uncertainty in planning | 6 | 6 | 3 |" in table
    # Both tables are well-formed: every row has as many cells as its header.
    rows = [line for line in table.splitlines() if line.startswith("|")]
    heads = [k for k, line in enumerate(rows) if line.startswith("| strategy")]
    for start, end in zip(heads, heads[1:] + [len(rows)]):
        assert len({line.count("|") for line in rows[start:end]}) == 1, rows[start:end]


def test_the_papers_orderings_are_tested_on_paired_trials(tmp_path, capsys):
    """A beats B in every trial (holds); C and D tie on average with scatter (unresolved); E
    loses to F in every trial (reversed). Read back from a trials.csv as the command does."""
    rng = np.random.default_rng(0)
    results = []
    for i in range(8):
        base = rng.integers(0, 5, 9)
        noise = rng.integers(-3, 4)
        for name, passes in (("A", base + 2), ("B", base), ("C", base + noise),
                             ("D", base - noise), ("E", base), ("F", base + 1)):
            results.append(experiment.TrialResult(name, i, 0, tuple(int(v) for v in passes),
                                                  1, int(sum(passes)), 0.0))
    path = tmp_path / "trials.csv"
    path.write_text(experiment.trials_csv(results, SPEC["world"].goal.deltas))
    assert comparison.main([str(path)]) == 0
    text = capsys.readouterr().out
    cells = [[c.strip() for c in line.split("|")[1:-1]] for line in text.splitlines()
             if line.startswith("| ")]
    verdicts = {row[0]: row[-1] for row in cells if len(row) == 4}
    assert verdicts["A at least B"] == "holds"
    assert verdicts["C above D"] == "unresolved"
    assert verdicts["E above F"] == "reversed"
    assert "| A | 8 | " in text  # the side-by-side row: 8 trials of ours


def test_a_bad_trials_file_is_one_line(tmp_path):
    (tmp_path / "notes.csv").write_text("a,b\n1,2\n")
    for path in (tmp_path / "missing.csv", tmp_path / "notes.csv"):
        with pytest.raises(ConfigError, match="trials"):
            comparison.main([str(path)])
