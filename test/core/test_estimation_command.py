"""The estimation experiment's command line and its figures: one world file option, filter
parameters set from it, bad input refused in one line, every row of the table printed, and
the calibration figures computed as defined."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from planar_batting_ros.experiments import estimation


def run_command(argv) -> int:
    try:
        return estimation.main(argv)
    except SystemExit as exit:  # argparse's errors
        return exit.code


@pytest.mark.parametrize("setting, message", [
    ("foo=1", "expected NAME=VALUE with NAME one of centre_roughening, initial_frames,"),
    ("roughening", "expected NAME=VALUE"),
    ("roughening=-1", "roughening must be a number in [0.0, 10.0], got -1"),
    ("roughening=[1", "'[1' is not a number, word or list"),
    ("resampling=best", "resampling must be one of ['multinomial', 'systematic']"),
    ("particle_count=50", "--param particle_count: use --particles"),
    ("shape_switch_probability=0.1", "expected NAME=VALUE with NAME one of"),
])
def test_a_bad_filter_parameter_is_refused_in_one_line(setting, message, capsys):
    assert run_command(["--trials", "1", "--param", setting]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert message in last and "Traceback" not in last


@pytest.mark.parametrize("text, message", [
    (None, "No such file"),
    ("cameras: 3\n", "cameras"),
    ("camera: {noise_stddev: 0.1}\n", "cameras:"),
])
def test_a_bad_world_file_is_refused_in_one_line(text, message, tmp_path, capsys):
    path = tmp_path / "world.yaml"
    if text is not None:
        path.write_text(text)
    assert run_command(["--world", str(path), "--trials", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ") and message in err[-1]
    assert not any("Traceback" in line for line in err)


def test_a_short_run_prints_every_row_with_its_target_and_bound(tmp_path, capsys):
    """Two particle counts on the paper's world (one camera): the Markdown table has a row per
    figure, a column per count, the parameters set are in its title, and the plots (the
    reliability plot among them) are written."""
    argv = ["--world", "config/paper_world.yaml", "--trials", "1", "--particles", "70", "14",
            "--duration", "4", "--kidnap", "1", "--no-position-observer", "--shape-samples", "16",
            "--param", "roughening=0.5", "--plots", str(tmp_path)]
    assert run_command(argv) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert lines[0].startswith("config/paper_world.yaml: cameras side (noise 0.1)")
    assert lines[0].endswith("roughening 0.5")
    assert lines[2] == "| figure | target | N = 70 | N = 14 | bound |"
    rows = [line.split(" | ") for line in lines[4:]]
    assert [row[0].lstrip("| ") for row in rows] == [figure for _, figure, *_ in
                                                    estimation.ROWS]
    assert all(len(row) == 5 for row in rows)
    assert "not run (its bounds print n/a): --no-position-observer" in captured.err
    found = dict(zip((key for key, *_ in estimation.ROWS), rows))
    assert found["found"][-1].strip(" |") == "at most: n/a"
    assert found["serves"][2] == "2" and found["reserves"][2] == "1"
    assert {"entropy_n70.png", "entropy_n14.png", "reliability.png"} <= {
        p.name for p in tmp_path.iterdir()}


def test_the_median_error_bound_is_the_largest_radius_fewer_than_half_could_be_within():
    radii = estimation.FLIGHT_RADII
    caps = [0.02, 0.1, 0.3, 0.45, 0.49, 0.5, 0.8, 0.9][:len(radii)]
    assert estimation._median_error_exceeds(np.array(caps)) == radii[4]
    assert estimation._median_error_exceeds(np.full(len(radii), 0.6)) == 0.0
    assert estimation._median_error_exceeds(np.full(len(radii), 0.1)) == radii[-1]
    assert np.isnan(estimation._median_error_exceeds(np.full(len(radii), np.nan)))


def test_a_figure_at_a_time_after_the_serve_is_the_nearest_frame_or_nan_if_it_ended():
    elapsed = np.arange(1, 152) * 0.02 - 0.005  # frames 5 ms off the serve's tick
    values = np.arange(151.0)
    assert estimation._at(elapsed, values, 3.0) == 149.0
    assert estimation._at(elapsed, values, 1.0) == 49.0
    assert np.isnan(estimation._at(elapsed[:100], values[:100], 3.0))
    assert np.isnan(estimation._at(elapsed[:0], values[:0], 3.0))


def test_the_most_probable_shape_is_read_at_three_seconds_after_the_serve():
    elapsed = np.arange(1, 201) * 0.02
    posterior = np.full((200, 7), 0.1)
    posterior[:, 2] = 0.4  # shape 2 leads until 2.5 s, shape 5 after
    posterior[elapsed > 2.5, 5] = 0.5
    record = SimpleNamespace(elapsed=elapsed, shape_posterior=posterior)
    assert estimation.window_top_shape(record) == 5.0
    early = SimpleNamespace(elapsed=elapsed[:120], shape_posterior=posterior[:120])
    assert np.isnan(estimation.window_top_shape(early))


def test_the_90_percent_ellipse_holds_90_percent_of_gaussian_draws():
    rng = np.random.default_rng(0)
    covariance = np.array([[0.04, 0.015], [0.015, 0.01]])
    mean = np.array([3.0, 5.0])
    truths = rng.multivariate_normal(mean, covariance, 4000)
    frames = [SimpleNamespace(truth=truth, belief=SimpleNamespace(
        mean=np.append(mean, [0, 0, 0, 0, 0]), position_covariance=covariance))
        for truth in truths]
    assert abs(estimation._in_region(frames).mean() - 0.9) < 0.015
    shrunk = [SimpleNamespace(truth=f.truth, belief=SimpleNamespace(
        mean=f.belief.mean, position_covariance=covariance / 4)) for f in frames]
    assert estimation._in_region(shrunk).mean() < 0.6  # an overconfident covariance fails


def test_reliability_of_a_calibrated_posterior_follows_the_diagonal():
    """Posteriors drawn so that each shape is true with the probability they give it: every
    well-filled bin's observed frequency is near its mean claimed probability; a posterior
    that always bets everything on a random shape is right 1 time in 7 at probability 1."""
    rng = np.random.default_rng(1)
    posteriors = rng.dirichlet(np.full(7, 0.3), size=20000)
    shapes = np.array([rng.choice(7, p=p) for p in posteriors])
    records = [SimpleNamespace(shape_posterior=p[None, :], shape=s)
               for p, s in zip(posteriors, shapes)]
    edges, claimed, frequency, counts = estimation.reliability(records)
    assert len(edges) == 11 and counts.sum() == 7 * len(posteriors)
    filled = counts > 2000
    assert filled.sum() >= 5
    assert np.all(np.abs(frequency[filled] - claimed[filled]) < 0.03)
    bold = [SimpleNamespace(shape_posterior=np.eye(7)[[rng.integers(7)]], shape=s)
            for s in shapes]
    _, _, frequency, counts = estimation.reliability(bold)
    assert abs(frequency[-1] - 1 / 7) < 0.02 and counts[-1] == len(shapes)


def test_a_mean_over_serves_counts_the_serves_lasting_that_long():
    rows = [np.array([1.0, 2.0, math.nan]), np.array([3.0, math.nan, math.nan]),
            np.array([5.0, 4.0, 1.0])]
    mean = estimation._mean_over_serves(rows)
    assert mean[0] == 3.0 and mean[1] == 3.0 and math.isnan(mean[2])  # 1 of 3 is too few
